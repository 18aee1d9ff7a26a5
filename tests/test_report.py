"""report.video and report.html on small inputs (no robot, no link, no browser)."""

from __future__ import annotations

import numpy as np
import pytest

from keyclone.report.html import Figure, render_report, similarity_text
from keyclone.report.video import side_by_side_video


@pytest.fixture(scope="module")
def skel():
    from keyclone.source import load

    return load("demo:I:0").slice(0, 12)  # 12 frames at 15 Hz = 0.73 s


def _frames(path):
    import imageio.v2 as iio

    r = iio.get_reader(str(path))
    try:
        frames = [f for f in r]
    finally:
        r.close()
    return frames


def test_video_uses_given_robot_frames(skel, tmp_path):
    robot = [np.full((200, 320, 3), 30 * k, dtype=np.uint8) for k in range(8)]  # 8 frames at 10 fps = 0.7 s
    out = side_by_side_video(skel, robot, tmp_path / "v.mp4", fps=10, panel_w=320, panel_h=240)
    frames = _frames(out)
    assert len(frames) == 8  # the skeleton's 0.73 s at 10 fps
    # below the 40-px label strip the right panel is the given frame (dark at first, lighter later)
    assert frames[0][120:200, 330:630].mean() < frames[-1][120:200, 330:630].mean() - 50


def test_similarity_text():
    assert similarity_text({"decision": "stored", "similarity": 0.0}, 0.62) == "below 0.62"
    assert similarity_text({"decision": "duplicate", "similarity": 0.9512}, 0.62) == "0.95"
    assert similarity_text({"decision": "stored", "similarity": 0.3}, 0.62) == "0.30"


def test_report_says_when_the_outcome_differs_from_the_paper(tmp_path):
    png = tmp_path / "x.png"
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    plt.imsave(png, np.zeros((4, 4, 3)))
    acts = [
        {
            "name": n,
            "decision": d,
            "matched": m,
            "similarity": s,
            "keyposes": 5,
            "bytes": b,
            "raw_bytes": 600,
            "frames": 50,
        }
        for n, d, m, s, b in (
            ("I", "stored", None, 0.0, 40),
            ("II", "stored", None, 0.0, 41),
            ("III", "duplicate", "I", 0.93, 0),
            ("IV", "duplicate", "I", 0.7, 0),
        )
    ]
    summary = {
        "actions": acts,
        "outcome_as_paper": False,
        "outcome_notes": ["Action IV was duplicate as I"],
        "match": {"threshold": 0.62},
    }
    html = render_report(summary, [Figure("f", "Figure 3: groups", png, "A sentence.")])
    assert "NOT the outcome the paper reports" in html and "Action IV was duplicate as I" in html
    assert "recognised <b>III</b> as <b>I</b>" in html and "below 0.62" in html
    assert "data:image/png;base64," in html and "A sentence." in html
    summary["outcome_as_paper"], summary["outcome_notes"] = True, []
    assert "NOT the outcome" not in render_report(summary, [])
