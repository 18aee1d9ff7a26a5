"""MediaPipe camera source on a real photograph and on a video made from it.

Needs the camera extra (mediapipe 0.10.21, OpenCV, scikit-image), which lives in
``.venv-camera`` (``make camera``; run with ``make test-camera``). Skips elsewhere.
"""

from __future__ import annotations

import importlib.util
import io

import numpy as np
import pytest

MISSING = [m for m in ("mediapipe", "cv2", "skimage") if importlib.util.find_spec(m) is None]
pytestmark = pytest.mark.skipif(
    bool(MISSING),
    reason=f"camera extra not installed here (missing {', '.join(MISSING)}): run `make test-camera`",
)

from keyclone.source.mediapipe_map import LIVE_JOINTS, MP_LANDMARKS  # noqa: E402

FPS = 10.0


@pytest.fixture(scope="module")
def astronaut() -> np.ndarray:
    from skimage import data

    return data.astronaut()  # 512x512 RGB: Eileen Collins, waist up, arms down holding a helmet


@pytest.fixture(scope="module")
def photo_joints(astronaut):
    from keyclone.source.camera import PoseConfig, PoseEstimator, pose_to_joints

    with PoseEstimator(PoseConfig(static_image_mode=True)) as est:
        res = est.process(astronaut)
    assert res is not None, "MediaPipe found no person in skimage's astronaut photo"
    pos, conf = pose_to_joints(res, nominal_depth_m=2.0)
    return res, {n: pos[i] for i, n in enumerate(LIVE_JOINTS)}, dict(zip(LIVE_JOINTS, conf))


def video_frames(astronaut: np.ndarray, n: int, blank: tuple[int, ...] = ()) -> list[np.ndarray]:
    """The photo drifting a few pixels a frame (blank frames: no person)."""
    frames = []
    for k in range(n):
        if k in blank:
            frames.append(np.full_like(astronaut, 128))
        else:
            frames.append(np.roll(astronaut, shift=(0, 2 * k), axis=(0, 1)))
    return frames


