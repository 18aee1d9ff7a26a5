"""``keyclone ik-report``: clamp statistics and rest reading, bad inputs."""

from __future__ import annotations

import json

import numpy as np

from keyclone.cli.main import main
from keyclone.kinematics import JOINT_NAMES
from keyclone.kinematics.report import clamp_report


def test_summarize_counts_clamps_and_excess():
    a = np.zeros((10, 6))
    a[:, JOINT_NAMES.index("l_shoulder_pitch")] = -4.0  # below the end stop on every frame
    a[2, JOINT_NAMES.index("r_elbow")] = 120.0  # 30 deg beyond 90
    rep = clamp_report([{"angles_deg": a}], first_frames=3)
    rows = {r["joint"]: r for r in rep["per_joint"]}
    assert rows["l_shoulder_pitch"]["clamped_pct"] == 100.0 and rows["l_shoulder_pitch"]["below_pct"] == 100.0
    assert rows["l_shoulder_pitch"]["mean_excess_deg"] == 4.0
    assert rows["r_elbow"]["clamped_frames"] == 1 and rows["r_elbow"]["max_excess_deg"] == 30.0
    assert rows["r_elbow"]["above_pct"] == 10.0 and rows["l_elbow"]["clamped_frames"] == 0
    assert rows["l_shoulder_pitch"]["rest_median_deg"] == -4.0
    assert rep["clamped_values"] == 11


def test_cli_json_on_demo_with_truth(capsys):
    assert main(["ik-report", "demo:I", "demo:II", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["files"] == 2 and rep["joints"] == list(JOINT_NAMES)
    for r in rep["per_joint"]:
        assert 0 < r["truth_mean_abs_err_deg"] < 6
        assert abs(r["rest_median_deg"]) < 16


def test_cli_bad_input_exit_2_or_skipped(tmp_path, capsys):
    bad = tmp_path / "x_skeleton3D.txt"
    bad.write_text("0 0 0 1\n" * 20)
    assert main(["ik-report", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "all zeros" in err and "Traceback" not in err
    assert main(["ik-report", str(bad), "demo:I", "--skip-bad", "--markdown"]) == 0
    cap = capsys.readouterr()
    assert "| l_elbow |" in cap.out and "1 input(s) rejected" in cap.err


def test_bench_ik_runs(capsys):
    assert main(["bench", "ik", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "solve_angles" in out and "FrameSolver.step" in out
    assert main(["bench", "ik", "--repeats", "0"]) == 2


def test_bench_ik_branches_on_recordings(tmp_path, capsys):
    from keyclone.bench.ik import HYSTERESIS_DEG, branch_rows
    from keyclone.source import demo_action, write_csv

    rows = branch_rows([demo_action("I", noise=False)])
    assert [r["hysteresis_deg"] for r in rows] == list(HYSTERESIS_DEG)
    assert all(r["median_deg"] < 1.0 for r in rows)  # noise-free: the robot's arm points where the person's does
    for name in ("I", "II"):
        write_csv(demo_action(name), tmp_path / f"{name}.csv")
    assert main(["bench", "ik", "--branches", str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "2 recordings" and len(out) == 3 + len(HYSTERESIS_DEG)
