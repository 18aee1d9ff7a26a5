"""The robot outlives what is around it: a log that cannot be written, a dead memorization process,
an unusable --db, a watchdog out of range; a replay outlives its logs."""

from __future__ import annotations

import json
import os
import resource
import signal
import time

import numpy as np
import pytest

from keyclone.cli.main import main
from keyclone.errors import InputError
from keyclone.library import Library
from keyclone.link.sender import PacketSender
from keyclone.link.stream import ActionPipeline, FallbackDetector, StreamConfig, stream_actions
from keyclone.robot import server
from keyclone.robot.emulation import EmulationConfig
from keyclone.robot.mock import MockBackend
from keyclone.robot.server import RobotConfig, RobotServer
from keyclone.robot.session import ReplaySource, SessionConfig, run_session

KEY = os.urandom(32)
BASE = np.array([2048, 1800, 2300, 1800, 2300, 2048])


def wait_for(cond, timeout_s=20.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end and not cond():
        time.sleep(0.01)
    return cond()


def start(tmp_path, **kw):
    cfg = {"listen": ("127.0.0.1", 0), "key": KEY, "events_path": str(tmp_path / "events.jsonl"), **kw}
    warnings: list[str] = []
    mock = MockBackend(BASE)
    srv = RobotServer(RobotConfig(**cfg), backend=mock, warn=warnings.append)
    th = srv.serve_in_thread()
    return srv, th, mock, warnings


def send(srv, *motions):
    """Each call is a new session: sent once the last one may be taken over (EmulationConfig.session_takeover_s)."""
    assert wait_for(lambda: srv.emulator.last_rx_s is None or time.monotonic() - srv.emulator.last_rx_s > 1.05)
    tx = PacketSender(KEY, srv.address)
    cfg = StreamConfig(pace="fast", fast_rate_hz=500, rest_s=0)
    with tx:
        stream_actions(list(motions), tx, lambda: ActionPipeline(FallbackDetector(), cfg), cfg)


def motion(n=40, amp=300.0, f=0.5, pattern=(1, 0.5, 1, -1, 0.7, -0.6)):
    t = np.arange(n) / 15.0
    c = BASE + amp * np.sin(2 * np.pi * f * t)[:, None] * np.array(pattern)
    return np.rint(c).astype(np.int64), t


def events(tmp_path):
    return [json.loads(x) for x in (tmp_path / "events.jsonl").read_text().splitlines()]


# -- 2. a log that cannot be written ------------------------------------------------------
def test_robot_emulates_with_its_logs_on_a_full_disk(tmp_path):
    srv, th, mock, warnings = start(tmp_path, log_commands="/dev/full", events_path="/dev/full")
    send(srv, motion())
    assert wait_for(lambda: srv.emulator.stats.applied >= 40)
    srv.stop()
    th.join(10)
    assert not th.is_alive() and mock.n_commands >= 40 and mock.violations == 0
    logs = srv.summary["logs"]
    assert logs["commands"]["lost"] == mock.n_commands and logs["commands"]["lines"] == 0
    assert logs["events"]["lost"] >= 2 and logs["events"]["lines"] == 0
    assert sorted(w.split(":")[0] for w in warnings) == ["--events /dev/full", "--log-commands /dev/full"]


def test_a_log_past_a_size_limit_keeps_whole_lines_and_resumes_when_it_can(tmp_path):
    from keyclone.robot.safety import LineLog

    said: list[str] = []
    path = tmp_path / "c.jsonl"
    log = LineLog(path, "--log-commands c.jsonl", said.append)
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (1000, hard))  # what a full disk does to this file
    try:
        for i in range(50):
            log.write_line(json.dumps({"i": i, "pad": "x" * 40}))
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
    for i in range(50, 55):
        log.write_line(json.dumps({"i": i, "pad": "x" * 40}))
    log.close()
    rows = [json.loads(x) for x in path.read_text().splitlines()]  # every line whole
    kept = [r["i"] for r in rows]
    assert kept[-5:] == [50, 51, 52, 53, 54] and kept[:-5] == list(range(len(kept) - 5))
    assert log.lost == 55 - len(kept) > 0 and log.lines == len(kept) and log.bytes == path.stat().st_size
    assert len(said) == 2 and "cannot write" in said[0] and "writing again" in said[1]


