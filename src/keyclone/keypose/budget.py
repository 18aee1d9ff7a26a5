"""Budget mode shared by the threshold detectors: keep exactly K key poses.

Rule (the same for every detector that has a native threshold):

1. **Search the threshold.** Run the detector at every value of a grid of thresholds
   (the detector supplies the grid: quantiles of its own score, or a log grid). When a
   grid value gives exactly K, stop. Otherwise, between each pair of neighbouring grid
   values whose counts bracket K, bisect (at most ``refine_steps`` runs per pair,
   bounded overall). Keep the run whose count is closest to K (ties: the one with more
   key poses, so step 2 removes rather than invents).
2. **Fix up to exactly K** with the detector's own per-frame score (never the error,
   which would hand the paper's detectors the optimum's knowledge): too many ->
   drop the interior key poses with the lowest score; too few -> add the non-kept
   frames with the highest score. The number of frames added or dropped is reported
   as ``params["fixup_frames"]`` so a reader sees how much of the result is the
   detector's own and how much the fix-up.

The count of the paper's detectors is not monotone in their threshold (a key pose is
a *state change*, so both a very low and a very high threshold give few), which is why
step 1 scans a grid instead of bisecting once.

Pure; never reads files or prints.
"""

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


def search_threshold(
    run: Callable[[float], np.ndarray],
    k: int,
    grid: np.ndarray,
    score: np.ndarray,
    *,
    refine_steps: int = 12,
    max_runs: int = 200,
) -> tuple[np.ndarray, float, int]:
    """Steps 1 and 2 above. Returns ``(indices, threshold_used, fixup_frames)``."""
    grid = np.unique(np.asarray(grid, dtype=np.float64))
    if grid.size == 0:
        raise ValueError("empty threshold grid")
    tried: list[tuple[int, float, np.ndarray]] = []

    def go(th: float) -> int:
        idx = run(float(th))
        tried.append((len(idx), float(th), idx))
        return len(idx)

    counts = [go(g) for g in grid]
    exact = any(c == k for c in counts)
    runs = len(counts)
    if not exact:
        for i in range(len(grid) - 1):
            c0, c1 = counts[i], counts[i + 1]
            if (c0 - k) * (c1 - k) >= 0:
                continue
            lo, hi, clo = grid[i], grid[i + 1], c0
            for _ in range(refine_steps):
                if runs >= max_runs:
                    break
                mid = 0.5 * (lo + hi)
                cm = go(mid)
                runs += 1
                if cm == k:
                    exact = True
                    break
                if (cm - k) * (clo - k) > 0:
                    lo, clo = mid, cm
                else:
                    hi = mid
            if exact or runs >= max_runs:
                break
    n_best, th_best, idx_best = min(tried, key=lambda r: (abs(r[0] - k), -r[0]))
    fixed = fix_count(idx_best, k, score)
    return fixed, th_best, abs(n_best - k)
