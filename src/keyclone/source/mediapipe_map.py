"""Map MediaPipe Pose's 33 landmarks onto keyclone's (Kinect-named) joints and axes (docs/camera.md). No
mediapipe import."""

from __future__ import annotations

import numpy as np

from .lifting import optical_to_keyclone
from .skeleton import KINECT_JOINTS

# MediaPipe Pose landmark indices (mp.solutions.pose.PoseLandmark).
MP_LANDMARKS: tuple[str, ...] = tuple(
    "nose left_eye_inner left_eye left_eye_outer right_eye_inner right_eye right_eye_outer left_ear right_ear "
    "mouth_left mouth_right left_shoulder right_shoulder left_elbow right_elbow left_wrist right_wrist left_pinky "
    "right_pinky left_index right_index left_thumb right_thumb left_hip right_hip left_knee right_knee left_ankle "
    "right_ankle left_heel right_heel left_foot_index right_foot_index".split()
)
N_MP = len(MP_LANDMARKS)

# Each keyclone joint is the mean of these MediaPipe landmarks.
JOINT_SOURCES: dict[str, tuple[str, ...]] = {
    "hip_center": ("left_hip", "right_hip"),
    "spine": ("left_shoulder", "right_shoulder", "left_hip", "right_hip"),
    "shoulder_center": ("left_shoulder", "right_shoulder"),
    "head": ("left_ear", "right_ear"),
    "shoulder_left": ("left_shoulder",),
    "elbow_left": ("left_elbow",),
    "wrist_left": ("left_wrist",),
    "hand_left": ("left_wrist", "left_pinky", "left_index"),
    "shoulder_right": ("right_shoulder",),
    "elbow_right": ("right_elbow",),
    "wrist_right": ("right_wrist",),
    "hand_right": ("right_wrist", "right_pinky", "right_index"),
    "hip_left": ("left_hip",),
    "knee_left": ("left_knee",),
    "ankle_left": ("left_ankle",),
    "foot_left": ("left_foot_index",),
    "hip_right": ("right_hip",),
    "knee_right": ("right_knee",),
    "ankle_right": ("right_ankle",),
    "foot_right": ("right_foot_index",),
}

# The joints a MediaPipe-based source provides, in Kinect order.
LIVE_JOINTS: tuple[str, ...] = tuple(j for j in KINECT_JOINTS if j in JOINT_SOURCES)


_MEMBERS = [np.array([MP_LANDMARKS.index(n) for n in JOINT_SOURCES[j]]) for j in LIVE_JOINTS]
_W = np.zeros((len(LIVE_JOINTS), N_MP))  # joint = mean of its landmarks
for _i, _m in enumerate(_MEMBERS):
    _W[_i, _m] = 1.0 / len(_m)


def world_to_keyclone(world_xyz: np.ndarray, nominal_depth_m: float = 2.0) -> np.ndarray:
    """MediaPipe world landmarks (..., 3) -> keyclone camera frame, the hips ``nominal_depth_m`` away."""
    p = optical_to_keyclone(world_xyz)
    p[..., 2] += nominal_depth_m
    return p


def normalized_to_pixels(xy_norm: np.ndarray, width: int, height: int) -> np.ndarray:
    """MediaPipe image landmarks (..., 2) in [0, 1] of the image -> pixels (u right, v down)."""
    xy = np.asarray(xy_norm, dtype=np.float64)
    return np.stack([xy[..., 0] * width, xy[..., 1] * height], axis=-1)


def to_kinect_joints(points33: np.ndarray, confidence33: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """33 landmarks (33, 3) already in keyclone axes + visibility (33,) -> (LIVE_JOINTS, 3), (LIVE_JOINTS,).

    A NaN landmark makes every joint built from it NaN with confidence 0.
    """
    p = np.asarray(points33, dtype=np.float64)
    c = np.asarray(confidence33, dtype=np.float64)
    if p.shape != (N_MP, 3):
        raise ValueError(f"expected ({N_MP}, 3) MediaPipe landmarks, got {p.shape}")
    if c.shape != (N_MP,):
        raise ValueError(f"expected ({N_MP},) visibilities, got {c.shape}")
    finite = np.isfinite(p).all(axis=1)
    pos = _W @ np.where(finite[:, None], p, 0.0)
    pos[np.array([not finite[m].all() for m in _MEMBERS])] = np.nan  # only joints built from a NaN landmark
    c = np.where(finite, np.clip(np.nan_to_num(c, nan=0.0), 0.0, 1.0), 0.0)
    conf = np.array([c[m].min() for m in _MEMBERS])
    return pos, conf


def joint_pixels(pixels33: np.ndarray) -> np.ndarray:
    """33 landmark pixels (33, 2) -> joint pixels (LIVE_JOINTS, 2), for drawing a preview."""
    px = np.asarray(pixels33, dtype=np.float64)
    if px.shape != (N_MP, 2):
        raise ValueError(f"expected ({N_MP}, 2) landmark pixels, got {px.shape}")
    return _W @ px
