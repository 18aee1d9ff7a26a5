"""The built-in demonstrator: a scripted person doing the paper's Actions I-IV (III repeats I with natural
variation, IV ends with I's later part), seeded Kinect-like noise, the true angles in ``meta["angles_deg"]``."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import InputError
from ..kinematics.ik import DEFAULT_CONFIG, forward_arms
from ..kinematics.joints import JOINT_NAMES
from .skeleton import KINECT_JOINTS, Skeleton

DEMO_ACTIONS: tuple[str, ...] = ("I", "II", "III", "IV")
DEMO_RATE_HZ = 15.0

# Short names for the script: joint -> index in JOINT_NAMES (l_elbow -> le, r_shoulder_pitch -> rp, ...).
_K = {f"{n[0]}{n.rsplit('_', 1)[1][0]}": i for i, n in enumerate(JOINT_NAMES)}
# Script targets stay inside these (a little inside Table 6; roll 45 caps a moving pitch).
_SAFE_DEG = dict(le=(2.0, 87.0), lr=(-30.0, 88.0), lp=(0.0, 175.0), re=(2.0, 87.0), rr=(-30.0, 88.0), rp=(0.0, 175.0))
REST_DEG = dict(le=12.0, lr=0.0, lp=0.0, re=12.0, rr=0.0, rp=0.0)  # relaxed arms: elbows a little bent

# A script is a list of steps (duration_s, {joint: target_deg}): every named joint moves
# to its target over the step with a minimum-jerk profile; the others hold.
Step = tuple[float, dict]

_I_EARLY: list[Step] = [
    (1.5, {}),  # rest
    (1.4, dict(lp=90, le=15, rp=90, re=15)),  # both arms forward
    (0.4, {}),
    (1.2, dict(rp=160)),  # right arm up overhead
    (0.4, {}),
    (0.6, dict(re=60)),
    (0.6, dict(re=20)),
    (0.6, dict(re=60)),
    (0.6, dict(re=20)),  # wave twice
]
_I_LATE: list[Step] = [
    (1.2, dict(rp=90, le=80, re=80)),  # right arm back forward, both elbows bent
    (0.8, dict(lr=-15, rr=-15)),  # hands towards each other
    (0.8, dict(lr=20, rr=20)),  # and apart
    (0.4, {}),
    (1.2, dict(lp=0, rp=0, lr=0, rr=0, le=12, re=12)),  # arms down
    (1.4, dict(lr=80, rr=80)),  # sideways raise to horizontal (pitch constant: singular pose)
    (0.6, {}),
    (1.4, dict(lr=0, rr=0)),  # down
    (1.5, {}),  # rest
]
_II: list[Step] = [
    (2.0, {}),
    (1.2, dict(lr=45, le=85)),  # left arm out, elbow bent
    (1.2, dict(rr=45, re=85)),  # right arm out, elbow bent
    (0.4, {}),
    (1.0, dict(lp=40, rp=40)),  # both lifted forward a little (roll 45: away from the singular pose)
    (0.8, dict(le=30, re=30)),
    (0.8, dict(le=85, re=85)),
    (1.4, dict(lr=0, rr=0, lp=120, rp=20, le=10, re=40)),  # left arm high in front, right low
    (1.2, dict(lp=20, rp=120, le=40, re=10)),  # swap
    (1.2, dict(lp=120, rp=20, le=10, re=40)),  # swap back
    (1.0, dict(rp=0, re=12)),
    (1.4, dict(lp=0, le=12)),
    (2.5, {}),
]
# Action IV (paper 3.3.3: "partially similar to Action I; the later part of [I] is
# detected as a part of Action IV"): its own, longer and busier first part - left-arm
# led, elbows-bent punches, asymmetric raises, none of I's poses (no both-arms-forward,
# no right arm overhead, no wave) - then it joins I at the end of I's first later move
# (both forearms forward, elbows bent) and does the rest of I's later part exactly.
_IV_OWN: list[Step] = [
    (1.0, {}),  # rest
    (1.0, dict(lp=55, le=85, lr=25)),  # left fist up in guard (right arm stays down)
    (0.5, dict(lp=85, le=12)),  # left jab
    (0.5, dict(lp=55, le=85)),  # back to guard
    (0.5, dict(lp=85, le=12)),  # left jab again
    (0.6, dict(lp=55, le=85, rp=45, re=85)),  # guard, right fist comes up
    (1.1, dict(lp=135, lr=40, le=35, rp=20, rr=30, re=75)),  # left arm high out front, right low and bent
    (0.4, {}),
    (1.1, dict(lp=30, lr=15, le=65, rp=120, rr=40, re=45)),  # swap: right high out, left low
    (0.4, {}),
    (0.8, dict(rp=70, rr=10, re=85, lp=60, lr=35, le=20)),  # right hook across, left swings out front-side
]
# Where IV joins I: the full pose at the end of I's first later step.
_JOIN_DEG = dict(lp=90, lr=0, le=80, rp=90, rr=0, re=80)
_IV: list[Step] = _IV_OWN + [(_I_LATE[0][0], dict(_JOIN_DEG))] + _I_LATE[1:]


def _script(name: str, rng: np.random.Generator) -> list[Step]:
    if name != "III":
        return list({"I": _I_EARLY + _I_LATE, "II": _II, "IV": _IV}[name])
    steps = []  # III: I again, with natural variation in timing and amplitude
    for dur, tgt in _I_EARLY + _I_LATE:
        scale = rng.uniform(0.85, 1.15)
        new = {}
        for k, v in tgt.items():
            rest = REST_DEG[k]
            amp = rng.uniform(0.9, 1.08)
            v2 = v if v == rest else rest + (v - rest) * amp + rng.normal(0, 2.0)  # rest stays rest
            lo, hi = _SAFE_DEG[k]
            new[k] = float(np.clip(v2, lo, hi))
        steps.append((dur * scale, new))
    total = sum(d for d, _ in steps)
    ref = sum(d for d, _ in _I_EARLY + _I_LATE)
    k = ref / total * rng.uniform(0.96, 1.04)  # about the same length overall
    return [(d * k, t) for d, t in steps]


def script_angles(steps: list[Step], rate_hz: float) -> np.ndarray:
    """A script -> joint angles (frames, 6) sampled at ``rate_hz`` (minimum-jerk moves)."""
    total = sum(d for d, _ in steps)
    n = int(round(total * rate_hz))
    t = np.arange(n) / rate_hz
    pose = np.array([REST_DEG[k] for k in sorted(_K, key=_K.get)], dtype=np.float64)
    knots_t, knots = np.concatenate([[0.0], np.cumsum([d for d, _ in steps])]), [pose]
    for _, tgt in steps:
        knots.append(knots[-1].copy())
        knots[-1][[_K[k] for k in tgt]] = list(tgt.values())
    seg = np.clip(np.searchsorted(knots_t, t, side="right") - 1, 0, len(steps) - 1)
    t0 = knots_t[seg]
    d = knots_t[seg + 1] - t0
    tau = np.clip((t - t0) / np.where(d > 0, d, 1.0), 0.0, 1.0)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    a = np.asarray(knots)
    return a[seg] + (a[seg + 1] - a[seg]) * s[:, None]


# Body in the torso frame (forward, left, up), metres, relative to the hips midpoint;
# proportions of a ~1.75 m adult, shoulder points where Kinect v1 puts them.
_BODY = {
    "hip_center": (0.0, 0.0, 0.05),
    "spine": (0.0, 0.0, 0.22),
    "shoulder_center": (0.0, 0.0, 0.50),
    "head": (0.0, 0.0, 0.72),
    "shoulder_left": (0.0, 0.18, 0.46),
    "shoulder_right": (0.0, -0.18, 0.46),
    "hip_left": (0.0, 0.10, 0.0),
    "hip_right": (0.0, -0.10, 0.0),
    "knee_left": (0.02, 0.10, -0.45),
    "knee_right": (0.02, -0.10, -0.45),
    "ankle_left": (0.0, 0.10, -0.86),
    "ankle_right": (0.0, -0.10, -0.86),
    "foot_left": (0.10, 0.10, -0.92),
    "foot_right": (0.10, -0.10, -0.92),
}
UPPER_ARM_M = 0.28
FOREARM_M = 0.25
HAND_M = 0.08
# Joints Kinect v1 mostly infers (MSR: confidence ~0) and places off the body plane.
_INFERRED_TORSO = {"shoulder_center": (0.09, 0.0, 0.0), "spine": (-0.09, 0.0, 0.0), "hip_center": (-0.09, 0.0, 0.0)}
_ARM_JOINTS = ("elbow_left", "wrist_left", "hand_left", "elbow_right", "wrist_right", "hand_right")


def _rot(axis: str, deg: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) about a camera axis."""
    r = np.radians(np.asarray(deg, dtype=np.float64))
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    m = np.broadcast_to(np.eye(3), r.shape + (3, 3)).copy()
    m[..., i, i] = m[..., j, j] = np.cos(r)
    m[..., i, j], m[..., j, i] = -np.sin(r), np.sin(r)
    return m


