"""The one interface every motor backend implements (mock, sim, dynamixel), values in ``JOINT_NAMES`` order.
A backend only moves motors; it never decides what is safe (``robot.safety`` clamps every goal before it)."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ..errors import HardwareError


class NotConnectedError(HardwareError):
    """A backend method was called before ``connect()`` (or after ``disconnect()``)."""


class MotorBackend(ABC):
    """connect / write goals / read positions / disconnect."""

    name: str = "backend"
    simulated: bool = True  # ``update`` advances simulated time (a caller may run faster than real time)
    raw_clipped_values: int = 0  # goals cut to the device's own range after its calibration (dynamixel)

    def __init__(self) -> None:
        self._connected = False

    @property
    def connected(self) -> bool:
        return self._connected

    def _require_connected(self) -> None:
        if not self._connected:
            raise NotConnectedError(f"{self.name} backend is not connected; call connect() first")

    @abstractmethod
    def connect(self) -> None:
        """Open the device (or build the model) and enable torque."""

    @abstractmethod
    def disconnect(self, *, torque_off: bool = False) -> None:
        """Hold position (or, with ``torque_off``, relax the motors) and close."""

    @abstractmethod
    def write_goals(self, counts: np.ndarray, speeds_counts_per_s: np.ndarray | None = None) -> None:
        """Set the six goal positions (int counts, already within limits) and speeds (None: the maximum)."""

    @abstractmethod
    def read_positions(self) -> np.ndarray:
        """The six measured positions, int64 counts."""

    def update(self, dt_s: float) -> None:  # noqa: B027 (a no-op unless the backend simulates)
        """Advance the backend by one control period (simulated backends step their model)."""
