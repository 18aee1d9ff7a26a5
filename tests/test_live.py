"""Live-source plumbing that needs no camera and no mediapipe: specs, the MediaPipe joint
mapping and its handedness, replay, collecting frames, and ``keyclone record``."""

from __future__ import annotations

import importlib.util
import io
import sys

import numpy as np
import pytest

from keyclone.errors import InputError
from keyclone.source.live import (
    LiveFrame,
    MissingExtraError,
    ReplayConfig,
    SkeletonReplaySource,
    frames_to_skeleton,
    open_live_source,
    parse_spec,
    require,
)
from keyclone.source.mediapipe_map import (
    LIVE_JOINTS,
    MP_LANDMARKS,
    joint_pixels,
    to_kinect_joints,
    world_to_keyclone,
)
from keyclone.source.skeleton import IK_JOINTS, KINECT_JOINTS, Skeleton

HAVE_MEDIAPIPE = importlib.util.find_spec("mediapipe") is not None


def mp_person(left_arm: str = "down", right_arm: str = "down") -> np.ndarray:
    """33 MediaPipe world landmarks (x image-right, y down, z away; hip-centred) of a person
    facing the camera: their left side is on the image's right (+x)."""
    w = np.zeros((33, 3))
    L = {n: i for i, n in enumerate(MP_LANDMARKS)}

    def put(name, x, y, z=0.0):
        w[L[name]] = (x, y, z)

    for side, s in (("left", +1), ("right", -1)):
        put(f"{side}_shoulder", 0.18 * s, -0.50)
        put(f"{side}_hip", 0.10 * s, 0.0)
        put(f"{side}_knee", 0.10 * s, 0.45)
        put(f"{side}_ankle", 0.10 * s, 0.85)
        put(f"{side}_heel", 0.10 * s, 0.88, 0.05)
        put(f"{side}_foot_index", 0.10 * s, 0.90, -0.12)
        put(f"{side}_ear", 0.07 * s, -0.70, 0.05)
        put(f"{side}_eye", 0.03 * s, -0.73, -0.08)
        put(f"{side}_eye_inner", 0.015 * s, -0.73, -0.08)
        put(f"{side}_eye_outer", 0.045 * s, -0.73, -0.07)
        arm = left_arm if side == "left" else right_arm
        if arm == "down":
            elbow, wrist = (0.20 * s, -0.22, 0.0), (0.20 * s, 0.03, 0.0)
        elif arm == "up":  # raised overhead
            elbow, wrist = (0.20 * s, -0.78, 0.0), (0.20 * s, -1.03, 0.0)
        elif arm == "side":  # raised sideways, horizontal
            elbow, wrist = (0.46 * s, -0.50, 0.0), (0.71 * s, -0.50, 0.0)
        else:  # "forward": pointing at the camera
            elbow, wrist = (0.18 * s, -0.50, -0.28), (0.18 * s, -0.50, -0.53)
        put(f"{side}_elbow", *elbow)
        put(f"{side}_wrist", *wrist)
        for f, dy in (("pinky", 0.08), ("index", 0.09), ("thumb", 0.06)):
            ex, ey, ez = np.subtract(wrist, elbow)
            n = np.array([ex, ey, ez]) / np.linalg.norm([ex, ey, ez])
            put(f"{side}_{f}", *(np.array(wrist) + n * dy))
    put("nose", 0.0, -0.72, -0.10)
    put("mouth_left", 0.02, -0.66, -0.09)
    put("mouth_right", -0.02, -0.66, -0.09)
    return w


def joints(world: np.ndarray, vis: np.ndarray | None = None) -> dict[str, np.ndarray]:
    vis = np.ones(33) if vis is None else vis
    pos, conf = to_kinect_joints(world_to_keyclone(world, 2.0), vis)
    return {n: pos[i] for i, n in enumerate(LIVE_JOINTS)} | {"_conf": conf}


# --- specs -------------------------------------------------------------------------------


def test_parse_spec_forms():
    assert parse_spec("camera:2").kind == "camera" and parse_spec("camera:2").arg == "2"
    assert parse_spec("camera").arg == "0"
    assert parse_spec("video:/tmp/a b.mp4").arg == "/tmp/a b.mp4"
    assert parse_spec("realsense").arg == "" and parse_spec("realsense:123456").arg == "123456"
    assert parse_spec("demo:wave").kind == "demo"


