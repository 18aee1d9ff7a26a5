"""Detectors: budgets exact, ends kept, streaming == offline, delays, the exact rules."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from keyclone.keypose import ALGORITHMS, KeyPoses, detect, get_detector, run_stream
from keyclone.keypose.error import keypose_error_deg
from keyclone.keypose.lookahead import LookaheadConfig, LookaheadStream, lookahead_indices
from keyclone.keypose.optimal import optimal_error_deg
from keyclone.keypose.paper import (
    Algorithm1Config,
    Algorithm1Stream,
    ConditionConfig,
    algorithm1_indices,
    condition_indices,
)
from keyclone.kinematics.joints import DEG_PER_COUNT


def lookahead_reference(counts: np.ndarray, times_s: np.ndarray, cfg: LookaheadConfig) -> np.ndarray:
    """The same decisions written plainly (no numba): the oracle for the tests."""
    c = np.asarray(counts, dtype=np.float64)
    t = np.asarray(times_s, dtype=np.float64)
    n = c.shape[0]
    lam, D, W = cfg.lam_counts, cfg.delay_frames, cfg.max_segment_frames
    inf = float("inf")
    F = [inf] * n
    B = [-1] * n
    alive = [False] * n
    keep = [False] * n

    def cost(a, b):
        return float(np.sum(np.abs(c[a] + np.outer((t[a + 1 : b] - t[a]) / (t[b] - t[a]), c[b] - c[a]) - c[a + 1 : b])))

    def relax(q, last):
        cands = [(F[a] + cost(a, q) + lam, a) for a in range(max(last, q - W), q) if alive[a] and F[a] < inf]
        F[q], B[q] = min(cands, key=lambda x: x[0]) if cands else (inf, -1)

    last = 0
    for b in range(n):
        if b == 0:
            F[0], alive[0], keep[0] = 0.0, True, True
            continue
        alive[b] = True
        relax(b, last)
        f = b - D
        if f <= last:
            continue
        path = []
        p = b
        while p != last and p != -1:
            if p <= f:
                path.append(p)
            p = B[p]
        path.reverse()
        if not path and b - last >= W:
            path = [f]
        if path:
            for p in path:
                keep[p] = True
            for a in range(last + 1, f + 1):
                if not keep[a]:
                    alive[a] = False
            last = path[-1]
            for q in range(f + 1, b + 1):
                relax(q, last)
        else:
            alive[f] = False
            for q in range(f + 1, b + 1):
                relax(q, last)
    p = n - 1
    while p != last and p != -1:
        keep[p] = True
        p = B[p]
    return np.flatnonzero(keep).astype(np.int64)


def _motion(n, seed, step=30):
    rng = np.random.default_rng(seed)
    c = 2048 + np.cumsum(rng.integers(-step, step + 1, size=(n, 6)), axis=0)
    t = np.cumsum(rng.uniform(0.03, 0.2, n))
    return c.astype(np.int64), t


def _check(kp: KeyPoses, n):
    idx = kp.indices
    assert idx.dtype == np.int64
    assert idx[0] == 0 and idx[-1] == n - 1
    assert np.all(np.diff(idx) > 0)


@settings(max_examples=25, deadline=None)
@given(st.integers(3, 80), st.integers(0, 2**31 - 1), st.data())
def test_budget_modes_exact_for_every_detector(n, seed, data):
    c, t = _motion(n, seed)
    k = data.draw(st.integers(2, n))
    frac = data.draw(st.floats(0.05, 1.0))
    for name in ALGORITHMS:
        kp = detect(c, t, name, count=k)
        _check(kp, n)
        assert len(kp.indices) == k, name
        assert kp.error_deg == pytest.approx(keypose_error_deg(c, t, kp.indices))
        kb = detect(c, t, name, budget=frac)
        assert len(kb.indices) == max(2, min(n, round(frac * n))), name


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 60), st.integers(0, 2**31 - 1))
def test_threshold_mode_keeps_ends(n, seed):
    c, t = _motion(n, seed)
    for name in ALGORITHMS:
        kp = detect(c, t, name)
        assert kp.indices[0] == 0 and kp.indices[-1] == n - 1
        assert np.all(np.diff(kp.indices) > 0)


STREAMING = [a for a in ALGORITHMS if get_detector(a).streaming]


@pytest.mark.parametrize("name", STREAMING)
@settings(max_examples=20, deadline=None)
@given(n=st.integers(1, 70), seed=st.integers(0, 2**31 - 1), th_q=st.floats(0.0, 1.0))
def test_streaming_equals_offline_and_respects_delay(name, n, seed, th_q):
    det = get_detector(name)
    c, t = _motion(n, seed)
    # a threshold from the detector's own range, so every branch is exercised
    grid = det.grid(c, t) if name != "uniform" else np.arange(1, 6)
    th = float(grid[int(th_q * (len(grid) - 1))])
    offline = det.run(c, t, th)
    s = det.stream(th)
    got = []
    for b in range(n):
        new = s.push(c[b], float(t[b]))
        for i in new:
            assert i == 0 or i <= b - det.delay_frames, (name, i, b)
        got.extend(new)
    got.extend(s.finish())
    assert got == sorted(got)
    assert np.array_equal(np.array(got, dtype=np.int64), offline), name
    assert np.array_equal(run_stream(det.stream(th), c, t), offline)


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 60), st.integers(0, 2**31 - 1), st.floats(0.0, 200.0), st.integers(1, 5), st.integers(6, 30))
def test_lookahead_fast_equals_reference(n, seed, th, d, w):
    c, t = _motion(n, seed)
    cfg = LookaheadConfig(threshold=th, delay_frames=d, max_segment_frames=w)
    fast = lookahead_indices(c, t, cfg)
    assert np.array_equal(fast, lookahead_reference(c, t, cfg))
    assert np.all(np.diff(fast) <= w)  # no segment longer than W


@settings(max_examples=30, deadline=None)
@given(st.integers(3, 25), st.integers(0, 2**31 - 1), st.floats(0.5, 300.0))
def test_lookahead_without_truncation_is_the_exact_optimum_for_its_count(n, seed, th):
    c, t = _motion(n, seed)
    cfg = LookaheadConfig(threshold=th, delay_frames=n + 1, max_segment_frames=n + 2)
    idx = lookahead_indices(c, t, cfg)
    assert keypose_error_deg(c, t, idx) == pytest.approx(optimal_error_deg(c, t, len(idx)), abs=1e-9)


def test_lookahead_finds_the_corners_of_a_piecewise_linear_motion():
    corners = [0, 17, 40, 58, 80]
    n = corners[-1] + 1
    t = np.arange(n) / 15.0
    rng = np.random.default_rng(1)
    vals = rng.integers(1200, 2900, size=(len(corners), 6))
    c = np.stack([np.interp(np.arange(n), corners, vals[:, j]) for j in range(6)], axis=1)
    idx = lookahead_indices(c, t, LookaheadConfig(threshold=0.01))
    assert idx.tolist() == corners
    assert keypose_error_deg(c, t, idx) == pytest.approx(0.0, abs=1e-9)


def test_lookahead_stream_grows_and_refuses_push_after_finish():
    c, t = _motion(300, 5)
    s = LookaheadStream(LookaheadConfig(), capacity=8)
    got = run_stream(s, c, t)
    assert np.array_equal(got, lookahead_indices(c, t, LookaheadConfig()))
    with pytest.raises(RuntimeError):
        s.push(c[0], 99.0)


def test_config_validation():
    with pytest.raises(ValueError):
        LookaheadConfig(delay_frames=0)
    with pytest.raises(ValueError):
        LookaheadConfig(delay_frames=5, max_segment_frames=5)
    with pytest.raises(ValueError):
        LookaheadConfig(threshold=float("nan"))
    with pytest.raises(ValueError):
        Algorithm1Config(formula="eq3")
    with pytest.raises(ValueError):
        ConditionConfig(threshold=-1)


# ---------------------------------------------------------------- the paper's rules
def _one_joint(vals_deg):
    c = np.full((len(vals_deg), 6), 2048.0)
    c[:, 0] += np.asarray(vals_deg) / DEG_PER_COUNT
    return np.rint(c).astype(np.int64)


def test_direction_rule_marks_the_turning_points():
    # up 10 steps, down 10 steps, up 10 steps on one joint (10 deg a step)
    v = np.concatenate([np.arange(0, 100, 10), np.arange(100, 0, -10), np.arange(0, 101, 10)])
    c = _one_joint(v)
    # threshold above every rho: the state never changes, only the direction rule fires
    idx = algorithm1_indices(c, Algorithm1Config(threshold=2.0, deadband_deg=1.0))
    assert idx.tolist() == [0, 10, 20, len(v) - 1]


def test_deadband_hides_jitter_from_the_direction_rule():
    rng = np.random.default_rng(0)
    v = np.linspace(0, 90, 40) + rng.uniform(-0.3, 0.3, 40)
    c = _one_joint(v)
    jittery = algorithm1_indices(c, Algorithm1Config(threshold=2.0, deadband_deg=0.0))
    calm = algorithm1_indices(c, Algorithm1Config(threshold=2.0, deadband_deg=1.0))
    assert calm.tolist() == [0, 39]
    assert len(jittery) >= len(calm)


def test_state_rule_key_where_state_changes():
    c, _ = _motion(60, 11)
    cfg = Algorithm1Config(threshold=0.2, deadband_deg=1e9)  # direction rule off
    from keyclone.keypose.paper import algorithm1_scores

    rho = algorithm1_scores(c, cfg)
    state = np.concatenate([[False], rho[1:-1] >= 0.2])
    change = np.flatnonzero(state[1:] != state[:-1]) + 1
    expect = sorted({0, 59, *[int(i) for i in change if i < 59]})
    assert algorithm1_indices(c, cfg).tolist() == expect


def test_eq2_score_is_in_unit_interval_and_zero_for_proportional_changes():
    from keyclone.keypose.paper import algorithm1_scores

    c, _ = _motion(80, 2)
    rho = algorithm1_scores(c, Algorithm1Config())
    assert np.all(rho >= -1e-12) and np.all(rho <= 1 + 1e-12)
    # constant velocity on every joint: every change vector equals the mean -> rho 0
    lin = np.rint(2048 + np.outer(np.arange(30), [3, -2, 5, 1, -4, 2])).astype(np.int64)
    assert np.allclose(algorithm1_scores(lin, Algorithm1Config())[1:-1], 0.0)


def test_running_stats_differ_from_offline_but_stream_matches_running():
    c, t = _motion(120, 4)
    off = algorithm1_indices(c, Algorithm1Config(threshold=0.3, deadband_deg=3.0))
    run = algorithm1_indices(c, Algorithm1Config(threshold=0.3, deadband_deg=3.0, stats="running"))
    s = Algorithm1Stream(Algorithm1Config(threshold=0.3, deadband_deg=3.0, stats="offline"))  # forced to running
    assert s.cfg.stats == "running"
    assert np.array_equal(run_stream(s, c, t), run)
    assert off[0] == run[0] == 0


def test_condition_rule_start_stop_and_reversal():
    # joint still 5 frames, moves up 5 steps, reverses 5 steps, still again
    v = [0] * 5 + [10, 20, 30, 40, 50] + [40, 30, 20, 10, 0] + [0] * 5
    c = _one_joint(v)
    t = np.arange(len(v)) / 15.0  # a 10 deg step is 150 deg/s
    idx = condition_indices(c, t, ConditionConfig(threshold=50.0))
    assert idx.tolist() == [0, 4, 9, 14, len(v) - 1]


def test_detect_argument_errors():
    c, t = _motion(20, 0)
    with pytest.raises(ValueError):
        detect(c, t, "uniform", count=3, budget=0.5)
    with pytest.raises(ValueError):
        detect(c, t, "uniform", budget=1.5)
    with pytest.raises(ValueError):
        detect(c, t, "uniform", count=1)
    with pytest.raises(KeyError):
        detect(c, t, "nope")
    with pytest.raises(KeyError):
        get_detector("revised:deadband=3")
    with pytest.raises(NotImplementedError):
        get_detector("optimal").stream()


def test_variants_change_behaviour():
    c, t = _motion(100, 8)
    a = detect(c, t, "revised:deadband_deg=0.5")
    b = detect(c, t, "revised:deadband_deg=50")
    assert len(a.indices) > len(b.indices)
    assert get_detector("keyclone:delay_frames=1").delay_frames == 1


def test_optimal_threshold_mode_is_fewest_poses_under_the_bound():
    c, t = _motion(40, 9)
    kp = detect(c, t, "optimal", threshold=1.0)
    k = len(kp.indices)
    assert kp.error_deg <= 1.0
    assert optimal_error_deg(c, t, k - 1) > 1.0


def test_search_deadband_budget_needs_less_fixup():
    c, t = _motion(120, 21, step=15)
    plain = detect(c, t, "revised:deadband_deg=0", budget=0.2)
    searched = detect(c, t, "revised:deadband_deg=0,search_deadband=1", budget=0.2)
    assert len(plain.indices) == len(searched.indices) == 24
    assert searched.params["fixup_frames"] <= plain.params["fixup_frames"]
    assert plain.params["fixup_frames"] > 0  # jitter of 15 counts a step: the direction rule alone overshoots
