"""The optimal DP: fast == reference == brute force, and it is a lower bound for every detector."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from keyclone.keypose import ALGORITHMS, detect
from keyclone.keypose.error import check_inputs, keypose_error_deg
from keyclone.keypose.optimal import optimal_error_deg, optimal_indices, optimal_many, segment_costs


def segment_costs_reference(counts: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """(n, n) cost matrix, plain loops: cost[a, b] for a < b, +inf elsewhere."""
    c, t = check_inputs(counts, times_s)
    n, m = c.shape
    cost = np.full((n, n), np.inf)
    for a in range(n):
        for b in range(a + 1, n):
            s = 0.0
            for i in range(a + 1, b):
                w = (t[i] - t[a]) / (t[b] - t[a])
                for j in range(m):
                    s += abs(c[a, j] + w * (c[b, j] - c[a, j]) - c[i, j])
            cost[a, b] = s
    return cost


def optimal_indices_reference(counts: np.ndarray, times_s: np.ndarray, k: int) -> np.ndarray:
    """Exact minimum-error set of ``k`` key poses by the plain DP recurrence."""
    c, t = check_inputs(counts, times_s)
    n = c.shape[0]
    if k == n:
        return np.arange(n, dtype=np.int64)
    cost = segment_costs_reference(c, t)
    inf = float("inf")
    best = [[inf] * n for _ in range(k + 1)]
    back = [[-1] * n for _ in range(k + 1)]
    best[1][0] = 0.0
    for kk in range(2, k + 1):
        for b in range(1, n):
            for a in range(b):
                v = best[kk - 1][a] + cost[a, b]
                if v < best[kk][b]:
                    best[kk][b] = v
                    back[kk][b] = a
    out = [n - 1]
    b = n - 1
    for kk in range(k, 1, -1):
        b = back[kk][b]
        out.append(b)
    return np.array(out[::-1], dtype=np.int64)


def _motion(n, seed, joints=6):
    rng = np.random.default_rng(seed)
    c = 2048 + np.cumsum(rng.integers(-30, 31, size=(n, joints)), axis=0)
    t = np.cumsum(rng.uniform(0.03, 0.2, n))
    return c, t


def _brute(c, t, k):
    n = len(c)
    best = (np.inf, None)
    for mid in itertools.combinations(range(1, n - 1), k - 2):
        idx = [0, *mid, n - 1]
        e = keypose_error_deg(c, t, idx)
        if e < best[0] - 1e-12:
            best = (e, idx)
    return best


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 40), st.integers(0, 2**31 - 1))
def test_segment_costs_fast_equals_reference(n, seed):
    c, t = _motion(n, seed)
    assert np.allclose(segment_costs(c, t), segment_costs_reference(c, t), rtol=1e-12, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 9), st.integers(0, 2**31 - 1), st.data())
def test_optimal_equals_reference_and_brute_force(n, seed, data):
    c, t = _motion(n, seed, joints=data.draw(st.integers(1, 6)))
    k = data.draw(st.integers(2, n))
    fast = optimal_indices(c, t, k)
    ref = optimal_indices_reference(c, t, k)
    e_brute, _ = _brute(c, t, k)
    assert len(fast) == k and fast[0] == 0 and fast[-1] == n - 1
    assert keypose_error_deg(c, t, fast) == pytest.approx(e_brute, abs=1e-9)
    assert keypose_error_deg(c, t, ref) == pytest.approx(e_brute, abs=1e-9)
    assert optimal_error_deg(c, t, k) == pytest.approx(e_brute, abs=1e-9)


def test_optimal_many_matches_single_and_falls_with_k():
    c, t = _motion(60, 3)
    res = optimal_many(c, t, range(2, 61))
    errs = [res[k][1] for k in range(2, 61)]
    assert all(a >= b - 1e-12 for a, b in zip(errs, errs[1:]))
    assert errs[-1] == 0.0
    for k in (2, 10, 24, 59):
        assert np.array_equal(res[k][0], optimal_indices(c, t, k))
        assert res[k][1] == pytest.approx(keypose_error_deg(c, t, res[k][0]))


@pytest.mark.parametrize("k", [0, 1, 61])
def test_bad_k_rejected(k):
    c, t = _motion(60, 0)
    with pytest.raises(ValueError):
        optimal_indices(c, t, k)


@settings(max_examples=15, deadline=None)
@given(st.integers(8, 50), st.integers(0, 2**31 - 1), st.floats(0.1, 0.9))
def test_no_detector_beats_optimal(n, seed, frac):
    c, t = _motion(n, seed)
    for name in ALGORITHMS:
        kp = detect(c, t, name, budget=frac)
        k = len(kp.indices)
        assert kp.error_deg >= optimal_error_deg(c, t, k) - 1e-9, name
