"""Python API input validation (second user audit): bad input is a clear ValueError / InputError
(or a "rejected" result), never a silent wrong answer or an error from deep inside numpy/numba."""

from __future__ import annotations

import numpy as np
import pytest

from keyclone.bench.codebook import assign_plain
from keyclone.codebook.codebook import Codebook, build_codebook
from keyclone.errors import InputError
from keyclone.keypose.registry import get_detector
from keyclone.kinematics import to_trajectory
from keyclone.kinematics.joints import MAX_COUNTS, MIN_COUNTS, clamp_counts, counts_to_angles
from keyclone.library.dbfile import LibraryAccessError
from keyclone.library.store import Library
from keyclone.source import load
from keyclone.source.csvsrc import write_csv
from keyclone.source.skeleton import Skeleton


def motion(n: int = 60, rate_hz: float = 15.0, seed: int = 0):
    """A smooth synthetic arm motion inside Table 6: (n, 6) counts and (n,) seconds."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate_hz
    base = np.array([2048, 1500, 2300, 1800, 2600, 1700], dtype=float)
    c = base + np.array([300, -200, 500, -300, 600, -500]) * np.sin(np.pi * t / t[-1])[:, None]
    c += rng.normal(0, 4, c.shape)
    return np.clip(np.rint(c), MIN_COUNTS, MAX_COUNTS).astype(np.int64), t


# -- 1. codebook ------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e300, -2e6])
def test_codebook_assign_and_append_refuse_what_is_not_a_count(bad):
    cb = Codebook(np.array([[2048] * 6]), 12.0)
    pose = np.full(6, 2048.0)
    pose[3] = bad
    with pytest.raises(ValueError, match="finite motor counts"):
        cb.assign(pose)
    with pytest.raises(ValueError, match="finite motor counts"):
        cb.append(pose)
    with pytest.raises(ValueError, match="finite motor counts"):
        cb.nearest(pose)
    assert len(cb) == 1 and cb.opened == []  # nothing was added


def test_codebook_values_past_table6_but_counts_are_still_clamped():
    cb = Codebook(None, 12.0)
    g = cb.append(np.array([99999, -5, 0, 4095, 0, 4095]))
    assert np.array_equal(cb.centroids[g], clamp_counts(np.array([99999, -5, 0, 4095, 0, 4095]))[0])
    assert cb.assign(np.array([1e6, -1e6, 2048, 2048, 2048, 2048])) in (0, 1)


@pytest.mark.parametrize("shape", [(2, 3), (3,), (12,), (1, 6), (1, 2, 6), ()])
def test_codebook_single_pose_calls_refuse_shapes_that_are_not_a_pose(shape):
    cb = Codebook(None, 12.0)
    for call in (cb.assign, cb.append, cb.nearest):
        with pytest.raises(ValueError, match=r"expected shape \(6,\)"):
            call(np.full(shape, 2048.0))
    assert len(cb) == 0


@pytest.mark.parametrize("shape", [(2, 3), (3,), (6,), (12,), (1, 2, 6), ()])
def test_codebook_batch_calls_refuse_shapes_that_are_not_poses(shape):
    cb = Codebook(np.array([[2048] * 6]), 12.0)
    for call in (cb.assign_many,):
        with pytest.raises(ValueError, match=r"expected shape \(k, 6\)"):
            call(np.full(shape, 2048.0))
    assert len(cb) == 1


def test_codebook_assign_many_refuses_a_flat_array_it_used_to_reshape():
    cb = Codebook(None, 12.0)
    with pytest.raises(ValueError, match=r"\(k, 6\).*got \(2, 3\)"):
        cb.assign_many(np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"\(k, 6\)"):
        cb.assign_many(np.zeros(12))
    with pytest.raises(ValueError, match="numbers"):
        cb.assign_many(np.array([["a"] * 6]))
    assert len(cb) == 0


def test_build_codebook_names_the_shape_it_wants():
    c, _ = motion()
    with pytest.raises(ValueError, match=r"expected shape \(k, 6\).*got \(60, 3\)"):
        build_codebook(c[:, :3])
    with pytest.raises(InputError, match="not motor counts"):
        build_codebook(np.vstack([c, np.full((1, 6), 1e300)]))
    assert len(build_codebook(c)) >= 1


def test_assign_many_still_equals_its_reference_on_valid_input():
    c, _ = motion(200, seed=4)
    a, b = Codebook(None, 8.0), Codebook(None, 8.0)
    assert np.array_equal(a.assign_many(c), assign_plain(b, c))
    assert np.array_equal(a.centroids, b.centroids)


# -- 2. trajectories and skeletons ------------------------------------------------------------------
def test_to_trajectory_refuses_times_of_another_length():
    with pytest.raises(ValueError, match=r"times_s must be \(5,\).*got \(3,\)"):
        to_trajectory(np.zeros((5, 6)), np.zeros(3))
    with pytest.raises(ValueError, match=r"times_s must be \(5,\)"):
        to_trajectory(np.zeros((5, 6)), np.zeros((5, 1)))
    assert to_trajectory(np.zeros((5, 6)), np.arange(5.0)).n_frames == 5


def _skeleton(times):
    n = len(times)
    return Skeleton(np.zeros((n, 2, 3)), ("a", "b"), np.asarray(times, dtype=float), np.ones((n, 2)))


@pytest.mark.parametrize("times, k", [([0.0, 0.2, 0.1, 0.3], 2), ([0.0, 0.1, 0.1], 2), ([0.0, np.nan, 0.2], 1)])
def test_skeleton_refuses_times_that_do_not_increase_naming_the_frame(times, k):
    with pytest.raises(ValueError, match=f"times_s must increase: frame {k} "):
        _skeleton(times)


def test_skeleton_with_increasing_times_and_its_slices_are_fine():
    s = _skeleton([0.0, 0.1, 0.25, 0.3])
    assert s.slice(1, 3).times_s.tolist() == pytest.approx([0.0, 0.15])
    assert _skeleton([]).n_frames == 0 and _skeleton([5.0]).n_frames == 1


# -- 3. library ----------------------------------------------------------------------------------------
@pytest.fixture
def lib(tmp_path):
    with Library.open(tmp_path / "lib.db") as lb:
        yield lb


@pytest.mark.parametrize("scale", [1000.0, 1e9])
def test_memorize_refuses_times_that_are_not_seconds(lib, scale):
    c, t = motion()
    res = lib.memorize(c, t * scale, source="demo.csv")
    assert res.decision == "rejected" and res.action_id is None and len(lib) == 0
    assert "times are seconds" in res.reason and "demo.csv" in res.reason
    assert lib.memorize(c, t).decision == "stored"


def test_memorize_refuses_times_that_go_back_naming_the_frame(lib):
    c, t = motion()
    t = t.copy()
    t[7] = t[5]
    res = lib.memorize(c, t)
    assert res.decision == "rejected" and "frame 7" in res.reason and "increase" in res.reason


@pytest.mark.parametrize("n", [0, 1])
def test_memorize_one_frame_says_an_action_needs_two(lib, n):
    c, t = motion()
    res = lib.memorize(c[:n], t[:n])
    assert res.decision == "rejected" and f"only {n} frame" in res.reason and "at least 2" in res.reason


def test_memorize_times_of_another_shape_are_rejected(lib):
    c, t = motion()
    for bad_t in (t[:-1], t[:, None], np.float64(0.0)):
        res = lib.memorize(c, bad_t)
        assert res.decision == "rejected" and "expected counts" in res.reason


def test_add_keyposes_with_three_joints_is_rejected_with_a_reason(lib):
    c, t = motion()
    res = lib.add_keyposes(c[::5, :3], t[::5])
    assert res.decision == "rejected" and "(K>=1, 6)" in res.reason and len(lib) == 0
    assert lib.add_keyposes(c[::5], t[::5]).decision == "stored"


@pytest.mark.parametrize("bad", [None, 2.5, "1", True])
def test_get_refuses_an_id_that_is_not_an_integer(lib, bad):
    c, t = motion()
    assert lib.memorize(c, t).decision == "stored"
    for call in (lib.get, lib.delete, lambda x: lib.rename(x, "n"), lib.export_json):
        with pytest.raises(ValueError, match="action id must be an integer"):
            call(bad)
    assert len(lib) == 1


@pytest.mark.parametrize("aid", [2**70, -(2**70), 2**63, 7])
def test_get_of_an_id_no_action_has_is_no_action(lib, aid):
    c, t = motion()
    assert lib.memorize(c, t).decision == "stored"
    for call in (lib.get, lib.delete, lambda x: lib.rename(x, "n")):
        with pytest.raises(InputError, match=f"no action {aid}"):
            call(aid)
    assert lib.get(np.int64(1)).id == 1  # numpy integers are integers


def test_a_closed_library_says_it_is_closed(tmp_path):
    lb = Library.open(tmp_path / "lib.db")
    c, t = motion()
    assert lb.memorize(c, t).decision == "stored"
    lb.close()
    lb.close()  # twice is fine
    for call in (
        lambda: lb.get(1),
        lb.list,
        lambda: len(lb),
        lb.stats,
        lambda: lb.memorize(c, t),
        lambda: lb.add_keyposes(c[::5], t[::5]),
        lambda: lb.search([0]),
        lambda: lb.delete(1),
        lambda: lb.rename(1, "x"),
        lambda: lb.export_json(1),
        lb.check_writable,
    ):
        with pytest.raises(LibraryAccessError, match="the library is closed"):
            call()
    with Library.open(tmp_path / "lib.db") as again:
        assert len(again) == 1


def test_search_refuses_what_is_not_a_series_of_group_ids(lib):
    c, t = motion()
    assert lib.memorize(c, t).decision == "stored"
    n = len(lib.codebook)
    for bad, words in (
        (["a"], "integers"),
        (np.zeros((2, 2), int), "1-D"),
        ([0.5, 1.0], "integers"),
        ([10**9], f"group ID {10**9} is not"),
        ([0, -1], "group ID -1 is not"),
        (3, "1-D"),
    ):
        with pytest.raises(ValueError, match=words):
            lib.search(bad)
    series = np.frombuffer(lib._conn.execute("SELECT match FROM actions").fetchone()[0], "<u2").astype(np.int64)
    assert series.max() < n
    assert lib.search(series).action_id == 1  # a valid series still finds its action
    lib.search([])  # the empty series is a series


# -- 4. streaming detectors ------------------------------------------------------------------------------
STREAMS = ("keyclone", "keyclone-d1", "condition", "revised-live", "original-live", "uniform")


@pytest.mark.parametrize("name", STREAMS)
def test_stream_push_refuses_a_time_that_does_not_increase(name):
    c, t = motion()
    s = get_detector(name).stream()
    s.push(c[0], 0.0)
    s.push(c[1], 0.1)
    with pytest.raises(ValueError, match=r"times must increase: frame 2 at t=0.1 s after frame 1 at t=0.1 s"):
        s.push(c[2], 0.1)
    with pytest.raises(ValueError, match="times must increase: frame 2"):
        s.push(c[2], 0.05)
    with pytest.raises(ValueError, match="finite"):
        s.push(c[2], float("nan"))
    # the refused frames left no trace: the stream goes on as if they had not been pushed
    ref = get_detector(name).stream()
    ref.push(c[0], 0.0)
    ref.push(c[1], 0.1)
    got = [s.push(c[i], t[i] + 0.1 - t[1]) for i in range(2, len(t))] + [s.finish()]
    want = [ref.push(c[i], t[i] + 0.1 - t[1]) for i in range(2, len(t))] + [ref.finish()]
    assert got == want


@pytest.mark.parametrize("name", STREAMS)
@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros(7), np.zeros((6, 1)), np.zeros((1, 6)), 2048.0])
def test_stream_push_refuses_a_frame_without_six_counts(name, bad):
    s = get_detector(name).stream()
    with pytest.raises(ValueError, match="expected 6 counts"):
        s.push(bad, 0.0)
    s.push(np.full(6, 2048), 0.0)
    with pytest.raises(ValueError, match="frame 1: expected 6 counts"):
        s.push(bad, 0.1)


@pytest.mark.parametrize("name", STREAMS)
def test_stream_accepts_lists_and_arrays_alike(name):
    c, t = motion(30)
    a, b = get_detector(name).stream(), get_detector(name).stream()
    ga = [a.push(c[i], float(t[i])) for i in range(len(t))] + [a.finish()]
    gb = [b.push([int(x) for x in c[i]], t[i]) for i in range(len(t))] + [b.finish()]
    assert ga == gb and ga[0] == [0]


# -- 5. the joint table ---------------------------------------------------------------------------------
@pytest.mark.parametrize("shape", [(2, 3), (3,), (7,), (6, 2), ()])
def test_joint_table_functions_refuse_arrays_without_a_joint_axis(shape):
    for fn in (clamp_counts, counts_to_angles):
        with pytest.raises(ValueError, match=r"expected shape \(\.\.\., 6\)"):
            fn(np.zeros(shape))


def test_clamp_counts_is_bit_identical_on_valid_input():
    rng = np.random.default_rng(7)
    x = rng.uniform(-3000, 8000, (500, 6))
    x[rng.random(x.shape) < 0.05] = np.nan
    x[rng.random(x.shape) < 0.02] = np.inf
    x[0] = [0.5, 1.5, 2.5, -0.5, 4095.5, 2047.5]  # rint ties
    got, mask = clamp_counts(x)
    bad = ~np.isfinite(x)  # the definition, written out
    safe = np.clip(2048, [1300, 512, 2048, 1024, 1536, 0], [3072, 2560, 4095, 2700, 3584, 2048]).astype(float)
    r = np.rint(np.where(bad, safe, x))
    want = np.clip(r, MIN_COUNTS, MAX_COUNTS)
    assert got.dtype == np.int64 and np.array_equal(got, want.astype(np.int64))
    assert np.array_equal(mask, bad | (want != r))
    g3, m3 = clamp_counts(x.reshape(50, 10, 6))
    assert np.array_equal(g3.reshape(500, 6), got) and np.array_equal(m3.reshape(500, 6), mask)
    assert np.array_equal(clamp_counts(x[3])[0], got[3])


# -- 6. sources ------------------------------------------------------------------------------------------
def test_load_of_a_directory_says_it_is_a_directory(tmp_path):
    for p in (tmp_path, str(tmp_path)):
        with pytest.raises(InputError, match="is a directory"):
            load(p)
    d = tmp_path / "take.csv"
    d.mkdir()
    with pytest.raises(InputError, match="is a directory"):
        load(d)
    with pytest.raises(InputError, match="no such file"):
        load(tmp_path / "missing")


def test_write_csv_refuses_an_empty_skeleton(tmp_path):
    out = tmp_path / "e.csv"
    with pytest.raises(InputError, match="no frames"):
        write_csv(_skeleton([]), out)
    assert not out.exists()


def test_library_add_of_a_one_frame_recording_says_an_action_needs_two(tmp_path, capsys):
    import json

    from keyclone.cli.main import main

    one, two = tmp_path / "one.csv", tmp_path / "two.csv"
    s = load("demo:I")
    write_csv(s.slice(0, 1), one)
    write_csv(s.slice(0, 12), two)
    rc = main(["library", "--db", str(tmp_path / "l.db"), "add", str(one), str(two), "--json"])
    out = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert rc == 2 and [o["decision"] for o in out] == ["rejected", "stored"]
    assert "only 1 frame; an action needs at least 2" in out[0]["reason"] and "one.csv" in out[0]["reason"]


def test_a_reader_giving_times_that_do_not_increase_is_an_input_error_naming_the_line():
    from keyclone.source.loader import finish
    from keyclone.source.skeleton import KINECT_JOINTS

    n, j = 4, len(KINECT_JOINTS)
    pos = np.random.default_rng(0).uniform(-0.5, 0.5, (n, j, 3))
    kw = dict(
        path="rec.txt",
        positions_m=pos,
        joint_names=KINECT_JOINTS,
        confidence=np.ones((n, j)),
        missing=np.zeros((n, j), bool),
        frame_ids=np.arange(n),
        lines=np.array([1, 21, 41, 61]),
        rate_hz=15.0,
        frames=None,
        max_gap_frames=3,
    )
    with pytest.raises(InputError, match=r"rec.txt:41: frame time 0.1 s is not after"):
        finish(times_s=np.array([0.0, 0.1, 0.1, 0.2]), **kw)
    assert finish(times_s=np.array([0.0, 0.1, 0.2, 0.3]), **kw).n_frames == n


def test_memorize_refuses_a_short_30hz_recording_given_in_milliseconds(lib):
    """2 s at 30 Hz in ms lasts 2,000 "s" with 33 "s" steps: under both import limits (3,600 s, 60 s), caught by
    the frame rate (median step over 1 s); the same recording in seconds is stored, and so is a slow 2 Hz one."""
    c, _ = motion(60)
    t = np.arange(60) / 30.0
    res = lib.memorize(c, t * 1000.0)
    assert res.decision == "rejected" and "frames come 33.3333 s apart (median)" in res.reason
    assert "divide them by 1000" in res.reason
    assert lib.memorize(c, t).decision == "stored"
    assert lib.memorize(c + 300, np.arange(60) / 2.0, force=True).decision == "stored"


@pytest.mark.parametrize("blank", [None, "", "   ", "\t"])
def test_memorize_gives_a_blank_name_the_default(lib, blank):
    c, t = motion()
    res = lib.memorize(c, t, name=blank)
    assert res.decision == "stored" and lib.get(res.action_id).name == f"action-{res.action_id}"
    assert lib.memorize(c + 200, t, name="  wave ", force=True).decision == "stored"
    assert lib.list()[-1]["name"] == "  wave "  # a real name is kept as given
