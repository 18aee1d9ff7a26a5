"""The one interface every motor backend implements (mock, sim, dynamixel).

A backend only moves motors. It never decides what is safe: ``robot.safety`` clamps
and bounds every goal before a backend sees it. All values are in the joint order of
``kinematics.joints.JOINT_NAMES``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ..errors import HardwareError


class NotConnectedError(HardwareError):
    """A backend method was called before ``connect()`` (or after ``disconnect()``)."""


class MotorBackend(ABC):
    """connect / write goals / read positions / disconnect, usable as a context manager."""

    name: str = "backend"
    #: True when ``update`` advances simulated time (mock, sim) and a caller may run
    #: faster than real time; False for hardware, which moves by itself in wall-clock time.
    simulated: bool = True
    #: goal values the backend had to cut to its device's own range after its calibration (the Dynamixel
    #: backend's raw 0..4095 after a servo config's direction/offset); 0 where there is no such mapping
    raw_clipped_values: int = 0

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
        """Set the six goal positions (int counts, already within limits) and moving speeds.

        ``speeds_counts_per_s`` None = the backend's maximum speed.
        """

    @abstractmethod
    def read_positions(self) -> np.ndarray:
        """The six measured positions, int64 counts."""

    def update(self, dt_s: float) -> None:  # noqa: B027 (a no-op unless the backend simulates)
        """Advance the backend by one control period (simulated backends step their model)."""

    def __enter__(self) -> MotorBackend:
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.disconnect()
