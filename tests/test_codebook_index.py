"""The codebook's grid index: exactly the plain assignment rule, kept incrementally.

The plain rule (``keyclone.bench.codebook.assign_plain``): the nearest group over all (lowest ID
at equal Chebyshev distance), taken when ``d_deg <= tolerance_deg + 1e-9``, else a group is
opened at the pose snapped to the centroid grid. The inputs are built to hit the edges:
several groups at exactly the same distance (IDs in an order the grid does not visit),
groups exactly at the tolerance and one count beyond it, poses outside Table 6, and
tolerances that are and are not a whole number of counts.
"""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from codebook_reference import assign_indexed_reference
from keyclone.bench.codebook import assign_plain
from keyclone.cli.main import main
from keyclone.codebook import Codebook
from keyclone.codebook import codebook as cbmod
from keyclone.codebook.index import (
    CentroidGrid,
    assign_indexed,
    cell_width_counts,
    tolerance_counts,
)
from keyclone.errors import InputError
from keyclone.kinematics.joints import DEG_PER_COUNT, MAX_COUNTS, MIN_COUNTS, N_JOINTS, clamp_counts

TOLERANCE_KINDS = ("whole", "whole+eps", "whole-eps", "half", "random")


def _tolerance(rng, kind: str) -> float:
    k = int(rng.integers(1, 400))
    if kind == "whole":
        return k * DEG_PER_COUNT
    if kind == "whole+eps":
        return k * DEG_PER_COUNT - 5e-10  # still passes d = k (the rule's +1e-9)
    if kind == "whole-eps":
        return k * DEG_PER_COUNT - 2e-9  # d = k fails by a hair
    if kind == "half":
        return (k + 0.5) * DEG_PER_COUNT
    return float(rng.uniform(0.05, 40.0))


