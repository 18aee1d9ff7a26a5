"""The duplicate decision: library == the bench's simulation; MSR figures (shared data)."""

from dataclasses import replace

import numpy as np
import pytest

from keyclone.bench import dedupe as ev
from keyclone.library import Library, LibraryConfig, MatchConfig
from keyclone.library.dedupe import (
    ARM_JOINTS,
    decision_motion,
    find_duplicate,
    match_series,
    resample_keyposes,
    verify_similarity,
    verify_tolerances_deg,
)
from keyclone.library.similarity import SearchIndex
from similarity_reference import lcss_reference
from test_library_store import demo_motion


def _items():
    out = []
    for k in range(6):
        for e in range(3):
            c, t = demo_motion(k, n=35 + 3 * e, seed=10 * k + e, noise=8.0)
            out.append(ev.Item(k + 1, 7, e + 1, f"synthetic-{k}-{e}", c, t))
    return out


ONE_STAGE = MatchConfig(verify_tolerance_deg=0.0)
TWO_STAGE = MatchConfig(threshold=0.4, verify_tolerance_deg=25.0, verify_window=0.2, verify_other_arm_deg=0.0)
PER_ARM = MatchConfig(threshold=0.4, verify_tolerance_deg=18.0, verify_other_arm_deg=30.0, verify_window=0.2)


@pytest.mark.parametrize("threshold", [0.5, 0.7])
@pytest.mark.parametrize("base", [ONE_STAGE, TWO_STAGE, PER_ARM], ids=["one-stage", "two-stage", "per-arm"])
def test_simulation_makes_the_library_decisions(tmp_path, threshold, base):
    items = _items()
    order = [items[i] for i in np.random.default_rng(3).permutation(len(items))]
    method = ev.Method("m", base)
    sim = ev.simulate(order, method, threshold, {})
    match = replace(base, verify_threshold=threshold) if base.verifies else replace(base, threshold=threshold)
    cfg = LibraryConfig(match=match, codebook=LibraryConfig().codebook)
    lib = Library.open(tmp_path / f"d{threshold}.db", cfg)
    stored_by_pos = {}
    for pos, it in enumerate(order):
        r = lib.memorize(it.counts, it.times_s)
        skipped, matched = sim[pos][1], sim[pos][2]
        assert (r.decision == "duplicate") == skipped
        if r.decision == "stored":
            stored_by_pos[r.action_id] = it
        else:
            assert stored_by_pos[r.matched_id] is matched
    lib.close()
    s = ev.score([sim])
    assert s["tp"] + s["fn"] + s["fp"] <= len(items) - 1
    assert 0.0 <= s["f1"] <= 1.0


def test_score_counts():
    a, b = ev.Item(1, 1, 1, "a", None, None), ev.Item(1, 1, 2, "b", None, None)
    c = ev.Item(2, 1, 1, "c", None, None)
    run = [(a, False, None), (b, True, a), (c, True, a)]
    s = ev.score([run])
    assert (s["tp"], s["fp"], s["fn"]) == (1, 1, 0)


def test_resampled_series_is_time_aware():
    kp = np.array([[2048] * 6, [2500] * 6])
    slow = resample_keyposes(kp, np.array([0.0, 2.0]), 0.2)
    fast = resample_keyposes(kp, np.array([0.0, 1.0]), 0.2)
    assert len(slow) == 11 and len(fast) == 6
    assert np.array_equal(slow[0], kp[0]) and np.array_equal(slow[-1], kp[1])


def test_paper_series_is_the_keypose_groups():
    from keyclone.codebook import Codebook

    cb = Codebook(None, 5.0)
    kp = np.array([[2048] * 6, [2500] * 6, [2048] * 6])
    g = cb.assign_many(kp)
    s = match_series(kp, np.array([0, 1, 2.0]), g, cb, MatchConfig(series="keyposes"))
    assert list(s) == [0, 1, 0]


@pytest.mark.shared_data
@pytest.mark.slow
def test_msr_repetitions_are_found_more_often_than_other_actions(msr_dir):
    items = ev.load_msr(msr_dir, log=lambda *a: None)
    s5 = [it for it in items if it.subject == 5]
    assert len(s5) >= 50
    order = ev.subject_order(items, 5)
    m = ev.KEYCLONE.match
    res = ev.score([ev.simulate(order, ev.KEYCLONE, m.verify_threshold if m.verifies else m.threshold, {})])
    firsts = len({it.action for it in s5})
    # measured 0.77-0.89 precision, 0.61-0.71 recall on s05 across two storage variants (library.md section 3)
    assert res["precision"] >= 0.7 and res["recall"] >= 0.4
    assert res["recall"] >= 1.5 * res["fp"] / firsts  # a repetition is skipped far more often than a new action


