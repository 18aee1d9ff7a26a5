"""Types shared by the key-pose detectors."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..kinematics.joints import DEG_PER_COUNT


@dataclass(frozen=True)
class KeyPoses:
    indices: np.ndarray  # sorted int64 frame indices; first and last frame always included
    algorithm: str  # detector name
    params: dict = field(default_factory=dict)  # the detector's parameters (threshold, budget, ...)
    error_deg: float = float("nan")  # equation 4 against the original counts


class StreamingDetector(Protocol):
    """A detector fed one frame at a time; it decides frame i once it has seen frame i + ``delay_frames``."""

    delay_frames: int

    def push(self, counts: np.ndarray, t_s: float) -> list[int]: ...  # one frame in: the frames now decided key poses

    def finish(self) -> list[int]: ...  # end of the action: the pending frames decided (the last is a key pose)


def check_frame(counts, t_s: float, n: int, last_t_s: float, n_joints: int = 6) -> float:
    """``float(t_s)`` when frame ``n`` has ``n_joints`` counts and a finite time after ``last_t_s``, else a ValueError."""
    try:
        ok = len(counts) == n_joints and getattr(counts, "ndim", 1) == 1
    except TypeError:
        ok = False
    if not ok:
        raise ValueError(
            f"frame {n}: expected {n_joints} counts (one per joint), got "
            f"{getattr(counts, 'shape', None) or type(counts).__name__}"
        )
    t = float(t_s)
    if t - t != 0:  # NaN or inf
        raise ValueError(f"frame {n}: t_s must be a finite number of seconds, got {t!r}")
    if n and not t > last_t_s:
        raise ValueError(f"times must increase: frame {n} at t={t!r} s after frame {n - 1} at t={last_t_s!r} s")
    return t


class FrameStream:
    """Base of the streaming detectors on angles; subclasses define ``_step(angles_deg, t_s, index) -> decided``."""

    delay_frames = 1

    def __init__(self) -> None:
        self._n, self._t, self._done = 0, 0.0, False

    def push(self, counts, t_s: float) -> list[int]:
        if self._done:
            raise RuntimeError("push() after finish(): start a new detector for a new action")
        t = check_frame(counts, t_s, self._n, self._t)
        b, self._n = self._n, self._n + 1
        out = self._step([float(v) * DEG_PER_COUNT for v in counts], t, b)
        self._t = t
        return out

    def finish(self) -> list[int]:
        n, self._done = self._n, True
        return [n - 1] if n > 1 else []
