"""What the readers refuse, in one line naming the file and the line, and what they read although it is
unusual: the length limit, frame ids and times no tracker gives, frames without a person, confidences off
the format's range, byte-order marks, pipes, symlink loops and UTKinect rows out of order."""

from __future__ import annotations

import os
import threading
import tracemalloc

import numpy as np
import pytest

import keyclone.source.reader as reader
from keyclone.errors import InputError
from keyclone.source import demo_action, load, write_csv

JOINTS = ("shoulder_left", "shoulder_right", "elbow_left", "elbow_right", "wrist_left", "wrist_right", "spine")


def csv_text(n: int, step_s: float = 1 / 30, at_one_point: slice = slice(0)) -> str:
    """``n`` frames of demo:I (looped) on the minimal joint set, ``step_s`` apart; frames ``at_one_point``
    have every joint at one point."""
    sk = demo_action("I", noise=False)
    idx = [sk.joint_names.index(j) for j in JOINTS]
    pos = np.resize(sk.positions_m[:, idx].reshape(sk.n_frames, -1), (n, 3 * len(JOINTS)))
    pos[at_one_point] = np.tile([0.1, 0.2, 2.0], len(JOINTS))
    t = np.arange(n) * step_s
    head = ",".join(["time_s"] + [f"{j}_{a}" for j in JOINTS for a in "xyz"])
    body = "\n".join(f"{t[k]:.9f}," + ",".join(f"{v:.4f}" for v in pos[k]) for k in range(n))
    return head + "\n" + body + "\n"


def utk_text(ids) -> str:
    sk = demo_action("I", noise=False)
    return "".join(
        f"{i} " + " ".join(f"{v:.4f}" for v in sk.positions_m[k].reshape(-1)) + "\n" for k, i in enumerate(ids)
    )


def test_the_length_limit_is_public_and_refused_at_the_first_frame_past_it(tmp_path, monkeypatch):
    from keyclone.source import MAX_FRAMES

    assert MAX_FRAMES == 100_000 and reader.MAX_FRAMES == MAX_FRAMES
    monkeypatch.setattr(reader, "MAX_FRAMES", 50)
    sk = demo_action("I", noise=False)
    (tmp_path / "a.csv").write_text(csv_text(51))
    write_csv(sk.slice(0, 50), tmp_path / "ok.csv")
    utk = tmp_path / "joints_s01_e01.txt"
    utk.write_text(utk_text(range(0, 120, 2)))
    msr = tmp_path / "a01_s01_e01_skeleton3D.txt"
    msr.write_text("0.1 0.2 2.5 1\n" * 20 * 60)
    for p, line in ((tmp_path / "a.csv", 52), (utk, 51), (msr, 20 * 50 + 1)):
        with pytest.raises(InputError) as e:
            load(p)
        assert e.value.line == line and e.value.path == str(p)
        assert str(e.value).endswith("longer than 50 frames (the limit, 55 minutes at 30 Hz): split the recording")
    assert load(tmp_path / "ok.csv").n_frames == 50

    def endless():  # a pipe that never ends: the reader stops at the limit instead of filling the memory
        yield 1, csv_text(1).splitlines()[0]
        for k in range(10**9):
            yield k + 2, f"{k / 30}," + ",".join(["0.1", "0.5", "2.0"] * len(JOINTS))

    from keyclone.source.csvsrc import read_csv

    with pytest.raises(InputError, match="longer than 50 frames") as e:
        read_csv(endless(), "pipe")
    assert e.value.line == 52


def test_a_20000_frame_csv_reads(tmp_path):
    p = tmp_path / "long.csv"
    p.write_text(csv_text(20_000))
    sk = load(p)
    assert sk.n_frames == 20_000 and sk.times_s[-1] == pytest.approx(19_999 / 30)


def test_a_utkinect_frame_id_past_the_integer_range_is_one_line(tmp_path):
    p = tmp_path / "joints_s01_e01.txt"
    p.write_text(utk_text([0, 2, 10**30, 8]))
    with pytest.raises(InputError, match=r"frame id 1e\+30 is not an integer in 0\.\.2147483647") as e:
        load(p)
    assert e.value.line == 3 and e.value.path == str(p)


def test_frames_closer_than_a_millisecond_are_refused_with_the_line(tmp_path):
    p = tmp_path / "ns.csv"
    p.write_text(csv_text(40, step_s=1e-9))
    with pytest.raises(InputError, match=r"is only 1e-09 s after the previous frame's .* at least 1 ms") as e:
        load(p)
    assert e.value.line == 3
    p.write_text(csv_text(40, step_s=2e-3))
    assert load(p).n_frames == 40


def test_a_csv_with_a_byte_order_mark_reads(tmp_path):
    text = csv_text(30)
    for name in ("bom.csv", "bom_no_extension"):
        (tmp_path / name).write_text(text, encoding="utf-8-sig")
        assert load(tmp_path / name).n_frames == 30


