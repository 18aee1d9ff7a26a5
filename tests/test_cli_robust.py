"""CLI robustness from a user audit: link failures are loud, options are checked as typed,
help states defaults, a mismatched --input is flagged, folder errors say what to do,
unknown options are reported on the right subcommand. Network: real UDP on 127.0.0.1."""

from __future__ import annotations

import json
import time

import pytest

from keyclone.cli.main import build_parser, main
from keyclone.link.receiver import PacketReceiver
from keyclone.link.sender import PacketSender
from keyclone.robot.mock import MockBackend
from keyclone.robot.server import RejectWarner, RobotConfig, RobotServer

KEY = b"k" * 32
OTHER_KEY = b"x" * 32
BASE = [2048, 2048, 2048, 2048, 2048, 2048]


@pytest.fixture()
def key(tmp_path):
    p = tmp_path / "k.key"
    assert main(["keygen", str(p)]) == 0
    return str(p)


def _err_lines(capsys):
    return capsys.readouterr().err.strip().splitlines()


# -- 1. stream: unresolvable host, every send failing ----------------------------------------
def test_unresolvable_host_is_an_input_error_naming_the_host(key, capsys):
    capsys.readouterr()
    assert main(["stream", "--demo", "I", "--to", "nosuchhost.invalid:9751", "--key", key]) == 2
    err = _err_lines(capsys)
    assert len(err) == 1 and "nosuchhost.invalid" in err[0] and "resolve" in err[0]


def test_port_0_is_not_a_destination(key, capsys):
    capsys.readouterr()
    assert main(["stream", "--demo", "I", "--to", "127.0.0.1:0", "--key", key]) == 2
    assert "port 0" in capsys.readouterr().err


def test_sender_reports_the_first_send_error_once():
    seen = []
    tx = PacketSender(KEY, ("255.255.255.255", 9), on_first_error=seen.append)  # no SO_BROADCAST: sendto fails
    assert tx.on_reply(PacketReceiver(KEY).answer(tx.hello()))  # the handshake, without the network
    for i in range(5):
        tx.send(BASE, action=1, frame_time_ms=i)
    assert tx.stats.send_errors == 5 and tx.stats.sent == 0
    assert len(seen) == 1 and isinstance(seen[0], OSError) and tx.first_error is seen[0]
    tx.close()


def test_stream_where_every_send_fails_says_so_in_one_line_and_exits_3(key, capsys):
    """Broadcast without SO_BROADCAST: the kernel refuses every sendto (no HELLO leaves the host)."""
    capsys.readouterr()
    rc = main(
        [
            "stream",
            "--demo",
            "I",
            "--pace",
            "fast",
            "--fast-rate-hz",
            "20000",
            "--to",
            "255.255.255.255:9751",
            "--key",
            key,
        ]
    )
    out, err = capsys.readouterr()
    assert rc == 3 and out == ""
    assert len(err.strip().splitlines()) == 1
    assert "255.255.255.255:9751 does not answer (cannot send: " in err and "same key" in err


def test_stream_help_documents_exit_3():
    helptext = _sub(build_parser(), "stream").format_help()
    assert "exit status" in helptext and "3 no robot answered" in " ".join(helptext.split())


# -- 2. robot: wrong key warns, rate-limited -----------------------------------------------
def test_auth_reject_warner_rate_limits():
    w = RejectWarner("tag", interval_s=5.0)
    assert w.check(0, 0.0) is None
    first = w.check(3, 1.0)
    assert first is not None and first.startswith("3 packets rejected") and "same key file" in first
    assert w.check(50, 2.0) is None  # within the interval
    assert w.check(50, 5.9) is None
    later = w.check(80, 6.5)
    assert later is not None and "77 more" in later and "80 in all" in later
    assert w.check(80, 20.0) is None  # nothing new: no warning
    assert w.warnings == 2
    with pytest.raises(ValueError):
        RejectWarner("tag", interval_s=0)


def test_robot_warns_once_on_stderr_when_packets_have_the_wrong_key(tmp_path, capsys):
    events = tmp_path / "ev.jsonl"
    srv = RobotServer(RobotConfig(listen=("127.0.0.1", 0), key=KEY, events_path=str(events)), backend=MockBackend(BASE))
    th = srv.serve_in_thread()
    try:
        bad = PacketSender(OTHER_KEY, srv.address)
        for burst in range(3):
            for _ in range(10):
                bad.send_raw(bad.hello())  # its handshake fails the tag: another key
            t_end = time.monotonic() + 10
            while srv.receiver.stats.rejected.get("tag", 0) < 10 * (burst + 1) and time.monotonic() < t_end:
                time.sleep(0.01)
        good = PacketSender(KEY, srv.address)
        good.send(BASE, action=1, frame_time_ms=0, start=True)
        t_end = time.monotonic() + 10
        while srv.receiver.stats.accepted < 1 and time.monotonic() < t_end:
            time.sleep(0.01)
        bad.close()
        good.close()
    finally:
        srv.stop()
        th.join(10)
    assert srv.summary["link"]["rejected"]["tag"] == 30 and srv.summary["link"]["accepted"] == 1
    warn = [x for x in capsys.readouterr().err.splitlines() if "rejected" in x]
    assert len(warn) == 1, warn  # 30 bad packets within a few seconds: one line
    assert "wrong key?" in warn[0] and "same key file" in warn[0]
    ev = [json.loads(x) for x in events.read_text().splitlines()]
    assert [e["reason"] for e in ev if e["event"] == "warning"] == ["tag"]


