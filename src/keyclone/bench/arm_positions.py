"""The person's 3D arm positions as a duplicate reference: what the robot's six joints do not hold.

Each arm's elbow and wrist, relative to the shoulder centre, in torso lengths, sampled at a
fixed rate, compared by LCSS per arm (the arm moving more held tight, the other loose).
``keyclone bench dedupe`` reports it beside the library's decisions, with what storing it
would cost (:func:`stored_bytes`); the library does not store it (the robot is sent joint
counts only, Figure 2). Pure: no I/O. tests/ hold the numba kernel equal to a plain DP.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..library.similarity import lcss_of_hits

# per arm, the points compared (Kinect v1 names; a skeleton without them has no reference)
ARM_POINTS = (("elbow_left", "wrist_left"), ("elbow_right", "wrist_right"))
WRIST = 1  # index of the wrist within an arm's points: how much an arm moves is its wrist's path
POINT_NAMES = tuple(j for arm in ARM_POINTS for j in arm)  # the order of arm_points' second axis


@dataclass(frozen=True)
class PositionMatch:
    tolerance_torso: float = 0.30  # the arm moving more: each point within this distance (torso lengths)
    other_arm_torso: float = 1.20  # the other arm: each point within this distance (torso lengths)
    window: float = 0.2  # matched samples at most this fraction of the duration apart in phase
    quantum_torso: float = 0.05  # points are compared on this grid (what a stored copy would keep)
    sample_s: float = 1 / 15  # the points are resampled at this period (MSR's frame period)
    threshold: float = 0.56  # LCSS / longer length: a duplicate at or above it (best F1 at P >= 0.90 on s01-s03)

    def __post_init__(self):
        for name in ("tolerance_torso", "other_arm_torso", "quantum_torso", "sample_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        if not 0 <= self.window <= 1:
            raise ValueError(f"window must be 0..1 (a fraction of the duration), got {self.window!r}")
        if not 0 <= self.threshold <= 1:
            raise ValueError(f"threshold must be 0..1, got {self.threshold!r}")


def _origin_and_pelvis(names: tuple[str, ...], p: np.ndarray, where: str):
    def mean_of(*js):
        return np.mean([p[:, names.index(j)] for j in js], axis=0)

    if "shoulder_center" in names:
        origin = mean_of("shoulder_center")
    elif "shoulder_left" in names and "shoulder_right" in names:
        origin = mean_of("shoulder_left", "shoulder_right")
    else:
        raise InputError("the skeleton has no shoulder_center nor shoulder_left + shoulder_right", path=where)
    for js in (("hip_center",), ("hip_left", "hip_right"), ("spine",)):
        if all(j in names for j in js):
            return origin, mean_of(*js)
    raise InputError("the skeleton has no hip_center, hip_left + hip_right nor spine for its torso length", path=where)


def arm_points(positions_m, joint_names, times_s, config: PositionMatch = PositionMatch(), where: str = "skeleton"):
    """Quantised arm points (samples, 4, 3) int64: elbow and wrist of the left, then the right arm.

    Relative to the shoulder centre (camera axes: the body's turn is kept, it tells actions
    apart), divided by the recording's median torso length (shoulder centre to pelvis), on
    the ``quantum_torso`` grid, linearly resampled every ``sample_s`` from the first frame.
    Frames where a point is not finite are interpolated from their neighbours; an
    ``InputError`` when a point is never finite or the torso length cannot be measured.
    """
    names = tuple(joint_names)
    p = np.asarray(positions_m, dtype=np.float64)
    t = np.asarray(times_s, dtype=np.float64)
    if p.ndim != 3 or p.shape[1:] != (len(names), 3) or t.shape != (len(p),) or len(p) < 1:
        raise InputError(
            f"expected positions (frames, {len(names)}, 3) and times (frames,), got {p.shape} and {t.shape}", path=where
        )
    missing = [j for j in POINT_NAMES if j not in names]
    if missing:
        raise InputError(f"the skeleton has no {', '.join(missing)}: no arm-position reference", path=where)
    origin, pelvis = _origin_and_pelvis(names, p, where)
    with np.errstate(invalid="ignore"):
        torso = np.linalg.norm(origin - pelvis, axis=1)
    torso = torso[np.isfinite(torso) & (torso > 1e-6)]
    if not len(torso):
        raise InputError("the torso length (shoulder centre to pelvis) is never measurable", path=where)
    rel = (np.stack([p[:, names.index(j)] for j in POINT_NAMES], axis=1) - origin[:, None]) / np.median(torso)
    n = max(1, int(np.floor((t[-1] - t[0]) / config.sample_s + 1e-9)) + 1)
    ts = t[0] + config.sample_s * np.arange(n)
    out = np.empty((n, rel.shape[1], 3))
    for k in range(rel.shape[1]):
        for c in range(3):
            v = rel[:, k, c]
            ok = np.isfinite(v)
            if not ok.any():
                raise InputError(f"{POINT_NAMES[k]} is never tracked", path=where)
            out[:, k, c] = np.interp(ts, t[ok], v[ok])
    return np.rint(out / config.quantum_torso).astype(np.int64)


def stored_bytes(points: np.ndarray) -> int:
    """What storing these quantised points would cost: zlib (level 9) of their frame-to-frame deltas.

    Measured, not a format keyclone writes: deltas as int8 when they fit (else int16), one
    byte of header for the width.
    """
    q = np.asarray(points, dtype=np.int64).reshape(len(points), -1)
    d = np.diff(np.vstack([np.zeros((1, q.shape[1]), np.int64), q]), axis=0)
    raw = d.astype(np.int8).tobytes() if np.abs(d).max(initial=0) < 128 else d.astype("<i2").tobytes()
    return 1 + len(zlib.compress(raw, 9))


def _moving_more(a: np.ndarray, b: np.ndarray) -> int:
    """0 when the left arm's wrist travels at least as far as the right's over both motions, else 1."""

    def path(z, arm):
        w = z[:, 2 * arm + WRIST].astype(np.float64)
        return float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum()) if len(w) > 1 else 0.0

    return 0 if path(a, 0) + path(b, 0) >= path(a, 1) + path(b, 1) else 1


def tolerances_sq(a, b, config: PositionMatch) -> np.ndarray:
    """Squared per-arm tolerances in quanta: (left, right)."""
    tight = (config.tolerance_torso / config.quantum_torso) ** 2
    loose = (config.other_arm_torso / config.quantum_torso) ** 2
    return np.array([tight, loose] if _moving_more(a, b) == 0 else [loose, tight])


def checked_points(a, b):
    a = np.ascontiguousarray(a, dtype=np.int64)
    b = np.ascontiguousarray(b, dtype=np.int64)
    for x in (a, b):
        if x.ndim != 3 or x.shape[1:] != (4, 3):
            raise ValueError(f"arm points must be (samples, 4, 3) from arm_points(), got {x.shape}")
    return a, b


_ARM_HITS = None


def similarity(a, b, config: PositionMatch = PositionMatch()) -> float:
    """Per arm, LCSS of the arm's points (every point within its arm's tolerance, in phase); the smaller
    of the two arms' LCSS, divided by the longer length (numba: which samples each arm matches, then
    ``similarity.lcss_of_hits``)."""
    global _ARM_HITS
    if _ARM_HITS is None:
        import numba

        @numba.njit(cache=True)
        def _kernel(a, b, arm, tol_sq):
            hits = np.ones((a.shape[0], b.shape[0]), dtype=np.bool_)
            for i in range(a.shape[0]):
                for j in range(b.shape[0]):
                    for k in range(2 * arm, 2 * arm + 2):  # the arm's elbow, then its wrist
                        d = 0
                        for c in range(3):
                            e = a[i, k, c] - b[j, k, c]
                            d += e * e
                        if d > tol_sq:
                            hits[i, j] = False
                            break
            return hits

        _ARM_HITS = _kernel
    a, b = checked_points(a, b)
    if len(a) == 0 or len(b) == 0:
        return 0.0
    tol = tolerances_sq(a, b, config)
    return min(lcss_of_hits(_ARM_HITS(a, b, arm, float(tol[arm])), config.window) for arm in (0, 1)) / max(
        len(a), len(b)
    )
