"""keyclone keyposes / evaluate / plot / bench keyposes, called in-process."""

import json

import numpy as np
import pytest

from keyclone.cli.main import main
from keyclone.keypose import keypose_error_deg
from keyclone.kinematics.joints import JOINT_NAMES, MAX_COUNTS, MIN_COUNTS

FIELDS = {
    "input",
    "frames",
    "rate_hz",
    "joints",
    "algorithm",
    "keypose_frames",
    "error_deg",
    "times_s",
    "counts",
    "clamped",
}


def _json_lines(capsys):
    return [json.loads(line) for line in capsys.readouterr().out.splitlines() if line.strip()]


def test_keyposes_json_fields_and_consistency(capsys):
    assert main(["keyposes", "demo:I", "demo:II", "--json", "--count", "40"]) == 0
    recs = _json_lines(capsys)
    assert [r["input"] for r in recs] == ["demo:I", "demo:II"]
    for r in recs:
        assert FIELDS <= set(r)
        n = r["frames"]
        assert isinstance(n, int) and n == len(r["times_s"]) == len(r["counts"])
        assert r["joints"] == list(JOINT_NAMES)
        assert r["algorithm"] == "keyclone" and r["rate_hz"] > 0
        kf = r["keypose_frames"]
        assert len(kf) == 40 and kf == sorted(kf) and kf[0] == 0 and kf[-1] == n - 1
        c = np.array(r["counts"])
        assert c.shape == (n, 6) and np.all(c >= MIN_COUNTS) and np.all(c <= MAX_COUNTS)
        assert isinstance(r["clamped"], int) and r["clamped"] >= 0
        # the error is equation 4 against the counts it reports
        assert r["error_deg"] == pytest.approx(keypose_error_deg(c, np.array(r["times_s"]), kf), abs=1e-5)


@pytest.mark.parametrize("mode", [["--budget", "0.3"], ["--threshold", "0.3"], []])
@pytest.mark.parametrize("alg", ["revised", "condition", "uniform", "optimal", "keyclone", "original-live"])
def test_keyposes_every_algorithm_and_mode(capsys, alg, mode):
    if alg == "uniform" and mode == ["--threshold", "0.3"]:
        mode = ["--threshold", "4"]
    if alg == "optimal" and mode == ["--threshold", "0.3"]:
        mode = ["--threshold", "2.0"]
    assert main(["keyposes", "demo:III", "--frames", "0:80", "--algorithm", alg, "--json", *mode]) == 0
    (r,) = _json_lines(capsys)
    assert r["frames"] == 81 and r["algorithm"] == alg
    if mode[:1] == ["--budget"]:
        assert len(r["keypose_frames"]) == round(0.3 * 81)


def test_keyposes_human_table(capsys):
    assert main(["keyposes", "demo:I", "--budget", "0.4"]) == 0
    out = capsys.readouterr().out
    assert "demo:I:" in out and "key poses" in out and "deg" in out


def _one_error_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("keyclone: error:")
    return err[0]


def test_bad_inputs_exit_2_with_one_line(tmp_path, capsys):
    assert main(["keyposes", str(tmp_path / "missing_skeleton3D.txt")]) == 2
    assert "missing_skeleton3D.txt" in _one_error_line(capsys)
    trunc = tmp_path / "a01_s01_e01_skeleton3D.txt"
    trunc.write_text("0.1 0.2 2.0 1\n" * 30)  # 30 rows: not a whole number of 20-joint frames
    assert main(["keyposes", str(trunc)]) == 2
    assert str(trunc) in _one_error_line(capsys)
    zeros = tmp_path / "a02_s01_e01_skeleton3D.txt"
    zeros.write_text("0 0 0 0\n" * 40)
    assert main(["evaluate", str(zeros)]) == 2
    assert str(zeros) in _one_error_line(capsys)
    nan = tmp_path / "n.csv"
    nan.write_text("time_s,shoulder_left_x\n0.0,nan\n")
    assert main(["keyposes", str(nan)]) == 2
    _one_error_line(capsys)
    assert main(["keyposes", "demo:I", "--frames", "9:x"]) == 2
    _one_error_line(capsys)
    assert main(["plot", "demo:I", "--out", str(tmp_path / "x.jpg")]) == 2
    _one_error_line(capsys)


def test_unknown_algorithm_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as e:
        main(["keyposes", "demo:I", "--algorithm", "nope"])
    assert e.value.code == 2
    assert "unknown key-pose algorithm" in capsys.readouterr().err


def test_evaluate_table3_json(capsys):
    args = [
        "evaluate",
        "demo:I",
        "demo:II",
        "--frames",
        "0:120",
        "--budget",
        "0.4",
        "--budget",
        "0.28",
        "--algorithm",
        "keyclone",
        "--algorithm",
        "uniform",
        "--algorithm",
        "revised",
        "--json",
    ]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["inputs"] == 2 and out["table"] == "3"
    rows = {(r["algorithm"], r["budget"]): r for r in out["rows"]}
    assert set(rows) == {(a, b) for a in ("optimal", "keyclone", "uniform", "revised") for b in (0.4, 0.28)}
    for (_a, b), r in rows.items():
        assert r["mean_keyposes"] == pytest.approx(round(b * 121))
        assert r["ratio_to_optimal"] >= 1.0 - 1e-9
    assert rows[("optimal", 0.4)]["ratio_to_optimal"] == pytest.approx(1.0)
    assert rows[("optimal", 0.28)]["mean_error_deg"] > rows[("optimal", 0.4)]["mean_error_deg"]
    assert len(out["per_file"]) == 2 * 2 * 4


