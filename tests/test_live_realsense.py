"""The RealSense source's device code against a fake pyrealsense2 module (no camera, no SDK).

The fake implements only the calls the source makes (config / pipeline / align /
frames / intrinsics), so this checks the glue: streams requested, depth scale, colour
intrinsics, alignment, timestamps, errors. It cannot show that the real SDK behaves
as the fake does: see docs/camera.md.
"""

from __future__ import annotations

import types

import numpy as np
import pytest

from keyclone.errors import HardwareError
from keyclone.source.camera import PoseResult
from keyclone.source.lifting import Intrinsics, LiftConfig, optical_to_keyclone
from keyclone.source.mediapipe_map import LIVE_JOINTS, to_kinect_joints
from keyclone.source.realsense import RealSenseConfig, RealSenseSource, rgbd_to_joints
from test_lifting import project_optical
from test_live import mp_person  # tests/ is on sys.path (pytest rootdir insertion)

W, H = 320, 240
INTR = Intrinsics(W, H, fx=300.0, fy=300.0, cx=160.0, cy=120.0)
DEPTH_SCALE = 0.001


def person_optical(left_arm="down") -> np.ndarray:
    """33 landmarks in optical axes, hips 2.2 m in front of the camera."""
    return mp_person(left_arm=left_arm) + np.array([0.0, 0.0, 2.2])


def render(points_opt: np.ndarray, holes: tuple[int, ...] = ()) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of the landmarks and a z16 depth image: a 7x7 patch at each landmark's depth, wall at 4 m."""
    px = project_optical(points_opt, INTR)
    depth = np.full((H, W), 4000, dtype=np.uint16)
    order = np.argsort(-points_opt[:, 2])  # far first, near ones drawn over them
    for k in order:
        u, v = np.round(px[k]).astype(int)
        if 0 <= u < W and 0 <= v < H:
            depth[max(v - 3, 0) : v + 4, max(u - 3, 0) : u + 4] = round(points_opt[k, 2] / DEPTH_SCALE)
    for k in holes:
        u, v = np.round(px[k]).astype(int)
        assert 4 <= u < W - 4 and 4 <= v < H - 4, "put holes inside the image"
        depth[v - 4 : v + 5, u - 4 : u + 5] = 0
    return px, depth


class FakeEstimator:
    """Stands in for MediaPipe: returns the pixels the test rendered for the current frame."""

    def __init__(self, script):
        self.script = script  # list of (pixels | None) per frame, consumed in order
        self.closed = False

    def process(self, rgb):
        assert rgb.shape == (H, W, 3)
        px = self.script.pop(0)
        if px is None:
            return None
        return PoseResult(world_m=np.zeros((33, 3)), pixels=px, visibility=np.ones(33))

    def close(self):
        self.closed = True


def fake_rs(framesets, calls):
    """A module with the pyrealsense2 names the source uses. ``framesets``: (t_ms, depth) or an exception."""
    rs = types.SimpleNamespace()
    rs.stream = types.SimpleNamespace(color="color", depth="depth")
    rs.camera_info = types.SimpleNamespace(serial_number="serial_number")
    device = types.SimpleNamespace(get_info=lambda what: {"serial_number": "123"}[what])
    rs.context = lambda: types.SimpleNamespace(query_devices=lambda: [device] if framesets is not None else [])
    rs.format = types.SimpleNamespace(rgb8="rgb8", z16="z16")

    class Frame:
        def __init__(self, data, intr=None):
            self._data = data
            self.profile = types.SimpleNamespace(as_video_stream_profile=lambda: types.SimpleNamespace(intrinsics=intr))

        def get_data(self):
            return self._data

        def __bool__(self):
            return self._data is not None

    class Frameset:
        def __init__(self, t_ms, depth):
            self.t_ms, self.depth = t_ms, depth
            self.aligned = False

        def get_timestamp(self):
            return self.t_ms

        def get_depth_frame(self):
            assert self.aligned, "depth must be aligned to colour before use"
            return Frame(self.depth)

        def get_color_frame(self):
            rs_intr = types.SimpleNamespace(
                width=W, height=H, fx=INTR.fx, fy=INTR.fy, ppx=INTR.cx, ppy=INTR.cy, model="none", coeffs=[0.0] * 5
            )
            return Frame(np.zeros((H, W, 3), dtype=np.uint8), rs_intr)

    class config:
        def enable_device(self, serial):
            calls.append(("device", serial))

        def enable_stream(self, stream, w, h, fmt, fps):
            calls.append(("stream", stream, w, h, fmt, fps))

    class pipeline:
        def __init__(self, ctx=None):
            pass

        def start(self, cfg):
            calls.append(("start",))
            sensor = types.SimpleNamespace(get_depth_scale=lambda: DEPTH_SCALE)
            device = types.SimpleNamespace(first_depth_sensor=lambda: sensor)
            return types.SimpleNamespace(get_device=lambda: device)

        def wait_for_frames(self, timeout_ms):
            item = framesets.pop(0)
            if isinstance(item, Exception):
                raise item
            return Frameset(*item)

        def stop(self):
            calls.append(("stop",))

    class align:
        def __init__(self, to):
            assert to == "color"

        def process(self, fs):
            fs.aligned = True
            return fs

    rs.config, rs.pipeline, rs.align = config, pipeline, align
    return rs