def feed(path: str | int, text: str) -> threading.Thread:
    def write():
        with open(path, "w") as fh:
            fh.write(text)

    th = threading.Thread(target=write, daemon=True)
    th.start()
    return th


def test_pipes_read_and_symlink_loops_and_devices_say_so(tmp_path):
    text = csv_text(30)
    fifo = tmp_path / "take"  # no extension: the format comes from the content, read once
    os.mkfifo(fifo)
    th = feed(fifo, text)
    assert load(fifo).n_frames == 30
    th.join(5)
    r, w = os.pipe()  # what the shell's <(cat take.csv) gives: /dev/fd/N
    th = feed(w, text)
    assert load(f"/dev/fd/{r}").n_frames == 30
    th.join(5)
    os.close(r)
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    with pytest.raises(InputError, match="a symlink loop"):
        load(tmp_path / "a")
    with pytest.raises(InputError, match="not a file or a pipe"):
        load("/dev/null")


def test_frames_with_every_joint_at_one_point_hold_no_person(tmp_path):
    p = tmp_path / "point.csv"
    p.write_text(csv_text(30, at_one_point=slice(None)))
    with pytest.raises(InputError, match="arm joints at one point: no person tracked"):
        load(p)
    p.write_text(csv_text(30, at_one_point=slice(10, 12)))  # a short run inside: filled like lost frames
    sk = load(p)
    assert sk.n_frames == 30 and (sk.confidence[10:12] == 0).all() and (sk.confidence[9] == 1).all()
    assert np.ptp(sk.positions_m[10], axis=0).max() > 0.1
    p.write_text(csv_text(30, at_one_point=slice(5, 10)))
    with pytest.raises(InputError, match="5 consecutive frames lost") as e:
        load(p)
    assert e.value.line == 7


def test_an_msr_confidence_off_its_range_is_refused_with_the_line(tmp_path):
    p = tmp_path / "a01_s01_e01_skeleton3D.txt"
    rows = [f"{0.01 * j:.2f} 0.5 2.5 1.0" for j in range(1, 21)] * 3
    rows[27] = "0.08 0.5 2.5 -7"
    p.write_text("\n".join(rows) + "\n")
    with pytest.raises(InputError, match=r"confidence -7 outside \[0, 1\]") as e:
        load(p)
    assert e.value.line == 28


def test_utkinect_rows_out_of_order_are_read_with_a_warning_line(tmp_path, capsys):
    p = tmp_path / "joints_s01_e01.txt"
    p.write_text(utk_text([0, 2, 8, 4, 6, 10]))
    sk = load(p)
    np.testing.assert_array_equal(sk.frame_ids, [0, 2, 4, 6, 8, 10])
    err = capsys.readouterr().err.splitlines()
    assert err == [f"keyclone: warning: {p}:4: frame id 4 follows 8: rows sorted by id, repeated ids dropped (0 rows)"]
    p.write_text(utk_text([0, 2, 4, 6, 8, 10]))
    load(p)
    assert capsys.readouterr().err == ""


def test_record_stops_at_the_length_limit_and_keeps_no_images(tmp_path, monkeypatch):
    import io

    import keyclone.source.record as record
    from keyclone.source.livebase import LiveFrame, LiveSource

    class Camera(LiveSource):  # an endless camera with a 1 MB image a frame
        spec, joint_names, rate_hz = "camera:0", demo_action("I").joint_names, 30.0

        def frames(self):
            sk = demo_action("I", noise=False)
            for k in range(10**9):
                img = np.zeros((480, 640, 3), np.uint8)
                yield LiveFrame(k / 30, sk.positions_m[k % sk.n_frames], sk.confidence[0], img, np.zeros((20, 2)))

    monkeypatch.setattr(record, "MAX_FRAMES", 100)
    out, shown = io.StringIO(), []
    preview = type(
        "Preview", (), {"show": lambda self, f: shown.append(f.image_rgb.shape) is None, "close": lambda self: None}
    )
    monkeypatch.setattr(record, "Preview", lambda err: preview())
    cfg = record.RecordConfig(source="camera:0", out=tmp_path / "a.csv", preview=True)
    tracemalloc.start()
    try:
        assert record.run_record(cfg, open_source=lambda s, **o: Camera(), out=out, err=io.StringIO()) == 0
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(shown) == 100 and peak < 20e6  # the 100 images (92 MB) went to the preview, not into memory
    assert "100 frames" in out.getvalue() and "(stopped at the 100-frame limit)" in out.getvalue()
    assert load(tmp_path / "a.csv").n_frames == 100
    with pytest.raises(InputError, match="--max-frames must be 0..100"):
        record.RecordConfig(source="camera:0", out=tmp_path / "b.csv", max_frames=101)
