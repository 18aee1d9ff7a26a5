"""Headless rendering: a missing GL library never stops a replay; rendering says what to install."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

pytest.importorskip("mujoco")


def _run(args, gl):
    env = dict(os.environ, MUJOCO_GL=gl)
    return subprocess.run(
        [sys.executable, "-m", "keyclone.cli.main", *args], env=env, capture_output=True, text=True, timeout=300
    )


def test_unavailable_gl_backend_still_replays_and_render_fails_with_one_line(tmp_path):
    r = _run(["replay", "--input", "demo:III", "--speed", "8", "--backend", "sim", "--json"], "osmesa")
    assert r.returncode == 0, r.stderr
    out = tmp_path / "x.mp4"
    r = _run(
        ["render", "--input", "demo:III", "--speed", "8", "--out", str(out), "--size", "160x120", "--fps", "5"],
        "osmesa",
    )
    if r.returncode == 0:  # OSMesa is installed here: it rendered
        assert out.stat().st_size > 0
    else:
        assert r.returncode == 1
        err = [x for x in r.stderr.splitlines() if x.startswith("keyclone: error:")]
        assert len(err) == 1 and "headless rendering failed" in err[0] and "libosmesa6" in err[0]


def test_frame_of_a_pose():
    import numpy as np

    from keyclone.robot.render import FrameRecorder
    from keyclone.robot.sim import SimBackend

    b = SimBackend(initial_counts=[3072, 1024, 2048, 2048, 2048, 1024])
    b.connect()
    rec = FrameRecorder(b.model, b.data, width=160, height=120, camera="front", keep=True)
    img = rec.capture()
    rec.close()
    assert img.shape == (120, 160, 3) and np.asarray(img).std() > 5 and len(rec.kept) == 1
