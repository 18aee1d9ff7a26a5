"""keyclone replay / render / servos scan from the command line (in-process)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from keyclone.cli.main import main

pytest.importorskip("mujoco")


def _json_out(capsys):
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("backend", ["sim", "mock"])
def test_replay_input_both_ways(capsys, backend):
    assert main(["replay", "--input", "demo:I", "--backend", backend, "--json"]) == 0
    on = _json_out(capsys)
    assert main(["replay", "--input", "demo:I", "--backend", backend, "--json", "--no-continuous"]) == 0
    off = _json_out(capsys)
    for d in (on, off):
        assert {"standstills", "tracking_rms_deg", "duration_s", "commands"} <= set(d)
        assert d["tracking_reference"] == "original trajectory"
    assert on["continuous"] and not off["continuous"]
    assert on["standstills"] == 0
    if backend == "sim":
        assert off["standstills"] > 0
        assert on["tracking_rms_deg"] < off["tracking_rms_deg"]
        assert on["tracking_rms_deg"] <= 3.0  # the issue: at most 3 deg on the simulated robot


def test_replay_library_action_with_logs(tmp_path, capsys):
    from keyclone.library import Library
    from keyclone.robot.session import load_recording

    counts, t = load_recording("demo:II")
    db = tmp_path / "lib.db"
    lib = Library.open(db)
    res = lib.memorize(counts, t, name="two")
    lib.close()
    assert res.action_id is not None
    pos, cmds = tmp_path / "pos.jsonl", tmp_path / "cmd.jsonl"
    rc = main(
        [
            "replay",
            str(res.action_id),
            "--db",
            str(db),
            "--backend",
            "sim",
            "--json",
            "--speed",
            "2",
            "--log-positions",
            str(pos),
            "--log-commands",
            str(cmds),
        ]
    )
    assert rc == 0
    d = _json_out(capsys)
    assert d["tracking_reference"].startswith("key poses")
    assert d["speed_factor"] == 2.0
    assert (
        main(
            [
                "replay",
                str(res.action_id),
                "--db",
                str(db),
                "--backend",
                "sim",
                "--json",
                "--speed",
                "2",
                "--no-continuous",
            ]
        )
        == 0
    )
    off = _json_out(capsys)
    assert d["standstills"] < off["standstills"]
    assert d["tracking_rms_deg"] < off["tracking_rms_deg"]
    lines = [json.loads(x) for x in pos.read_text().splitlines()]
    assert lines[0]["t"] == 0 and all(len(x["counts"]) == 6 for x in lines)
    assert lines[-1]["t"] == pytest.approx(d["duration_s"], abs=0.03)
    c = [json.loads(x) for x in cmds.read_text().splitlines()]
    assert c and all(x["source"] in ("replay", "hold") for x in c)
    # the stored action compared with the recording it came from
    rc = main(["replay", str(res.action_id), "--db", str(db), "--input", "demo:II", "--backend", "mock", "--json"])
    assert rc == 0 and _json_out(capsys)["tracking_reference"] == "original trajectory"


@pytest.mark.parametrize(
    "argv",
    [
        ["replay", "--backend", "sim"],
        ["replay", "3", "--backend", "sim"],
        ["replay", "--input", "/no/such/file.txt", "--backend", "mock"],
        ["replay", "--input", "demo:I", "--backend", "mock", "--video", "x.mp4"],
        ["replay", "--input", "demo:I", "--backend", "sim", "--video", "x.avi"],
        ["replay", "--input", "demo:I", "--backend", "mock", "--speed", "0"],
        ["render", "--input", "demo:I"],
        ["servos", "scan", "--port", "/dev/x", "--ids", "1-999"],
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("keyclone: error:")


def test_missing_action_and_bad_db(tmp_path, capsys):
    from keyclone.library import Library

    db = tmp_path / "lib.db"
    Library.open(db).close()
    assert main(["replay", "7", "--db", str(db), "--backend", "mock"]) == 2
    bad = tmp_path / "bad.db"
    bad.write_bytes(b"not sqlite at all")
    assert main(["replay", "1", "--db", str(bad), "--backend", "mock"]) == 2


def test_render_mp4_and_frames(tmp_path, capsys):
    import imageio.v2 as imageio

    out, frames = tmp_path / "r.mp4", tmp_path / "frames"
    rc = main(
        [
            "render",
            "--input",
            "demo:III",
            "--speed",
            "4",
            "--out",
            str(out),
            "--frames",
            str(frames),
            "--fps",
            "5",
            "--size",
            "160x120",
        ]
    )
    assert rc == 0
    assert out.stat().st_size > 1000
    pngs = sorted(frames.glob("*.png"))
    assert len(pngs) >= 5
    img = imageio.imread(pngs[len(pngs) // 2])
    assert img.shape == (120, 160, 3) and img.std() > 5  # not blank
    reader = imageio.get_reader(str(out))
    assert reader.count_frames() == len(pngs)
    reader.close()


def test_servos_scan_cli(capsys):
    pytest.importorskip("dynamixel_sdk")
    from fake_servo_bus import FakeServo, FakeServoBus

    with FakeServoBus(1, [FakeServo(1), FakeServo(5, model_number=12)]) as bus:
        assert main(["servos", "scan", "--port", bus.port, "--ids", "0-6", "--json", "--latency-ms", "100"]) == 0
        found = _json_out(capsys)
        assert [r["servo_id"] for r in found] == [1, 5]
        assert main(["servos", "scan", "--port", bus.port, "--ids", "1,5", "--latency-ms", "100"]) == 0
        text = capsys.readouterr().out
        assert "2 of 2 IDs answered" in text and "AX-12A" in text and "MX-28" in text


def test_servos_scan_bad_port_exits_1(capsys, tmp_path):
    assert main(["servos", "scan", "--port", str(tmp_path / "ttyNOPE"), "--ids", "1"]) == 1
    assert "cannot open servo port" in capsys.readouterr().err


def test_replay_on_dynamixel_through_fake_bus(capsys, tmp_path):
    pytest.importorskip("dynamixel_sdk")
    from fake_servo_bus import FakeServo, FakeServoBus

    servos = [FakeServo(i) for i in range(1, 7)]
    cfg = tmp_path / "servos.toml"
    with FakeServoBus(1, servos) as bus:
        cfg.write_text(f'port = "{bus.port}"\nprotocol = 1\nlatency_timer_ms = 100\nretries = 3\n')
        rc = main(
            [
                "replay",
                "--input",
                "demo:I",
                "--backend",
                "dynamixel",
                "--config",
                str(cfg),
                "--speed",
                "20",
                "--json",
                "--torque-off",
            ]
        )
        assert rc == 0
        d = _json_out(capsys)
        assert d["backend"] == "dynamixel" and d["commands"] > 10
        assert all(s.torque(1) == 0 for s in servos)
        goals = [s.goal(1) for s in servos]
        assert np.all(np.asarray(goals) > 0)


def test_bench_replay_without_recordings_exits_2(tmp_path, capsys):
    assert main(["bench", "replay", "--msr-dir", str(tmp_path / "none")]) == 2
    assert "MSR Action3D folder not found" in capsys.readouterr().err


def test_stream_counts_are_the_default_jitter_filter_rounded():
    """--pipeline stream replays what `keyclone stream` sends: the default One Euro filter, rounded."""
    from keyclone.kinematics.filters import filter_counts, jitter_rms
    from keyclone.kinematics.joints import MAX_COUNTS, MIN_COUNTS
    from keyclone.link.stream import stream_counts
    from keyclone.robot.session import load_recording

    raw, t = load_recording("demo:I")
    got = stream_counts(raw, t)
    ref = np.clip(np.rint(filter_counts(raw, t, "one-euro")), MIN_COUNTS, MAX_COUNTS).astype(np.int64)
    assert got.shape == raw.shape and got.dtype == np.int64
    np.testing.assert_array_equal(got, ref)
    assert jitter_rms(got) < jitter_rms(raw)


def test_decomposition_medians():
    from keyclone.bench.replay import decomposition

    rows = [
        {
            "tracking_rms_deg": tr,
            "tracking_rms_vs_raw_deg": tr + 1,
            "jitter_rms_deg": 1.0,
            "jitter_rms_lag_removed_deg": 0.5,
            "filter_lag_ms": 30.0,
            "keypose_rms_deg": 2.0,
            "speed_limited_rms_deg": 0.5,
            "ideal_rms_deg": 2.5,
        }
        for tr in (2.5, 3.0, 6.5)
    ]
    d = decomposition(rows)
    assert d["tracking"] == 3.0 and d["tracking_vs_raw"] == 4.0 and d["n_le3_vs_raw"] == 0
    assert d["servo_diff"] == 0.5
    assert abs(d["servo_quad"] - np.sqrt(3.0**2 - 2.5**2)) < 1e-9
    assert d["ideal"] == 2.5 and d["keyposes"] == 2.0 and d["jitter"] == 1.0


def test_replay_track_mode_from_the_cli(capsys):
    assert (
        main(
            [
                "replay",
                "--input",
                "demo:I",
                "--backend",
                "sim",
                "--advance",
                "track",
                "--track-lead-ms",
                "65",
                "--json",
            ]
        )
        == 0
    )
    d = _json_out(capsys)
    assert d["advance"] == "track" and d["standstills"] == 0 and d["tracking_rms_deg"] <= 3.0
    assert main(["replay", "--input", "demo:I", "--backend", "mock", "--advance", "track", "--track-lead-ms", "0"]) == 2
    assert "--track-lead-ms" in capsys.readouterr().err
