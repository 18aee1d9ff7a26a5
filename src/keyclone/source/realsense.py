"""Intel RealSense source (``realsense[:SERIAL]``): MediaPipe landmarks on the colour image lifted with the
aligned depth (docs/camera.md). pyrealsense2 and mediapipe are imported only through ``livebase.require``."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from ..errors import HardwareError
from .lifting import Intrinsics, LiftConfig, lift_landmarks
from .livebase import LiveFrame, LiveSource, require
from .mediapipe_map import LIVE_JOINTS, joint_pixels, to_kinect_joints


@dataclass(frozen=True)
class RealSenseConfig:
    """Options of the ``realsense`` source (``open_live_source("realsense:SERIAL", **opts)``)."""

    serial: str = ""  # device serial number ("" = the first device found)
    width: int = 640  # colour and depth width in pixels
    height: int = 480  # colour and depth height in pixels
    fps: int = 30  # stream rate (a rate both streams support at this size)
    timeout_ms: int = 5000  # wait_for_frames timeout before the camera counts as lost
    max_seconds: float = 0.0  # stop after this much device time, person or not (0 = no limit)
    window_px: int = 5  # depth window side around each landmark (odd)
    min_depth_m: float = 0.2  # nearer depth readings are rejected
    max_depth_m: float = 6.0  # farther depth readings are rejected
    outlier_m: float = 0.10  # depth samples this far from the window median are dropped
    depth_offset_m: float = 0.0  # added to surface depth (a joint centre lies behind the skin)
    min_detection_confidence: float = 0.5  # MediaPipe person detector threshold
    min_tracking_confidence: float = 0.5  # MediaPipe tracker threshold
    keep_images: bool = False  # attach the colour image and joint pixels to each frame (preview)

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0 or self.fps <= 0:
            raise ValueError(f"width, height and fps must be > 0, got {self.width}x{self.height}@{self.fps}")
        if self.timeout_ms <= 0 or self.max_seconds < 0:
            raise ValueError("timeout_ms must be > 0 and max_seconds >= 0")
        self.lift_config(0.001)  # validates the depth fields

    def lift_config(self, depth_scale_m: float) -> LiftConfig:
        keys = ("window_px", "min_depth_m", "max_depth_m", "outlier_m", "depth_offset_m")
        return LiftConfig(depth_scale_m=depth_scale_m, **{k: getattr(self, k) for k in keys})


def rgbd_to_joints(
    pixels33: np.ndarray, visibility33: np.ndarray, depth: np.ndarray, intr: Intrinsics, cfg: LiftConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Pure: 33 landmark pixels + visibility, aligned depth, intrinsics -> (LIVE_JOINTS, 3), (LIVE_JOINTS,)."""
    pts, conf = lift_landmarks(pixels33, visibility33, depth, intr, cfg)
    return to_kinect_joints(pts, conf)


class RealSenseSource(LiveSource):
    """A RealSense colour + aligned depth pipeline feeding the pose estimator and the lifting."""

    joint_names = LIVE_JOINTS

    def __init__(self, cfg: RealSenseConfig = RealSenseConfig(), *, estimator=None, rs_module=None, context=None):
        self.cfg, self.spec, self.rate_hz = cfg, "realsense" + (f":{cfg.serial}" if cfg.serial else ""), float(cfg.fps)
        self._estimator = estimator  # anything with process(rgb) -> PoseResult | None
        self._rs = rs_module  # the pyrealsense2 module (tests hand in a fake)
        self._context = context  # an rs.context (tests hand in one holding a software device)
        self._pipeline = None
        self.n_read = 0  # framesets read
        self.n_detected = 0  # framesets with a person and some depth

    def open(self) -> None:
        if self._pipeline is not None:
            return
        rs = self._rs or require("pyrealsense2", "realsense")
        c = self.cfg
        if self._estimator is None:
            from .camera import PoseConfig, PoseEstimator

            keys = ("min_detection_confidence", "min_tracking_confidence")  # MediaPipe's thresholds
            self._estimator = PoseEstimator(PoseConfig(**{k: getattr(c, k) for k in keys}))
        ctx = self._context if self._context is not None else rs.context()
        serials = [d.get_info(rs.camera_info.serial_number) for d in ctx.query_devices()]
        if not serials:
            raise HardwareError(
                "no RealSense camera found: check the USB 3 cable and port, and that "
                "rs-enumerate-devices (librealsense tools) lists it"
            )
        if c.serial and c.serial not in serials:
            raise HardwareError(f"no RealSense with serial {c.serial}; connected: {', '.join(serials)}")
        config = rs.config()
        if c.serial:
            config.enable_device(c.serial)
        config.enable_stream(rs.stream.color, c.width, c.height, rs.format.rgb8, c.fps)
        config.enable_stream(rs.stream.depth, c.width, c.height, rs.format.z16, c.fps)
        pipeline = rs.pipeline(ctx)
        try:
            profile = pipeline.start(config)
        except RuntimeError as e:
            who = f"RealSense {c.serial}" if c.serial else "a RealSense camera"
            raise HardwareError(
                f"could not start {who} at {c.width}x{c.height}@{c.fps} (colour rgb8 + depth z16): {e}; "
                "check the USB 3 connection, the serial (rs-enumerate-devices) and the stream size"
            ) from e
        self._depth_scale_m = float(profile.get_device().first_depth_sensor().get_depth_scale())
        self._align, self._pipeline = rs.align(rs.stream.color), pipeline
        self._lift = c.lift_config(self._depth_scale_m)
        self._intr: Intrinsics | None = None

    def close(self) -> None:
        if self._pipeline is not None:
            try:
                self._pipeline.stop()
            finally:
                self._pipeline = None
        est, self._estimator = self._estimator, None
        if est is not None and hasattr(est, "close"):
            est.close()

    def frames(self) -> Iterator[LiveFrame]:
        self.open()
        t0_ms = None
        while True:
            try:
                frameset = self._pipeline.wait_for_frames(self.cfg.timeout_ms)
            except RuntimeError as e:
                raise HardwareError(
                    f"{self.spec}: no frames for {self.cfg.timeout_ms} ms ({e}); "
                    "check the cable and that no other program holds the camera"
                ) from e
            aligned = self._align.process(frameset)
            depth_f, color_f = aligned.get_depth_frame(), aligned.get_color_frame()
            if not depth_f or not color_f:
                continue
            t_ms = float(frameset.get_timestamp())
            t0_ms = t_ms if t0_ms is None else t0_ms
            t = (t_ms - t0_ms) / 1000.0
            if self.cfg.max_seconds and t > self.cfg.max_seconds:
                return
            self.n_read += 1
            if self._intr is None:  # depth is aligned to colour: the colour intrinsics hold for both
                i = color_f.profile.as_video_stream_profile().intrinsics
                self._intr = Intrinsics(
                    int(i.width), int(i.height), float(i.fx), float(i.fy), float(i.ppx), float(i.ppy)
                )
            rgb, depth = np.asanyarray(color_f.get_data()), np.asanyarray(depth_f.get_data())
            res = self._estimator.process(rgb)
            if res is None:
                continue
            pos, conf = rgbd_to_joints(res.pixels, res.visibility, depth, self._intr, self._lift)
            if not (conf > 0).any():
                continue  # a person but no depth on any joint (too near, too far, or in the sun)
            self.n_detected += 1
            extra = dict(image_rgb=rgb, pixels=joint_pixels(res.pixels)) if self.cfg.keep_images else {}
            yield LiveFrame(t, pos, conf, **extra)
