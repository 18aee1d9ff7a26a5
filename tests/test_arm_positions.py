"""The arm-position duplicate reference (``keyclone.bench.arm_positions``) and its bench method."""

import numpy as np
import pytest

from keyclone.bench import arm_positions as ap
from keyclone.bench import dedupe as ev
from keyclone.errors import InputError
from keyclone.source import load
from similarity_reference import in_band

QUIET = dict(log=lambda *a: None)
CFG = ap.PositionMatch()


def similarity_reference(a, b, config=CFG) -> float:
    """Per arm, LCSS of the arm's points (every point within its arm's tolerance, in phase); the smaller of
    the two arms' LCSS, divided by the longer length. Plain DP."""
    a, b = ap.checked_points(a, b)
    n, m = len(a), len(b)
    if n == 0 or m == 0:
        return 0.0
    tol = ap.tolerances_sq(a, b, config)
    out = []
    for arm in (0, 1):
        prev = [0] * (m + 1)
        for i in range(n):
            cur = [0] * (m + 1)
            for j in range(m):
                hit = in_band(i, n, j, m, config.window) and all(
                    sum((int(a[i, 2 * arm + k, c]) - int(b[j, 2 * arm + k, c])) ** 2 for c in range(3)) <= tol[arm]
                    for k in range(2)
                )
                cur[j + 1] = prev[j] + 1 if hit else max(prev[j + 1], cur[j])
            prev = cur
        out.append(prev[-1])
    return min(out) / max(n, m)


def _points(rng, n, scale=12):
    return rng.integers(-scale, scale + 1, size=(n, 4, 3))


@pytest.mark.parametrize("seed", range(40))
def test_fast_similarity_equals_the_plain_dp(seed):
    rng = np.random.default_rng(seed)
    a = _points(rng, int(rng.integers(1, 25)))
    b = (
        a[np.sort(rng.choice(len(a), size=max(1, len(a) - 3), replace=True))] + rng.integers(-6, 7, size=(1, 4, 3))
        if seed % 2
        else _points(rng, int(rng.integers(1, 25)))
    )
    cfg = ap.PositionMatch(
        tolerance_torso=float(rng.choice([0.1, 0.3, 0.5])),
        other_arm_torso=float(rng.choice([0.3, 1.2])),
        window=float(rng.choice([0.0, 0.1, 0.2, 1.0])),
    )
    assert ap.similarity(a, b, cfg) == similarity_reference(a, b, cfg)


def test_identical_motions_score_one_and_the_tight_arm_is_the_one_that_moves():
    rng = np.random.default_rng(3)
    n = 20
    a = np.zeros((n, 4, 3), dtype=np.int64)
    a[:, 3, 0] = np.arange(n) * 2  # the right wrist moves, the left arm hangs
    assert ap.similarity(a, a) == 1.0
    b = a.copy()
    b[:, 2:, 1] += 8  # the right arm 8 quanta (0.4 torso) off: beyond the tight 0.30 tolerance
    assert ap.similarity(a, b) == 0.0 == similarity_reference(a, b)
    c = a.copy()
    c[:, :2, 1] += 8  # the idle left arm as far off: inside the loose 1.20 tolerance
    assert ap.similarity(a, c) == 1.0
    d = a.copy()
    d[:, :2] = rng.integers(-30, 31, size=(n, 2, 3))  # the left arm now moves more: it becomes the tight one
    assert ap.similarity(a, d) < 1.0
    assert ap.similarity(a, a[::2].copy()) == 0.5  # the same motion twice as fast: divided by the longer length
    assert ap.similarity(a, a[:0]) == 0.0


def test_a_repetition_in_phase_is_found_and_a_time_reversed_one_is_not():
    t = np.linspace(0, 1, 30)
    a = np.zeros((30, 4, 3), dtype=np.int64)
    a[:, 3, 0] = np.rint(40 * t)
    a[:, 3, 2] = np.rint(20 * np.sin(3 * t))
    jitter = a + np.random.default_rng(1).integers(-2, 3, size=a.shape)  # within the tolerance everywhere
    assert ap.similarity(a, jitter) == 1.0
    assert ap.similarity(a, a[::-1].copy()) < 0.5


def _skeleton(seed=0):
    return load(f"demo:I:{seed}")


def test_arm_points_are_invariant_to_where_the_person_stands_and_their_size():
    sk = _skeleton()
    p0 = ap.arm_points(sk.positions_m, sk.joint_names, sk.times_s)
    assert p0.shape == (int(np.floor(sk.times_s[-1] / CFG.sample_s + 1e-9)) + 1, 4, 3) and p0.dtype == np.int64
    moved = ap.arm_points(sk.positions_m + np.array([0.7, -0.2, 1.5]), sk.joint_names, sk.times_s)
    bigger = ap.arm_points(sk.positions_m * 1.3, sk.joint_names, sk.times_s)
    assert np.abs(moved - p0).max() <= 1 and np.abs(bigger - p0).max() <= 1  # (rounding on the grid)
    assert np.abs(p0).max() > 5  # the arms do move: the check above is not of zeros


def test_arm_points_resample_to_the_fixed_period_and_fill_untracked_frames():
    sk = _skeleton()
    p0 = ap.arm_points(sk.positions_m, sk.joint_names, sk.times_s)
    # the same motion recorded at twice the rate (midpoints inserted) gives the same samples
    pos = sk.positions_m
    mid = 0.5 * (pos[1:] + pos[:-1])
    fine = np.empty((2 * len(pos) - 1, *pos.shape[1:]))
    fine[0::2], fine[1::2] = pos, mid
    tf = np.empty(len(fine))
    tf[0::2], tf[1::2] = sk.times_s, 0.5 * (sk.times_s[1:] + sk.times_s[:-1])
    p2 = ap.arm_points(fine, sk.joint_names, tf)
    assert p2.shape == p0.shape and np.abs(p2 - p0).max() <= 1 and np.mean(p2 == p0) > 0.99  # (grid rounding)
    holed = pos.copy()
    holed[5:8, sk.joint_names.index("wrist_right")] = np.nan
    p1 = ap.arm_points(holed, sk.joint_names, sk.times_s)
    assert np.all(np.isfinite(p1)) and np.abs(p1 - p0).max() <= 3


