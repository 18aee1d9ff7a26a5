"""Budget mode of the threshold detectors, exactly K key poses: the detector's own threshold searched, then
fixed up to K by its own score, never the error (docs/keypose.md). Pure."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def k_from_budget(n_frames: int, *, count: int | None = None, budget: float | None = None) -> int:
    """Resolve ``count`` (exact K) or ``budget`` (fraction of frames) to K in [min, n]."""
    if (count is None) == (budget is None):
        raise ValueError("give exactly one of count= or budget=")
    lo = 1 if n_frames == 1 else 2
    if count is not None:
        k = int(count)
        if not lo <= k <= n_frames:
            raise ValueError(f"count must be between {lo} and {n_frames} for {n_frames} frames, got {count}")
        return k
    b = float(budget)
    if not (np.isfinite(b) and 0.0 < b <= 1.0):
        raise ValueError(f"budget must be a fraction in (0, 1], got {budget}")
    return int(min(n_frames, max(lo, round(b * n_frames))))


def fix_count(indices: np.ndarray, k: int, score: np.ndarray) -> np.ndarray:
    """Add / drop interior frames by ``score`` (higher = more key-like) to reach exactly ``k``."""
    n = score.shape[0]
    keep = np.zeros(n, dtype=bool)
    keep[np.asarray(indices, dtype=np.int64)] = True
    keep[0] = keep[n - 1] = True
    have = int(keep.sum())
    if have > k:
        interior = np.flatnonzero(keep[1:-1]) + 1
        order = interior[np.argsort(score[interior], kind="stable")]
        keep[order[: have - k]] = False
    elif have < k:
        free = np.flatnonzero(~keep)
        order = free[np.argsort(-score[free], kind="stable")]
        keep[order[: k - have]] = True
    return np.flatnonzero(keep).astype(np.int64)


REFINE_STEPS = 12  # bisection runs per bracketing pair of grid values
MAX_RUNS = 200  # detector runs per search, the grid included


def search_threshold(
    run: Callable[[float], np.ndarray], k: int, grid: np.ndarray, score: np.ndarray
) -> tuple[np.ndarray, float, int]:
    """A grid, then bisection (the count is not monotone in the threshold), then the fix-up to ``k``:
    ``(indices, threshold_used, fixup_frames)``."""
    grid = np.unique(np.asarray(grid, dtype=np.float64))
    if grid.size == 0:
        raise ValueError("empty threshold grid")
    tried: list[tuple[int, float, np.ndarray]] = []

    def go(th: float) -> int:
        idx = run(float(th))
        tried.append((len(idx), float(th), idx))
        return len(idx)

    counts = [go(g) for g in grid]
    exact = k in counts
    for i in range(len(grid) - 1):
        if exact or len(tried) >= MAX_RUNS:
            break
        if (counts[i] - k) * (counts[i + 1] - k) >= 0:
            continue
        lo, hi, clo = grid[i], grid[i + 1], counts[i]
        for _ in range(REFINE_STEPS):
            if len(tried) >= MAX_RUNS:
                break
            mid = 0.5 * (lo + hi)
            cm = go(mid)
            if cm == k:
                exact = True
                break
            if (cm - k) * (clo - k) > 0:
                lo, clo = mid, cm
            else:
                hi = mid
    n_best, th_best, idx_best = min(tried, key=lambda r: (abs(r[0] - k), -r[0]))
    return fix_count(idx_best, k, score), th_best, abs(n_best - k)