# -- 3. the memorization process dies ------------------------------------------------------
def _decisions(tmp_path):
    return [e for e in events(tmp_path) if e["event"] == "action"]


def test_a_killed_memorization_process_is_said_restarted_and_loses_nothing(tmp_path):
    db = str(tmp_path / "lib.db")
    srv, th, mock, warnings = start(tmp_path, db_path=db)
    pid = events(tmp_path)[0]["memorize_pid"]
    send(srv, motion(f=0.5))
    assert wait_for(lambda: srv.memorizer.done == 1)
    os.kill(pid, signal.SIGKILL)
    assert wait_for(lambda: srv.memorizer.restarts == 1, 5)
    assert any("died (killed by SIGKILL)" in w and "started it again" in w for w in warnings)
    new_pid = srv.memorizer.pid
    assert new_pid != pid
    os.kill(new_pid, signal.SIGSTOP)  # it takes the next actions but answers none
    try:
        send(srv, motion(60, 400, 1.2, (-1, 0, 0, 1, 0, 0)), motion(f=0.5))  # a new action and a repeat of the first
        assert wait_for(lambda: srv.memorizer.submitted == 3)
    finally:
        os.kill(new_pid, signal.SIGKILL)  # the next process gets both
    assert wait_for(lambda: srv.memorizer.done == 3, 30)
    srv.stop()
    th.join(30)
    acts = _decisions(tmp_path)
    assert [a["decision"] for a in acts] == ["stored", "stored", "duplicate"]
    restarted = [e for e in events(tmp_path) if e["event"] == "memorization"]
    assert [e["state"] for e in restarted] == ["restarted", "restarted"] and restarted[0]["pid"] == new_pid
    assert srv.summary["memorized"] == 3 and srv.summary["memorize_restarts"] == 2
    with Library.open(db, create=False, read_only=True) as lib:
        ids = {r["id"] for r in lib.list()}
    assert {acts[0]["action_id"], acts[1]["action_id"], acts[2]["matched_id"]} <= ids and len(ids) == 2


def test_memorization_stops_loudly_after_its_restarts(tmp_path, monkeypatch):
    monkeypatch.setattr(server, "MAX_RESTARTS", 0)
    srv, th, mock, warnings = start(tmp_path, db_path=str(tmp_path / "lib.db"))
    os.kill(srv.memorizer.pid, signal.SIGKILL)
    assert wait_for(lambda: srv.memorizer.stopped is not None, 5)
    send(srv, motion())
    assert wait_for(lambda: srv.memorizer.done == 1)
    srv.stop()
    th.join(10)
    assert any(w.startswith("memorization stopped") for w in warnings)
    (act,) = _decisions(tmp_path)
    assert act["decision"] == "not_memorized" and act["reason"].startswith("memorization stopped")
    assert srv.summary["memorized"] == 0 and mock.n_commands >= 40  # emulation went on


# -- 6. an unusable --db -------------------------------------------------------------------
def _bad_dbs(tmp_path):
    (tmp_path / "actions.csv").write_text("t,x\n0,1\n")
    (tmp_path / "corrupt.db").write_bytes(b"SQLite format 3\x00" + os.urandom(8000))
    good = tmp_path / "good.db"
    Library.open(good).close()
    return {
        "csv": (str(tmp_path / "actions.csv"), None),
        "corrupt": (str(tmp_path / "corrupt.db"), None),
        "missing folder": (str(tmp_path / "nowhere" / "lib.db"), None),
        "a folder": (str(tmp_path), None),
        "read-only": (str(good), lambda p: Library.open(p, read_only=True)),  # as a read-only folder leaves it
    }


