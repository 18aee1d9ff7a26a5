"""Plain oracles the compiled similarity kernels are held to (test-only; the search's is the bench's)."""

import numpy as np

from keyclone.bench.library import lcs_reference, search_reference
from keyclone.library.similarity import joint_tolerances, normaliser_length, required_lcs

__all__ = ["candidates_reference", "in_band", "lcs_reference", "lcss_reference", "search_reference"]


def candidates_reference(
    query,
    stored: list[tuple[int, np.ndarray]],
    *,
    match=None,
    threshold: float = 0.8,
    normaliser: str = "longer",
    limit: int | None = None,
) -> list[tuple[int, float]]:
    """Every stored action with similarity >= threshold as (id, similarity), best first, ties by id."""
    from fractions import Fraction

    m = len(query)
    out = []
    for aid, seq in stored:
        nn = normaliser_length(m, len(seq), normaliser)
        if nn == 0:
            continue
        lcs = lcs_reference(query, seq, match)
        if lcs >= required_lcs(nn, threshold):
            out.append((Fraction(lcs, nn), aid))
    out.sort(key=lambda t: (-t[0], t[1]))
    return [(aid, float(f)) for f, aid in out[:limit]]


def in_band(i: int, n: int, j: int, m: int, window: float) -> bool:
    """Sample i of n and sample j of m are close enough in relative time (|t_i/T - t_j/T'| <= window)."""
    return abs((2 * i + 1) * m - (2 * j + 1) * n) <= 2 * window * n * m + 1e-9


def lcss_reference(a: np.ndarray, b: np.ndarray, tolerance_counts, window: float) -> int:
    """Longest common subsequence of two pose series (rows of joint counts), plain DP.

    Sample i of ``a`` matches sample j of ``b`` when every joint k is within
    ``tolerance_counts`` (one number for every joint, or one per joint) and both lie at
    about the same relative time (:func:`in_band`): a repetition is the same poses in
    the same order at about the same phase, whatever its speed.
    """
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    n, m = len(a), len(b)
    if n == 0 or m == 0:
        return 0
    tol = joint_tolerances(tolerance_counts, a.shape[1])
    prev = [0] * (m + 1)
    for i in range(n):
        cur = [0] * (m + 1)
        for j in range(m):
            hit = in_band(i, n, j, m, window) and all(
                abs(int(a[i, k]) - int(b[j, k])) <= tol[k] for k in range(a.shape[1])
            )
            cur[j + 1] = prev[j] + 1 if hit else max(prev[j + 1], cur[j])
        prev = cur
    return prev[-1]
