"""``MockBackend``: six servos that record every command and move at the commanded speed (tests, benchmarks);
a goal outside Table 6 or not an integer is refused and counted in ``violations``."""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..kinematics.joints import CENTER_COUNT, MAX_COUNTS, MIN_COUNTS, N_JOINTS
from .backend import MotorBackend

_LO = tuple(int(x) for x in MIN_COUNTS)
_HI = tuple(int(x) for x in MAX_COUNTS)


@dataclass(frozen=True)
class MockCommand:
    t_s: float  # monotonic time of the write
    counts: np.ndarray  # (6,) int64 goal
    speeds_counts_per_s: np.ndarray | None  # (6,) or None = maximum


class MockBackend(MotorBackend):
    name = "mock"
    simulated = True

    def __init__(
        self, initial_counts=None, *, max_speed_counts_per_s: float = 7000.0, max_records: int | None = 100_000
    ) -> None:
        super().__init__()
        if not max_speed_counts_per_s > 0:
            raise ValueError(f"max_speed_counts_per_s must be > 0, got {max_speed_counts_per_s}")
        init = np.clip(CENTER_COUNT, MIN_COUNTS, MAX_COUNTS) if initial_counts is None else initial_counts
        init = np.asarray(init, dtype=np.float64).reshape(-1)
        if init.shape != (N_JOINTS,):
            raise ValueError(f"initial_counts needs {N_JOINTS} values")
        self.max_speed_counts_per_s = float(max_speed_counts_per_s)
        self._initial = np.clip(init, MIN_COUNTS, MAX_COUNTS)
        self.positions = self._initial.copy()  # float counts
        self.goals = self._initial.copy()
        self._max_speeds = np.full(N_JOINTS, self.max_speed_counts_per_s)
        self.speeds = self._max_speeds
        self.commands: deque[MockCommand] = deque(maxlen=max_records)
        self.n_commands = 0
        self.violations = 0  # goals outside Table 6 / non-integer / wrong shape seen by write_goals
        self.torque_on = False
        self.disconnects: list[bool] = []  # torque_off flag of each disconnect

    def connect(self) -> None:
        self._connected = True
        self.torque_on = True

    def disconnect(self, *, torque_off: bool = False) -> None:
        if self._connected:
            self.disconnects.append(torque_off)
            if torque_off:
                self.torque_on = False
            else:
                self.goals = self.positions.copy()
        self._connected = False

    def write_goals(self, counts, speeds_counts_per_s=None) -> None:
        self._require_connected()
        c = np.asarray(counts)
        ok = c.shape == (N_JOINTS,) and c.dtype.kind in "iu"
        vals = c.tolist() if ok else []
        if not ok or not all(lo <= v <= hi for v, lo, hi in zip(vals, _LO, _HI)):
            self.violations += 1
            return  # a real servo would have gone there; the mock refuses and counts
        s = None
        if speeds_counts_per_s is not None:
            s = np.asarray(speeds_counts_per_s, dtype=np.float64)
            sl = s.tolist() if s.shape == (N_JOINTS,) else []
            if len(sl) != N_JOINTS or not all(0 < v < float("inf") for v in sl):
                self.violations += 1
                return
            s = np.minimum(s, self.max_speed_counts_per_s)
        self.goals = c.astype(np.float64)
        self.speeds = self._max_speeds if s is None else s
        self.n_commands += 1
        self.commands.append(MockCommand(time.monotonic(), c.astype(np.int64), s))

    def read_positions(self) -> np.ndarray:
        self._require_connected()
        return np.rint(self.positions).astype(np.int64)

    def update(self, dt_s: float) -> None:
        if not self._connected or not self.torque_on or not dt_s > 0:
            return
        d = self.goals - self.positions
        step = np.clip(d, -self.speeds * dt_s, self.speeds * dt_s)
        self.positions = self.positions + step
