"""Choosing what to store: per-joint piecewise-linear tracks under an error bound.

Per joint, breakpoints minimising ``sum of |track - original| + penalty * breakpoints``;
values on a grid of ``quantum`` counts (``rint``), the costs computed with those
quantised, clamped values. The mean equation-4 error of an action is bounded by
``max_error_deg``: one penalty shared by the six joints (equal marginal cost, the
Lagrangian optimum for the sum), bisected per action.

Pure: no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import InputError
from ..kinematics.joints import DEG_PER_COUNT, MAX_COUNTS, MIN_COUNTS, N_JOINTS
from .encoding import Tracks


@dataclass(frozen=True)
class TrackConfig:
    max_error_deg: float = 1.97  # mean eq.-4 error the stored motion may have against the input
    quantum_deg: float = 4.0  # value grid of the breakpoints (0.088 = lossless counts)
    max_segment_frames: int = 48  # longest interval between two breakpoints of a joint

    def __post_init__(self):
        if not (self.max_error_deg >= 0 and np.isfinite(self.max_error_deg)):
            raise ValueError(f"max_error_deg must be >= 0, got {self.max_error_deg!r}")
        if not (DEG_PER_COUNT * 0.999 <= self.quantum_deg <= 255 * DEG_PER_COUNT):
            raise ValueError(f"quantum_deg must be within 0.088..22.4 deg, got {self.quantum_deg!r}")
        if self.max_segment_frames < 2:
            raise ValueError("max_segment_frames must be >= 2")

    @property
    def quantum(self) -> int:
        return max(1, int(round(self.quantum_deg / DEG_PER_COUNT)))


def uniform_grid(counts: np.ndarray, times_s: np.ndarray, where: str = "input") -> tuple[np.ndarray, int]:
    """Counts resampled onto a uniform grid at the median frame period: (frames, 6) float, period_us."""
    c = np.asarray(counts, dtype=np.float64)
    t = np.asarray(times_s, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != N_JOINTS or len(t) != len(c):
        raise InputError(
            f"expected counts (frames, {N_JOINTS}) and times (frames,), got {c.shape} and {t.shape}", path=where
        )
    if len(c) == 0:
        raise InputError("the demonstration has no frames", path=where)
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(t))):
        raise InputError("counts or times contain NaN or inf", path=where)
    if len(c) == 1:
        return c.copy(), 66_667
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise InputError("frame times must increase strictly", path=where)
    period = float(np.median(dt))
    period_us = max(1, int(round(period * 1e6)))
    if abs(period_us - period * 1e6) > 0.01 * period * 1e6:  # the grid would not be the demonstration's timing
        raise InputError(
            f"frames come {period:.3g} s apart (median), finer than the record's 1 us grid: times are seconds",
            path=where,
        )
    n = int(round((t[-1] - t[0]) / (period_us * 1e-6))) + 1
    grid = t[0] + np.arange(n) * period_us * 1e-6
    if n == len(t) and np.allclose(grid, t, atol=period * 0.02):
        return c.copy(), period_us
    out = np.stack([np.interp(grid, t, c[:, j]) for j in range(N_JOINTS)], axis=1)
    return out, period_us


def _quantise(x: np.ndarray, q: int) -> tuple[np.ndarray, np.ndarray]:
    """Grid index and the decoded (clamped) value for each sample (frames, 6)."""
    g = np.rint(x / q).astype(np.int64)
    v = np.clip(g * q, MIN_COUNTS, MAX_COUNTS).astype(np.float64)
    return g, v


_DP = None


def _dp(x: np.ndarray, v: np.ndarray, lmax: int, penalty: float) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per joint, the breakpoints minimising cost + penalty * count and each segment's cost: the sum over the
    frames inside it of |clamp(line of the stored v) - x|, computed as needed (numba; memory linear)."""
    global _DP
    if _DP is None:
        import numba

        @numba.njit(cache=True)
        def kernel(x, u, lo_c, hi_c, lmax, penalty, back, seg):
            n = x.shape[0]
            f = np.empty(n)
            f[0] = 0.0
            for k in range(1, n):
                best = np.inf
                for ln in range(min(lmax, k), 0, -1):  # start frames in increasing order: ties to the earliest
                    i = k - ln
                    c = 0.0
                    for m in range(1, ln):
                        c += abs(min(max(u[i] + (m / ln) * (u[k] - u[i]), lo_c), hi_c) - x[i + m])
                    cand = f[i] + c + penalty
                    if cand < best:
                        best, back[k], seg[k] = cand, i, c
                f[k] = best

        _DP = kernel
    n = len(x)
    frames, costs = [], []
    for j in range(N_JOINTS):
        back, seg = np.zeros(n, dtype=np.int64), np.zeros(n)
        xj, vj = np.ascontiguousarray(x[:, j]), np.ascontiguousarray(v[:, j])
        _DP(xj, vj, float(MIN_COUNTS[j]), float(MAX_COUNTS[j]), lmax, float(penalty), back, seg)
        idx = [n - 1]
        while idx[-1] != 0:
            idx.append(int(back[idx[-1]]))
        fr = np.array(idx[::-1], dtype=np.int64)
        frames.append(fr)
        costs.append(seg[fr[1:]])
    return frames, costs