@pytest.mark.parametrize("case", ["csv", "corrupt", "missing folder", "a folder", "read-only"])
def test_an_unusable_db_stops_the_robot_before_ready(tmp_path, case):
    db, opener = _bad_dbs(tmp_path)[case]
    cfg = RobotConfig(listen=("127.0.0.1", 0), key=KEY, db_path=db, events_path=str(tmp_path / "ev.jsonl"))
    srv = RobotServer(cfg, backend=MockBackend(BASE), library_opener=opener)
    with pytest.raises(InputError, match="--db"):
        srv.start()
    assert not srv.ready.is_set() and not (tmp_path / "ev.jsonl").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_a_library_in_a_read_only_folder_stops_the_robot(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    Library.open(folder / "lib.db").close()
    folder.chmod(0o555)
    try:
        with pytest.raises(InputError, match="--db"):
            server.check_library(str(folder / "lib.db"))
    finally:
        folder.chmod(0o755)


def test_the_cli_refuses_an_unusable_db_in_one_line(tmp_path, capsys):
    key = tmp_path / "k.key"
    assert main(["keygen", str(key)]) == 0
    (tmp_path / "a.csv").write_text("t,x\n0,1\n")
    capsys.readouterr()
    argv = ["robot", "--key", str(key), "--listen", "127.0.0.1:0", "--db", str(tmp_path / "a.csv")]
    assert main(argv + ["--exit-after-idle", "0.1"]) == 2
    out = capsys.readouterr()
    assert '"ready"' not in out.out and len(out.err.strip().splitlines()) == 1 and "not a keyclone library" in out.err


# -- 7. replay with its logs on a full disk -------------------------------------------------
def test_a_replay_finishes_and_holds_with_its_logs_on_a_full_disk():
    kp = np.array([BASE, BASE + 150, BASE - 100])
    src = ReplaySource(kp, np.array([0.0, 0.5, 1.0]), label="three poses")
    backend = MockBackend(BASE)
    said: list[str] = []
    cfg = SessionConfig(src, backend=backend, log_commands="/dev/full", log_positions="/dev/full")
    res = run_session(cfg, warn=said.append)
    assert res.report.commands > 10 and backend.n_commands > res.report.commands  # and the final hold
    assert backend.commands[-1].counts.tolist() == backend.commands[-2].counts.tolist()
    assert np.abs(backend.commands[-1].counts - (BASE - 100)).max() <= 30  # it got to the last pose and holds
    assert backend.disconnects == [False] and backend.violations == 0
    assert sorted(w.split(":")[0] for w in said) == ["--log-commands /dev/full", "--log-positions /dev/full"]


# -- 9. the watchdog's range ----------------------------------------------------------------
@pytest.mark.parametrize("ms", [1e12, 10_000, 5, float("inf")])
def test_the_watchdog_is_bounded(ms, tmp_path, capsys):
    with pytest.raises(ValueError, match="within 20..5000"):
        EmulationConfig(watchdog_ms=ms)
    key = tmp_path / "k.key"
    assert main(["keygen", str(key)]) == 0
    capsys.readouterr()
    assert main(["robot", "--key", str(key), "--listen", "127.0.0.1:0", "--watchdog-ms", str(ms)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--watchdog-ms must be within 20..5000 ms" in err[0]
    EmulationConfig(watchdog_ms=20)
    EmulationConfig(watchdog_ms=5000)


def test_a_log_that_cannot_be_opened_is_one_line(tmp_path):
    src = ReplaySource(np.array([BASE, BASE + 50]), np.array([0.0, 0.5]))
    with pytest.raises(InputError, match=r"--log-positions .*: cannot write it \(Is a directory\)"):
        run_session(SessionConfig(src, backend=MockBackend(BASE), log_positions=str(tmp_path)))
