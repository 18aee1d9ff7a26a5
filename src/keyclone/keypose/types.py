"""Types shared by the key-pose detectors."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class KeyPoses:
    indices: np.ndarray  # sorted int64 frame indices; first and last frame always included
    algorithm: str  # detector name
    params: dict = field(default_factory=dict)  # the detector's parameters (threshold, budget, ...)
    error_deg: float = float("nan")  # equation 4 against the original counts


class StreamingDetector(Protocol):
    """A detector fed one frame at a time.

    ``delay_frames`` says how many frames after frame i it must see before it decides
    on frame i (the revised detector needs i+1, so 1).
    """

    delay_frames: int

    def push(self, counts: np.ndarray, t_s: float) -> list[int]:
        """Feed one frame (6 counts); return indices of frames now decided to be key poses."""
        ...

    def finish(self) -> list[int]:
        """End of the action: decide the frames still pending (the last is always a key pose)."""
        ...


def check_frame(counts, t_s: float, n: int, last_t_s: float, n_joints: int = 6) -> float:
    """The checks every stream's ``push`` makes on frame ``n`` (a couple of comparisons: it runs per frame).

    ``counts`` must hold ``n_joints`` values in one axis and ``t_s`` be finite and after ``last_t_s`` (the
    previous frame's time; unused for frame 0); else a ValueError saying what was expected. Returns
    ``float(t_s)``.
    """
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
