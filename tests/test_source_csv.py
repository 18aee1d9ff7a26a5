"""Generic CSV reader/writer and format detection."""

from __future__ import annotations

import numpy as np
import pytest

from keyclone.errors import InputError
from keyclone.kinematics import solve
from keyclone.source import demo_action, load, write_csv


def test_round_trip_and_ik(tmp_path):
    sk = demo_action("III", seed=2)
    p = tmp_path / "take.csv"
    write_csv(sk, p)
    back = load(p)
    assert p.read_text().startswith("time_s,frame_id,hip_center_x")
    assert back.joint_names == sk.joint_names and back.n_frames == sk.n_frames
    np.testing.assert_allclose(back.positions_m, sk.positions_m, atol=1e-6)
    np.testing.assert_allclose(back.times_s, sk.times_s, atol=1e-6)
    np.testing.assert_allclose(back.confidence, sk.confidence, atol=1e-3)
    np.testing.assert_array_equal(back.frame_ids, sk.frame_ids)
    assert back.rate_hz == pytest.approx(15.0, rel=1e-3)
    np.testing.assert_allclose(solve(back).angles_deg, solve(sk).angles_deg, atol=0.05)


def minimal_csv(tmp_path, rows=5, extra=""):
    sk = demo_action("I", noise=False)
    names = ["shoulder_left", "shoulder_right", "elbow_left", "elbow_right", "wrist_left", "wrist_right", "spine"]
    head = ["time_s"] + [f"{n}_{a}" for n in names for a in "xyz"]
    lines = [",".join(head)]
    for k in range(rows):
        vals = [f"{k / 15:.4f}"] + [f"{v:.5f}" for n in names for v in sk.joint(n)[k]]
        lines.append(",".join(vals))
    p = tmp_path / "mine.csv"
    p.write_text("# recorded by hand\n" + "\n".join(lines) + "\n" + extra)
    return p, sk


def test_minimal_joint_set_and_frames_by_row(tmp_path):
    p, sk = minimal_csv(tmp_path, rows=12)
    got = load(p, frames=(2, 9))
    assert got.n_frames == 8 and got.frame_ids[0] == 2 and got.times_s[0] == 0.0
    assert "hip_left" not in got.joint_names
    np.testing.assert_allclose(solve(got).angles_deg, sk.meta["angles_deg"][2:10], atol=0.05)


def test_empty_cells_mean_not_tracked(tmp_path):
    p, _ = minimal_csv(tmp_path, rows=6)
    lines = p.read_text().splitlines()
    f = lines[4].split(",")
    f[7:10] = ["", "", ""]  # elbow_left_x/y/z (cols: time, sl xyz, sr xyz, el xyz)
    lines[4] = ",".join(f)
    p.write_text("\n".join(lines) + "\n")
    sk = load(p)
    assert sk.confidence[2, sk.joint_names.index("elbow_left")] == 0.0


@pytest.mark.parametrize(
    "edit,msg,line",
    [
        (lambda ls: ls.__setitem__(3, ls[3].rsplit(",", 2)[0]), "truncated", 4),
        (lambda ls: ls.__setitem__(3, ls[3].replace(ls[3].split(",")[4], "nan", 1)), "finite", 4),
        (lambda ls: ls.__setitem__(3, ls[3].replace(ls[3].split(",")[4], "1.2.3", 1)), "not a number", 4),
        (lambda ls: ls.__setitem__(4, "0.0" + ls[4][ls[4].index(",") :]), "is not after the previous", 5),
        (lambda ls: ls.__setitem__(1, ls[1] + ",elbow_knob_x"), "unknown CSV column", 2),
        (lambda ls: ls.__setitem__(1, ls[1].replace("wrist_left_z", "time_s")), "duplicate", 2),
    ],
)
def test_bad_csv_rejected_with_line(tmp_path, edit, msg, line):
    p, _ = minimal_csv(tmp_path)
    ls = p.read_text().splitlines()
    edit(ls)
    p.write_text("\n".join(ls) + "\n")
    with pytest.raises(InputError, match=msg) as e:
        load(p)
    assert e.value.line == line and e.value.path == str(p)


def test_missing_needed_joint_and_all_zero(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("time_s,shoulder_left_x,shoulder_left_y,shoulder_left_z\n0,1,2,3\n")
    with pytest.raises(InputError, match="needs"):
        load(p)
    sk = demo_action("I", noise=False).slice(0, 4)
    sk = type(sk)(np.zeros_like(sk.positions_m), sk.joint_names, sk.times_s, sk.confidence, "z", 15.0)
    q = tmp_path / "zeros.csv"
    write_csv(sk, q)
    with pytest.raises(InputError, match="all zeros"):
        load(q)


def test_format_detection(tmp_path):
    q = tmp_path / "noext"
    write_csv(demo_action("I"), q)
    assert load(q).meta["format"] == "csv"  # by content
    (tmp_path / "joints_s01_e01.txt").write_text(q.read_text())
    with pytest.raises(InputError, match="UTKinect"):  # by name, before the content
        load(tmp_path / "joints_s01_e01.txt")
    r = tmp_path / "blob.bin"
    r.write_text("hello world\n")
    with pytest.raises(InputError, match="unknown skeleton format"):
        load(r)
    with pytest.raises(InputError, match="no such file"):
        load(tmp_path / "missing.dat")
    assert load("I", fmt="demo").source == "demo:I"


def test_roll_offset_comment_reaches_the_ik(tmp_path):
    sk = demo_action("I", noise=False)
    p = tmp_path / "a.csv"
    write_csv(sk, p)
    base = solve(load(p)).angles_deg
    text = p.read_text()
    q = tmp_path / "b.csv"
    q.write_text("# ik_roll_offset_deg = 0\n" + text)
    got = load(q)
    assert got.meta["ik_roll_offset_deg"] == 0.0
    diff = solve(got).angles_deg - base
    np.testing.assert_allclose(diff[:, [1, 4]], 10.0, atol=1e-3)  # rolls only (l/r_shoulder_roll)
    np.testing.assert_allclose(diff[:, [0, 2, 3, 5]], 0.0, atol=1e-3)
    r = tmp_path / "c.csv"
    write_csv(got, r)
    assert load(r).meta["ik_roll_offset_deg"] == 0.0
    bad = tmp_path / "d.csv"
    bad.write_text("# ik_roll_offset_deg = lots\n" + text)
    with pytest.raises(InputError, match="not a number") as e:
        load(bad)
    assert e.value.line == 1