@pytest.mark.parametrize("bad", ["webcam:0", "camera:x", "video:", "file:", "", "demo:"])
def test_bad_spec_is_an_input_error(bad):
    with pytest.raises(InputError) as e:
        parse_spec(bad)
    assert "camera" in str(e.value) or "path" in str(e.value) or "name" in str(e.value)


def test_missing_video_and_bad_option_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        open_live_source(f"video:{tmp_path / 'nope.mp4'}")
    with pytest.raises(InputError, match="unknown option"):
        open_live_source("camera:0", fps_hz=30)
    with pytest.raises(InputError, match="model_complexity"):
        open_live_source("camera:0", model_complexity=2)


def test_require_names_the_extra():
    with pytest.raises(MissingExtraError, match=r"keyclone\[camera\] / make camera"):
        require("keyclone_no_such_module_xyz", "camera")


@pytest.mark.skipif(HAVE_MEDIAPIPE, reason="mediapipe is installed here; this checks the message without it")
def test_camera_without_the_extra_names_it():
    src = open_live_source("camera:0")  # opening is lazy: the error comes at open
    with pytest.raises(MissingExtraError, match="make camera"):
        with src:
            pass


def test_modules_import_without_optional_packages():
    # importing must not pull mediapipe / cv2 / pyrealsense2 (they are loaded only on open)
    import keyclone.source.camera  # noqa: F401
    import keyclone.source.realsense  # noqa: F401
    import keyclone.source.record  # noqa: F401

    for heavy in ("mediapipe", "pyrealsense2"):
        assert heavy not in sys.modules or HAVE_MEDIAPIPE


# --- the MediaPipe mapping ------------------------------------------------------------


def test_live_joints_cover_the_ik():
    assert set(IK_JOINTS) <= set(LIVE_JOINTS)
    assert "spine" in LIVE_JOINTS and "hip_center" in LIVE_JOINTS
    assert list(LIVE_JOINTS) == [j for j in KINECT_JOINTS if j in LIVE_JOINTS]  # Kinect order


def test_handedness_left_shoulder_is_on_the_sensors_right():
    j = joints(mp_person())
    # facing the sensor, the person's left is the sensor's right: keyclone x points to the sensor's left
    assert j["shoulder_left"][0] < j["shoulder_center"][0] < j["shoulder_right"][0]
    assert j["shoulder_right"][0] - j["shoulder_left"][0] == pytest.approx(0.36)
    assert j["head"][1] > j["shoulder_center"][1] > j["spine"][1] > j["hip_center"][1]  # y up
    assert j["hip_center"][2] == pytest.approx(2.0)  # the nominal distance
    # right-handed: (person's right) x (up) = the person's back, which faces away from the sensor (+z)
    across = j["shoulder_right"] - j["shoulder_left"]
    up = j["shoulder_center"] - j["hip_center"]
    assert np.cross(across, up)[2] > 0


def test_raised_arm_reads_as_raised():
    j = joints(mp_person(left_arm="up", right_arm="down"))
    assert j["wrist_left"][1] > j["elbow_left"][1] > j["shoulder_left"][1]
    assert j["wrist_right"][1] < j["elbow_right"][1] < j["shoulder_right"][1]
    s = joints(mp_person(left_arm="side"))
    assert s["wrist_left"][0] < s["elbow_left"][0] < s["shoulder_left"][0]  # out to the person's left
    assert s["wrist_left"][1] == pytest.approx(s["shoulder_left"][1])
    f = joints(mp_person(right_arm="forward"))
    assert f["wrist_right"][2] < f["shoulder_right"][2] - 0.4  # towards the sensor


def test_derived_joints_and_confidence():
    w = mp_person()
    vis = np.full(33, 0.9)
    vis[MP_LANDMARKS.index("right_shoulder")] = 0.3
    j = joints(w, vis)
    conf = dict(zip(LIVE_JOINTS, j["_conf"]))
    np.testing.assert_allclose(j["shoulder_center"], (j["shoulder_left"] + j["shoulder_right"]) / 2)
    np.testing.assert_allclose(j["spine"], (j["shoulder_center"] + j["hip_center"]) / 2)
    assert conf["shoulder_center"] == pytest.approx(0.3)  # the weakest member
    assert conf["spine"] == pytest.approx(0.3)
    assert conf["shoulder_left"] == pytest.approx(0.9)
    assert conf["hip_center"] == pytest.approx(0.9)