def expected_joints(points_opt):
    return to_kinect_joints(optical_to_keyclone(points_opt), np.ones(33))


def test_rgbd_to_joints_recovers_the_person():
    pts = person_optical(left_arm="side")
    px, depth = render(pts)
    pos, conf = rgbd_to_joints(px, np.ones(33), depth, INTR, LiftConfig())
    exp, _ = expected_joints(pts)
    for name in ("shoulder_left", "shoulder_right", "elbow_left", "wrist_left", "wrist_right", "hip_center"):
        i = LIVE_JOINTS.index(name)
        np.testing.assert_allclose(pos[i], exp[i], atol=0.003, err_msg=name)
        assert conf[i] == pytest.approx(1.0)
    j = dict(zip(LIVE_JOINTS, pos))
    assert j["shoulder_left"][0] < j["shoulder_right"][0]  # left is on the sensor's right
    assert j["wrist_left"][0] < j["elbow_left"][0] < j["shoulder_left"][0]  # arm out to the person's left


def test_source_end_to_end_with_a_fake_sdk():
    pts = person_optical()
    px, depth = render(pts)
    px2, depth2 = render(person_optical(left_arm="up"), holes=(16,))  # no depth at the right wrist
    calls: list = []
    framesets = [(1000.0, depth), (1033.3, depth), (1066.7, depth2), (1100.0, depth)]
    rs = fake_rs(framesets, calls)
    est = FakeEstimator([px, None, px2, px])  # nobody found in the 2nd frame
    src = RealSenseSource(
        RealSenseConfig(serial="123", width=W, height=H, fps=30, max_seconds=0.09), estimator=est, rs_module=rs
    )
    with src:
        frames = list(src.frames())
    assert ("device", "123") in calls
    assert ("stream", "color", W, H, "rgb8", 30) in calls and ("stream", "depth", W, H, "z16", 30) in calls
    assert calls[-1] == ("stop",) and est.closed
    assert src.spec == "realsense:123" and src.joint_names == LIVE_JOINTS
    assert [round(f.t_s, 4) for f in frames] == [0.0, 0.0667]  # device time; frame 2 had no person, 4 is past 0.09 s
    exp, _ = expected_joints(pts)
    np.testing.assert_allclose(
        frames[0].positions_m[LIVE_JOINTS.index("elbow_right")], exp[LIVE_JOINTS.index("elbow_right")], atol=0.003
    )
    c = dict(zip(LIVE_JOINTS, frames[1].confidence))
    assert c["wrist_right"] == 0 and c["hand_right"] == 0 and c["elbow_right"] == pytest.approx(1.0)
    assert c["wrist_left"] == 0  # the raised hand is above the top of the image
    assert c["elbow_left"] == pytest.approx(1.0)
    p = dict(zip(LIVE_JOINTS, frames[1].positions_m))
    assert p["elbow_left"][1] > p["shoulder_left"][1]  # the raised arm reads as raised


def test_timeouts_and_start_failures_are_hardware_errors():
    calls: list = []
    rs = fake_rs([RuntimeError("Frame didn't arrive within 5000")], calls)
    src = RealSenseSource(RealSenseConfig(width=W, height=H), estimator=FakeEstimator([]), rs_module=rs)
    with pytest.raises(HardwareError, match="no frames"):
        with src:
            list(src.frames())
    assert ("stop",) in calls

    rs = fake_rs([], [])

    def bad_start(self, cfg):
        raise RuntimeError("No device connected")

    rs.pipeline.start = bad_start
    with pytest.raises(HardwareError, match="could not start a RealSense camera"):
        RealSenseSource(RealSenseConfig(), estimator=FakeEstimator([]), rs_module=rs).open()
    with pytest.raises(HardwareError, match="no RealSense with serial 999; connected: 123"):
        RealSenseSource(RealSenseConfig(serial="999"), estimator=FakeEstimator([]), rs_module=rs).open()
    with pytest.raises(HardwareError, match="no RealSense camera found"):
        RealSenseSource(RealSenseConfig(), estimator=FakeEstimator([]), rs_module=fake_rs(None, [])).open()


