"""``sim``: the simulated ROBOTIS-OP2-like humanoid (MuJoCo), a :class:`MotorBackend`. Each MX-28 is a
moving-speed profile, a force-limited PD actuator and gear backlash (docs/sim-model.md)."""

from __future__ import annotations

import math
import os
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..kinematics.joints import (
    DEG_PER_COUNT,
    JOINT_NAMES,
    MAX_COUNT,
    MX28_NO_LOAD_COUNTS_PER_S,
    N_JOINTS,
    angles_to_counts_float,
    counts_to_angles,
)
from .backend import MotorBackend

os.environ.setdefault("MUJOCO_GL", "egl")  # headless; must be set before mujoco is imported

MX28_MAX_SPEED_COUNTS_PER_S = MX28_NO_LOAD_COUNTS_PER_S  # 3754.7 counts/s
RAD_PER_COUNT = math.radians(DEG_PER_COUNT)
DEFAULT_MODEL = "op2_upper.xml"
REST_COUNTS = np.full(N_JOINTS, 2048, dtype=np.int64)  # arms hanging, elbows straight (all in Table 6)


#: why rendering is unavailable in this process, when MUJOCO_GL named a GL library that
#: did not load (mujoco was then imported with rendering disabled); None otherwise
GL_FAILURE: str | None = None


def import_mujoco():
    """``import mujoco``, surviving a MUJOCO_GL library that is missing (mujoco then fails to import at all):
    physics needs no GL, so import it again with rendering disabled and remember why in ``GL_FAILURE``."""
    global GL_FAILURE
    import sys
    import warnings

    try:
        import mujoco

        return mujoco
    except ImportError as e:
        if e.name == "mujoco":
            raise InputError("the sim backend needs mujoco: pip install mujoco") from e
        err: Exception = e
    except Exception as e:  # noqa: BLE001 - e.g. AttributeError from PyOpenGL without its library
        err = e
    gl = os.environ.get("MUJOCO_GL", "")
    GL_FAILURE = f"MUJOCO_GL={gl!r} could not be loaded ({type(err).__name__}: {err})"
    for fallback in (["osmesa"] if gl == "egl" else []) + ["disable"]:
        for name in list(sys.modules):
            if name.split(".")[0] in ("mujoco", "OpenGL"):
                del sys.modules[name]
        os.environ["MUJOCO_GL"] = fallback
        try:
            import mujoco
        except Exception:  # noqa: BLE001 - try the next one
            continue
        if fallback == "disable":
            warnings.warn(f"{GL_FAILURE}; simulating without rendering", RuntimeWarning, stacklevel=2)
        else:
            GL_FAILURE = None
        return mujoco
    raise InputError(f"mujoco could not be imported: {GL_FAILURE}")  # pragma: no cover


def counts_to_radians(counts) -> np.ndarray:
    """Motor counts (..., 6) -> joint angles in radians (keyclone convention, joint table sign)."""
    return np.radians(counts_to_angles(counts))


def radians_to_counts_float(angles_rad) -> np.ndarray:
    """Joint angles (..., 6) in radians -> unrounded, unclamped motor counts."""
    return angles_to_counts_float(np.degrees(np.asarray(angles_rad, dtype=np.float64)))


