"""One shared loop timer with absolute deadlines (being late never accumulates)."""

from __future__ import annotations

import time
from dataclasses import dataclass


@dataclass
class PacerStats:
    late: int = 0  # deadlines already passed when asked
    max_late_s: float = 0.0


class Pacer:
    """Absolute-deadline timer. ``wait_until(offset_s)`` sleeps until ``t0 + offset_s`` (``t0``: the first call)."""

    SPIN_S = 0.0002  # the last 0.2 ms are spun for precision

    def __init__(self, *, reanchor_after_s: float | None = None, clock=time.monotonic, sleep=time.sleep) -> None:
        """``reanchor_after_s``: when a deadline is missed by more than this, move ``t0`` forward
        so later deadlines do not fire in a burst (None = keep the schedule, catch up)."""
        self.reanchor_after_s = reanchor_after_s
        self._clock = clock
        self._sleep = sleep
        self.t0: float | None = None
        self.stats = PacerStats()

    def wait_until(self, offset_s: float) -> float:
        """Block until the deadline of ``offset_s``; returns how late we were (s, >= 0)."""
        if self.t0 is None:
            self.t0 = self._clock()
        target = self.t0 + offset_s
        late = self._clock() - target
        if late > 0:
            self.stats.late += 1
            self.stats.max_late_s = max(self.stats.max_late_s, late)
            if self.reanchor_after_s is not None and late > self.reanchor_after_s:
                self.t0 += late
        if late >= 0:
            return late
        while True:
            remaining = target - self._clock()
            if remaining <= 0:
                return 0.0
            if remaining > self.SPIN_S:
                self._sleep(remaining - self.SPIN_S)


class RatePacer(Pacer):
    """``tick()`` waits for deadline k * period_s, k = 0, 1, 2, ..."""

    def __init__(self, rate_hz: float, **kw) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        super().__init__(**kw)
        self.period_s = 1.0 / rate_hz
        self._k = 0

    def tick(self) -> float:
        late = self.wait_until(self._k * self.period_s)
        self._k += 1
        return late