def test_arm_points_refuse_what_cannot_be_measured():
    sk = _skeleton()
    names = list(sk.joint_names)
    k = names.index("elbow_left")
    with pytest.raises(InputError, match="no elbow_left"):
        ap.arm_points(np.delete(sk.positions_m, k, axis=1), tuple(n for n in names if n != "elbow_left"), sk.times_s)
    never = sk.positions_m.copy()
    never[:, names.index("wrist_left")] = np.nan
    with pytest.raises(InputError, match="wrist_left is never tracked"):
        ap.arm_points(never, sk.joint_names, sk.times_s)
    flat = sk.positions_m.copy()
    flat[:, names.index("hip_center")] = flat[:, names.index("shoulder_center")]
    with pytest.raises(InputError, match="torso length"):
        ap.arm_points(flat, sk.joint_names, sk.times_s)
    with pytest.raises(InputError, match="expected positions"):
        ap.arm_points(sk.positions_m[:, :3], sk.joint_names, sk.times_s)


@pytest.mark.parametrize(
    "field, value",
    [
        ("tolerance_torso", 0.0),
        ("other_arm_torso", float("nan")),
        ("quantum_torso", -1.0),
        ("sample_s", 0.0),
        ("window", 1.5),
        ("threshold", 2.0),
    ],
)
def test_position_match_validates(field, value):
    with pytest.raises(ValueError, match=field):
        ap.PositionMatch(**{field: value})


def test_stored_bytes_follow_how_much_the_points_move():
    still = np.zeros((60, 4, 3), dtype=np.int64)
    rng = np.random.default_rng(0)
    noisy = rng.integers(-3, 4, size=(60, 4, 3))
    jumpy = rng.integers(-300, 300, size=(60, 4, 3))  # deltas past int8: the int16 path
    assert ap.stored_bytes(still) < ap.stored_bytes(noisy) < ap.stored_bytes(jumpy)
    assert ap.stored_bytes(jumpy) > 60 * 12  # 12 int16 deltas a sample do not compress to under a byte each


def _demo_items(tmp_path):
    rows = ["demo:I:1,1,wave", "demo:II:1,1,point", "demo:I:2,1,wave", "demo:III:1,1,other", "demo:II:2,1,point"]
    m = tmp_path / "m.csv"
    m.write_text("\n".join(["path,subject,action", *rows]) + "\n")
    return ev.load_manifest(m, **QUIET)


def test_the_reference_skips_repetitions_and_keeps_new_actions(tmp_path):
    items = _demo_items(tmp_path)
    assert all(it.skeleton is not None for it in items)
    out = ev.simulate_positions(items, CFG, {})
    assert [skipped for _, skipped, _ in out] == [False, False, True, False, True]
    assert [m.path if m else None for _, _, m in out][2] == items[0].path  # the wave matched the first wave
    assert out[4][2].path == items[1].path
    # with tolerances under one quantum no two demonstrations match: everything is stored
    tight = ap.PositionMatch(tolerance_torso=0.01, other_arm_torso=0.01)
    assert not any(s for _, s, _ in ev.simulate_positions(items, tight, {}))


def test_the_reference_in_the_bench_reports_its_figures_and_its_cost(tmp_path):
    items = _demo_items(tmp_path)
    r = ev.dedupe_figures(items, ev.ARM_POSITIONS, {}, train=(), **QUIET)
    shipped = r["at_shipped_threshold"]
    assert shipped["threshold"] == CFG.threshold and shipped["all"]["tp"] == 2 and shipped["all"]["fp"] == 0
    assert r["positions"]["tolerance_torso"] == CFG.tolerance_torso
    frames = sum(len(it.counts) for it in items)
    want = sum(ap.stored_bytes(ev.item_arm_points(it, CFG, {})) for it in items) / frames
    assert r["stored_bytes_per_frame"] == round(want, 3) > 0


def test_an_item_without_a_skeleton_is_refused_by_name():
    it = ev.Item(1, 1, 1, "x.txt", np.zeros((3, 6), np.int64), np.arange(3) / 15.0)
    with pytest.raises(InputError, match="needs one"):
        ev.item_arm_points(it, CFG, {})


@pytest.mark.shared_data
def test_on_msr_the_positions_find_more_repetitions_than_the_joint_angles(msr_dir):
    """The documented finding (docs/benchmarks/library.md section 3), on the training people at the
    shipped thresholds: the person's arm positions find more of their repetitions than the six angles."""
    items = [it for it in ev.load_msr(msr_dir, **QUIET) if it.subject in (1, 2, 3)]
    cache = {}
    pos = ev.score([ev.simulate(ev.subject_order(items, s), ev.ARM_POSITIONS, CFG.threshold, cache) for s in (1, 2, 3)])
    ang = ev.score(
        [
            ev.simulate(ev.subject_order(items, s), ev.KEYCLONE, ev.shipped_threshold(ev.KEYCLONE), cache)
            for s in (1, 2, 3)
        ]
    )
    assert pos["precision"] >= 0.9 and ang["precision"] >= 0.9
    assert pos["recall"] > ang["recall"] + 0.15