class SimBackend(MotorBackend):
    """MuJoCo humanoid with six MX-28-like position servos."""

    name = "sim"
    simulated = True

    timestep_s = 0.002  # one physics step
    approach_time_s = 0.05  # P-band of the servo's approach: it slows like a P controller over its last 50 ms
    max_speed_rad_s = MX28_MAX_SPEED_COUNTS_PER_S * RAD_PER_COUNT

    def __init__(self, model_path: str | Path | None = None, initial_counts=None) -> None:
        super().__init__()
        self.model_path = Path(model_path or str(resources.files("keyclone.robot") / "assets" / DEFAULT_MODEL))
        init = REST_COUNTS if initial_counts is None else np.asarray(initial_counts, dtype=np.float64)
        if init.shape != (N_JOINTS,) or not np.all(np.isfinite(init)):
            raise ValueError(f"initial_counts must be {N_JOINTS} finite counts, got {initial_counts!r}")
        self.initial_counts, self.model, self.data = init, None, None
        self.time_s, self._residual_s, self._torque = 0.0, 0.0, False
        self.recorder = None  # a robot.render.FrameRecorder while a video is written

    # -- model access by name -------------------------------------------------------------
    def _load(self) -> None:
        mujoco = import_mujoco()
        if not self.model_path.is_file():
            raise InputError(
                "MuJoCo model file not found; pass an MJCF path or reinstall keyclone", path=str(self.model_path)
            )
        try:
            model = mujoco.MjModel.from_xml_path(str(self.model_path))
        except ValueError as e:
            raise InputError(f"not a valid MJCF model: {e}", path=str(self.model_path)) from e
        model.opt.timestep = self.timestep_s
        self._mj = mujoco
        self.model, self.data = model, mujoco.MjData(model)
        qadr, dadr, act, blq = [], [], [], []
        for name in JOINT_NAMES:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            if jid < 0 or aid < 0:
                raise InputError(
                    f"model has no joint/actuator named {name!r} (expected {', '.join(JOINT_NAMES)})",
                    path=str(self.model_path),
                )
            qadr.append(model.jnt_qposadr[jid])
            dadr.append(model.jnt_dofadr[jid])
            act.append(aid)
            bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name + "_backlash")
            blq.append(model.jnt_qposadr[bid] if bid >= 0 else -1)
        self._qadr, self._dadr, self._act, self._blq = map(np.array, (qadr, dadr, act, blq))
        # servo gains as the model states them: force = ctrl - kp q - kv qdot
        self._kp = -model.actuator_biasprm[self._act, 1].copy()
        self._kv = -model.actuator_biasprm[self._act, 2].copy()
        self._kff = model.dof_damping[self._dadr].copy()  # back-EMF compensated by feed-forward
        self._gain = model.actuator_gainprm[self._act, 0].copy()
        self._bias = model.actuator_biasprm[self._act].copy()

    def joint_angles_rad(self) -> np.ndarray:
        """Measured output angles (motor side + backlash), in ``JOINT_NAMES`` order."""
        if self.model is None:
            self._require_connected()
        q = self.data.qpos[self._qadr].copy()
        has_bl = self._blq >= 0
        q[has_bl] += self.data.qpos[self._blq[has_bl]]
        return q

    # -- MotorBackend ---------------------------------------------------------------------
    def connect(self) -> None:
        if self.model is None:
            self._load()
        mj = self._mj
        mj.mj_resetData(self.model, self.data)
        q0 = counts_to_radians(self.initial_counts)
        self.data.qpos[self._qadr] = q0
        mj.mj_forward(self.model, self.data)
        self._sp, self._goal = q0.copy(), q0.copy()  # profile setpoint and goal (rad)
        self._speed = np.full(N_JOINTS, self.max_speed_rad_s)
        self.set_torque(True)
        self.time_s, self._residual_s, self._connected = 0.0, 0.0, True

    def set_torque(self, on: bool) -> None:
        self._torque = on
        if on:
            self.model.actuator_gainprm[self._act, 0] = self._gain
            self.model.actuator_biasprm[self._act] = self._bias
        else:  # relaxed MX-28: no holding torque at all
            self.model.actuator_gainprm[self._act, 0] = 0.0
            self.model.actuator_biasprm[self._act] = 0.0
            self.data.ctrl[self._act] = 0.0

    def disconnect(self, *, torque_off: bool = False) -> None:
        if not self._connected:
            return
        if torque_off:
            self.set_torque(False)
        else:
            self._goal = self.joint_angles_rad()  # hold where the arm is
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None
        self._connected = False

    def write_goals(self, counts: np.ndarray, speeds_counts_per_s: np.ndarray | None = None) -> None:
        self._require_connected()
        c = np.asarray(counts, dtype=np.float64).reshape(-1)
        if c.shape != (N_JOINTS,) or not np.all(np.isfinite(c)):
            raise ValueError(f"goals must be {N_JOINTS} finite counts, got {counts!r}")
        self._goal = counts_to_radians(c)
        if speeds_counts_per_s is None:
            self._speed = np.full(N_JOINTS, self.max_speed_rad_s)
        else:
            s = np.abs(np.asarray(speeds_counts_per_s, dtype=np.float64).reshape(-1)) * RAD_PER_COUNT
            # an MX-28 moving speed of 0 means "as fast as it can"; never faster than no-load speed
            s = np.where((s > 0) & np.isfinite(s), s, self.max_speed_rad_s)
            self._speed = np.minimum(s, self.max_speed_rad_s)
        if not self._torque:
            self.set_torque(True)

    def read_positions(self) -> np.ndarray:
        self._require_connected()
        c = np.rint(radians_to_counts_float(self.joint_angles_rad()))
        return np.clip(c, 0, MAX_COUNT).astype(np.int64)

    def update(self, dt_s: float) -> None:
        self._require_connected()
        # whole physics steps; the remainder carries over, so callers with any period keep time
        self._residual_s += max(0.0, float(dt_s))
        n = int(np.floor(self._residual_s / self.timestep_s + 1e-6))
        self._residual_s -= n * self.timestep_s
        mj, m, d = self._mj, self.model, self.data
        dt, tau = self.timestep_s, self.approach_time_s
        for _ in range(n):
            if self._torque:
                err = self._goal - self._sp
                v = np.clip(err / tau, -self._speed, self._speed)
                step = v * dt
                # never step past the goal
                step = np.where(np.abs(step) > np.abs(err), err, step)
                self._sp = self._sp + step
                d.ctrl[self._act] = self._kp * self._sp + (self._kv + self._kff) * v
            mj.mj_step(m, d)
            self.time_s += dt
            if self.recorder is not None:
                self.recorder.maybe_capture(self.time_s)