def test_frames_without_any_depth_are_skipped():
    pts = person_optical()
    px, _ = render(pts)
    empty = np.zeros((H, W), dtype=np.uint16)
    calls: list = []
    rs = fake_rs([(0.0, empty), (33.0, empty)], calls)
    src = RealSenseSource(
        RealSenseConfig(width=W, height=H, max_seconds=0.01), estimator=FakeEstimator([px, px]), rs_module=rs
    )
    with src:
        assert list(src.frames()) == []
    assert src.n_read == 1 and src.n_detected == 0


def test_config_validation():
    with pytest.raises(ValueError):
        RealSenseConfig(window_px=4)
    with pytest.raises(ValueError):
        RealSenseConfig(fps=0)


def _real_rs():
    try:
        import pyrealsense2 as rs
    except ImportError as e:  # not installed, or libusb-1.0 missing
        pytest.skip(f"pyrealsense2 does not import here ({e}); `make camera` + apt-get install libusb-1.0-0")
    return rs


def test_real_sdk_names_the_source_uses_exist():
    rs = _real_rs()
    for name in ("config", "pipeline", "align", "context"):
        assert hasattr(rs, name)
    assert hasattr(rs.stream, "color") and hasattr(rs.stream, "depth")
    assert hasattr(rs.format, "rgb8") and hasattr(rs.format, "z16")
    for attr in ("width", "height", "fx", "fy", "ppx", "ppy"):
        assert hasattr(rs.intrinsics, attr)
    for meth in ("start", "stop", "wait_for_frames"):
        assert hasattr(rs.pipeline, meth)


def test_real_sdk_without_a_camera_is_a_hardware_error():
    rs = _real_rs()
    if len(rs.context().query_devices()):
        pytest.skip("a RealSense is plugged in: this test checks the no-device message")
    src = RealSenseSource(RealSenseConfig(), estimator=FakeEstimator([]))
    with pytest.raises(HardwareError, match="no RealSense camera found"):
        src.open()


