"""What the inverse kinematics makes of recordings: per joint, how often and how far the Table 6 limits
clamp the angle, and what arms at rest read on the first frames (``keyclone ik-report``). Pure."""

from __future__ import annotations

import numpy as np

from .ik import LIMITS_HIGH_DEG, LIMITS_LOW_DEG
from .joints import JOINT_NAMES


def _r(x, nd: int) -> float:
    return round(float(x), nd)


def clamp_report(per_file: list[dict], first_frames: int = 3) -> dict:
    """``per_file``: ``{"angles_deg": (frames, 6)[, "truth_deg": (frames, 6)]}`` per recording -> the report."""
    if not per_file:
        return {"files": 0, "frames": 0, "joints": list(JOINT_NAMES), "per_joint": [], "rest_median_deg": None}
    A = np.concatenate([f["angles_deg"] for f in per_file])
    low, high = np.maximum(LIMITS_LOW_DEG - A, 0.0), np.maximum(A - LIMITS_HIGH_DEG, 0.0)
    exc = low + high
    rest = np.array([f["angles_deg"][:first_frames].mean(axis=0) for f in per_file])
    ends = np.cumsum([len(f["angles_deg"]) for f in per_file])[:-1]
    files_clamped = np.array([m.any(axis=0) for m in np.split(exc > 0, ends)])
    truth = [f for f in per_file if "truth_deg" in f]
    err = np.concatenate([np.abs(f["angles_deg"] - f["truth_deg"]) for f in truth]) if truth else None
    rows = []
    for j, name in enumerate(JOINT_NAMES):
        c, e = exc[:, j] > 0, exc[:, j]
        row = {
            "joint": name,
            "range_deg": [_r(LIMITS_LOW_DEG[j], 1) + 0.0, _r(LIMITS_HIGH_DEG[j], 1) + 0.0],
            "clamped_frames": int(c.sum()),
            "clamped_pct": _r(100.0 * c.mean(), 2),
            "below_pct": _r(100.0 * (low[:, j] > 0).mean(), 2),
            "above_pct": _r(100.0 * (high[:, j] > 0).mean(), 2),
            "mean_excess_deg": _r(e[c].mean(), 2) if c.any() else 0.0,
            "median_excess_deg": _r(np.median(e[c]), 2) if c.any() else 0.0,
            "max_excess_deg": _r(e.max(), 2),
            "clamped_over_10deg_pct": _r(100.0 * (e > 10.0).mean(), 2),
            "files_with_clamps_pct": _r(100.0 * files_clamped[:, j].mean(), 1),
            "rest_median_deg": _r(np.median(rest[:, j]), 1),
            "rest_iqr_deg": [_r(np.percentile(rest[:, j], 25), 1), _r(np.percentile(rest[:, j], 75), 1)],
        }
        if err is not None:
            row["truth_mean_abs_err_deg"] = _r(err[:, j].mean(), 2)
            row["truth_p95_abs_err_deg"] = _r(np.percentile(err[:, j], 95), 2)
        rows.append(row)
    return {
        "files": len(per_file),
        "frames": int(A.shape[0]),
        "joints": list(JOINT_NAMES),
        "clamped_values": int((exc > 0).sum()),
        "clamped_pct_of_values": _r(100.0 * (exc > 0).mean(), 2),
        "first_frames": first_frames,
        "per_joint": rows,
    }