def body_positions(angles_deg: np.ndarray, rng: np.random.Generator, noise: bool, rate_hz: float):
    """Angles (frames, 6) -> (positions (frames, 20, 3) camera frame, confidence (frames, 20))."""
    n = angles_deg.shape[0]
    arms = forward_arms(angles_deg, UPPER_ARM_M, FOREARM_M, DEFAULT_CONFIG.roll_offset_deg)
    pts = np.zeros((n, len(KINECT_JOINTS), 3))
    for j, name in enumerate(KINECT_JOINTS):
        if name in _BODY:
            pts[:, j] = _BODY[name]
    for side in ("left", "right"):
        sh = np.asarray(_BODY[f"shoulder_{side}"])
        el, wr = arms[f"elbow_{side}"], arms[f"wrist_{side}"]
        pts[:, KINECT_JOINTS.index(f"elbow_{side}")] = sh + el
        pts[:, KINECT_JOINTS.index(f"wrist_{side}")] = sh + wr
        fore = (wr - el) / FOREARM_M
        pts[:, KINECT_JOINTS.index(f"hand_{side}")] = sh + wr + HAND_M * fore
    conf = np.ones((n, len(KINECT_JOINTS)))
    if noise:
        for name, off in _INFERRED_TORSO.items():
            j = KINECT_JOINTS.index(name)
            pts[:, j] += off
            conf[:, j] = 0.0
    # torso (f, l, u) -> camera of a person facing the sensor (x = -l, y = u, z = -f)
    cam = np.stack([-pts[..., 1], pts[..., 2], -pts[..., 0]], axis=-1)
    t = np.arange(n) / rate_hz
    # where the sensor stands: a little to the side, tilted down, person ~2.5 m away
    yaw = rng.uniform(-25, 25)
    tilt = rng.uniform(-15, 5)
    # the person sways a little (whole body; the IK must not care)
    sway_yaw = rng.uniform(2, 5) * np.sin(2 * np.pi * t / rng.uniform(6, 10) + rng.uniform(0, 6.3))
    sway_lean = rng.uniform(1, 3) * np.sin(2 * np.pi * t / rng.uniform(5, 9) + rng.uniform(0, 6.3))
    R = _rot("x", np.full(n, tilt)) @ _rot("y", yaw + sway_yaw) @ _rot("x", sway_lean)
    cam = np.einsum("fij,fkj->fki", R, cam)
    shift = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.2), rng.uniform(2.2, 2.9)])
    drift = 0.02 * np.sin(2 * np.pi * t / 8.0)[:, None] * np.array([1.0, 0.0, 0.5])
    cam = cam + shift + drift[:, None, :]
    if noise:
        sigma = np.array([0.004, 0.004, 0.008])  # depth is noisier than the image plane
        cam = cam + rng.normal(size=cam.shape) * sigma
        wob = np.zeros_like(cam)  # slow per-joint wobble (AR(1), ~1 s)
        e = rng.normal(size=cam.shape) * 0.004 * np.sqrt(1 - 0.9**2)
        for k in range(1, n):
            wob[k] = 0.9 * wob[k - 1] + e[k]
        cam = cam + wob
        for name in _ARM_JOINTS:  # occasional inferred joints: a few frames, a few cm off
            j = KINECT_JOINTS.index(name)
            k = 0
            while k < n:
                if rng.random() < 0.012:
                    ln = int(rng.integers(1, 6))
                    off = rng.normal(size=3)
                    off *= rng.uniform(0.03, 0.06) / np.linalg.norm(off)
                    cam[k : k + ln, j] += off
                    conf[k : k + ln, j] = 0.0
                    k += ln
                k += 1
        for side in ("left", "right"):  # Kinect's hands are unsure more often than not
            j = KINECT_JOINTS.index(f"hand_{side}")
            conf[:, j] = np.minimum(conf[:, j], rng.uniform(0.3, 1.0, size=n))
    return cam, conf