class SoftwareRig:
    """Real pyrealsense2 frames from a software device (no camera) behind a pipeline-shaped shim.

    A software device cannot drive an ``rs.pipeline``, so ``pipeline``/``config``/``context``
    are shims; everything the frames go through is the real SDK: the depth sensor's
    depth units, ``rs.align(rs.stream.color)``, composite framesets, profiles and
    their intrinsics, ``get_data`` and timestamps. The depth camera has other
    intrinsics than the colour camera, so the source only gets it right if it uses
    the aligned depth and the colour intrinsics.
    """

    DEPTH_INTR = Intrinsics(W, H, fx=250.0, fy=250.0, cx=158.0, cy=122.0)

    def __init__(self, rs, depth_images: list[np.ndarray], t0_ms: float = 5000.0):
        self.rs = rs
        self.sdev = rs.software_device()
        self.dsen, self.csen = self.sdev.add_sensor("Depth"), self.sdev.add_sensor("Color")

        def vstream(kind, fmt, bpp, uid, k: Intrinsics):
            i = rs.intrinsics()
            i.width, i.height, i.fx, i.fy, i.ppx, i.ppy = k.width, k.height, k.fx, k.fy, k.cx, k.cy
            i.model, i.coeffs = rs.distortion.none, [0.0] * 5
            vs = rs.video_stream()
            vs.type, vs.fmt, vs.width, vs.height, vs.fps, vs.bpp, vs.index, vs.uid = kind, fmt, W, H, 30, bpp, 0, uid
            vs.intrinsics = i
            return vs

        self.dprof = self.dsen.add_video_stream(vstream(rs.stream.depth, rs.format.z16, 2, 0, self.DEPTH_INTR))
        self.dsen.add_read_only_option(rs.option.depth_units, DEPTH_SCALE)
        self.cprof = self.csen.add_video_stream(vstream(rs.stream.color, rs.format.rgb8, 3, 1, INTR))
        ext = rs.extrinsics()
        ext.rotation, ext.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0]
        self.dprof.register_extrinsics_to(self.cprof, ext)
        self.dq, self.cq, self.out = rs.frame_queue(4, True), rs.frame_queue(4, True), rs.frame_queue(4, True)
        self.dsen.open(self.dprof)
        self.csen.open(self.cprof)
        self.dsen.start(self.dq)
        self.csen.start(self.cq)
        self._pending: list = []
        self.block = rs.processing_block(lambda f, src: src.frame_ready(src.allocate_composite_frame(self._pending)))
        self.block.start(self.out)
        self.images = list(depth_images)
        self.t0_ms, self.k, self._keep = t0_ms, 0, []

    def _push(self, sensor, queue, prof, arr, bpp):
        f = self.rs.software_video_frame()
        a = np.ascontiguousarray(arr).copy()
        self._keep.append(a)  # the SDK keeps a pointer to the pixels
        f.pixels, f.stride, f.bpp = a, W * bpp, bpp
        f.timestamp, f.frame_number = self.t0_ms + 1000.0 * self.k / 30, self.k
        f.domain = self.rs.timestamp_domain.hardware_clock
        f.profile = prof.as_video_stream_profile()
        sensor.on_video_frame(f)
        return queue.wait_for_frame(2000)

    def wait_for_frames(self, timeout_ms):
        if not self.images:
            raise RuntimeError(f"Frame didn't arrive within {timeout_ms}")
        depth = self.images.pop(0)
        d = self._push(self.dsen, self.dq, self.dprof, depth, 2)
        c = self._push(self.csen, self.cq, self.cprof, np.zeros((H, W, 3), np.uint8), 3)
        self.k += 1
        self._pending[:] = [d, c]
        self.block.invoke(d)
        return self.out.wait_for_frame(timeout_ms).as_frameset()

    def module(self):
        rs, rig = self.rs, self
        shim = types.SimpleNamespace(stream=rs.stream, format=rs.format, align=rs.align, camera_info=rs.camera_info)
        dev = types.SimpleNamespace(get_info=lambda what: "sw-1")
        shim.context = lambda: types.SimpleNamespace(query_devices=lambda: [dev])

        class config:
            def enable_device(self, serial):
                pass

            def enable_stream(self, *a):
                pass

        class pipeline:
            def __init__(self, ctx=None):
                pass

            def start(self, cfg):
                return types.SimpleNamespace(get_device=lambda: rig.sdev)  # the real device: real depth units

            def wait_for_frames(self, timeout_ms):
                return rig.wait_for_frames(timeout_ms)

            def stop(self):
                pass

        shim.config, shim.pipeline = config, pipeline
        return shim


def render_in_depth_camera(points_opt: np.ndarray) -> np.ndarray:
    """z16 depth of the landmarks as 11x11 patches in the DEPTH camera's own pixels."""
    k = SoftwareRig.DEPTH_INTR
    px = project_optical(points_opt, k)
    depth = np.full((H, W), 4000, dtype=np.uint16)
    for i in np.argsort(-points_opt[:, 2]):
        u, v = np.round(px[i]).astype(int)
        if 0 <= u < W and 0 <= v < H:
            depth[max(v - 5, 0) : v + 6, max(u - 5, 0) : u + 6] = round(points_opt[i, 2] / DEPTH_SCALE)
    return depth


def test_real_sdk_align_and_frames_through_the_source():
    rs = _real_rs()
    pts = person_optical(left_arm="side")
    pts_up = person_optical(left_arm="up")
    rig = SoftwareRig(rs, [render_in_depth_camera(pts), render_in_depth_camera(pts_up)])
    est = FakeEstimator([project_optical(pts, INTR), project_optical(pts_up, INTR)])  # pixels on the COLOUR image
    src = RealSenseSource(RealSenseConfig(width=W, height=H), estimator=est, rs_module=rig.module())
    frames = []
    with pytest.raises(HardwareError, match="no frames"):  # the rig runs dry after two framesets
        with src:
            for f in src.frames():
                frames.append(f)
    assert src._depth_scale_m == pytest.approx(DEPTH_SCALE)
    assert [round(f.t_s, 4) for f in frames] == [0.0, 0.0333]
    for f, p in zip(frames, (pts, pts_up)):
        exp, _ = expected_joints(p)
        for name in ("shoulder_left", "shoulder_right", "elbow_left", "elbow_right", "hip_center"):
            i = LIVE_JOINTS.index(name)
            np.testing.assert_allclose(f.positions_m[i], exp[i], atol=0.01, err_msg=name)
            assert f.confidence[i] > 0.9, name
