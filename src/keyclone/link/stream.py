"""PC side pipeline (``keyclone stream``): counts -> jitter filter -> streaming key poses -> packets,
paced onto a ``PacketSender``; a frame goes out once the detector has decided on it (the KP bit is final)."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from ..kinematics.filters import FILTERS, OneEuroConfig, make_filter
from ..kinematics.joints import MAX_COUNTS, MIN_COUNTS, N_JOINTS
from .pacing import Pacer, RatePacer
from .packet import NO_GROUP
from .sender import PacketSender

PACES = ("realtime", "fast")


@dataclass
class StreamConfig:
    filter: str = "one-euro"  # jitter filter before the detector: "one-euro" | "none"
    one_euro: OneEuroConfig = field(default_factory=OneEuroConfig)  # its parameters
    cb_speed_counts_per_s: float = 20.0  # CB = 1 while some joint moves faster than this (~1.8 deg/s)
    end_repeats: int = 4  # the END frame is sent this many more times (30% loss: all 5 lost 0.2%)
    pace: str = "realtime"  # "realtime": at the source's own times; "fast": at fast_rate_hz
    fast_rate_hz: float = 1000.0  # datagram rate with pace="fast" (the robot's socket buffer is finite)
    rest_s: float = 1.0  # pause between two actions (realtime pace)

    def __post_init__(self) -> None:
        if self.filter not in FILTERS:
            raise ValueError(f"filter must be one of {FILTERS}, got {self.filter!r}")
        if self.pace not in PACES:
            raise ValueError(f"pace must be one of {PACES}, got {self.pace!r}")
        if self.end_repeats < 0 or not self.cb_speed_counts_per_s >= 0:
            raise ValueError("end_repeats and cb_speed_counts_per_s must be >= 0")
        if not self.fast_rate_hz > 0 or self.rest_s < 0:
            raise ValueError("fast_rate_hz must be > 0 and rest_s >= 0")


@dataclass(frozen=True)
class OutFrame:
    """One frame ready for the wire."""

    index: int  # frame index within the action
    t_s: float  # source time since the action's first frame
    counts: tuple[int, ...]  # six counts after the filter, within Table 6
    kp: bool
    cb: bool
    group_id: int  # NO_GROUP unless a key pose with a known group
    interval_ms: int  # ms from the previous key pose (0 if not a key pose / first one)
    start: bool = False
    end: bool = False


class ActionPipeline:
    """One action: ``push(counts, t_s)`` / ``finish()`` -> frames ready to send, in order."""

    def __init__(
        self, detector, config: StreamConfig | None = None, group_of: Callable[[np.ndarray], int] | None = None
    ) -> None:
        self.cfg = config or StreamConfig()
        self.detector = detector
        # at least one frame is held back: the last frame must go out with END and KP set
        self.delay = max(1, int(getattr(detector, "delay_frames", 0)))
        self.filter = make_filter(self.cfg.filter, self.cfg.one_euro)
        self.group_of = group_of
        self._pending: deque = deque()  # (index, t_s, counts tuple, cb)
        self._keys: set[int] = set()
        self._n = 0
        self._next_out = 0
        self._prev: np.ndarray | None = None
        self._prev_t: float | None = None
        self._last_kp_t: float | None = None
        self.late_keyposes = 0  # decisions about frames already sent (detector broke its delay)
        self.keyposes: list[int] = []

    def push(self, counts, t_s: float) -> list[OutFrame]:
        raw = np.asarray(counts, dtype=np.float64).reshape(N_JOINTS)
        raw = np.where(np.isfinite(raw), raw, np.nan)
        if self._prev is not None:
            raw = np.where(np.isnan(raw), self._prev, raw)  # a lost joint holds its last value
        f = self.filter.push(np.nan_to_num(raw, nan=2048.0), t_s)
        c = np.clip(np.rint(f), MIN_COUNTS, MAX_COUNTS).astype(np.int64)
        dt = t_s - self._prev_t if self._prev_t is not None else 0.0  # (_prev and _prev_t are set together)
        cb = bool(dt > 0 and np.max(np.abs(c - self._prev)) / dt > self.cfg.cb_speed_counts_per_s)
        self._prev, self._prev_t = c.astype(np.float64), t_s
        i = self._n
        self._n += 1
        self._pending.append((i, float(t_s), tuple(int(v) for v in c), cb))
        self._note(self.detector.push(c, float(t_s)))
        return self._emit(i - self.delay, final=False)

    def finish(self) -> list[OutFrame]:
        self._note(self.detector.finish())
        return self._emit(self._n - 1, final=True)

    def _note(self, decided: Iterable[int]) -> None:
        for k in decided:
            k = int(k)
            if k < self._next_out:
                self.late_keyposes += 1
            else:
                self._keys.add(k)

    def _emit(self, upto: int, final: bool) -> list[OutFrame]:
        out = []
        while self._pending and self._pending[0][0] <= upto:
            i, t, c, cb = self._pending.popleft()
            last = final and not self._pending
            kp = i == 0 or last or i in self._keys
            self._keys.discard(i)
            interval, gid = 0, NO_GROUP
            if kp:
                if self._last_kp_t is not None:
                    interval = max(0, int(round((t - self._last_kp_t) * 1000)))
                self._last_kp_t = t
                self.keyposes.append(i)
                if self.group_of is not None:
                    g = self.group_of(np.array(c, dtype=np.int64))
                    gid = NO_GROUP if g is None or g < 0 else int(g)
            out.append(OutFrame(i, t, c, kp, cb, gid, interval, start=i == 0, end=last))
            self._next_out = i + 1
        return out


# --- a stand-in detector --------------------------------------------------------------


class FallbackDetector:
    """``--algorithm fallback``: a key pose where some joint reverses or starts/stops moving (deadband in
    counts/frame), decided when the next frame arrives; the link tests use it (no keypose tuning)."""

    delay_frames = 1

    def __init__(self, deadband_counts: float = 4.0) -> None:
        self.deadband = deadband_counts
        self._hist: list[np.ndarray] = []
        self._n = 0

    def push(self, counts, t_s: float) -> list[int]:
        self._hist = (self._hist + [np.asarray(counts, dtype=np.float64)])[-3:]
        self._n += 1
        if len(self._hist) < 3:
            return []
        d1 = self._hist[1] - self._hist[0]
        d2 = self._hist[2] - self._hist[1]
        s1 = np.where(np.abs(d1) > self.deadband, np.sign(d1), 0)
        s2 = np.where(np.abs(d2) > self.deadband, np.sign(d2), 0)
        return [self._n - 2] if bool(np.any(s1 != s2)) else []

    def finish(self) -> list[int]:
        return [self._n - 1] if self._n else []


def make_detector(name: str | None = None):
    """A fresh ``get_detector(name).stream()`` (None: the default; "fallback": :class:`FallbackDetector`);
    ``KeyError`` for an unknown name, ``ValueError`` for one without a streaming form."""
    if name == "fallback":
        return FallbackDetector()
    from ..keypose import DEFAULT_ALGORITHM, get_detector

    det = get_detector(name or DEFAULT_ALGORITHM)
    if not hasattr(det, "stream"):
        return det
    if not getattr(det, "streaming", True):
        raise ValueError(f"detector {det.name!r} needs the whole action; pick one with a streaming form")
    return det.stream()


# --- pacing onto the socket ---------------------------------------------------------


@dataclass
class StreamResult:
    actions: int = 0
    packets: int = 0
    frames: int = 0
    keyposes: list = field(default_factory=list)  # per action: number of key poses
    late_keyposes: int = 0
    max_late_ms: float = 0.0  # how late the pacer was at worst
    session_id: int = 0

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def _frames(action) -> Iterable[tuple[np.ndarray, float]]:
    """An action given as ``(counts (N, 6), times (N,))`` arrays or as ``(counts, t_s)`` frames."""
    if isinstance(action, tuple) and len(action) == 2 and isinstance(action[0], np.ndarray):
        return zip(action[0], map(float, action[1]))
    return action


def stream_actions(
    actions: Iterable,
    sender: PacketSender,
    make_pipeline: Callable[[], ActionPipeline],
    config: StreamConfig | None = None,
    *,
    live: bool = False,
    should_stop: Callable[[], bool] = lambda: False,
) -> StreamResult:
    """Send each action (one ``ActionPipeline`` each, numbered 1, 2, ...) paced by ``config.pace``; ``live``:
    the source paces itself."""
    cfg = config or StreamConfig()
    res = StreamResult(session_id=sender.session_id)
    fast = cfg.pace == "fast"
    rate = RatePacer(cfg.fast_rate_hz, reanchor_after_s=2.0 / cfg.fast_rate_hz)
    rt = Pacer(reanchor_after_s=0.25)  # after a stall, shift the schedule instead of sending a burst
    warm = make_pipeline()  # JIT-compiled detectors compile here, not on the first real frame
    for i in range(12):
        warm.push(2048.0 + 40.0 * np.sin(i / 2.0) * np.ones(N_JOINTS), i / 15.0)
    warm.finish()
    offset_s = 0.0  # source time of the current action's first frame on the realtime clock

    def send(fr: OutFrame, action_no: int, repeat: bool = False) -> None:
        if fast:
            rate.tick()
        sender.send(
            fr.counts,
            action=action_no,
            frame_time_ms=int(round(fr.t_s * 1000)),
            kp=fr.kp,
            cb=fr.cb,
            start=fr.start and not repeat,
            end=fr.end,
            group_id=fr.group_id,
            interval_ms=fr.interval_ms,
        )
        res.packets += 1

    for a_no, action in enumerate(actions, start=1):
        if should_stop():
            break
        pipe = make_pipeline()
        last_t = 0.0
        for counts, t_s in _frames(action):
            if should_stop():
                break
            if not (fast or live):
                rt.wait_until(offset_s + t_s)
            last_t = t_s
            res.frames += 1
            for fr in pipe.push(counts, t_s):
                send(fr, a_no)
        final = pipe.finish()
        for fr in final:
            send(fr, a_no)
        if final:
            p = pipe._prev_t / (pipe._n - 1) if pipe._prev_t is not None and pipe._n > 1 else 0.0
            period = min(p, 0.5) if math.isfinite(p) and p > 0 else 1.0 / 15  # the action's own frame period
            for k in range(cfg.end_repeats):
                if not (fast or live):
                    rt.wait_until(offset_s + last_t + (k + 1) * period / 2)
                send(final[-1], a_no, repeat=True)
        res.actions += 1
        res.keyposes.append(len(pipe.keyposes))
        res.late_keyposes += pipe.late_keyposes
        offset_s += last_t + cfg.rest_s
    res.max_late_ms = round(max(rt.stats.max_late_s, rate.stats.max_late_s) * 1e3, 3)
    return res


def stream_counts(counts, times_s) -> np.ndarray:
    """The (N, 6) int64 counts ``keyclone stream`` puts on the wire for one action by default (the default
    ``StreamConfig``; the stand-in detector, as only the counts matter)."""
    pipe = ActionPipeline(FallbackDetector(), StreamConfig())
    frames = []
    for c, t in zip(np.asarray(counts), np.asarray(times_s, dtype=np.float64)):
        frames.extend(pipe.push(c, float(t)))
    frames.extend(pipe.finish())
    return np.array([f.counts for f in sorted(frames, key=lambda f: f.index)], dtype=np.int64)