def _edge_case_state(rng, tol_deg: float, n_groups: int, n_poses: int):
    """Centroids and poses built around a few anchor poses so that ties and edges occur."""
    T = tolerance_counts(tol_deg)
    lo, hi = MIN_COUNTS, MAX_COUNTS
    anchors = rng.integers(lo, hi + 1, size=(max(1, n_groups // 6), N_JOINTS))
    cents, poses = [], []
    for _ in range(n_groups):
        a = anchors[rng.integers(len(anchors))]
        d = int(rng.choice([T, T + 1, max(T - 1, 0), T // 2, 2 * T + 1, int(rng.integers(0, 2 * T + 3))]))
        off = rng.integers(-d, d + 1, size=N_JOINTS)
        off[rng.integers(N_JOINTS)] = d * rng.choice([-1, 1])  # the Chebyshev distance to the anchor is exactly d
        cents.append(a + off)
    for _ in range(n_poses):
        r = rng.random()
        if r < 0.45:
            p = anchors[rng.integers(len(anchors))].copy()  # equidistant from many of its groups
        elif r < 0.75:
            c = cents[rng.integers(len(cents))] if cents else anchors[0]
            d = int(rng.choice([T, T + 1, 0, 1]))
            p = c + rng.integers(-d, d + 1, size=N_JOINTS)
            p[rng.integers(N_JOINTS)] = c[rng.integers(N_JOINTS)] + d  # exactly at or one past the tolerance
        elif r < 0.85:
            p = rng.integers(-3000, 8000, size=N_JOINTS)  # outside Table 6: clamped first
        else:
            p = rng.integers(lo, hi + 1, size=N_JOINTS)
        poses.append(p)
    c = np.array(cents, dtype=np.int64).reshape(-1, N_JOINTS)
    c = c[rng.permutation(len(c))]  # IDs unrelated to the grid's visiting order
    return c, np.array(poses, dtype=np.int64).reshape(-1, N_JOINTS)


def _same_codebook(a: Codebook, b: Codebook):
    assert len(a) == len(b)
    assert np.array_equal(a.centroids, b.centroids)
    assert a.opened == b.opened and a.version == b.version


# -- the tolerance in counts ---------------------------------------------------------------
@pytest.mark.parametrize("kind", TOLERANCE_KINDS)
def test_tolerance_counts_is_the_rules_float_test(kind):
    rng = np.random.default_rng(hash(kind) % 2**32)
    for _ in range(200):
        tol = _tolerance(rng, kind)
        T = tolerance_counts(tol)
        assert T * DEG_PER_COUNT <= tol + 1e-9 < (T + 1) * DEG_PER_COUNT
    assert tolerance_counts(16 * DEG_PER_COUNT) == 16
    assert tolerance_counts(16 * DEG_PER_COUNT - 2e-9) == 15
    assert tolerance_counts(0.01) == 0


def test_cell_width_respects_factor_and_cell_cap():
    for T in (0, 1, 50, 182, 284, 5000):
        w = cell_width_counts(T, 1.5, 1 << 18)
        assert w >= 1.5 * T + 1
        assert np.prod((MAX_COUNTS - MIN_COUNTS) // w + 1) <= 1 << 18
    assert cell_width_counts(10, 2.0, 10**13) == 21
    assert cell_width_counts(0, 1.5, 1 << 18) > 1  # T = 0: 2,048^6 one-count cells would not fit


# -- the indexed assignment against the plain rule ------------------------------------------
@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    kind=st.sampled_from(TOLERANCE_KINDS),
    step=st.sampled_from([1, 16]),
    n_groups=st.integers(0, 60),
    n_poses=st.integers(0, 60),
    split=st.integers(1, 60),
)
def test_assign_many_is_the_plain_rule(seed, kind, step, n_groups, n_poses, split):
    rng = np.random.default_rng(seed)
    tol = _tolerance(rng, kind)
    c, p = _edge_case_state(rng, tol, n_groups, n_poses)
    fast = Codebook(c if len(c) else None, tol, step)
    ref = Codebook(c if len(c) else None, tol, step)
    got = np.concatenate([fast.assign_many(p[s : s + split]) for s in range(0, len(p), split)] + [np.zeros(0, int)])
    want = assign_plain(ref, p)
    assert np.array_equal(got, want)
    _same_codebook(fast, ref)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), kind=st.sampled_from(TOLERANCE_KINDS), step=st.sampled_from([1, 16]))
def test_assign_one_by_one_agrees_with_the_rule(seed, kind, step):
    rng = np.random.default_rng(seed)
    tol = _tolerance(rng, kind)
    c, p = _edge_case_state(rng, tol, 40, 40)
    one, ref = (Codebook(c, tol, step) for _ in range(2))
    a = np.array([one.assign(x) for x in p])
    r = assign_plain(ref, p)
    assert np.array_equal(a, r)
    _same_codebook(one, ref)


def test_ties_go_to_the_lowest_id_wherever_the_grid_lists_it():
    q = np.array([2300, 1500, 2600, 1800, 2500, 1000])
    T = 182
    tol = T * DEG_PER_COUNT
    # four groups at exactly the tolerance on different joints and sides (different cells), then a nearer one
    offs = np.zeros((4, N_JOINTS), dtype=np.int64)
    offs[0, 5], offs[1, 0], offs[2, 3], offs[3, 1] = T, -T, T, -T
    for order in ([0, 1, 2, 3], [3, 2, 1, 0], [2, 0, 3, 1]):
        cb = Codebook(q + offs[order], tol)
        assert cb.assign(q) == 0 == assign_plain(cb, q[None])[0]
        cb2 = Codebook(q + offs[order], tol - 2e-9)  # one count less: none of them is within it
        assert cb2.assign(q) == 4
    cb = Codebook(np.concatenate([q + offs, [q + 7]]), tol)
    assert cb.assign(q) == 4  # strictly nearer beats a lower ID


@pytest.mark.parametrize("kind", TOLERANCE_KINDS)
def test_groups_exactly_at_the_tolerance_across_a_cell_boundary(kind):
    """The pose's tolerance box ends exactly on a cell's first (or last) count: that cell is searched."""
    rng = np.random.default_rng(len(kind))
    for _ in range(20):
        tol = _tolerance(rng, kind)
        T = tolerance_counts(tol)
        w = Codebook(None, tol)._grid.width
        for j in range(N_JOINTS):
            for side in (1, -1):
                q = (MIN_COUNTS + MAX_COUNTS) // 2
                q[j] = MIN_COUNTS[j] + w - T if side > 0 else MIN_COUNTS[j] + w - 1 + T  # q +- T: next cell's edge
                if not (MIN_COUNTS[j] <= q[j] - T and q[j] + T <= MAX_COUNTS[j]):
                    continue
                at, past = q.copy(), q.copy()
                at[j] += side * T
                past[(j + 1) % N_JOINTS] += T + 1
                for cents, want in (([past, at], 0 if T == 0 and np.array_equal(at, q) else 1), ([at, past], 0)):
                    cb, ref = Codebook(np.stack(cents), tol), Codebook(np.stack(cents), tol)
                    assert cb.assign(q) == assign_plain(ref, q[None])[0] == want
                    assert len(cb) == 2


def test_poses_outside_table6_are_clamped_first_and_non_counts_refused():
    cb = Codebook(None, 16.0)
    ref = Codebook(None, 16.0)
    p = np.array(
        [[99999, -5, 0, 4095, 0, 4095], [3.5e5, 1e6, -1e6, 7000, 2000.4, 2000.6], [1840, 512, 2070, 1024, 1536, 0]],
        dtype=np.float64,
    )
    assert np.array_equal(cb.assign_many(p), assign_plain(ref, p))
    _same_codebook(cb, ref)
    assert np.all(cb.centroids >= MIN_COUNTS) and np.all(cb.centroids <= MAX_COUNTS)
    for bad in (np.nan, np.inf, -np.inf, 1e9):
        q = p.copy()
        q[1, 2] = bad
        with pytest.raises(ValueError, match="expected finite motor counts"):
            cb.assign_many(q)
    _same_codebook(cb, ref)  # a refused batch opened nothing


@pytest.mark.parametrize(
    "dtype", [np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32, np.uint64, np.float32, np.float64]
)
def test_integer_fast_path_clamps_like_clamp_counts(dtype):
    info = np.iinfo(dtype) if np.issubdtype(dtype, np.integer) else None
    rng = np.random.default_rng(3)
    if info is not None:
        lo, hi = max(int(info.min), -(2**40)), min(int(info.max), 2**40)
        x = rng.integers(lo, hi, size=(200, N_JOINTS), endpoint=True).astype(dtype)
        x[0], x[1] = info.min, info.max
    else:
        x = rng.uniform(-5000, 9000, size=(200, N_JOINTS)).astype(dtype)
    assert np.array_equal(cbmod.clamped_poses(x), clamp_counts(x.astype(np.float64))[0])


# -- the compiled search against its plain twin ---------------------------------------------
@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    kind=st.sampled_from(TOLERANCE_KINDS),
    factor=st.sampled_from([0.3, 1.0, 1.5, 2.0, 3.0]),
    max_cells=st.sampled_from([1, 64, 1 << 18]),
)
def test_compiled_indexed_search_is_its_plain_reference(seed, kind, factor, max_cells):
    rng = np.random.default_rng(seed)
    tol = _tolerance(rng, kind)
    c, p = _edge_case_state(rng, tol, 50, 50)
    p = clamp_counts(p)[0]
    T = tolerance_counts(tol)
    results = []
    for fn in (assign_indexed, assign_indexed_reference):
        grid = CentroidGrid(T, 128, factor=factor, max_cells=max_cells)
        cc = np.zeros((128, N_JOINTS), dtype=np.int64)
        cc[: len(c)] = clamp_counts(c)[0]
        grid.insert(cc, 0, len(c))
        out, n, done = fn(cc, len(c), p, p, grid, 128)
        results.append((out[:done], n, done, cc[:n].copy(), grid.head.copy(), grid.nxt[:n].copy()))
    (o1, n1, d1, c1, h1, x1), (o2, n2, d2, c2, h2, x2) = results
    assert np.array_equal(o1, o2) and n1 == n2 and d1 == d2
    assert np.array_equal(c1, c2) and np.array_equal(h1, h2) and np.array_equal(x1, x2)
    ref = Codebook(clamp_counts(c)[0], tol)
    assert np.array_equal(o1, assign_plain(ref, p[:d1]))  # any grid shape: the plain rule


def test_kernel_stops_at_max_groups_like_the_reference():
    T = 10
    grid_a, grid_b = CentroidGrid(T, 8), CentroidGrid(T, 8)
    ca, cb = np.zeros((8, N_JOINTS), np.int64), np.zeros((8, N_JOINTS), np.int64)
    p = np.array([[1500, 1000, 2500, 1500, 2000, 500 + 100 * k] for k in range(6)])
    p[4] = p[1]  # found again: never opens
    ra = assign_indexed(ca, 0, p, p, grid_a, 3)
    rb = assign_indexed_reference(cb, 0, p, p, grid_b, 3)
    assert ra[1:] == rb[1:] == (3, 3)
    assert np.array_equal(ra[0][:3], [0, 1, 2]) and np.array_equal(rb[0][:3], [0, 1, 2])


# -- incremental upkeep -------------------------------------------------------------------------
def test_open_truncate_append_copy_keep_the_index():
    rng = np.random.default_rng(5)
    tol = 12.3
    c, p = _edge_case_state(rng, tol, 30, 300)
    fast, ref = Codebook(c, tol), Codebook(c, tol)
    for k, (a, b) in enumerate([(0, 60), (60, 120), (120, 200), (200, 300)]):
        n0 = len(fast)
        assert np.array_equal(fast.assign_many(p[a:b]), assign_plain(ref, p[a:b]))
        _same_codebook(fast, ref)
        if k % 2 == 0 and len(fast) > n0:  # a rolled-back transaction, then the same poses again
            keep = n0 + (len(fast) - n0) // 2
            fast.truncate(keep)
            ref.truncate(keep)
            assert np.array_equal(fast.assign_many(p[a:b]), assign_plain(ref, p[a:b]))
            _same_codebook(fast, ref)
    g = fast.append(p[0] + 3)
    assert g == ref.append(p[0] + 3)
    snap = fast.copy()
    extra = rng.integers(MIN_COUNTS, MAX_COUNTS + 1, size=(80, N_JOINTS))
    assert np.array_equal(fast.assign_many(extra), assign_plain(ref, extra))
    back = Codebook(snap.centroids, tol)  # the copy did not see the later groups
    assert np.array_equal(snap.assign_many(extra), assign_plain(back, extra))
    fast.truncate(0)
    ref.truncate(0)
    assert np.array_equal(fast.assign_many(extra), assign_plain(ref, extra))
    _same_codebook(fast, ref)


def test_empty_codebook_and_empty_input():
    cb = Codebook(None, 16.0)
    assert cb.assign_many(np.zeros((0, N_JOINTS))).shape == (0,)
    assert len(cb) == 0 and cb.version == 0
    assert cb.assign(np.array([2000] * 6)) == 0 and cb.opened == [0]
    with pytest.raises(ValueError):
        cb.truncate(2)


def test_the_65535_group_cap_raises_after_the_same_groups():
    rng = np.random.default_rng(9)
    base = clamp_counts(rng.integers(MIN_COUNTS, MAX_COUNTS + 1, size=(65533, N_JOINTS)))[0]
    far = np.array([[MIN_COUNTS[j] + 3 * k for j in range(N_JOINTS)] for k in range(5)])  # 5 new groups, 2 fit
    far = np.concatenate([far[:1], far[:1], far[1:]])  # the second pose joins the first's new group
    results = []
    for use_ref in (False, True):
        cb = Codebook(base, 0.05)  # T = 0: only an equal pose joins
        with pytest.raises(InputError, match="codebook is full"):
            assign_plain(cb, far) if use_ref else cb.assign_many(far)
        results.append((len(cb), cb.centroids[-3:].copy(), cb.opened, cb.version))
    assert results[0][0] == results[1][0] == 65535
    assert np.array_equal(results[0][1], results[1][1]) and results[0][2:] == results[1][2:]


def test_nearest_keeps_its_unbounded_meaning():
    c0 = np.array([2000, 1500, 2500, 1800, 2500, 1000])
    cb = Codebook(np.stack([c0, c0 + 600]), 1.0)
    i, d = cb.nearest(c0 + 400)
    assert i == 1 and d == pytest.approx(200 * DEG_PER_COUNT)  # far beyond the tolerance, still the nearest
    i, d = cb.nearest(c0 - 300)
    assert i == 0 and d == pytest.approx(300 * DEG_PER_COUNT)


# -- the benchmark command -------------------------------------------------------------------
def test_bench_codebook_cli_reports_zero_mismatches(capsys):
    rc = main(
        [
            "bench",
            "codebook",
            "--groups",
            "300",
            "--poses",
            "400",
            "--runs",
            "2",
            "--batch",
            "37",
            "--tolerance-deg",
            "9.5",
            "--json",
        ]
    )
    cap = capsys.readouterr()
    out = json.loads(cap.out)  # stdout is exactly the JSON; the runs are reported on stderr
    assert rc == 0
    assert "bench codebook: run 2 of 2: 400 poses through the reference rule" in cap.err
    assert out["mismatches"] == 0 and out["groups"] == 300 and out["groups_opened"] > 0
    assert out["reference_ms_per_1000_poses"] > out["index_ms_per_1000_poses"] > 0


def test_bench_codebook_cli_refuses_bad_sizes(capsys):
    with pytest.raises(SystemExit) as e:
        main(["bench", "codebook", "--groups", "70000"])
    assert e.value.code == 2 and "65535" in capsys.readouterr().err
    assert main(["bench", "codebook", "--groups", "65530", "--poses", "400", "--runs", "1"]) == 2
    assert "exceed the codebook's 65,535" in capsys.readouterr().err
