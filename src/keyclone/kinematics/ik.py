"""Inverse kinematics: a human skeleton -> the six joint angles, then MX-28 counts within Table 6 (every clamp
counted, NaN/inf never passes); the geometry is in docs/kinematics.md. Pure."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..source.skeleton import Skeleton
from .joints import (
    JOINT_NAMES,
    MAX_COUNTS,
    MIN_COUNTS,
    N_JOINTS,
    angles_to_counts_float,
    clamp_counts,
    counts_to_angles,
    joint_index,
)

_PELVIS = {"hips": ("hip_left", "hip_right"), "hip_center": ("hip_center",), "spine": ("spine",)}
_UP_FROM = ("auto", *_PELVIS)

# Per arm: (side sign, pitch index, roll index, elbow index in JOINT_NAMES, shoulder, elbow, wrist).
ARMS: tuple[tuple[int, int, int, int, str, str, str], ...] = tuple(
    (sign, joint_index(f"{s}_shoulder_pitch"), joint_index(f"{s}_shoulder_roll"), joint_index(f"{s}_elbow"))
    + (f"shoulder_{side}", f"elbow_{side}", f"wrist_{side}")
    for sign, s, side in ((+1, "l", "left"), (-1, "r", "right"))
)

# Table 6 limits in degrees (low, high) per joint, in JOINT_NAMES order.
LIMITS_LOW_DEG, LIMITS_HIGH_DEG = np.sort([counts_to_angles(MIN_COUNTS), counts_to_angles(MAX_COUNTS)], axis=0)


@dataclass(frozen=True)
class JointTrajectory:
    """The six joint angles and motor counts of a sequence."""

    angles_deg: np.ndarray  # (frames, 6) float64, keyclone convention (joints.py), before limits
    counts: np.ndarray  # (frames, 6) int64 motor counts after Table 6 limits
    times_s: np.ndarray  # (frames,) float64 seconds
    clamped: np.ndarray  # (frames, 6) bool, True where a limit (or a NaN guard) changed the value
    joint_names: tuple[str, ...] = JOINT_NAMES

    @property
    def n_frames(self) -> int:
        return int(self.counts.shape[0])

    @property
    def n_clamped(self) -> int:
        return int(self.clamped.sum())


@dataclass(frozen=True)
class IKConfig:
    hold_band_deg: float = 10.0  # upper arm within this angle of the left axis: pitch held at its previous value
    blend_band_deg: float = 30.0  # from hold_band_deg to this: pitch blends linearly from previous to measured
    branch_hysteresis_deg: float = 25.0  # take the other (p +- 180, 180 - r) solution only if this much less out
    # of limits. roll_offset_deg, subtracted from both shoulder rolls: Kinect puts its shoulder joints ~5 cm
    # inside the anatomical ones, so hanging arms read ~10 deg abducted (MSR s01-s03; docs/kinematics.md)
    roll_offset_deg: float = 10.0
    up_from: str = "auto"  # pelvis point: "auto" (hips midpoint, else hip_center, else spine) or one of them

    def __post_init__(self) -> None:
        if not (0.0 <= self.hold_band_deg <= self.blend_band_deg <= 90.0):
            raise ValueError(
                f"need 0 <= hold_band_deg <= blend_band_deg <= 90, got {self.hold_band_deg}, {self.blend_band_deg}"
            )
        if not (self.branch_hysteresis_deg >= 0.0):
            raise ValueError(f"branch_hysteresis_deg must be >= 0, got {self.branch_hysteresis_deg}")
        if not math.isfinite(self.roll_offset_deg) or abs(self.roll_offset_deg) > 45.0:
            raise ValueError(f"roll_offset_deg must be finite and within +-45 deg, got {self.roll_offset_deg}")
        if self.up_from not in _UP_FROM:
            raise ValueError(f"up_from must be one of {', '.join(_UP_FROM)}, got {self.up_from!r}")


DEFAULT_CONFIG = IKConfig()


def _pelvis_names(names: tuple[str, ...], up_from: str) -> tuple[str, ...]:
    for key in ("hips", "hip_center", "spine") if up_from == "auto" else (up_from,):
        if all(n in names for n in _PELVIS[key]):
            return _PELVIS[key]
    raise KeyError(
        f"the skeleton needs hip_left+hip_right, hip_center or spine for the torso axis; it has {', '.join(names)}"
    )


def torso_frames(positions_m: np.ndarray, joint_names, up_from: str = "auto") -> np.ndarray:
    """Torso rotation (frames, 3, 3): rows are the forward, left and up axes in camera coordinates
    (``R @ v_camera`` gives ``(forward, left, up)``). NaN where the torso is degenerate."""
    names = tuple(joint_names)
    missing = [n for arm in ARMS for n in arm[4:] if n not in names]
    if missing:
        raise KeyError(f"the skeleton lacks {', '.join(missing)} needed by the inverse kinematics")
    p = np.asarray(positions_m, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        sl, sr = p[:, names.index("shoulder_left")], p[:, names.index("shoulder_right")]
        pel = np.mean([p[:, names.index(n)] for n in _pelvis_names(names, up_from)], axis=0)
        up = 0.5 * (sl + sr) - pel
        up = up / np.linalg.norm(up, axis=-1, keepdims=True)
        lat = sl - sr
        lat = lat - np.sum(lat * up, axis=-1, keepdims=True) * up
        nl = np.linalg.norm(lat, axis=-1, keepdims=True)
        lat = np.where(nl > 1e-9, lat / nl, np.nan)
        return np.stack([np.cross(lat, up), lat, up], axis=-2)


def arm_vectors(positions_m: np.ndarray, joint_names, R: np.ndarray):
    """Per arm: unit upper-arm direction (frames, 3) in torso coordinates and elbow angle (frames,)."""
    names = tuple(joint_names)
    p = np.asarray(positions_m, dtype=np.float64)
    out = []
    for _s, _ip, _ir, _ie, sh, el, wr in ARMS:
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            ua = p[:, names.index(el)] - p[:, names.index(sh)]
            fa = p[:, names.index(wr)] - p[:, names.index(el)]
            d = np.einsum("fij,fj->fi", R, ua)
            n = np.linalg.norm(d, axis=-1, keepdims=True)
            d = np.where(n > 1e-9, d / n, np.nan)
            cr = np.linalg.norm(np.cross(ua, fa), axis=-1)
            dot = np.sum(ua * fa, axis=-1)
            elbow = np.degrees(np.arctan2(cr, dot))
            nfa, nua = np.linalg.norm(fa, axis=-1), np.linalg.norm(ua, axis=-1)
            bad = ~(np.isfinite(nfa) & np.isfinite(nua) & (nfa > 1e-9) & (nua > 1e-9))
            elbow = np.where(bad, np.nan, elbow)
        out.append((d, elbow))
    return out


def _wrap180(x):
    return (x + 180.0) % 360.0 - 180.0


def _excess(v, lo, hi):
    return max(lo - v, 0.0) + max(v - hi, 0.0)


def _up(deg: float) -> float:
    """An angle from (-270, 270] wrapped into (-90, 270]."""
    return deg + 360.0 if deg <= -90.0 else deg


def _roll_for_pitch(f: float, a: float, u: float, p_deg: float) -> float:
    """Best roll for a given pitch: r = atan2(s l, f sin p - u cos p), wrapped into (-90, 270]."""
    pr = math.radians(p_deg)
    return _up(math.degrees(math.atan2(a, f * math.sin(pr) - u * math.cos(pr))))


def _select(f: float, a: float, u: float, prev_p: float | None, ip: int, ir: int, cfg: IKConfig) -> tuple[float, float]:
    """The sequential step for one arm and one frame: (pitch, roll) in degrees from direction (f, s*l, u)."""
    p_a = _up(math.degrees(math.atan2(f, -u)))
    p_b = _up(p_a - 180.0)
    sigma = math.degrees(math.asin(min(1.0, math.hypot(f, u))))  # angle between the upper arm and the left axis
    lo_p, hi_p = LIMITS_LOW_DEG[ip], LIMITS_HIGH_DEG[ip]
    lo_r, hi_r = LIMITS_LOW_DEG[ir], LIMITS_HIGH_DEG[ir]

    def cost(p: float) -> float:
        return _excess(p, lo_p, hi_p) + _excess(_roll_for_pitch(f, a, u, p) - cfg.roll_offset_deg, lo_r, hi_r)

    if prev_p is None:  # first frame: the principal solution unless clearly worse
        p = p_b if cost(p_b) + cfg.branch_hysteresis_deg < cost(p_a) else p_a
        return p, _roll_for_pitch(f, a, u, p)
    da = abs(_wrap180(p_a - prev_p))
    db = abs(_wrap180(p_b - prev_p))
    near, far = (p_a, p_b) if da <= db else (p_b, p_a)
    hold, blend = cfg.hold_band_deg, cfg.blend_band_deg
    w = 0.0 if sigma <= hold else 1.0 if sigma >= blend else (sigma - hold) / (blend - hold)
    if w >= 1.0:
        p = far if cost(far) + cfg.branch_hysteresis_deg < cost(near) else near
    else:
        p = prev_p + w * _wrap180(near - prev_p)
        p = p + 360.0 if p <= -90.0 else (p - 360.0 if p > 270.0 else p)
    return p, _roll_for_pitch(f, a, u, p)


def solve_frame(
    positions_m: np.ndarray, joint_names, *, prev_angles_deg: np.ndarray | None = None, config: IKConfig | None = None
) -> np.ndarray:
    """Six angles (degrees, before limits) for one frame (joints, 3) after ``prev_angles_deg`` (None: the first
    frame); NaN where the frame is degenerate (``FrameSolver`` holds those)."""
    p = np.asarray(positions_m, dtype=np.float64)[None]
    return _solve(p, tuple(joint_names), config or DEFAULT_CONFIG, prev_angles_deg)[0]


class FrameSolver:
    """Stateful live IK: ``step(positions (joints, 3), names) -> angles (6,)``, always finite: a frame that
    cannot be solved holds the last good angles (0 before any) and says so in ``last_held``."""

    def __init__(self, config: IKConfig | None = None):
        self.config = config or DEFAULT_CONFIG
        self._last = np.full(N_JOINTS, np.nan)  # last finite answer per joint, NaN before any
        self.last_held = np.zeros(N_JOINTS, dtype=bool)

    def step(self, positions_m: np.ndarray, joint_names) -> np.ndarray:
        a = solve_frame(positions_m, joint_names, prev_angles_deg=self._last, config=self.config)
        bad = ~np.isfinite(a)
        self._last = np.where(bad, self._last, a)
        self.last_held = bad
        return np.where(np.isfinite(self._last), self._last, 0.0)


def solve_angles(positions_m: np.ndarray, joint_names, config: IKConfig | None = None) -> np.ndarray:
    """``solve_frame`` over a sequence (frames, joints, 3) -> angles (frames, 6)."""
    return _solve(np.asarray(positions_m, dtype=np.float64), tuple(joint_names), config or DEFAULT_CONFIG, None)


def _solve(p: np.ndarray, names: tuple[str, ...], cfg: IKConfig, prev_deg: np.ndarray | None) -> np.ndarray:
    out = np.full((p.shape[0], N_JOINTS), np.nan)
    for (s, ip, ir, ie, *_), (d, elbow) in zip(ARMS, arm_vectors(p, names, torso_frames(p, names, cfg.up_from))):
        out[:, ie] = elbow
        f, a, u = d[:, 0].tolist(), (s * d[:, 1]).tolist(), d[:, 2].tolist()
        prev = None if prev_deg is None or not np.isfinite(prev_deg[ip]) else float(prev_deg[ip])
        for k in np.flatnonzero(np.isfinite(np.arctan2(d[:, 0], -d[:, 2]))).tolist():
            prev, roll = _select(f[k], a[k], u[k], prev, ip, ir, cfg)
            out[k, ip], out[k, ir] = prev, roll - cfg.roll_offset_deg
    return out


def to_trajectory(angles_deg: np.ndarray, times_s: np.ndarray) -> JointTrajectory:
    """Angles (frames, 6) -> ``JointTrajectory`` with counts after Table 6 limits; a non-finite angle is
    held at the joint's last finite value and counted as clamped."""
    a = np.asarray(angles_deg, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != N_JOINTS:
        raise ValueError(f"angles_deg must be (frames, {N_JOINTS}), got {a.shape}")
    t = np.asarray(times_s, dtype=np.float64)
    if t.shape != (len(a),):
        raise ValueError(f"times_s must be ({len(a)},) -- one time per frame of angles_deg {a.shape} -- got {t.shape}")
    bad = ~np.isfinite(a)  # held at the joint's last finite value (0 before any)
    last = np.maximum.accumulate(np.where(~bad, np.arange(len(a))[:, None], -1), axis=0)
    held = np.where(last < 0, 0.0, np.take_along_axis(np.where(bad, 0.0, a), np.maximum(last, 0), axis=0))
    counts, clamped = clamp_counts(angles_to_counts_float(held))
    return JointTrajectory(angles_deg=held, counts=counts, times_s=t.copy(), clamped=clamped | bad)


def forward_arms(
    angles_deg: np.ndarray, upper_arm_m: float = 0.28, forearm_m: float = 0.26, roll_offset_deg: float | None = None
) -> dict[str, np.ndarray]:
    """Forward kinematics consistent with the IK: angles (frames, 6) -> ``{"elbow_left": (frames, 3), "wrist_left",
    ...}``, (forward, left, up) metres from the shoulder: roll about forward (plus ``roll_offset_deg``, the IK's
    by default), then pitch about left; the elbow bends the forearm forward, no upper-arm twist."""
    a = np.asarray(angles_deg, dtype=np.float64)
    off = DEFAULT_CONFIG.roll_offset_deg if roll_offset_deg is None else roll_offset_deg
    out: dict[str, np.ndarray] = {}
    for s, ip, ir, ie, _sh, el, wr in ARMS:
        p = np.radians(a[:, ip])
        r = np.radians(s * (a[:, ir] + off))
        e = np.radians(a[:, ie])

        # local vectors at zero pose: upper arm (0, 0, -1), forearm (sin e, 0, -cos e)
        def chain(vf, vl, vu):
            l1 = vl * np.cos(r) - vu * np.sin(r)
            u1 = vl * np.sin(r) + vu * np.cos(r)
            f2 = vf * np.cos(p) - u1 * np.sin(p)
            u2 = vf * np.sin(p) + u1 * np.cos(p)
            return np.stack([f2, l1, u2], axis=-1)

        zero = np.zeros_like(p)
        upper = chain(zero, zero, -np.ones_like(p))
        fore = chain(np.sin(e), zero, -np.cos(e))
        out[el] = upper_arm_m * upper
        out[wr] = upper_arm_m * upper + forearm_m * fore
    return out


def config_for(skel: Skeleton) -> IKConfig:
    """The default config, with the source's own shoulder-roll bias if it declares one: a source whose
    shoulder joints are not Kinect v1's sets ``skel.meta["ik_roll_offset_deg"]`` (0 = anatomical)."""
    off = skel.meta.get("ik_roll_offset_deg")
    if off is None:
        return DEFAULT_CONFIG
    try:
        return IKConfig(roll_offset_deg=float(off))
    except (TypeError, ValueError) as e:
        raise InputError(f"ik_roll_offset_deg {off!r}: {e}", path=skel.source or None) from None


def solve(skel: Skeleton, config: IKConfig | None = None) -> JointTrajectory:
    """``Skeleton`` -> ``JointTrajectory`` (counts within limits); without ``config``, ``config_for(skel)``."""
    config = config or config_for(skel)
    try:
        angles = solve_angles(skel.positions_m, skel.joint_names, config)
    except KeyError as e:
        raise InputError(f"{e.args[0]} (inverse kinematics)", path=skel.source or None) from e
    return to_trajectory(angles, skel.times_s)