def demo_action(name: str, *, seed: int = 0, noise: bool = True, rate_hz: float = DEMO_RATE_HZ) -> Skeleton:
    """One scripted action (``"I"``, ``"II"``, ``"III"`` or ``"IV"``) as a ``Skeleton``, the ground truth in
    ``meta["angles_deg"]``; the same ``(name, seed, noise, rate_hz)`` always gives the same sequence."""
    if name not in DEMO_ACTIONS:
        raise InputError(f"unknown demo action {name!r}; expected one of {', '.join(DEMO_ACTIONS)}")
    if not (rate_hz > 0 and np.isfinite(rate_hz)):
        raise InputError(f"rate_hz must be a positive number, got {rate_hz}")
    base = 1000 * (1 + DEMO_ACTIONS.index(name))
    script_rng = np.random.default_rng([seed, base])
    angles = script_angles(_script(name, script_rng), rate_hz)
    pos, conf = body_positions(angles, np.random.default_rng([seed, base, 7]), noise, rate_hz)
    n, meta = angles.shape[0], {"angles_deg": angles, "action": name, "seed": seed, "noise": noise, "format": "demo"}
    t, ids = np.arange(n) / rate_hz, np.arange(n, dtype=np.int64)
    return Skeleton(pos, KINECT_JOINTS, t, conf, f"demo:{name}", float(rate_hz), ids, meta)


def load_demo(path: str, frames: tuple[int, int] | None = None) -> Skeleton:
    """``demo:NAME`` or ``demo:NAME:SEED`` (the loader's entry); ``frames`` = frame indices, inclusive."""
    parts = path.split(":")
    if len(parts) not in (2, 3) or parts[0] != "demo":
        raise InputError("expected demo:NAME or demo:NAME:SEED, e.g. demo:I", path=path)
    seed = 0
    if len(parts) == 3:
        try:
            seed = int(parts[2])
        except ValueError:
            raise InputError(f"demo seed {parts[2]!r} is not an integer", path=path) from None
        if seed < 0:
            raise InputError(f"demo seed must be >= 0, got {seed}", path=path)
    try:
        sk = demo_action(parts[1], seed=seed)
    except InputError as e:
        raise InputError(e.message, path=path) from e
    if frames is None:
        return sk
    a, b = frames
    if a >= sk.n_frames:
        raise InputError(f"no frames {a}..{b}: the demo has frames 0..{sk.n_frames - 1}", path=path)
    b = min(b, sk.n_frames - 1)
    return replace(sk.slice(a, b + 1), meta={**sk.meta, "angles_deg": sk.meta["angles_deg"][a : b + 1]})
