"""``keyclone demo`` end to end: two processes over UDP, the library's decisions, the replay, the report.

One demo run (fast pace, a short low-rate video) is shared by the tests of this module.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from keyclone.cli.main import main
from keyclone.orchestrate.demo import ActionData, DemoConfig, paper_outcome, run_demo, summarize_actions


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("demo-out")
    summary = run_demo(DemoConfig(out_dir=out, pace="fast", video_fps=4.0))
    return out, summary


def _by_name(summary: dict) -> dict:
    return {a["name"]: a for a in summary["actions"]}


def test_summary_json_fields(demo):
    out, summary = demo
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["actions"] == summary["actions"]
    assert [a["name"] for a in on_disk["actions"]] == ["I", "II", "III", "IV"]
    for a in on_disk["actions"]:
        assert a["decision"] in ("stored", "duplicate")
        assert set(a) >= {"name", "decision", "matched", "similarity", "keyposes", "bytes"}
        assert 0.0 <= a["similarity"] <= 1.0
        assert 2 <= a["keyposes"] <= a["frames"]
        if a["decision"] == "stored":
            assert a["matched"] is None and 0 < a["bytes"] < a["raw_bytes"]
        else:
            assert a["matched"] in ("I", "II", "III", "IV") and a["bytes"] == 0
    for key in ("continuous", "no_continuous"):
        r = on_disk["replay"][key]
        assert isinstance(r["standstills"], int) and r["standstills"] >= 0
        assert 0.0 <= r["tracking_rms_deg"] < 30.0
    assert on_disk["replay"]["action"] == "I"


def test_two_processes_over_authenticated_udp(demo):
    out, summary = demo
    link = summary["link"]
    assert link["mode"].startswith("two processes")
    assert link["robot_exit"] == 0
    stats = link["robot_stats"]
    # every frame the PC side sent reached the robot, was authentic and moved the (simulated) motors
    assert link["stream"]["packets"] == stats["link.accepted"] > 0
    assert stats["emulation.applied"] > 0 and stats["memorized"] == 4
    commands = (out / "robot-commands.jsonl").read_text().splitlines()
    assert len(commands) == link["commands_logged"] >= stats["emulation.applied"]
    first = json.loads(commands[0])
    assert len(first["counts"]) == 6 and first["source"] in ("emulate", "hold", "init")


def test_memorizes_new_actions_and_recognises_the_repeat(demo):
    _, summary = demo
    a = _by_name(summary)
    assert a["I"]["decision"] == "stored"
    assert a["II"]["decision"] == "stored"  # unlike I
    assert a["III"]["decision"] == "duplicate" and a["III"]["matched"] == "I"
    assert a["III"]["similarity"] > a["II"]["similarity"]


def test_action_iv_is_stored_as_the_paper_says(demo):
    """IV shares I's later part but starts its own way: a new action (the paper's Table 7 text)."""
    _, summary = demo
    a = _by_name(summary)
    assert a["IV"]["decision"] == "stored" and a["IV"]["matched"] is None
    assert summary["outcome_as_paper"] is True and summary["outcome_notes"] == []


def test_outcome_is_reported_honestly(demo):
    _, summary = demo
    as_paper, notes = paper_outcome(summary["actions"])
    assert summary["outcome_as_paper"] is as_paper
    assert summary["outcome_notes"] == notes
    assert (not notes) == as_paper


def test_replay_with_and_without_the_continuous_bit(demo):
    _, summary = demo
    c, nc = summary["replay"]["continuous"], summary["replay"]["no_continuous"]
    assert c["commands"] > 0 and nc["commands"] > 0
    assert c["duration_s"] > 0 and nc["duration_s"] > 0
    assert c["standstills"] <= nc["standstills"]  # the continuous bit never adds halts
    assert c["standstills"] == 0 and nc["standstills"] > 0  # Figure 7 against Figure 4


def test_outputs_written(demo):
    out, summary = demo
    assert (out / "library.sqlite").stat().st_size > 0
    html = (out / "report.html").read_text(encoding="utf-8")
    for needle in ("Table 7", "Table 2", "Figure 3", "Figure 12", "Figures 4 and 7", "Figure 9", "Figure 11"):
        assert needle in html, needle
    video = out / "replay.mp4"
    assert video.stat().st_size > 1000 and video.read_bytes()[4:8] == b"ftyp"


def test_demo_report_loads_in_chromium(demo, tmp_path):
    from test_report_browser import assert_all_loaded, check_in_chromium

    out, _ = demo
    res = check_in_chromium(out / "report.html", tmp_path)
    assert_all_loaded(res, min_images=6, video=True)


def test_summary_maps_ids_to_names():
    def act(name, ev):
        return ActionData(name, f"demo:{name}", None, np.zeros((10, 6), dtype=np.int64), np.arange(10) / 10.0, ev)

    rows = summarize_actions(
        [
            act(
                "I",
                {
                    "decision": "stored",
                    "action_id": 7,
                    "matched_id": None,
                    "similarity": 0.0,
                    "keyposes": 4,
                    "bytes": 30,
                },
            ),
            act(
                "II",
                {
                    "decision": "stored",
                    "action_id": 8,
                    "matched_id": None,
                    "similarity": 0.1,
                    "keyposes": 5,
                    "bytes": 31,
                },
            ),
            act(
                "III",
                {
                    "decision": "duplicate",
                    "action_id": None,
                    "matched_id": 7,
                    "similarity": 0.9,
                    "keyposes": 4,
                    "bytes": 0,
                },
            ),
            act(
                "IV",
                {
                    "decision": "duplicate",
                    "action_id": None,
                    "matched_id": 8,
                    "similarity": 0.7,
                    "keyposes": 4,
                    "bytes": 0,
                },
            ),
        ]
    )
    assert [r["matched"] for r in rows] == [None, None, "I", "II"]
    assert rows[0]["raw_bytes"] == 10 * 12
    ok, notes = paper_outcome(rows)
    assert ok is False and len(notes) == 1 and notes[0].startswith("Action IV was duplicate as II")


def test_cli_rejects_a_missing_input(tmp_path, capsys):
    rc = main(["demo", "--out", str(tmp_path / "o"), "--input", str(tmp_path / "nope.txt")])
    err = capsys.readouterr().err
    assert rc == 2 and "nope.txt" in err and "not found" in err and "Traceback" not in err


def test_cli_rejects_an_unknown_action(tmp_path, capsys):
    rc = main(["demo", "--out", str(tmp_path / "o"), "--actions", "I,V"])
    assert rc == 2 and "V" in capsys.readouterr().err


@pytest.mark.shared_data
@pytest.mark.slow
def test_demo_on_real_recordings(msr_files, tmp_path):
    """--input: the same recording twice is recognised; a different one is judged on its own."""
    first = next(p for p in msr_files if p.name.startswith("a01_s01"))
    other = next(p for p in msr_files if p.name.startswith("a10_s02"))
    summary = run_demo(DemoConfig(out_dir=tmp_path, inputs=(first, first, other), report=False, video=False))
    a = summary["actions"]
    assert [x["name"] for x in a] == [first.stem, first.stem, other.stem]
    assert a[0]["decision"] == "stored"
    assert a[1]["decision"] == "duplicate" and a[1]["matched"] == first.stem and a[1]["similarity"] > 0.9
    assert summary["outcome_as_paper"] is None  # not the paper's four actions
    assert "replay" in summary and summary["replay"]["action"] == first.stem


def test_cli_json_on_two_actions(tmp_path, capsys):
    """`keyclone demo --json`: stdout is exactly the summary (progress goes to stderr)."""
    rc = main(["demo", "--out", str(tmp_path), "--actions", "I,III", "--no-video", "--json"])
    out = capsys.readouterr().out
    assert rc == 0
    summary = json.loads(out)
    assert [a["name"] for a in summary["actions"]] == ["I", "III"]
    assert [a["decision"] for a in summary["actions"]] == ["stored", "duplicate"]
    assert summary["actions"][1]["matched"] == "I"
    assert summary["outcome_as_paper"] is None  # not all four of the paper's actions
    assert not (tmp_path / "replay.mp4").exists() and (tmp_path / "report.html").is_file()


def test_cli_takes_demo_inputs_and_fails_when_nothing_is_stored(tmp_path, capsys):
    """--input demo:NAME is accepted beside files; a run in which the robot stored no action (a one-frame
    recording is rejected) ends with exit 2 and says why, instead of a report with nothing in it."""
    from keyclone.source import load, write_csv

    one = tmp_path / "one.csv"
    write_csv(load("demo:I", frames=(0, 0)), one)
    rc = main(["demo", "--out", str(tmp_path / "o"), "--input", str(one), "--no-video", "--json"])
    cap = capsys.readouterr()
    assert rc == 2 and "the robot stored no action" in cap.err
    assert [a["decision"] for a in json.loads(cap.out)["actions"]] == ["skipped"] and "only 1 frame" in cap.err
    rc = main(["demo", "--out", str(tmp_path / "p"), "--input", "demo:III", "--no-video", "--json"])
    assert rc == 0 and json.loads(capsys.readouterr().out)["actions"][0]["decision"] == "stored"