def choose_tracks(
    counts: np.ndarray, times_s: np.ndarray, config: TrackConfig = TrackConfig(), where: str = "input"
) -> tuple[Tracks, float]:
    """Tracks for one demonstration and their mean eq.-4 error in degrees (on the frame grid)."""
    x, period_us = uniform_grid(counts, times_s, where)
    n = len(x)
    q = config.quantum
    g, v = _quantise(x, q)
    if n == 1:
        zero = tuple(np.zeros(1, np.int64) for _ in range(N_JOINTS))
        tr = Tracks(period_us, 0, q, zero, tuple(g[0:1, j] for j in range(N_JOINTS)))
        return tr, float(np.abs(v[0] - x[0]).mean() * DEG_PER_COUNT)
    lmax = min(config.max_segment_frames, n - 1)
    endpoint_err = np.abs(v - x)  # breakpoints carry their own quantisation error
    budget = config.max_error_deg / DEG_PER_COUNT * N_JOINTS * n

    def err_of(found):
        return sum(c.sum() + endpoint_err[fr, j].sum() for j, (fr, c) in enumerate(zip(*found)))

    lo, hi = 0.0, 4.0 * budget + 1.0
    found = _dp(x, v, lmax, lo)
    if err_of(found) > budget and q > 1:  # the value grid alone misses the bound: store exact counts
        return choose_tracks(counts, times_s, replace(config, quantum_deg=DEG_PER_COUNT), where)
    if err_of(found) <= budget:
        for _ in range(14):  # bisect the penalty: the largest one whose tracks keep the bound
            mid = 0.5 * (lo + hi)
            fr = _dp(x, v, lmax, mid)
            if err_of(fr) <= budget:
                lo, found = mid, fr
            else:
                hi = mid
    best = found[0]
    tr = Tracks(period_us, n - 1, q, tuple(best), tuple(g[best[j], j] for j in range(N_JOINTS)))
    return tr, float(err_of(found) * DEG_PER_COUNT / (N_JOINTS * n))


def tracks_from_keyposes(
    kp_counts: np.ndarray, kp_times_s: np.ndarray, quantum: int = 1, where: str = "input"
) -> Tracks:
    """Every given key pose becomes a breakpoint of every joint (times on a 1 ms grid)."""
    c = np.asarray(kp_counts, dtype=np.float64)
    t = np.asarray(kp_times_s, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != N_JOINTS or len(t) != len(c) or len(c) == 0:
        raise InputError(
            f"expected key poses (K>=1, {N_JOINTS}) and times (K,), got {c.shape} and {t.shape}", path=where
        )
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(t))):
        raise InputError("key poses or times contain NaN or inf", path=where)
    ms = np.rint((t - t[0]) * 1000).astype(np.int64)
    if np.any(np.diff(ms) <= 0):
        raise InputError("key-pose times must increase by at least 1 ms", path=where)
    g, _ = _quantise(c, quantum)
    return Tracks(
        1000, int(ms[-1]), quantum, tuple(ms.copy() for _ in range(N_JOINTS)), tuple(g[:, j] for j in range(N_JOINTS))
    )


def replay_error_deg(kp_counts: np.ndarray, kp_times_s: np.ndarray, counts: np.ndarray, times_s: np.ndarray) -> float:
    """Equation 4: mean |linear-in-time replay of the key poses - original| in degrees."""
    t = np.asarray(times_s, dtype=np.float64) - float(times_s[0])
    c = np.asarray(counts, dtype=np.float64)
    rec = np.stack([np.interp(t, kp_times_s, kp_counts[:, j]) for j in range(N_JOINTS)], axis=1)
    return float(np.abs(rec - c).mean() * DEG_PER_COUNT)
