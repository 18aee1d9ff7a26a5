"""The one joint table: names, order, signs, Table 6 limits and servo IDs of the six joints; every JSON field,
packet and array holds the joints in ``JOINT_NAMES`` order. ``counts = 2048 + sign * angle_deg / DEG_PER_COUNT``
(conventions in docs/kinematics.md)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

COUNTS_PER_TURN = 4096
CENTER_COUNT = 2048
MAX_COUNT = COUNTS_PER_TURN - 1
DEG_PER_COUNT = 360.0 / COUNTS_PER_TURN  # 0.0879 deg; the paper rounds it to 0.0878
MX28_NO_LOAD_COUNTS_PER_S = 55.0 * COUNTS_PER_TURN / 60.0  # 55 rpm at 12 V (ROBOTIS e-manual, MX-28)


@dataclass(frozen=True)
class Joint:
    name: str  # keyclone joint name, also the MJCF joint name
    paper_name: str  # as in the paper's Table 6
    sign: int  # +1 / -1: counts = CENTER + sign * angle / DEG_PER_COUNT
    min_count: int  # Table 6 lower limit (inclusive); "N/A" = the motor's own end
    max_count: int  # Table 6 upper limit (inclusive)
    servo_id: int  # ROBOTIS OP2 default Dynamixel ID


JOINTS: tuple[Joint, ...] = (
    Joint("l_elbow", "L_Elbow", +1, 1300, 3072, 6),
    Joint("l_shoulder_roll", "L_Shoulder_Roll", -1, 512, 2560, 4),
    Joint("l_shoulder_pitch", "L_Shoulder_Pitch", +1, 2048, MAX_COUNT, 2),
    Joint("r_elbow", "R_Elbow", -1, 1024, 2700, 5),
    Joint("r_shoulder_roll", "R_Shoulder_Roll", +1, 1536, 3584, 3),
    Joint("r_shoulder_pitch", "R_Shoulder_Pitch", -1, 0, 2048, 1),
)

JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in JOINTS)
N_JOINTS = len(JOINTS)
SIGNS = np.array([j.sign for j in JOINTS], dtype=np.int64)
MIN_COUNTS = np.array([j.min_count for j in JOINTS], dtype=np.int64)
MAX_COUNTS = np.array([j.max_count for j in JOINTS], dtype=np.int64)
SERVO_IDS = np.array([j.servo_id for j in JOINTS], dtype=np.int64)


def joint_index(name: str) -> int:
    """Index of a joint in ``JOINT_NAMES``; accepts the paper's names too."""
    for i, j in enumerate(JOINTS):
        if name in (j.name, j.paper_name):
            return i
    raise KeyError(f"unknown joint {name!r}; expected one of {', '.join(JOINT_NAMES)}")


def _check_joint_axis(a: np.ndarray, what: str) -> np.ndarray:
    """``a`` itself when its last axis holds the six joints; else a ValueError saying what was expected."""
    if a.shape[-1:] != (N_JOINTS,):
        raise ValueError(
            f"{what}: expected shape (..., {N_JOINTS}) (one value per joint, {', '.join(JOINT_NAMES)}), got {a.shape}"
        )
    return a


def angles_to_counts_float(angles_deg: np.ndarray) -> np.ndarray:
    """Angles (..., 6) in degrees -> unclamped, unrounded motor counts."""
    a = _check_joint_axis(np.asarray(angles_deg, dtype=np.float64), "angles_to_counts_float")
    return CENTER_COUNT + SIGNS * a / DEG_PER_COUNT


def counts_to_angles(counts: np.ndarray) -> np.ndarray:
    """Motor counts (..., 6) -> joint angles in degrees (keyclone convention)."""
    c = _check_joint_axis(np.asarray(counts, dtype=np.float64), "counts_to_angles")
    return (c - CENTER_COUNT) * SIGNS * DEG_PER_COUNT


def clamp_counts(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(int64 counts, clamped mask)``: counts (..., 6) rounded and clamped to the Table 6 limits; NaN or
    inf becomes the joint's centre clamped into its range, reported as clamped."""
    c = _check_joint_axis(np.asarray(counts, dtype=np.float64), "clamp_counts")
    bad = ~np.isfinite(c)
    safe_center = np.clip(CENTER_COUNT, MIN_COUNTS, MAX_COUNTS).astype(np.float64)
    c = np.where(bad, np.broadcast_to(safe_center, c.shape), c)
    r = np.rint(c)
    out = np.clip(r, MIN_COUNTS, MAX_COUNTS)
    clamped = bad | (out != r)
    return out.astype(np.int64), clamped


def within_limits(counts: np.ndarray) -> bool:
    """True when every value of ``counts`` (..., 6) is finite and inside Table 6."""
    c = np.asarray(counts)
    if not np.all(np.isfinite(c)):
        return False
    return bool(np.all((c >= MIN_COUNTS) & (c <= MAX_COUNTS)))
