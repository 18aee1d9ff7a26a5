"""The best possible key-pose set: exact dynamic programming on the equation-4 error, the yardstick every
detector is measured against (docs/keypose.md). The segment costs in numba, the DP in numpy. Pure."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..kinematics.joints import DEG_PER_COUNT
from .budget import k_from_budget
from .error import check_inputs


@njit(cache=True)
def segment_cost_nb(c, t, a, b):
    """Sum of |error| (counts) of frames a+1..b-1 against key poses a and b linear in time."""
    m = c.shape[1]
    s = 0.0
    inv = 1.0 / (t[b] - t[a])
    for i in range(a + 1, b):
        w = (t[i] - t[a]) * inv
        for j in range(m):
            s += abs(c[a, j] + w * (c[b, j] - c[a, j]) - c[i, j])
    return s


@njit(cache=True)
def _segment_costs_nb(c: np.ndarray, t: np.ndarray) -> np.ndarray:
    n = c.shape[0]
    cost = np.full((n, n), np.inf)
    for a in range(n):
        for b in range(a + 1, n):
            cost[a, b] = segment_cost_nb(c, t, a, b)
    return cost


def segment_costs(counts: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """(n, n) cost matrix (sum of |error| counts of the interior frames), numba kernel."""
    c, t = check_inputs(counts, times_s)
    return _segment_costs_nb(np.ascontiguousarray(c), np.ascontiguousarray(t))


def optimal_indices(counts: np.ndarray, times_s: np.ndarray, k: int) -> np.ndarray:
    """Exact minimum-error set of ``k`` key poses (sorted indices, first and last included)."""
    return optimal_many(counts, times_s, [k])[int(k)][0]


def optimal_many(counts: np.ndarray, times_s: np.ndarray, ks) -> dict[int, tuple[np.ndarray, float]]:
    """One DP for several budgets: ``{k: (indices, error_deg)}`` (the cost matrix is built once)."""
    c, t = check_inputs(counts, times_s)
    n, m = c.shape
    ks = sorted({k_from_budget(n, count=k) for k in ks})
    cost = segment_costs(c, t)
    # best[k, b]: the least cost of k key poses ending at frame b; back[k, b]: the key pose before b
    best = np.full((max(ks) + 1, n), np.inf)
    back = np.full((max(ks) + 1, n), -1, dtype=np.int64)
    best[1, 0] = 0.0
    for kk in range(2, max(ks) + 1):
        tot = best[kk - 1][:, None] + cost  # (a, b)
        back[kk] = np.argmin(tot, axis=0)
        best[kk] = tot[back[kk], np.arange(n)]
    out = {}
    for k in ks:
        idx, b = np.arange(n, dtype=np.int64), n - 1
        if k < n:
            for kk in range(k, 0, -1):
                idx[kk - 1], b = b, back[kk, b]
        out[k] = (idx[:k], 0.0 if k == n else float(best[k, n - 1]) / (n * m) * DEG_PER_COUNT)
    return out


def optimal_error_deg(counts: np.ndarray, times_s: np.ndarray, k: int) -> float:
    """The minimum equation-4 error (degrees) any set of ``k`` key poses can reach."""
    return optimal_many(counts, times_s, [k])[int(k)][1]