def test_evaluate_table4_sweep_and_human(capsys):
    assert (
        main(
            [
                "evaluate",
                "demo:I",
                "--frames",
                "0:100",
                "--algorithm",
                "revised",
                "--sweep-threshold",
                "--thresholds",
                "0.2,0.35",
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["table"] == "4"
    assert [r["threshold"] for r in out["rows"]] == [0.2, 0.35]
    assert all(r["ratio_to_optimal"] >= 1.0 - 1e-9 for r in out["rows"])
    assert main(["evaluate", "demo:I", "--frames", "0:60", "--algorithm", "uniform", "--budget", "0.5"]) == 0
    assert "Table 3" in capsys.readouterr().out


def test_plot_writes_png(tmp_path, capsys):
    out = tmp_path / "fig" / "revised.png"
    assert main(["plot", "demo:I", "--out", str(out), "--algorithm", "revised", "--budget", "0.4"]) == 0
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    assert "wrote" in capsys.readouterr().out


def test_plot_keyposes_function(tmp_path):
    from keyclone.report.keypose_plots import plot_keyposes

    c = np.rint(2048 + 300 * np.sin(np.linspace(0, 6, 50))[:, None] * np.ones(6)).astype(int)
    p = plot_keyposes(c, np.arange(50) / 15.0, [0, 10, 30, 49], tmp_path / "k.png", title="t")
    assert p.exists() and p.stat().st_size > 10_000


def test_bench_keyposes_json(capsys):
    assert main(["bench", "keyposes", "--json", "--frames", "40", "--repeats", "2"]) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    names = {r["algorithm"] for r in rows}
    assert {"keyclone", "revised-live", "condition", "uniform"} <= names and "optimal" not in names
    assert all(r["us_per_frame"] > 0 for r in rows)
    assert next(r for r in rows if r["algorithm"] == "uniform")["ratio_to_uniform"] == 1.0


@pytest.mark.shared_data
def test_keyclone_close_to_optimal_on_a_few_real_recordings(msr_files, capsys):
    files = [str(f) for f in msr_files if "_s05_" in f.name][::12][:6]
    assert main(["evaluate", *files, "--algorithm", "keyclone", "--algorithm", "uniform", "--json"]) == 0
    rows = {(r["algorithm"], r["budget"]): r for r in json.loads(capsys.readouterr().out)["rows"]}
    for b in (0.4, 0.28):
        assert rows[("keyclone", b)]["ratio_to_optimal"] < rows[("uniform", b)]["ratio_to_optimal"]
        assert rows[("keyclone", b)]["ratio_to_optimal"] < 1.3


def test_irregular_csv_recording_is_interpolated_in_time(tmp_path, capsys):
    """A CSV with uneven frame times (as UTKinect rows arrive): the error uses the real times."""
    from dataclasses import replace

    from keyclone.source import demo_action
    from keyclone.source.csvsrc import write_csv

    sk = demo_action("II")
    rng = np.random.default_rng(3)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(2, 8, sk.n_frames - 1) / 30.0)])
    sk = replace(sk, times_s=times, frame_ids=None, meta={})
    path = tmp_path / "uneven.csv"
    write_csv(sk, path)
    assert main(["keyposes", str(path), "--json", "--budget", "0.3", "--algorithm", "revised-live"]) == 0
    (r,) = _json_lines(capsys)
    t = np.array(r["times_s"])
    assert np.allclose(t, times - times[0], atol=1e-5)
    c = np.array(r["counts"])
    assert r["error_deg"] == pytest.approx(keypose_error_deg(c, t, r["keypose_frames"]), abs=1e-5)
    # interpolating by frame index instead of time would give another error
    assert abs(r["error_deg"] - keypose_error_deg(c, np.arange(len(t), dtype=float), r["keypose_frames"])) > 1e-4


def test_keyposes_skip_bad_goes_on_and_says_what_it_skipped(tmp_path, capsys):
    bad = tmp_path / "a01_s01_e01_skeleton3D.txt"
    bad.write_text("0.1 0.2 2.0 1\n" * 30)  # not a whole number of frames
    assert main(["keyposes", str(bad), "demo:I"]) == 2  # without it the first bad input ends the run
    capsys.readouterr()
    assert main(["keyposes", str(bad), "demo:I", "--json", "--skip-bad"]) == 0
    cap = capsys.readouterr()
    assert [json.loads(x)["input"] for x in cap.out.splitlines()] == ["demo:I"]
    assert "skipped" in cap.err and str(bad) in cap.err
    assert main(["keyposes", str(bad), "--skip-bad"]) == 2  # nothing readable at all is still an error
    assert "no readable recordings among the inputs" in capsys.readouterr().err


def test_keyposes_with_frames_says_where_its_frames_count_from(capsys):
    assert main(["keyposes", "demo:I", "--frames", "10:60", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["frames_selected"] == "10:60" and rec["frames"] == 51 and rec["keypose_frames"][0] == 0
    assert main(["keyposes", "demo:I", "--frames", "10:60"]) == 0
    assert "counted from the first frame of --frames 10:60" in capsys.readouterr().out
    assert main(["keyposes", "demo:I", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["frames_selected"] is None