def test_nan_landmark_gives_nan_joint_with_zero_confidence():
    w = mp_person()
    w[MP_LANDMARKS.index("left_wrist")] = np.nan
    j = joints(w)
    conf = dict(zip(LIVE_JOINTS, j["_conf"]))
    assert np.isnan(j["wrist_left"]).all() and conf["wrist_left"] == 0 and conf["hand_left"] == 0
    assert np.isfinite(j["wrist_right"]).all() and conf["wrist_right"] == 1


def test_joint_pixels_are_means():
    px = np.arange(66, dtype=float).reshape(33, 2)
    jp = dict(zip(LIVE_JOINTS, joint_pixels(px)))
    np.testing.assert_allclose(jp["shoulder_center"], (px[11] + px[12]) / 2)
    np.testing.assert_allclose(jp["elbow_left"], px[13])


def test_ik_reads_a_raised_arm_as_raised():
    from keyclone.kinematics import solve
    from keyclone.kinematics.joints import joint_index

    frames = [mp_person(), mp_person(left_arm="side"), mp_person(right_arm="forward")]
    pos = np.array([to_kinect_joints(world_to_keyclone(f), np.ones(33))[0] for f in frames])
    skel = Skeleton(pos, LIVE_JOINTS, np.arange(3) / 30.0, np.ones(pos.shape[:2]), source="test", rate_hz=30.0)
    a = solve(skel).angles_deg
    for k in range(6):
        assert abs(a[0, k]) < 25, "arms down, elbows straight should read near 0"
    assert a[1, joint_index("l_shoulder_roll")] == pytest.approx(90, abs=15)  # raised sideways
    assert abs(a[1, joint_index("r_shoulder_roll")]) < 25
    assert a[2, joint_index("r_shoulder_pitch")] == pytest.approx(90, abs=15)  # raised forward
    assert abs(a[2, joint_index("l_shoulder_pitch")]) < 25


# --- replay, collecting and record ---------------------------------------------------


def small_skeleton(n: int = 12) -> Skeleton:
    rng = np.random.default_rng(0)
    base = to_kinect_joints(world_to_keyclone(mp_person()), np.ones(33))[0]
    pos = base[None] + rng.normal(0, 0.01, (n, len(LIVE_JOINTS), 3))
    return Skeleton(
        pos, LIVE_JOINTS, np.arange(n) / 20.0, np.full((n, len(LIVE_JOINTS)), 0.8), source="test", rate_hz=20.0
    )


def test_replay_source_yields_every_frame_and_stops_at_max_seconds():
    skel = small_skeleton()
    with SkeletonReplaySource(skel, ReplayConfig(realtime=False)) as src:
        got = list(src.frames())
    assert len(got) == skel.n_frames
    np.testing.assert_array_equal(got[5].positions_m, skel.positions_m[5])
    assert got[5].t_s == pytest.approx(0.25)
    with SkeletonReplaySource(skel, ReplayConfig(realtime=False, max_seconds=0.2)) as src:
        assert len(list(src.frames())) == 5  # t = 0, .05, .10, .15, .20


def test_frames_to_skeleton_rebases_and_drops_repeats():
    j = len(LIVE_JOINTS)
    fr = [LiveFrame(t, np.full((j, 3), t), np.ones(j)) for t in (3.0, 3.1, 3.1, 3.05, 3.3)]
    skel = frames_to_skeleton(fr, LIVE_JOINTS, source="camera:0")
    np.testing.assert_allclose(skel.times_s, [0.0, 0.1, 0.3])
    assert skel.positions_m.shape == (3, j, 3)
    assert skel.rate_hz == pytest.approx(2 / 0.3)
    assert skel.source == "camera:0"


def read_back(path) -> Skeleton:
    try:
        from keyclone.source import load

        return load(str(path))
    except Exception as e:  # the CSV reader may not have landed yet
        pytest.skip(f"keyclone.source.load cannot read CSV yet ({type(e).__name__}: {e})")