def test_two_stage_rejects_a_candidate_whose_motion_differs():
    from keyclone.codebook import Codebook

    cfg = MatchConfig(
        threshold=0.3, match_tolerance_deg=25.0, verify_tolerance_deg=10.0, verify_window=0.2, verify_threshold=0.8
    )
    cb = Codebook(None, 16.0)
    t = np.linspace(0, 2.0, 5)
    up = np.array([[2048] * 6, [2150] * 6, [2250] * 6, [2150] * 6, [2048] * 6])
    other = up.copy()
    other[:, 0] += 180  # about 16 deg on one joint: close enough for the codebook, not for stage 2
    stored = {}
    idx = SearchIndex()
    series_of = {}
    for aid, kp in ((1, up), (2, other)):
        g, series_of[aid] = ev.label_action(kp, t, None, cb, "tracks", cfg)
        idx.add(aid, series_of[aid])
        stored[aid] = decision_motion(kp, t, cfg)
    q_motion = decision_motion(other, t, cfg)
    _, q_series = ev.label_action(other, t, None, cb, "tracks", cfg)
    stage1 = find_duplicate(q_series, idx, cb, cfg)  # no motion: stage 1 only
    assert stage1.action_id is not None
    res = find_duplicate(q_series, idx, cb, cfg, motion=q_motion, stored_motion=stored.__getitem__)
    assert res.action_id == 2 and res.similarity == 1.0
    assert verify_similarity(q_motion, stored[1], cfg) < 0.8
    del stored[2]
    idx = SearchIndex()  # (a library rebuilds its index when an action is deleted)
    idx.add(1, series_of[1])
    res = find_duplicate(q_series, idx, cb, cfg, motion=q_motion, stored_motion=stored.__getitem__)
    assert res.action_id is None


def _arm_motion(n=12, right_amp=900, left=2048, seed=0):
    """Right arm sweeps (all three joints), left arm hangs at ``left`` counts with a little jitter."""
    rng = np.random.default_rng(seed)
    m = np.full((n, 6), 2048, dtype=np.int64)
    sweep = (2048 + right_amp * np.sin(np.linspace(0, np.pi, n))).astype(np.int64)
    for j in ARM_JOINTS[1]:
        m[:, j] = sweep
    for j in ARM_JOINTS[0]:
        m[:, j] = left + rng.integers(-20, 21, n)
    return m


def test_per_arm_stage_two_holds_the_moving_arm_and_loosens_the_other():
    a = _arm_motion(left=2048, seed=1)
    b = _arm_motion(left=2048 + 280, seed=2)  # the hanging arm ~25 deg elsewhere (an unstable IK roll)
    tol = verify_tolerances_deg(a, b, MatchConfig())
    assert list(tol[ARM_JOINTS[1]]) == [18.0] * 3 and list(tol[ARM_JOINTS[0]]) == [30.0] * 3
    assert verify_similarity(a, b, MatchConfig()) == 1.0
    every_joint = MatchConfig(verify_tolerance_deg=18.0, verify_other_arm_deg=0.0)
    assert verify_similarity(a, b, every_joint) == 0.0
    # mirrored (a left-handed person): the left arm is now held tight
    am, bm = a[:, [3, 4, 5, 0, 1, 2]], b[:, [3, 4, 5, 0, 1, 2]]
    tol_m = verify_tolerances_deg(am, bm, MatchConfig())
    assert list(tol_m[ARM_JOINTS[0]]) == [18.0] * 3 and list(tol_m[ARM_JOINTS[1]]) == [30.0] * 3
    assert verify_similarity(am, bm, MatchConfig()) == 1.0
    # the moving arm off by ~25 deg is not a repetition, whatever the other arm does
    c = b.copy()
    c[:, ARM_JOINTS[1][0]] += 280
    assert verify_similarity(a, c, MatchConfig()) < 0.5


def test_per_arm_stage_two_is_symmetric_and_a_tie_keeps_both_arms_tight():
    rng = np.random.default_rng(4)
    for _k in range(30):
        a = rng.integers(1500, 2600, (int(rng.integers(1, 15)), 6))
        b = rng.integers(1500, 2600, (int(rng.integers(1, 15)), 6))
        cfg = MatchConfig(
            verify_tolerance_deg=float(rng.integers(10, 40)), verify_other_arm_deg=float(rng.integers(20, 90))
        )
        assert verify_similarity(a, b, cfg) == verify_similarity(b, a, cfg)
        assert np.array_equal(verify_tolerances_deg(a, b, cfg), verify_tolerances_deg(b, a, cfg))
        want = lcss_reference(a, b, verify_tolerances_deg(a, b, cfg) / (360 / 4096), cfg.verify_window)
        assert verify_similarity(a, b, cfg) == want / max(len(a), len(b))
    still = np.full((5, 6), 2048)
    assert list(verify_tolerances_deg(still, still, MatchConfig())) == [18.0] * 6
    off = MatchConfig(verify_tolerance_deg=18.0, verify_other_arm_deg=0.0)
    assert list(verify_tolerances_deg(_arm_motion(), _arm_motion(seed=3), off)) == [18.0] * 6


def test_match_config_validates_stage_two():
    for bad in (
        dict(verify_tolerance_deg=-1.0),
        dict(verify_window=0.0),
        dict(verify_threshold=1.5),
        dict(verify_other_arm_deg=-1.0),
    ):
        with pytest.raises(ValueError):
            MatchConfig(**bad)


def test_per_arm_is_the_default_and_a_config_round_trips():
    from keyclone.library.store import LibraryConfig

    assert MatchConfig().verify_other_arm_deg == 30.0 and MatchConfig().verify_tolerance_deg == 18.0
    for cfg in (LibraryConfig(), LibraryConfig(match=TWO_STAGE), LibraryConfig.paper()):
        assert LibraryConfig.from_json(cfg.to_json()) == cfg