def write_mp4(path, frames_rgb: list[np.ndarray], fps: float) -> None:
    import cv2

    h, w = frames_rgb[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    assert vw.isOpened(), "OpenCV cannot write mp4v here"
    for f in frames_rgb:
        vw.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    vw.release()


@pytest.fixture(scope="module")
def video_path(tmp_path_factory, astronaut):
    path = tmp_path_factory.mktemp("video") / "astronaut.mp4"
    write_mp4(path, video_frames(astronaut, 8, blank=(3,)), FPS)
    return path


def test_landmark_table_matches_mediapipe():
    import mediapipe as mp

    enum = mp.solutions.pose.PoseLandmark
    assert len(enum) == len(MP_LANDMARKS)
    for lm in enum:
        assert MP_LANDMARKS[lm.value] == lm.name.lower()


def test_only_the_shipped_model_is_accepted():
    from keyclone.source.camera import PoseConfig

    with pytest.raises(ValueError, match="only model_complexity=1"):
        PoseConfig(model_complexity=2)


def test_photo_landmarks_found_and_left_is_left(photo_joints):
    res, j, c = photo_joints
    for name in ("shoulder_left", "shoulder_right", "shoulder_center", "head"):
        assert c[name] > 0.9, f"{name} visibility {c[name]:.2f}"
    # the person's left shoulder is on the image's right ...
    assert res.pixels[MP_LANDMARKS.index("left_shoulder"), 0] > res.pixels[MP_LANDMARKS.index("right_shoulder"), 0]
    # ... and so on the sensor's right, which is keyclone -x
    assert j["shoulder_left"][0] < j["shoulder_center"][0] < j["shoulder_right"][0]
    width = np.linalg.norm(j["shoulder_right"] - j["shoulder_left"])
    assert 0.22 < width < 0.50, f"shoulder width {width:.2f} m"
    assert j["head"][1] > j["shoulder_center"][1] + 0.1  # y up
    assert j["shoulder_center"][1] > j["hip_center"][1] + 0.3


def test_photo_upper_arms_hang_down(photo_joints):
    _, j, _ = photo_joints
    down = j["hip_center"] - j["shoulder_center"]
    down /= np.linalg.norm(down)
    for side in ("left", "right"):
        upper = j[f"elbow_{side}"] - j[f"shoulder_{side}"]
        angle = np.degrees(np.arccos(np.clip(upper @ down / np.linalg.norm(upper), -1, 1)))
        assert angle < 35, f"{side} upper arm {angle:.0f} deg from the torso axis"
        assert j[f"elbow_{side}"][1] < j[f"shoulder_{side}"][1] - 0.15


def test_photo_angles_through_the_ik(photo_joints):
    import keyclone.kinematics as kin
    from keyclone.kinematics.joints import joint_index
    from keyclone.source.skeleton import Skeleton

    _, j, c = photo_joints
    pos = np.array([[j[n] for n in LIVE_JOINTS]])
    conf = np.array([[c[n] for n in LIVE_JOINTS]])
    a = kin.solve(Skeleton(pos, LIVE_JOINTS, np.zeros(1), conf, rate_hz=30.0)).angles_deg[0]
    for side in ("l", "r"):
        assert abs(a[joint_index(f"{side}_shoulder_roll")]) < 30  # arms at the sides, not raised sideways
        assert -10 < a[joint_index(f"{side}_shoulder_pitch")] < 45  # hanging, a little forward
        assert 0 < a[joint_index(f"{side}_elbow")] < 110  # bent (holding the helmet), not folded


def test_video_source_times_and_frames(video_path, photo_joints):
    from keyclone.source.live import open_live_source

    _, photo, _ = photo_joints
    with open_live_source(f"video:{video_path}", keep_images=True) as src:
        assert src.joint_names == LIVE_JOINTS
        assert src.rate_hz == pytest.approx(FPS)
        frames = list(src.frames())
        assert src.n_read == 8
    # frame 3 is blank: skipped, and the others keep their capture times
    assert [round(f.t_s, 6) for f in frames] == [0.0, 0.1, 0.2, 0.4, 0.5, 0.6, 0.7]
    for f in frames:
        assert f.positions_m.shape == (len(LIVE_JOINTS), 3) and f.confidence.shape == (len(LIVE_JOINTS),)
        assert f.image_rgb.shape == (512, 512, 3) and f.pixels.shape == (len(LIVE_JOINTS), 2)
        k = LIVE_JOINTS.index("shoulder_left")
        assert f.positions_m[k, 0] < f.positions_m[LIVE_JOINTS.index("shoulder_right"), 0]
        # the world pose is the photo's within a few cm (MP4 compression, the drift, tracking)
        for name in ("shoulder_left", "shoulder_right", "elbow_left", "elbow_right"):
            i = LIVE_JOINTS.index(name)
            assert np.linalg.norm(f.positions_m[i] - photo[name]) < 0.08, name
    # the drift of 2 px a frame shows in the joint pixels
    u = [f.pixels[LIVE_JOINTS.index("shoulder_center"), 0] for f in frames]
    assert u[-1] - u[0] == pytest.approx(2 * 7, abs=4)


def test_record_a_video_to_csv(video_path, tmp_path):
    from keyclone.cli.main import main

    out = tmp_path / "rec.csv"
    assert main(["record", "--source", f"video:{video_path}", "--out", str(out), "--seconds", "0.45"]) == 0
    lines = out.read_text().splitlines()
    assert lines[0].startswith("time_s,")
    assert len(lines) == 1 + 4  # frames at 0.0, 0.1, 0.2, 0.4 (0.3 is blank, 0.5 is past --seconds)
    header = lines[0].split(",")
    row = dict(zip(header, map(float, lines[-1].split(","))))
    assert row["time_s"] == pytest.approx(0.4)
    assert row["shoulder_left_x"] < row["shoulder_right_x"]


def test_record_preview_headless_is_skipped(video_path, tmp_path, monkeypatch):
    from keyclone.source.record import RecordConfig, run_record

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    err = io.StringIO()
    rc = run_record(
        RecordConfig(source=f"video:{video_path}", out=tmp_path / "p.csv", preview=True, max_frames=2),
        out=io.StringIO(),
        err=err,
    )
    assert rc == 0 and "preview skipped" in err.getvalue()


def test_video_frames_drive_the_streaming_ik(video_path):
    import keyclone.kinematics as kin
    from keyclone.kinematics.joints import joint_index
    from keyclone.source.live import open_live_source

    solver = kin.FrameSolver()  # what `keyclone stream --source video:...` does per frame
    with open_live_source(f"video:{video_path}") as src:
        angles = np.array([solver.step(f.positions_m, src.joint_names) for f in src.frames()])
    assert angles.shape == (7, 6) and np.isfinite(angles).all()
    for side in ("l", "r"):
        assert np.abs(angles[:, joint_index(f"{side}_shoulder_roll")]).max() < 30


def test_camera_branch_on_a_stand_in_device(video_path, monkeypatch):
    """camera:INDEX with OpenCV's device replaced by the video file (no webcam here)."""
    import cv2

    from keyclone.errors import HardwareError
    from keyclone.source.live import open_live_source

    real = cv2.VideoCapture
    opened = []

    def fake_capture(arg, *rest):
        opened.append(arg)
        return real(str(video_path)) if isinstance(arg, int) else real(arg, *rest)

    monkeypatch.setattr(cv2, "VideoCapture", fake_capture)
    frames = []
    with pytest.raises(HardwareError, match="camera 1 stopped delivering frames"):
        with open_live_source("camera:1", fps=10) as src:
            for f in src.frames():
                frames.append(f)
    assert opened == [1]
    assert len(frames) == 7  # the blank frame has no person
    t = [f.t_s for f in frames]
    assert t[0] >= 0 and all(b > a for a, b in zip(t, t[1:]))  # the monotonic clock, from the first grab


def test_missing_camera_is_a_hardware_error(monkeypatch):
    import cv2

    from keyclone.errors import HardwareError
    from keyclone.source.live import open_live_source

    class Closed:
        def __init__(self, *a):
            pass

        def isOpened(self):
            return False

        def set(self, *a):
            return False

        def release(self):
            pass

    monkeypatch.setattr(cv2, "VideoCapture", Closed)
    with pytest.raises(HardwareError, match="camera 7 did not open"):
        with open_live_source("camera:7"):
            pass


def test_a_corrupt_video_is_an_input_error(tmp_path):
    from keyclone.errors import InputError
    from keyclone.source.live import open_live_source

    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"\x00\x00\x00\x18ftypmp42" + b"not really a video" * 50)
    with pytest.raises(InputError) as e:
        with open_live_source(f"video:{bad}") as src:
            list(src.frames())
    assert str(bad) in str(e.value)


