"""Replay on the simulated robot, both ways (continuous bit on / off)."""

from __future__ import annotations

import pytest

pytest.importorskip("mujoco")

from keyclone.robot.replay import ReplayConfig, plan_replay, run_replay  # noqa: E402
from keyclone.robot.safety import SafetyLayer  # noqa: E402
from keyclone.robot.sim import SimBackend  # noqa: E402
from test_replay import _wave, every_5th  # noqa: E402


def _run(cb):
    t, counts = _wave(6.0)
    idx = every_5th(len(t))
    b = SimBackend()
    b.connect()
    plan = plan_replay(counts[idx], t[idx], continuous=cb)
    rep = run_replay(b, SafetyLayer(b), plan, ReplayConfig(continuous=cb), reference_counts=counts, reference_t_s=t)
    b.disconnect()
    return rep


def test_sim_replay_with_and_without_continuous_bit():
    on, off = _run(True), _run(False)
    assert on.standstills == 0
    assert off.standstills > 0
    assert on.tracking_rms_deg <= 3.0
    assert on.tracking_rms_deg < off.tracking_rms_deg
    assert on.backend == "sim"
    assert abs(on.duration_s - on.scheduled_s) < 0.5


@pytest.mark.shared_data
def test_bench_on_msr_recordings(msr_dir, tmp_path, capsys):
    """Real MSR actions through IK, the library and the simulated robot, both ways."""
    import json

    from keyclone.cli.main import main

    out = tmp_path / "rows.json"
    rc = main(
        [
            "bench",
            "replay",
            "--msr-dir",
            str(msr_dir),
            "--actions",
            "a01,a05,a09",
            "--subjects",
            "s02,s04",
            "--json",
            str(out),
            "--markdown",
            str(tmp_path / "t.md"),
        ]
    )
    assert rc == 0
    rows = json.loads(out.read_text())
    on = [r for r in rows if r["continuous"]]
    off = [r for r in rows if not r["continuous"]]
    assert len(on) >= 3 and len(on) == len(off)
    assert sum(r["standstills"] for r in on) == 0
    assert sum(r["standstills"] for r in off) > 0
    assert all(a["tracking_rms_deg"] < b["tracking_rms_deg"] for a, b in zip(on, off))
    assert "| recording |" in (tmp_path / "t.md").read_text()
    # default pipeline: stream (filtered counts); the raw IK figure is reported beside it
    assert all(r["pipeline"] == "stream" for r in rows)
    assert all(r["jitter_rms_deg"] > 0 and r["tracking_rms_vs_raw_deg"] > 0 for r in rows)
    out_raw = tmp_path / "raw.json"
    assert (
        main(
            [
                "bench",
                "replay",
                "--msr-dir",
                str(msr_dir),
                "--actions",
                "a05",
                "--subjects",
                "s02",
                "--pipeline",
                "raw",
                "--json",
                str(out_raw),
            ]
        )
        == 0
    )
    raw_rows = json.loads(out_raw.read_text())
    assert raw_rows and all(r["pipeline"] == "raw" for r in raw_rows)
    # raw: the reference is the raw IK output, so both figures are the same measurement
    assert all(abs(r["tracking_rms_vs_raw_deg"] - r["tracking_rms_deg"]) < 1e-3 for r in raw_rows)
    assert "decomposition" in capsys.readouterr().out


