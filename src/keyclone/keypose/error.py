"""Equation 4 of the paper: the mean |error| in degrees of the motion rebuilt from key poses, linear in time
between them (irregular frame times honoured). Pure."""

from __future__ import annotations

import numpy as np

from ..kinematics.joints import DEG_PER_COUNT


def check_inputs(counts: np.ndarray, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``counts`` (frames, joints) and ``times_s`` (frames,) as float64, or a ``ValueError`` saying what
    was expected (shapes, finiteness, increasing times)."""
    c = np.asarray(counts, dtype=np.float64)
    t = np.asarray(times_s, dtype=np.float64)
    if c.ndim != 2 or c.shape[0] < 1:
        raise ValueError(f"counts must be (frames, joints) with at least 1 frame, got shape {c.shape}")
    if t.shape != (c.shape[0],):
        raise ValueError(f"times_s must have shape ({c.shape[0]},), got {t.shape}")
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(t))):
        raise ValueError("counts and times_s must be finite (no NaN or inf)")
    if c.shape[0] > 1 and np.any(np.diff(t) <= 0):
        raise ValueError("times_s must be strictly increasing")
    return c, t


def reconstruct(counts: np.ndarray, times_s: np.ndarray, indices) -> np.ndarray:
    """The motion rebuilt from the key poses (sorted, the first and last frame among them), linear in time
    between them: (frames, joints) float64 counts."""
    c, t = check_inputs(counts, times_s)
    n_frames, idx = c.shape[0], np.asarray(indices, dtype=np.int64).ravel()
    if idx.size == 0:
        raise ValueError("at least one key pose is needed")
    if np.any(np.diff(idx) <= 0):
        raise ValueError("key-pose indices must be strictly increasing")
    if idx[0] != 0 or idx[-1] != n_frames - 1:
        raise ValueError(
            f"key poses must include the first (0) and last ({n_frames - 1}) frame, got {idx[0]}..{idx[-1]}"
        )
    if idx.size == 1:
        return c.copy()
    out = np.empty_like(c)
    tk = t[idx]
    for j in range(c.shape[1]):
        out[:, j] = np.interp(t, tk, c[idx, j])
    return out


def per_joint_error_deg(counts: np.ndarray, times_s: np.ndarray, indices) -> np.ndarray:
    """Equation 4 per joint: (joints,) mean over frames of |reconstructed - original| in degrees."""
    c, _ = check_inputs(counts, times_s)
    rec = reconstruct(c, times_s, indices)
    return np.mean(np.abs(rec - c), axis=0) * DEG_PER_COUNT


def keypose_error_deg(counts: np.ndarray, times_s: np.ndarray, indices) -> float:
    """Equation 4: mean over joints and frames of |reconstructed - original| counts x DEG_PER_COUNT."""
    return float(np.mean(per_joint_error_deg(counts, times_s, indices)))
