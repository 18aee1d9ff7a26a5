"""UTKinect reader: ids -> 30 Hz timestamps, repeated ids, selection by id, bad rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from keyclone.errors import InputError
from keyclone.kinematics import solve
from keyclone.source import KINECT_JOINTS, demo_action, load
from keyclone.source.utkinect import UTK_CAMERA_HZ


def write_utk(path: Path, ids, pos) -> Path:
    with open(path, "w") as fh:
        for fid, p in zip(ids, pos):
            fh.write(str(fid) + " " + " ".join(f"{v:.5f}" for v in p.reshape(-1)) + "\n")
    return path


def demo_rows(n=40):
    sk = demo_action("I", noise=False)
    return sk.positions_m[:n]


def test_ids_give_timestamps_and_duplicates_keep_first(tmp_path, capsys):
    pos = demo_rows(6)
    ids = [100, 103, 103, 108, 110, 116]
    pos[2] += 0.5  # the duplicate row: must be dropped
    p = write_utk(tmp_path / "joints_s01_e01.txt", ids, pos)
    sk = load(p)
    np.testing.assert_array_equal(sk.frame_ids, [100, 103, 108, 110, 116])
    np.testing.assert_allclose(sk.times_s, (np.array([100, 103, 108, 110, 116]) - 100) / 30.0)
    np.testing.assert_allclose(sk.positions_m[1], pos[1], atol=1e-5)
    assert sk.rate_hz == UTK_CAMERA_HZ and sk.joint_names == KINECT_JOINTS
    assert (
        f"warning: {p}:3: frame id 103 follows 103: rows sorted by id, repeated ids dropped (1 rows)"
        in capsys.readouterr().err
    )


def test_frames_select_by_id_inclusive(tmp_path):
    pos = demo_rows(8)
    ids = [5, 7, 11, 13, 18, 20, 26, 28]
    p = write_utk(tmp_path / "joints_s02_e03.txt", ids, pos)
    sk = load(p, frames=(11, 20))
    np.testing.assert_array_equal(sk.frame_ids, [11, 13, 18, 20])
    np.testing.assert_allclose(sk.times_s, [0, 2 / 30, 7 / 30, 9 / 30])
    with pytest.raises(InputError, match="no frames with ids"):
        load(p, frames=(100, 200))


def test_content_detection_and_ik_works(tmp_path):
    sk0 = demo_action("II", noise=False)
    ids = np.cumsum(np.r_[0, np.full(sk0.n_frames - 1, 2)]) + 30
    p = write_utk(tmp_path / "recording.txt", ids, sk0.positions_m)
    sk = load(p)
    assert sk.meta["format"] == "utkinect"
    tr = solve(sk)
    assert np.max(np.abs(tr.angles_deg - sk0.meta["angles_deg"])) < 0.1


def test_zero_rows_trimmed_and_short_gaps_filled(tmp_path):
    pos = demo_rows(10)
    pos[0] = 0
    pos[5] = 0
    p = write_utk(tmp_path / "joints_s01_e02.txt", list(range(0, 20, 2)), pos)
    sk = load(p)
    assert sk.n_frames == 9 and sk.frame_ids[0] == 2
    assert (sk.confidence[4] == 0).all() and np.abs(sk.positions_m[4]).sum() > 0


@pytest.mark.parametrize(
    "mutate,msg",
    [
        (lambda l: l.rsplit(" ", 5)[0], "truncated"),
        (lambda l: l.replace(l.split()[3], "nan", 1), "finite"),
        (lambda l: l.replace(l.split()[3], "x1", 1), "not a number"),
        (lambda l: "2.5 " + l.split(" ", 1)[1], "is not an integer in 0.."),
    ],
)
def test_bad_rows_rejected_with_line(tmp_path, mutate, msg):
    p = write_utk(tmp_path / "joints_s01_e01.txt", range(0, 10, 2), demo_rows(5))
    lines = p.read_text().splitlines()
    lines[2] = mutate(lines[2])
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=msg) as e:
        load(p)
    assert e.value.line == 3 and e.value.path == str(p)


def test_all_zero_file_rejected(tmp_path):
    p = write_utk(tmp_path / "joints_s01_e01.txt", range(3), np.zeros((3, 20, 3)))
    with pytest.raises(InputError, match="all zeros"):
        load(p)