# -- 3. render --fps ----------------------------------------------------------------------
@pytest.mark.parametrize("fps", ["0", "nan", "1000", "-5", "inf"])
def test_render_fps_is_checked(tmp_path, capsys, fps):
    capsys.readouterr()
    assert main(["render", "--input", "demo:I", "--out", str(tmp_path / "x.mp4"), "--fps", fps]) == 2
    err = _err_lines(capsys)
    assert len(err) == 1 and "--fps must be within 1..120" in err[0]
    assert not (tmp_path / "x.mp4").exists()


def test_long_render_shows_progress(tmp_path, capsys, monkeypatch):
    pytest.importorskip("mujoco")
    from keyclone.robot import render

    monkeypatch.setattr(render.FrameRecorder, "PROGRESS_EVERY_S", 0.0)  # every step, not every 3 s
    frames = tmp_path / "frames"
    rc = main(
        ["render", "--input", "demo:III", "--speed", "8", "--frames", str(frames), "--size", "32x24", "--fps", "2"]
    )
    err = capsys.readouterr().err
    if rc == 1 and "headless rendering failed" in err:
        pytest.skip("no EGL/OSMesa here")
    assert rc == 0, err
    prog = [x for x in err.splitlines() if x.startswith("render: ")]
    assert len(prog) > 3
    n = [int(x.split()[1]) for x in prog]
    assert n == sorted(n) and n[-1] <= len(list(frames.glob("*.png")))


# -- 4. option errors as typed --------------------------------------------------------------
@pytest.mark.parametrize(
    "argv, expected, internal",
    [
        (
            ["replay", "--input", "demo:I", "--backend", "mock", "--track-lead-ms", "-1000"],
            "--track-lead-ms must be > 0 and <= 1000 ms, got -1000",
            "track_lead_s",
        ),
        (
            ["replay", "--input", "demo:I", "--backend", "mock", "--control-period-ms", "0"],
            "--control-period-ms must be within 1..1000 ms, got 0",
            "control_period_s",
        ),
        (
            ["replay", "--input", "demo:I", "--backend", "mock", "--speed", "50"],
            "--speed must be within 0.05..20",
            "speed_factor",
        ),
        (
            ["replay", "--input", "demo:I", "--backend", "mock", "--push-counts", "-1"],
            "--push-counts must be >= 0",
            "push_counts",
        ),
        (
            ["stream", "--demo", "I", "--to", "127.0.0.1:9", "--fast-rate-hz", "0"],
            "--fast-rate-hz must be > 0 Hz, got 0",
            "fast_rate_hz",
        ),
        (["stream", "--demo", "I", "--to", "127.0.0.1:9", "--rest-s", "-1"], "--rest-s must be >= 0 s", "rest_s"),
        (
            ["stream", "--demo", "I", "--to", "127.0.0.1:9", "--end-repeats", "-1"],
            "--end-repeats must be >= 0, got -1",
            "cb_speed",
        ),
        (
            ["robot", "--listen", "127.0.0.1:0", "--watchdog-ms", "0"],
            "--watchdog-ms must be within 20..5000 ms",
            "watchdog_ms",
        ),
        (
            ["robot", "--listen", "127.0.0.1:0", "--realtime-priority", "100"],
            "--realtime-priority must be within 0..99",
            "realtime_priority",
        ),
    ],
)
def test_option_errors_name_the_option_and_unit_as_typed(key, capsys, argv, expected, internal):
    capsys.readouterr()
    if argv[0] in ("stream", "robot"):
        argv = argv + ["--key", key]
    assert main(argv) == 2
    err = _err_lines(capsys)
    assert len(err) == 1 and expected in err[0] and internal not in err[0], err


# -- 5. help ------------------------------------------------------------------------------
def _sub(parser, *names):
    for name in names:
        action = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
        parser = action.choices[name]
    return parser


@pytest.mark.parametrize(
    "cmd, option, default",
    [
        (("stream",), "--fast-rate-hz", "1000"),
        (("stream",), "--rest-s", "1"),
        (("stream",), "--end-repeats", "4"),
        (("replay",), "--control-period-ms", "20"),
        (("replay",), "--speed", "1"),
        (("replay",), "--push-counts", "120"),
        (("replay",), "--track-lead-ms", "50"),
        (("render",), "--fps", "30"),
        (("render",), "--size", "640x480"),
        (("render",), "--camera", "oblique"),
        (("robot",), "--log-time", "relative"),
        (("robot",), "--on-stop", "hold"),
        (("bench", "replay"), "--speed", None),
    ],
)
def test_options_have_help_with_their_default(cmd, option, default):
    p = _sub(build_parser(), *cmd)
    action = next(a for a in p._actions if option in a.option_strings)
    assert action.help, f"{' '.join(cmd)} {option} has no help"
    if default is not None:
        assert f"default {default}" in p._get_formatter()._expand_help(action), option