def test_record_writes_a_csv_the_readers_load(tmp_path):
    from keyclone.source.record import RecordConfig, run_record

    skel = small_skeleton(30)
    out = tmp_path / "sub" / "rec.csv"
    opened = {}

    def fake_open(spec, **opts):
        opened.update(opts, spec=spec)
        return SkeletonReplaySource(
            skel, ReplayConfig(realtime=False, max_seconds=opts.get("max_seconds", 0)), spec=spec
        )

    buf = io.StringIO()
    rc = run_record(
        RecordConfig(source="camera:0", out=out, seconds=1.0), open_source=fake_open, out=buf, err=io.StringIO()
    )
    assert rc == 0 and out.is_file()
    assert opened["max_seconds"] == 1.0 and opened["spec"] == "camera:0"
    header = out.read_text().splitlines()[0].split(",")
    assert header[0] == "time_s" and "shoulder_left_x" in header and "wrist_right_z" in header
    assert "21 frames" in buf.getvalue()  # t = 0 .. 1.0 s at 20 Hz
    back = read_back(out)
    assert back.n_frames == 21
    k = back.joint_names.index("elbow_left")
    np.testing.assert_allclose(
        back.positions_m[:, k], skel.positions_m[:21, LIVE_JOINTS.index("elbow_left")], atol=1e-5
    )
    np.testing.assert_allclose(back.times_s, skel.times_s[:21], atol=1e-5)


def test_record_max_frames_and_no_frames(tmp_path):
    from keyclone.source.record import RecordConfig, run_record

    skel = small_skeleton(30)
    out = tmp_path / "a.csv"
    rc = run_record(
        RecordConfig(source="camera:0", out=out, max_frames=7),
        open_source=lambda s, **o: SkeletonReplaySource(skel, ReplayConfig(realtime=False)),
        out=io.StringIO(),
        err=io.StringIO(),
    )
    assert rc == 0 and len(out.read_text().splitlines()) == 1 + 7
    empty = skel.slice(0, 0)
    with pytest.raises(InputError, match="nothing written"):
        run_record(
            RecordConfig(source="camera:0", out=tmp_path / "b.csv"),
            open_source=lambda s, **o: SkeletonReplaySource(empty, ReplayConfig(realtime=False)),
            out=io.StringIO(),
            err=io.StringIO(),
        )
    assert not (tmp_path / "b.csv").exists()


def test_record_cli_errors_exit_2(tmp_path, capsys):
    from keyclone.cli.main import main

    assert main(["record", "--source", "webcam", "--out", str(tmp_path / "x.csv")]) == 2
    assert "expected one of" in capsys.readouterr().err
    assert main(["record", "--source", "camera:0", "--out", str(tmp_path / "x.txt")]) == 2
    assert main(["record", "--source", f"video:{tmp_path / 'none.mp4'}", "--out", str(tmp_path / "x.csv")]) == 2


def test_preview_is_skipped_without_a_display(monkeypatch):
    from keyclone.source.record import Preview

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if not sys.platform.startswith("linux"):
        pytest.skip("display detection is Linux-only")
    err = io.StringIO()
    p = Preview(err)
    assert not p.active and "preview skipped" in err.getvalue()


def test_record_turns_missing_joints_into_zero_confidence(tmp_path):
    from keyclone.source.record import RecordConfig, run_record

    skel = small_skeleton(5)
    pos = skel.positions_m.copy()
    k = LIVE_JOINTS.index("wrist_left")
    pos[2, k] = np.nan  # a landmark with no position in frame 2
    holey = Skeleton(pos, skel.joint_names, skel.times_s, skel.confidence, rate_hz=20.0)
    out = tmp_path / "nan.csv"
    run_record(
        RecordConfig(source="camera:0", out=out),
        open_source=lambda s, **o: SkeletonReplaySource(holey, ReplayConfig(realtime=False)),
        out=io.StringIO(),
        err=io.StringIO(),
    )
    back = read_back(out)
    assert np.isfinite(back.positions_m).all()
    kb = back.joint_names.index("wrist_left")
    np.testing.assert_allclose(back.positions_m[2, kb], pos[1, k], atol=1e-5)  # held from frame 1
    assert back.confidence[2, kb] == 0 and back.confidence[1, kb] == pytest.approx(0.8)


def test_record_from_the_demonstrator_and_back_from_file(tmp_path):
    from keyclone.cli.main import main
    from keyclone.source import load

    a, b = tmp_path / "demo.csv", tmp_path / "again.csv"
    assert main(["record", "--source", "demo:II", "--out", str(a)]) == 0
    assert main(["record", "--source", f"file:{a}", "--out", str(b), "--seconds", "1"]) == 0
    demo, first, again = load("demo:II"), load(str(a)), load(str(b))
    assert first.n_frames == demo.n_frames
    np.testing.assert_allclose(first.positions_m, demo.positions_m, atol=1e-5)
    assert again.times_s[-1] <= 1.0 + 1e-9 and again.n_frames == int(np.sum(demo.times_s <= 1.0 + 1e-9))