# Key poses (counts, seconds) the library stored for two real MSR recordings (raw IK): a02 "horizontal
# arm wave" s05 e03 and a08 "draw tick" s04 e02. With foresight the goal reaches a turn early, or the arm
# starts slowly from rest, and without the keep-moving guard the arm stood still one period there.
_FORESIGHT_CASES = {
    "a02_s05_e03": (
        [0.0, 0.2667, 0.4, 0.6, 0.7333, 0.8, 1.0, 1.0667, 1.2, 1.3333, 1.4, 1.8667],
        [
            [2300, 1978, 2070, 1748, 2116, 2048],
            [2300, 1978, 2070, 1748, 2116, 2048],
            [2300, 1978, 2070, 1633, 2116, 1904],
            [2300, 1978, 2070, 1460, 2006, 1656],
            [2300, 1978, 2070, 1346, 1932, 1656],
            [2300, 1978, 2070, 1288, 2001, 1656],
            [2300, 1978, 2070, 1288, 2208, 1656],
            [2300, 1978, 2070, 1288, 2190, 1656],
            [2300, 1978, 2070, 1288, 2153, 1863],
            [2300, 1978, 2070, 1625, 2116, 2048],
            [2300, 1978, 2070, 1794, 2116, 2048],
            [2300, 1978, 2070, 1702, 2116, 2048],
        ],
    ),
    "a08_s04_e02": (
        [
            0.0,
            0.4,
            0.5333,
            0.6,
            0.6667,
            0.7333,
            0.8667,
            1.0,
            1.2,
            1.3333,
            1.4667,
            1.5333,
            1.6,
            1.6667,
            1.7333,
            1.8667,
            2.0667,
            2.2,
            2.4,
        ],
        [
            [2392, 2024, 2070, 1794, 2024, 2048],
            [2401, 2014, 2070, 1794, 2085, 2036],
            [2404, 2011, 2070, 1564, 2106, 2024],
            [2405, 2009, 2070, 1449, 2116, 1794],
            [2407, 2008, 2070, 1334, 2024, 1564],
            [2408, 2006, 2070, 1365, 1932, 1334],
            [2411, 2003, 2070, 1426, 1748, 1058],
            [2414, 1999, 2070, 1360, 1820, 1058],
            [2419, 1994, 2070, 1262, 1927, 1656],
            [2422, 1991, 2070, 1196, 1998, 1610],
            [2425, 1988, 2070, 1441, 2070, 1150],
            [2426, 1986, 2070, 1564, 2231, 920],
            [2428, 1985, 2070, 1582, 2392, 851],
            [2429, 1983, 2070, 1599, 2392, 782],
            [2431, 1981, 2070, 1617, 2392, 828],
            [2434, 1978, 2070, 1652, 2318, 920],
            [2438, 1995, 2070, 1706, 2208, 1610],
            [2420, 2007, 2070, 1741, 2134, 2048],
            [2392, 2024, 2070, 1794, 2024, 2048],
        ],
    ),
}


@pytest.mark.parametrize("name", sorted(_FORESIGHT_CASES))
def test_default_replay_keeps_moving_where_foresight_arrives_early(name):
    import numpy as np

    kt, kp = (np.asarray(x) for x in _FORESIGHT_CASES[name])
    cfg = ReplayConfig()
    b = SimBackend()
    b.connect()
    rep = run_replay(b, SafetyLayer(b), cfg.plan(kp, kt), cfg)
    b.disconnect()
    assert rep.advance == "track"
    assert rep.standstills == 0  # 1 each without the guard (measured when it was added)
    assert rep.tracking_rms_deg < 1.5


@pytest.mark.shared_data
def test_bench_replay_json_alone_goes_to_stdout_and_the_progress_to_stderr(msr_dir, tmp_path, capsys):
    import json

    from keyclone.cli.main import main

    assert (
        main(
            [
                "bench",
                "replay",
                "--msr-dir",
                str(msr_dir),
                "--actions",
                "a07",
                "--subjects",
                "s04",
                "--executions",
                "e01",
                "--json",
            ]
        )
        == 0
    )
    cap = capsys.readouterr()
    rows = json.loads(cap.out)  # nothing else on stdout
    assert len(rows) == 2 and {r["continuous"] for r in rows} == {True, False}
    assert "a07_s04_e01" in cap.err and "held-out subjects" in cap.err
    assert main(["bench", "replay", "--msr-dir", str(msr_dir), "--json", str(tmp_path / "no" / "r.json")]) == 2
    assert "does not exist" in capsys.readouterr().err