def test_defaults_stated_in_help_are_the_configs():
    from keyclone.robot.replay import ReplayConfig

    cfg = ReplayConfig()
    assert cfg.push_counts == 120 and round(cfg.track_lead_s * 1000) == 50


# -- 6. replay: --input unrelated to the stored action --------------------------------------
def test_replay_warns_when_input_is_not_the_actions_recording(tmp_path, capsys):
    pytest.importorskip("sqlite3")
    db = str(tmp_path / "a.db")
    assert main(["library", "--db", db, "add", "demo:I"]) == 0
    capsys.readouterr()
    assert main(["replay", "1", "--db", db, "--input", "demo:I", "--backend", "mock"]) == 0
    assert "warning" not in capsys.readouterr().err
    assert main(["replay", "1", "--db", db, "--input", "demo:II", "--backend", "mock"]) == 0
    err = [x for x in capsys.readouterr().err.splitlines() if "warning" in x]
    assert len(err) == 1 and "deg RMS away from --input demo:II" in err[0]


def test_duration_mismatch_says_by_how_much():
    import numpy as np

    from keyclone.robot.session import mismatch_warning

    kp_t = np.linspace(0.0, 4.0, 9)
    kp_c = np.full((9, 6), 2048)
    ref_t = np.linspace(0.0, 10.0, 151)
    w = mismatch_warning("long.csv", np.full((151, 6), 2048), ref_t, "action 1 (x)", kp_c, kp_t)
    assert "lasts 10.00 s but action 1 (x) lasts 4.00 s (+6.00 s, 60% of the longer)" in w
    assert (
        mismatch_warning("same.csv", np.full((61, 6), 2048), np.linspace(0.0, 4.2, 61), "action 1 (x)", kp_c, kp_t)
        is None
    )


# -- 7. keygen and folders -------------------------------------------------------------------
def test_keygen_on_a_directory_says_so(tmp_path, capsys):
    assert main(["keygen", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "is a directory" in err and "file path" in err and "exists" not in err


@pytest.mark.parametrize(
    "argv",
    [
        ["keygen", "{d}/nope/k.key"],
        ["render", "--input", "demo:I", "--out", "{d}/nope/x.mp4"],
        ["replay", "--input", "demo:I", "--backend", "mock", "--log-commands", "{d}/nope/c.jsonl"],
        ["replay", "--input", "demo:I", "--backend", "mock", "--log-positions", "{d}/nope/p.jsonl"],
    ],
)
def test_missing_folder_says_create_it_first(tmp_path, capsys, argv):
    capsys.readouterr()
    assert main([a.format(d=tmp_path) for a in argv]) == 2
    err = _err_lines(capsys)
    assert len(err) == 1 and f"folder {tmp_path / 'nope'} does not exist: create it first" in err[0]
    assert not (tmp_path / "nope").exists()


# -- 8. unknown options on the right subcommand ----------------------------------------------
@pytest.mark.parametrize(
    "argv, prog",
    [
        (["library", "--db", "x.db", "list", "--bogus"], "keyclone library list"),
        (["library", "--bogus", "--db", "x.db", "list"], "keyclone library"),
        (["bench", "link", "--bogus"], "keyclone bench link"),
        (["replay", "--bogus"], "keyclone replay"),
    ],
)
def test_unknown_option_is_reported_by_its_subcommand(tmp_path, capsys, monkeypatch, argv, prog):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert f"usage: {prog} " in err and f"{prog}: error: unrecognized arguments: --bogus" in err
    assert not (tmp_path / "x.db").exists()


def test_a_live_source_whose_clock_repeats_or_steps_back_drops_those_frames(monkeypatch, capsys):
    """Streaming detectors need increasing times; a camera clock can repeat a stamp (or give NaN): the live path
    drops such frames, says so once on stderr, and passes every other frame through in order."""
    import threading

    import keyclone.source.live as live
    from keyclone.cli import link as L
    from keyclone.source import load
    from keyclone.source.live import LiveFrame

    sk = load("demo:I")
    times = [0.0, 0.1, 0.1, 0.05, float("nan"), 0.2, 0.3]

    class Fake:
        joint_names = sk.joint_names

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def frames(self):
            for k, t in enumerate(times):
                yield LiveFrame(t, sk.positions_m[k].copy(), sk.confidence[k].copy())

    monkeypatch.setattr(live, "open_live_source", lambda spec, **opts: Fake())
    out = list(L._live_action("camera:0", threading.Event()))
    assert [t for _, t in out] == [0.0, 0.1, 0.2, 0.3]
    assert all(c.shape == (6,) for c, _ in out)
    err = capsys.readouterr().err
    assert err.count("such frames are dropped") == 1
    times[:] = [float("nan"), 0.1, 0.2]  # the very first frame without a time: nothing before it to name
    assert [t for _, t in L._live_action("camera:0", threading.Event())] == [0.1, 0.2]
    assert "nan s is not a finite time; such frames are dropped" in capsys.readouterr().err
