"""Bit-parallel LCS and the indexed search against the plain DP (hypothesis)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from keyclone.codebook import Codebook
from keyclone.library.similarity import (
    NORMALISERS,
    SearchIndex,
    lcs_bitparallel,
    lcss,
    required_lcs,
    similarity_rate,
)
from similarity_reference import candidates_reference, in_band, lcs_reference, lcss_reference, search_reference


def test_reference_known_values():
    assert lcs_reference([1, 2, 3, 4], [2, 4, 3]) == 2
    assert lcs_reference([], [1]) == 0
    m = np.zeros((5, 5), bool)
    np.fill_diagonal(m, True)
    m[1, 2] = m[2, 1] = True
    assert lcs_reference([1, 1], [2, 2], m) == 2
    assert similarity_rate(3, 4, 6, "longer") == 0.5
    assert similarity_rate(3, 4, 6, "shorter") == 0.75
    assert similarity_rate(3, 4, 6, "new") == 0.75
    assert required_lcs(10, 0.6) == 6 and required_lcs(7, 0.5) == 4


seqs = st.lists(st.integers(0, 7), min_size=0, max_size=140)


@settings(max_examples=150, deadline=None)
@given(a=seqs, b=seqs, seed=st.integers(0, 2**31), density=st.floats(0, 0.6))
def test_bitparallel_equals_reference(a, b, seed, density):
    rng = np.random.default_rng(seed)
    m = rng.random((8, 8)) < density
    m = m | m.T
    np.fill_diagonal(m, True)
    assert lcs_bitparallel(a, b, None, 8) == lcs_reference(a, b, None)
    assert lcs_bitparallel(a, b, m, 8) == lcs_reference(a, b, m)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    threshold=st.sampled_from([0.2, 0.5, 0.62, 0.8, 1.0]),
    normaliser=st.sampled_from(NORMALISERS),
    tol=st.sampled_from([0.0, 10.0, 30.0]),
)
def test_search_equals_reference(seed, threshold, normaliser, tol):
    rng = np.random.default_rng(seed)
    cb = Codebook(rng.integers(1536, 2049, size=(12, 6)), 5.0)
    rel = cb.match_relation(tol)
    idx = SearchIndex()
    stored = []
    ids = rng.permutation(np.arange(1, 400))[:60]  # ids arrive out of order
    for i in ids:
        s = rng.integers(0, 12, rng.integers(1, 40))
        if i != ids[3]:  # (one id left out: a gap, as a deleted action leaves)
            idx.add(int(i), s)
            stored.append((int(i), s))
    for _ in range(3):
        base = stored[rng.integers(len(stored))][1]
        q = base.copy()
        q[rng.random(len(q)) < 0.3] = rng.integers(0, 12)
        for query in (q, rng.integers(0, 12, rng.integers(1, 40))):
            want = search_reference(query, stored, match=rel, threshold=threshold, normaliser=normaliser)
            got = idx.search(query, match=rel, n_symbols=12, threshold=threshold, normaliser=normaliser)
            assert (got.action_id, got.similarity) == want


def test_postings_and_tail_agree():
    rng = np.random.default_rng(5)
    idx = SearchIndex()
    stored = []
    for i in range(1, 30001):
        s = rng.integers(0, 50, rng.integers(2, 12))
        idx.add(i, s)
        stored.append((i, s))
    idx.prepare()  # inverted index over these rows
    for i in range(30001, 30101):  # a tail counted directly
        s = rng.integers(0, 50, rng.integers(2, 12))
        idx.add(i, s)
        stored.append((i, s))
    q = stored[-5][1]
    got = idx.search(q, threshold=0.9)
    assert got.action_id is not None and got.similarity == 1.0
    small = [x for x in stored if len(x[1]) >= 1]
    want = search_reference(q, small, threshold=0.9)
    assert (got.action_id, got.similarity) == want


def test_bad_normaliser():
    with pytest.raises(ValueError):
        similarity_rate(1, 2, 3, "median")


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    threshold=st.sampled_from([0.2, 0.5, 0.8]),
    normaliser=st.sampled_from(NORMALISERS),
    tol=st.sampled_from([0.0, 30.0]),
)
def test_candidates_equal_reference_and_lead_with_the_search_answer(seed, threshold, normaliser, tol):
    rng = np.random.default_rng(seed)
    cb = Codebook(rng.integers(1536, 2049, size=(10, 6)), 5.0)
    rel = cb.match_relation(tol)
    idx = SearchIndex()
    stored = []
    for i in rng.permutation(np.arange(1, 200))[:50]:
        s = rng.integers(0, 10, rng.integers(1, 30))
        idx.add(int(i), s)
        stored.append((int(i), s))
    for _ in range(3):
        q = stored[rng.integers(len(stored))][1].copy()
        q[rng.random(len(q)) < 0.3] = rng.integers(0, 10)
        want = candidates_reference(q, stored, match=rel, threshold=threshold, normaliser=normaliser)
        got = idx.candidates(q, match=rel, n_symbols=10, threshold=threshold, normaliser=normaliser)
        assert got == want
        assert (
            idx.candidates(q, match=rel, n_symbols=10, threshold=threshold, normaliser=normaliser, limit=3) == want[:3]
        )
        best = idx.search(q, match=rel, n_symbols=10, threshold=threshold, normaliser=normaliser)
        assert (best.action_id, best.similarity) == (want[0] if want else (None, 0.0))


poses = st.lists(st.lists(st.integers(0, 60), min_size=6, max_size=6), min_size=0, max_size=40)


@settings(max_examples=120, deadline=None)
@given(a=poses, b=poses, tol=st.sampled_from([0, 5, 20, 60]), window=st.sampled_from([0.05, 0.2, 0.5, 1.0]))
def test_lcss_fast_equals_reference(a, b, tol, window):
    a = np.array(a, dtype=np.int64).reshape(-1, 6)
    b = np.array(b, dtype=np.int64).reshape(-1, 6)
    assert lcss(a, b, tol, window) == lcss_reference(a, b, tol, window)


@settings(max_examples=120, deadline=None)
@given(
    a=poses,
    b=poses,
    tol=st.lists(st.sampled_from([0, 3, 10, 25, 60]), min_size=6, max_size=6),
    window=st.sampled_from([0.05, 0.2, 0.5, 1.0]),
)
def test_lcss_per_joint_tolerance_fast_equals_reference(a, b, tol, window):
    a = np.array(a, dtype=np.int64).reshape(-1, 6)
    b = np.array(b, dtype=np.int64).reshape(-1, 6)
    tol = np.array(tol, dtype=np.float64)
    assert lcss(a, b, tol, window) == lcss_reference(a, b, tol, window)
    # one number is the same as that number for every joint
    assert lcss(a, b, tol[0], window) == lcss(a, b, np.full(6, tol[0]), window)


def test_lcss_per_joint_tolerance_applies_per_joint():
    a = np.zeros((8, 6), dtype=np.int64)
    b = a.copy()
    b[:, 4] = 30
    assert lcss(a, b, [0, 0, 0, 0, 30, 0], 0.2) == 8 == lcss_reference(a, b, [0, 0, 0, 0, 30, 0], 0.2)
    assert lcss(a, b, [30, 30, 30, 30, 29, 30], 0.2) == 0 == lcss_reference(a, b, [30, 30, 30, 30, 29, 30], 0.2)
    with pytest.raises(ValueError):
        lcss(a, b, [1, 2, 3], 0.2)


def test_lcss_band_and_tolerance():
    a = np.zeros((10, 6), dtype=np.int64)
    b = a.copy()
    b[:, 2] = 7
    assert lcss(a, b, 7, 0.1) == 10 and lcss(a, b, 6, 1.0) == 0
    # the same poses in reversed order only align inside a wide band
    ramp = np.repeat(np.arange(10)[:, None] * 100, 6, axis=1)
    assert lcss(ramp, ramp[::-1], 0, 1.0) == 1
    assert lcss(ramp, ramp[::-1], 0, 0.05) == 0
    # a slower execution (every pose twice) still matches fully in phase
    slow = np.repeat(ramp, 2, axis=0)
    assert lcss(ramp, slow, 0, 0.1) == 10


def test_lcss_of_hits_is_the_plain_dp_over_any_match_matrix_and_band():
    from keyclone.library.similarity import lcss_of_hits

    rng = np.random.default_rng(7)
    for _ in range(200):
        n, m = int(rng.integers(1, 25)), int(rng.integers(1, 25))
        hits = rng.random((n, m)) < rng.random()
        window = float(rng.choice([0.05, 0.2, 0.5, 1.0]))
        prev = [0] * (m + 1)
        for i in range(n):
            cur = [0] * (m + 1)
            for j in range(m):
                cur[j + 1] = prev[j] + 1 if hits[i, j] and in_band(i, n, j, m, window) else max(prev[j + 1], cur[j])
            prev = cur
        assert lcss_of_hits(hits, window) == prev[-1]
    assert lcss_of_hits(np.zeros((0, 3), bool), 0.2) == 0
    with pytest.raises(ValueError, match="2-D"):
        lcss_of_hits(np.ones(4, bool), 0.2)
