"""Live emulation and action buffering on the robot side (section 2.3.1), without sockets.

``Emulator`` is handed accepted packets (authenticated and de-duplicated by ``link.receiver``) and
the time; each newer packet of the followed session becomes a goal through the ``SafetyLayer`` (at
the speed that arrives by the next frame; a reordered older packet never moves the arm), the arm
holds when the link goes quiet (watchdog), and each action's frames are collected to be memorized.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..link.packet import Packet
from .safety import SafetyLayer

# the watchdog's bounds (ms): below, a frame or two of network jitter holds the arm; above, a lost
# link leaves it on its last goal for seconds (and 1e12 would turn the watchdog off)
WATCHDOG_MS = (20.0, 5000.0)


@dataclass
class EmulationConfig:
    watchdog_ms: float = 500.0  # no valid packet for this long while emulating -> hold position
    hold_speed_counts_per_s: float = 1000.0  # speed of the hold goal (~88 deg/s): catches up a lagging arm gently
    default_frame_interval_ms: float = 1000.0 / 15  # assumed source frame interval until measured (MSR ~15 Hz)
    min_frame_interval_ms: float = 5.0  # bounds of the measured frame interval used for speeds
    max_frame_interval_ms: float = 500.0
    session_takeover_s: float = 1.0  # another session may take over the arm after this much silence
    action_timeout_s: float = 2.0  # an action whose END was lost closes after this much silence
    end_grace_s: float = 0.3  # after END, wait this long for reordered frames and END repeats before closing
    max_open_actions: int = 8  # open action buffers kept at once (oldest closed first)
    max_frames_per_action: int = 20_000  # frames buffered per action (~22 min at 15 Hz)

    def __post_init__(self) -> None:
        if not WATCHDOG_MS[0] <= self.watchdog_ms <= WATCHDOG_MS[1]:
            raise ValueError(
                f"watchdog_ms must be within {WATCHDOG_MS[0]:g}..{WATCHDOG_MS[1]:g}, got {self.watchdog_ms}"
            )
        if not self.hold_speed_counts_per_s > 0:
            raise ValueError(f"hold_speed_counts_per_s must be > 0, got {self.hold_speed_counts_per_s}")
        if not (0 < self.min_frame_interval_ms <= self.default_frame_interval_ms <= self.max_frame_interval_ms):
            raise ValueError("need 0 < min_frame_interval_ms <= default_frame_interval_ms <= max_frame_interval_ms")
        if self.session_takeover_s < 0 or self.action_timeout_s <= 0 or self.end_grace_s < 0:
            raise ValueError("session_takeover_s, end_grace_s must be >= 0 and action_timeout_s > 0")
        if self.max_open_actions < 1 or self.max_frames_per_action < 2:
            raise ValueError("max_open_actions must be >= 1 and max_frames_per_action >= 2")


@dataclass
class EmulationStats:
    applied: int = 0  # packets that became a motor goal
    late: int = 0  # accepted but older than the last applied packet (reordered): not applied
    other_session: int = 0  # accepted packets of a session that was not followed
    holds: int = 0  # watchdog holds
    actions_closed: int = 0
    frames_dropped: int = 0  # frames beyond max_frames_per_action

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class ClosedAction:
    """The received frames of one action, in sequence order (what memorization gets)."""

    session_id: int
    action: int
    counts: np.ndarray  # (N, 6) int64
    times_s: np.ndarray  # (N,) float64 source time since the action's first frame
    kp: np.ndarray  # (N,) bool KP bits as received
    seq_first: int
    seq_last: int
    reason: str  # "end", "next_action", "timeout", "stop", "evicted"

    @property
    def n_frames(self) -> int:
        return int(self.counts.shape[0])

    @property
    def name(self) -> str:
        return f"s{self.session_id:08x}-a{self.action}"

    def summary(self) -> dict:
        span = self.seq_last - self.seq_first + 1
        return {
            "session": f"{self.session_id:08x}",
            "action": self.action,
            "frames": self.n_frames,
            "keyposes_received": int(self.kp.sum()),
            "seq_span": span,
            "duration_s": round(float(self.times_s[-1] - self.times_s[0]), 3) if self.n_frames else 0.0,
            "closed_by": self.reason,
        }


@dataclass
class _Buffer:
    session_id: int
    action: int
    frames: dict = field(default_factory=dict)  # seq -> (frame_time_ms, counts, kp)
    last_rx_s: float = 0.0
    close_at_s: float | None = None  # set when END arrived (or a newer action began)
    close_reason: str | None = None  # "end" or "next_action" once close_at_s is set


class Emulator:
    """Packets in, safe motor goals and closed actions out."""

    def __init__(self, safety: SafetyLayer, config: EmulationConfig | None = None) -> None:
        self.safety = safety
        self.config = config or EmulationConfig()
        self.stats = EmulationStats()
        self.session: int | None = None  # the session being followed
        self.last_seq: int | None = None  # seq of the last applied packet
        self._last_ft_ms: int | None = None
        self._last_action: int | None = None
        self.last_rx_s: float | None = None  # time of the last applied/accepted packet of the followed session
        self.held = False
        self.frame_interval_s = self.config.default_frame_interval_ms / 1000.0
        self.last_goal: tuple[int, ...] | None = None  # counts of the last applied packet (before safety)
        self._buffers: dict[tuple[int, int], _Buffer] = {}
        self._closed: set[tuple[int, int]] = set()

    # --- packets ---------------------------------------------------------------------
    def on_packet(self, p: Packet, now_s: float) -> tuple[np.ndarray | None, list[ClosedAction]]:
        """Handle one accepted packet; returns (counts commanded or None, actions closed by it)."""
        closed: list[ClosedAction] = []
        cfg = self.config
        if self.session != p.session_id:
            if self.session is None or self.last_rx_s is None or now_s - self.last_rx_s > cfg.session_takeover_s:
                self.session, self.last_seq, self._last_ft_ms, self._last_action = p.session_id, None, None, None
            else:
                self.stats.other_session += 1
                return None, closed
        self.last_rx_s = now_s
        closed += self._buffer(p, now_s)
        if self.last_seq is not None and p.seq <= self.last_seq:
            self.stats.late += 1
            return None, closed
        self._update_interval(p)
        extra = {"session": p.session_id, "seq": p.seq}
        out = self.safety.command_arriving_in(p.counts, self.frame_interval_s, source="emulate", extra=extra)
        self.last_seq, self._last_ft_ms, self._last_action = p.seq, p.frame_time_ms, p.action
        self.last_goal = p.counts
        self.held = False
        self.stats.applied += 1
        return out, closed

    def _update_interval(self, p: Packet) -> None:
        if self.last_seq is None or self._last_ft_ms is None or p.action != self._last_action:
            return
        dseq = p.seq - self.last_seq
        dft = p.frame_time_ms - self._last_ft_ms
        if dseq <= 0 or dft <= 0:
            return  # END repeats carry the same frame time
        cfg = self.config
        dt = min(max(dft / dseq / 1000.0, cfg.min_frame_interval_ms / 1000.0), cfg.max_frame_interval_ms / 1000.0)
        self.frame_interval_s = 0.7 * self.frame_interval_s + 0.3 * dt

    def _buffer(self, p: Packet, now_s: float) -> list[ClosedAction]:
        closed: list[ClosedAction] = []
        if p.action == 0:
            return closed
        key = (p.session_id, p.action)
        if key in self._closed:
            return closed
        # a newer action of the same session closes the older ones (their END was lost, or its
        # grace is not over): marked here, closed by the next on_tick, off this packet's path
        for k, ob in self._buffers.items():
            if k[0] == p.session_id and k[1] < p.action and ob.close_reason is None:
                ob.close_at_s, ob.close_reason = now_s, "next_action"
        b = self._buffers.get(key)
        if b is None:
            if len(self._buffers) >= self.config.max_open_actions:
                oldest = min(self._buffers, key=lambda k: self._buffers[k].last_rx_s)
                closed.append(self._close(oldest, "evicted"))
            b = self._buffers[key] = _Buffer(p.session_id, p.action)
        b.last_rx_s = now_s
        if len(b.frames) < self.config.max_frames_per_action:
            b.frames[p.seq] = (p.frame_time_ms, p.counts, p.kp)
        else:
            self.stats.frames_dropped += 1
        if p.end and b.close_at_s is None:
            b.close_at_s, b.close_reason = now_s + self.config.end_grace_s, "end"
        return closed

    def _close(self, key: tuple[int, int], reason: str) -> ClosedAction:
        b = self._buffers.pop(key)
        self._closed.add(key)
        if len(self._closed) > 4096:  # forget the oldest half; their seqs are stale in the replay window anyway
            for k in sorted(self._closed)[:2048]:
                self._closed.discard(k)
        seqs = np.fromiter(b.frames.keys(), dtype=np.int64, count=len(b.frames))
        order = np.argsort(seqs, kind="stable")
        seqs = seqs[order]
        rows = list(b.frames.values())
        ft = np.array([rows[i][0] for i in order], dtype=np.int64)
        # END repeats carry the same frame time: keep the first; time never goes backwards in an action
        keep = np.ones(len(ft), dtype=bool)
        if len(ft) > 1:
            run_max = np.maximum.accumulate(ft)
            keep[1:] = ft[1:] > run_max[:-1]
        sel = order[keep]
        counts = np.array([rows[i][1] for i in sel], dtype=np.int64).reshape(-1, 6)
        times = ft[keep].astype(np.float64) / 1000.0
        kp = np.array([rows[i][2] for i in sel], dtype=bool)
        seqs = seqs.tolist()
        self.stats.actions_closed += 1
        return ClosedAction(
            b.session_id, b.action, counts, times, kp, seqs[0] if seqs else 0, seqs[-1] if seqs else 0, reason
        )

    # --- time ------------------------------------------------------------------------
    def on_tick(self, now_s: float) -> list[ClosedAction]:
        """Watchdog and action timeouts; call often (every few ms)."""
        cfg = self.config
        if (
            not self.held
            and self.last_seq is not None
            and self.last_rx_s is not None
            and now_s - self.last_rx_s > cfg.watchdog_ms / 1000.0
        ):
            self.safety.hold(extra={"reason": "watchdog"}, speed_counts_per_s=cfg.hold_speed_counts_per_s)
            self.held = True
            self.stats.holds += 1
        closed = []
        for key, b in list(self._buffers.items()):
            if b.close_at_s is not None and now_s >= b.close_at_s:
                closed.append(self._close(key, b.close_reason or "end"))
            elif now_s - b.last_rx_s > cfg.action_timeout_s:
                closed.append(self._close(key, "timeout"))
        return closed

    def close_all(self, reason: str = "stop") -> list[ClosedAction]:
        return [self._close(k, reason) for k in list(self._buffers)]

    @property
    def open_actions(self) -> int:
        return len(self._buffers)
