"""What the robot memorizes: the bench's stand-in for the stream, the robot's duplicate threshold, its libraries."""

import numpy as np
import pytest

from keyclone.cli.replay import stream_counts
from keyclone.kinematics import solve
from keyclone.library import ROBOT_MATCH, Library, LibraryConfig, MatchConfig
from keyclone.library import evaluate as ev
from keyclone.robot.server import _open_library
from keyclone.source import demo_action


def _demo_item(name, seed=0):
    sk = demo_action(name, seed=seed)
    tr = solve(sk)
    return ev.Item(action=name, subject=1, execution=seed + 1, path=f"demo:{name}:{seed}",
                   counts=tr.counts.astype(np.int64), times_s=np.asarray(sk.times_s, dtype=np.float64))


def test_stream_items_are_the_counts_keyclone_stream_sends():
    items = [_demo_item(n) for n in ("I", "II", "III", "IV")]
    cache = {}
    got = ev.stream_items(items, cache)
    for it, s in zip(items, got):
        want = stream_counts(it.counts, it.times_s)
        assert np.array_equal(s.counts, want)
        assert not np.array_equal(s.counts, it.counts)  # the filter did change them
        assert s.path == it.path and np.array_equal(s.times_s, it.times_s)
    assert ev.stream_items(items, cache)[0].counts is got[0].counts  # cached by path


def test_the_robot_method_runs_on_the_streamed_counts_in_its_own_cache():
    items = [_demo_item(n, seed) for n in ("I", "II") for seed in (0, 1)]
    cache = {}
    ev.dedupe_figures(items, ev.KEYCLONE, cache, log=lambda *a: None, train=())
    r = ev.dedupe_figures(items, ev.ROBOT, cache, log=lambda *a: None, train=())
    assert r["at_shipped_threshold"]["threshold"] == ROBOT_MATCH.verify_threshold == 0.70
    sub = cache[("counts", "stream")]
    kp_raw = ev.storage_keyposes(items[0], ev.KEYCLONE, cache)[0]
    kp_stream = sub[(items[0].path, "tracks")][0]
    assert not np.array_equal(kp_raw, kp_stream)  # same path, other counts: never mixed up


def test_method_counts_is_checked():
    with pytest.raises(ValueError, match="counts"):
        ev.dedupe_figures([_demo_item("I")], ev.Method("m", MatchConfig(), counts="filtered"), {}, log=lambda *a: None)


def test_a_library_the_robot_creates_gets_the_robot_threshold_and_an_existing_one_keeps_its_own(tmp_path):
    assert LibraryConfig.robot().match == ROBOT_MATCH
    assert LibraryConfig.from_json(LibraryConfig.robot().to_json()) == LibraryConfig.robot()
    assert ROBOT_MATCH.verify_threshold > MatchConfig().verify_threshold  # stricter: the stream's counts
    lib, why = _open_library(str(tmp_path / "new.sqlite"))
    assert why is None and lib.config.match == ROBOT_MATCH
    lib.close()
    Library.open(tmp_path / "pc.sqlite").close()  # made by `library add`: the default decision
    lib, why = _open_library(str(tmp_path / "pc.sqlite"))
    assert why is None and lib.config.match == MatchConfig()
    lib.close()
    lib = Library.open(tmp_path / "new.sqlite")  # reopened: the stored decision, not the caller's default
    assert lib.config.match == ROBOT_MATCH
    lib.close()


@pytest.mark.skipif(not ev.DEFAULT_DATA.is_dir(), reason=f"MSR Action3D not found at {ev.DEFAULT_DATA}")
def test_on_the_streamed_counts_the_robot_threshold_skips_fewer_actions_wrongly():
    items = ev.stream_items(ev.load_msr(log=lambda *a: None), {})
    cache = {}
    runs = lambda th: [ev.simulate(ev.subject_order(items, s), ev.ROBOT, th, cache) for s in (1, 2, 3, 4, 5)]  # noqa: E731
    default, robot = ev.score(runs(MatchConfig().verify_threshold)), ev.score(runs(ROBOT_MATCH.verify_threshold))
    assert robot["fp"] < default["fp"] and robot["precision"] > default["precision"]


def test_robot_help_states_both_thresholds(capsys):
    from keyclone.cli.main import main

    with pytest.raises(SystemExit):
        main(["robot", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"threshold {ROBOT_MATCH.verify_threshold:.2f}" in text
    assert f"libraries: {MatchConfig().verify_threshold:.2f}" in text
