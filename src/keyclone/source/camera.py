"""RGB camera (``camera:INDEX``) and video-file (``video:PATH``) sources: MediaPipe Pose world landmarks as a
live skeleton (docs/camera.md). mediapipe and OpenCV are imported only through ``livebase.require``."""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from ..errors import HardwareError, InputError
from .livebase import LiveFrame, LiveSource, SourceSpec, require
from .mediapipe_map import LIVE_JOINTS, N_MP, joint_pixels, normalized_to_pixels, to_kinect_joints, world_to_keyclone


@dataclass(frozen=True)
class PoseConfig:
    """MediaPipe Pose settings."""

    model_complexity: int = 1  # only 1 ships in mediapipe 0.10.21's wheel (0 and 2 are downloaded)
    static_image_mode: bool = False  # True: detect on every frame (photos); False: track across frames
    smooth_landmarks: bool = True  # MediaPipe's own temporal filter (tracking mode only)
    min_detection_confidence: float = 0.5  # person detector threshold
    min_tracking_confidence: float = 0.5  # below this the tracker re-detects

    def __post_init__(self) -> None:
        if self.model_complexity != 1:
            raise ValueError(
                f"model_complexity={self.model_complexity} needs a model that mediapipe downloads at run time; "
                "only model_complexity=1 ships inside mediapipe 0.10.21 (use 1)"
            )
        for name in ("min_detection_confidence", "min_tracking_confidence"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")


@dataclass(frozen=True)
class PoseResult:
    """MediaPipe's answer for one image, as arrays."""

    world_m: np.ndarray  # (33, 3) world landmarks, MediaPipe axes (x image-right, y down, z away), hip-centred
    pixels: np.ndarray  # (33, 2) image landmarks in pixels (u right, v down)
    visibility: np.ndarray  # (33,) MediaPipe visibility in [0, 1]


class PoseEstimator:
    """MediaPipe Pose on RGB uint8 images; ``process(rgb) -> PoseResult | None`` (None: nobody found)."""

    def __init__(self, cfg: PoseConfig = PoseConfig()):
        mp = require("mediapipe", "camera")
        self.cfg = cfg
        self._pose = mp.solutions.pose.Pose(
            static_image_mode=cfg.static_image_mode,
            model_complexity=cfg.model_complexity,
            smooth_landmarks=cfg.smooth_landmarks,
            enable_segmentation=False,
            min_detection_confidence=cfg.min_detection_confidence,
            min_tracking_confidence=cfg.min_tracking_confidence,
        )

    def process(self, rgb: np.ndarray) -> PoseResult | None:
        img = np.ascontiguousarray(rgb, dtype=np.uint8)
        if img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"expected an (H, W, 3) RGB image, got {img.shape}")
        img.flags.writeable = False
        res = self._pose.process(img)
        if res.pose_world_landmarks is None or res.pose_landmarks is None:
            return None
        world = np.array([(p.x, p.y, p.z) for p in res.pose_world_landmarks.landmark], dtype=np.float64)
        norm = np.array([(p.x, p.y) for p in res.pose_landmarks.landmark], dtype=np.float64)
        vis = np.array([p.visibility for p in res.pose_landmarks.landmark], dtype=np.float64)
        if world.shape != (N_MP, 3):
            raise HardwareError(f"MediaPipe returned {world.shape[0]} landmarks, expected {N_MP}")
        h, w = img.shape[:2]
        return PoseResult(world_m=world, pixels=normalized_to_pixels(norm, w, h), visibility=np.clip(vis, 0.0, 1.0))

    def close(self) -> None:
        self._pose.close()

    def __enter__(self) -> PoseEstimator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def pose_to_joints(res: PoseResult, nominal_depth_m: float) -> tuple[np.ndarray, np.ndarray]:
    """A MediaPipe result -> (LIVE_JOINTS, 3) keyclone positions and (LIVE_JOINTS,) confidence."""
    return to_kinect_joints(world_to_keyclone(res.world_m, nominal_depth_m), res.visibility)


