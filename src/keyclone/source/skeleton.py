"""The ``Skeleton`` type every source yields: metres, right-handed camera frame, y up, z from the sensor
towards the person, Kinect SDK joint names."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

# Kinect SDK order (also UTKinect's column order).
KINECT_JOINTS: tuple[str, ...] = tuple(
    "hip_center spine shoulder_center head shoulder_left elbow_left wrist_left hand_left shoulder_right elbow_right "
    "wrist_right hand_right hip_left knee_left ankle_left foot_left hip_right knee_right ankle_right foot_right".split()
)

# The joints the inverse kinematics needs (spine or hip_center for the torso axis).
IK_JOINTS: tuple[str, ...] = tuple(
    "shoulder_left shoulder_right shoulder_center elbow_left elbow_right wrist_left wrist_right".split()
)

# The joints whose tracking decides whether the arms were seen (an inferred one is the sensor's guess).
ARM_TRACKING_JOINTS: tuple[str, ...] = ("elbow_left", "elbow_right", "wrist_left", "wrist_right")
# ``library add`` and ``stream`` warn above this fraction of frames with an arm joint inferred
INFERRED_WARN_FRACTION = 0.3


def inferred_warning(fraction: float) -> str | None:
    """What to tell the person when the sensor only inferred an arm in ``fraction`` of the frames (None: nothing)."""
    if not fraction > INFERRED_WARN_FRACTION:
        return None
    return (
        f"the sensor only inferred an elbow or wrist in {fraction:.0%} of the frames: the motion read may not be "
        "what was shown, and repetitions of it may go unrecognised; demonstrate it again facing the sensor, "
        "arms clear of the body"
    )


class InferredMonitor:
    """Live form of :func:`inferred_warning`: the fraction of the last ``window_s`` seconds' frames in which
    any of ``joints`` is inferred; :meth:`update` returns the warning once each time the fraction rises above
    ``INFERRED_WARN_FRACTION`` (it re-arms when the fraction falls back under it), else None."""

    def __init__(self, joint_names, window_s: float = 2.0, joints: tuple[str, ...] = ARM_TRACKING_JOINTS):
        if not window_s > 0:
            raise ValueError(f"window_s must be > 0, got {window_s!r}")
        self.window_s = float(window_s)
        self._ks = [list(joint_names).index(n) for n in joints if n in joint_names]
        self._seen: deque[tuple[float, bool]] = deque()
        self._armed = True

    def update(self, t_s: float, confidence) -> str | None:
        bad = bool(self._ks) and bool((np.asarray(confidence)[self._ks] <= 0.0).any())
        self._seen.append((float(t_s), bad))
        while self._seen and self._seen[0][0] < t_s - self.window_s:
            self._seen.popleft()
        if self._seen[-1][0] - self._seen[0][0] < 0.5 * self.window_s:
            return None  # not a window's worth yet
        msg = inferred_warning(sum(b for _, b in self._seen) / len(self._seen))
        armed, self._armed = self._armed, msg is None
        return msg if armed else None


@dataclass(frozen=True)
class Skeleton:
    """A recorded or live skeleton sequence."""

    positions_m: np.ndarray  # (frames, joints, 3) float64, metres, camera frame
    joint_names: tuple[str, ...]  # names of axis 1 of positions_m
    times_s: np.ndarray  # (frames,) float64, seconds from the first kept frame, increasing
    confidence: np.ndarray  # (frames, joints) float64 in [0, 1]; 0 = inferred joint
    source: str = ""  # file path or "demo:NAME" or "camera:0"
    rate_hz: float = 0.0  # nominal frame rate of the source
    frame_ids: np.ndarray | None = None  # (frames,) ids of the kept frames in the source
    meta: dict = field(default_factory=dict)  # source-specific extras (e.g. ground truth)

    def __post_init__(self) -> None:
        p = self.positions_m
        if p.ndim != 3 or p.shape[2] != 3:
            raise ValueError(f"positions_m must be (frames, joints, 3), got {p.shape}")
        if p.shape[1] != len(self.joint_names):
            raise ValueError(f"{p.shape[1]} joints in positions_m but {len(self.joint_names)} names")
        if self.times_s.shape != (p.shape[0],):
            raise ValueError(f"times_s must be ({p.shape[0]},), got {self.times_s.shape}")
        step = np.diff(self.times_s)
        if step.size and not np.all(step > 0):  # (NaN fails too)
            k = int(np.flatnonzero(~(step > 0))[0]) + 1
            raise ValueError(
                f"times_s must increase: frame {k} at t={float(self.times_s[k])!r} s is not after "
                f"frame {k - 1} at t={float(self.times_s[k - 1])!r} s"
            )
        if self.confidence.shape != p.shape[:2]:
            raise ValueError(f"confidence must be {p.shape[:2]}, got {self.confidence.shape}")

    @property
    def n_frames(self) -> int:
        return int(self.positions_m.shape[0])

    def has(self, name: str) -> bool:
        return name in self.joint_names

    def joint(self, name: str) -> np.ndarray:
        """Positions (frames, 3) of one joint, by name."""
        try:
            k = self.joint_names.index(name)
        except ValueError:
            raise KeyError(f"joint {name!r} not in this skeleton ({', '.join(self.joint_names)})") from None
        return self.positions_m[:, k, :]

    def inferred_fraction(self, joints: tuple[str, ...] = ARM_TRACKING_JOINTS) -> float:
        """Fraction of frames in which any of ``joints`` is inferred (confidence 0); 0.0 without them or frames."""
        ks = [self.joint_names.index(n) for n in joints if n in self.joint_names]
        if not ks or self.n_frames == 0:
            return 0.0
        return float((self.confidence[:, ks] <= 0.0).any(axis=1).mean())

    def slice(self, start: int, stop: int) -> Skeleton:
        """Frames ``start:stop`` with times re-based to the first kept frame."""
        t, ids = self.times_s[start:stop], None if self.frame_ids is None else self.frame_ids[start:stop]
        pos, conf = self.positions_m[start:stop], self.confidence[start:stop]
        return replace(self, positions_m=pos, times_s=t - (t[0] if len(t) else 0.0), confidence=conf, frame_ids=ids)