@pytest.fixture()
def virtual_display(monkeypatch):
    """A private Xvfb screen for the preview window; skips where Xvfb is not installed."""
    import shutil
    import subprocess

    exe = shutil.which("Xvfb")
    if exe is None:
        pytest.skip("Xvfb not installed (apt-get install xvfb): the preview window needs a screen")
    proc = subprocess.Popen(
        [exe, "-displayfd", "1", "-screen", "0", "800x600x24", "-nolisten", "tcp"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
    )
    try:
        number = proc.stdout.readline().decode().strip()
        if not number.isdigit():
            pytest.skip("Xvfb did not start")
        monkeypatch.setenv("DISPLAY", f":{number}")
        yield f":{number}"
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_record_preview_shows_frames_and_q_stops(video_path, tmp_path, virtual_display, monkeypatch):
    import cv2

    from keyclone.source.record import PREVIEW_WINDOW, RecordConfig, run_record

    shown = []
    real_imshow, real_waitkey = cv2.imshow, cv2.waitKey

    def spy_imshow(name, img):
        real_imshow(name, img)
        shown.append((name, img.shape, int((img == (0, 200, 0)).all(axis=2).sum())))

    def press_q_on_third(delay):
        real_waitkey(delay)
        return ord("q") if len(shown) >= 3 else -1

    monkeypatch.setattr(cv2, "imshow", spy_imshow)
    monkeypatch.setattr(cv2, "waitKey", press_q_on_third)
    out = tmp_path / "p.csv"
    rc = run_record(
        RecordConfig(source=f"video:{video_path}", out=out, preview=True), out=io.StringIO(), err=io.StringIO()
    )
    assert rc == 0
    assert [s[0] for s in shown] == [PREVIEW_WINDOW] * 3 and shown[0][1] == (512, 512, 3)
    assert all(s[2] > 0 for s in shown)  # green joint dots were drawn
    assert len(out.read_text().splitlines()) == 1 + 3  # q stopped the recording after the third frame