@dataclass(frozen=True)
class CameraConfig(PoseConfig):
    """Options of the ``camera:`` and ``video:`` sources (``open_live_source(spec, **opts)``)."""

    nominal_depth_m: float = 2.0  # hips' distance from the camera (world landmarks are hip-centred)
    width: int = 0  # requested capture width in pixels (0 = device default; cameras only)
    height: int = 0  # requested capture height in pixels (0 = device default; cameras only)
    fps: float = 0.0  # requested capture rate (0 = device default; cameras only)
    max_seconds: float = 0.0  # stop after this much capture time, person or not (0 = no limit)
    keep_images: bool = False  # attach the RGB image and joint pixels to each frame (preview)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.nominal_depth_m > 0:
            raise ValueError(f"nominal_depth_m must be > 0, got {self.nominal_depth_m}")
        if self.width < 0 or self.height < 0 or self.fps < 0 or self.max_seconds < 0:
            raise ValueError("width, height, fps and max_seconds must be >= 0 (0 = default / no limit)")


class CameraSource(LiveSource):
    """MediaPipe Pose on an OpenCV capture (a webcam index or a video file)."""

    joint_names = LIVE_JOINTS

    def __init__(self, spec: SourceSpec, cfg: CameraConfig = CameraConfig()):
        self.source_spec, self.spec, self.cfg = spec, f"{spec.kind}:{spec.arg}", cfg
        self.rate_hz = float(cfg.fps) or 30.0
        self._cap = self._est = None
        self.n_read = 0  # frames read from the capture
        self.n_detected = 0  # frames in which a person was found

    def open(self) -> None:
        if self._cap is not None:
            return
        cv2 = require("cv2", "camera")
        est = PoseEstimator(self.cfg)
        if self.source_spec.kind == "camera":
            index = int(self.source_spec.arg)
            cap = cv2.VideoCapture(index)
            sizes = ((cv2.CAP_PROP_FRAME_WIDTH, self.cfg.width), (cv2.CAP_PROP_FRAME_HEIGHT, self.cfg.height))
            for prop, v in (*sizes, (cv2.CAP_PROP_FPS, self.cfg.fps)):
                if v:
                    cap.set(prop, v)
            if not cap.isOpened():
                est.close()
                raise HardwareError(
                    f"camera {index} did not open: check that it is plugged in, not in use by another "
                    f"program, and readable (/dev/video{index} on Linux); try another index"
                )
        else:
            cap = cv2.VideoCapture(self.source_spec.arg)
            if not cap.isOpened():
                est.close()
                raise InputError(
                    "OpenCV could not open this video (missing codec or not a video file)", path=self.source_spec.arg
                )
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        if 0 < fps < 1000:
            self.rate_hz = fps
        self._cap, self._est, self._cv2 = cap, est, cv2

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None
        if self._est is not None:
            self._est.close()
            self._est = None

    def frames(self) -> Iterator[LiveFrame]:
        self.open()
        cap, cv2, est = self._cap, self._cv2, self._est
        is_video = self.source_spec.kind == "video"
        file_fps = self.rate_hz if is_video and 0 < float(cap.get(cv2.CAP_PROP_FPS) or 0.0) < 1000 else 0.0
        t0 = None
        while True:
            ok, bgr = cap.read()
            if not ok:
                if is_video and self.n_read == 0:
                    raise InputError(
                        "OpenCV decoded no frame from this video (corrupt, empty or an unknown codec)",
                        path=self.source_spec.arg,
                    )
                if is_video:
                    return  # end of file
                raise HardwareError(f"camera {self.source_spec.arg} stopped delivering frames (unplugged?)")
            if is_video:
                t = self.n_read / file_fps if file_fps else cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
            else:
                now = time.monotonic()
                t0 = now if t0 is None else t0
                t = now - t0
            if self.cfg.max_seconds and t > self.cfg.max_seconds:
                return
            self.n_read += 1
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            res = est.process(rgb)
            if res is None:
                continue
            self.n_detected += 1
            pos, conf = pose_to_joints(res, self.cfg.nominal_depth_m)
            extra = dict(image_rgb=rgb, pixels=joint_pixels(res.pixels)) if self.cfg.keep_images else {}
            yield LiveFrame(float(t), pos, conf, **extra)
