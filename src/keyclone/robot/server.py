"""The robot process (``keyclone robot``): link -> emulation -> safety -> backend, plus memorization.

``RobotServer(config).run()`` owns the UDP socket, the backend, the command log and a memorization
worker. Every datagram goes through ``PacketReceiver.accept`` (strict, counted, never raising), every
goal through ``SafetyLayer``. Events (ready, holds, memorization decisions, final stats) are JSON
lines on stdout or ``events_path``. No exception from wire data ends the loop.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import HardwareError, InputError
from ..link.receiver import PacketReceiver
from .backend import MotorBackend
from .emulation import ClosedAction, EmulationConfig, Emulator
from .safety import CommandLog, LineLog, SafetyConfig, SafetyLayer

ON_STOP = ("hold", "torque-off")
LOG_TIME = ("relative", "monotonic")
TICK_S = 0.005  # control loop period when no packet arrives (watchdog, simulated time)
WORK_SAMPLES = 2_000_000  # per-packet work samples kept for the stats


@dataclass
class RobotConfig:
    listen: tuple[str, int] = ("127.0.0.1", 9870)  # UDP address to bind (port 0 = any free port)
    key: bytes = b""  # pre-shared link key (>= 16 bytes)
    backend: str = "mock"  # backends.make_backend name, when no backend object is handed in
    backend_options: dict = field(default_factory=dict)  # constructor options of that backend
    db_path: str | None = None  # action library for memorization; None = emulate only
    log_commands: str | None = None  # JSON-lines file of every motor command
    log_time: str = "relative"  # "t" in the command log: seconds since start, or raw monotonic clock
    events_path: str | None = None  # JSON-lines events; None = stdout
    on_stop: str = "hold"  # at SIGINT/SIGTERM/exit: hold position, or torque off
    max_actions: int | None = None  # stop after this many actions closed (None = never)
    exit_after_idle_s: float | None = None  # stop after this long without a valid packet (None = never)
    max_clock_skew_s: float = 0.0  # reject packets whose send time is this far from ours (0 = off)
    emulation: EmulationConfig = field(default_factory=EmulationConfig)  # watchdog, timeouts
    safety: SafetyConfig = field(default_factory=SafetyConfig)  # step bound, speed caps
    realtime_priority: int = 0  # >0: ask for SCHED_FIFO at this priority (Linux, needs CAP_SYS_NICE); 0 = normal
    health_check_ms: float = 200.0  # hardware backends: read positions this often (a servo error bit stops us)

    def __post_init__(self) -> None:
        if self.on_stop not in ON_STOP:
            raise ValueError(f"on_stop must be one of {ON_STOP}, got {self.on_stop!r}")
        if self.log_time not in LOG_TIME:
            raise ValueError(f"log_time must be one of {LOG_TIME}, got {self.log_time!r}")
        if self.max_actions is not None and self.max_actions < 1:
            raise ValueError("max_actions must be >= 1")
        if self.exit_after_idle_s is not None and not self.exit_after_idle_s > 0:
            raise ValueError("exit_after_idle_s must be > 0")
        if len(self.key) < 16:
            raise ValueError("key must have at least 16 bytes (keyclone keygen FILE)")
        if not 0 <= self.realtime_priority <= 99:
            raise ValueError("realtime_priority must be in 0..99")
        if not (self.health_check_ms >= 0 and self.health_check_ms < float("inf")):
            raise ValueError(f"health_check_ms must be finite and >= 0, got {self.health_check_ms}")


# what an operator should do about each kind of rejected packet (link.packet.REJECT_REASONS)
_OTHER = "is another program sending to this port? pick another --listen port"
_FAULTY = "the sender is faulty: report it with its version"
_CLOCK = "synchronise the PC's and the robot's clocks (NTP, chrony) or raise --max-clock-skew-s"
REJECT_HINTS = {
    "tag": ("authentication failed", "wrong key? the PC and robot must use the same key file"),
    "clock": ("sent at a time too far from this robot's clock", _CLOCK),
    "version": ("of another packet version", "run the same keyclone version on the PC and the robot"),
    "length": ("not keyclone packets (wrong size)", _OTHER),
    "magic": ("not keyclone packets (no KC magic)", _OTHER),
    "session": (
        "of a session this robot run never opened",
        "the robot restarted (restart the sender), or packets captured earlier are replayed",
    ),
    "replay": (
        "already received (the same session and sequence number)",
        "two senders share a session, or packets are being replayed: restart the sender",
    ),
    "stale": (
        "too old for the replay window of their session",
        "packets arrive far out of order, or an old session resumed: restart the sender",
    ),
    "flags": ("authentic but malformed (reserved flags)", _FAULTY),
    "counts": ("authentic but with counts outside 0..4095", _FAULTY),
}


class RejectWarner:
    """Rate-limited operator warning for one kind of rejected packet (pure: no clock, no I/O).

    ``check(n, now_s)`` with the running count of that kind's rejections returns a line the
    first time one is seen, then at most one line per ``interval_s`` while more keep
    arriving; else None. ``reason`` is one of :data:`REJECT_HINTS`.
    """

    def __init__(self, reason: str = "tag", interval_s: float = 5.0) -> None:
        if reason not in REJECT_HINTS:
            raise ValueError(f"reason must be one of {', '.join(REJECT_HINTS)}, got {reason!r}")
        if not interval_s > 0:
            raise ValueError(f"interval_s must be > 0, got {interval_s}")
        self.reason = reason
        self.what, self.hint = REJECT_HINTS[reason]
        self.interval_s = float(interval_s)  # at most one warning this often
        self._last_t: float | None = None  # when the last warning was given
        self._last_n = 0  # the rejection count it reported
        self.warnings = 0

    def check(self, n: int, now_s: float) -> str | None:
        if n <= self._last_n:
            return None
        if self._last_t is not None and now_s - self._last_t < self.interval_s:
            return None
        if self._last_t is None:
            msg = f"{n} packet{'s' if n != 1 else ''} rejected ({self.what}): {self.hint}"
        else:
            new = n - self._last_n
            msg = (
                f"{new} more packet{'s' if new != 1 else ''} rejected ({self.what}) in the last "
                f"{now_s - self._last_t:.0f} s, {n} in all: {self.hint}"
            )
        self._last_t, self._last_n = now_s, n
        self.warnings += 1
        return msg


def _warn_stderr(msg: str) -> None:
    try:
        print(f"keyclone robot: warning: {msg}", file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass  # stderr closed: warnings are best effort


def set_realtime_priority(priority: int) -> str:
    """Try SCHED_FIFO for this process; returns what happened (never raises)."""
    if priority <= 0:
        return "normal"
    try:
        import os

        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return f"SCHED_FIFO {priority}"
    except (AttributeError, OSError) as e:
        return f"normal (SCHED_FIFO refused: {e})"


class EventLog(LineLog):
    """JSON-lines events to a file or stdout (a line that cannot be written is counted and said once)."""

    def __init__(self, path: str | None, t0: float, warn=None) -> None:
        super().__init__(path, f"--events {path}" if path else "the events on stdout", warn)
        self._t0 = t0

    def emit(self, event: str, **fields) -> None:
        rec = {"event": event, "t": round(time.monotonic() - self._t0, 6), **fields}
        self.write_line(json.dumps(rec, default=_jsonable))


def _jsonable(o):
    if isinstance(o, (np.generic, np.ndarray)):
        return o.tolist()
    return str(o)


RESULT_FIELDS = ("decision", "action_id", "matched_id", "similarity", "keyposes", "bytes", "reason", "error_deg")


def _result_fields(res) -> dict:
    """An ``AddResult`` (library) as plain JSON fields (strict JSON: no NaN; long arrays as their size)."""
    out = {}
    for n in RESULT_FIELDS + ("groups_opened",):
        if hasattr(res, n):
            v = getattr(res, n)
            if isinstance(v, np.ndarray) and v.size > 512:
                v = int(v.size)
            elif isinstance(v, (float, np.floating)) and not np.isfinite(v):
                v = None
            out[n] = v  # numpy values: EventLog's _jsonable
    return out


MEMORIZED = ("stored", "duplicate")  # decisions after which the library holds the action
MAX_RESTARTS = 3  # times a dead memorization process is started again; then memorization stops (said)


def _open_library(db_path: str | None, opener=None):
    """(library or None, why not): a library that breaks while the robot runs must not stop it."""
    if db_path is None:
        return None, "no --db given: emulation only"
    from ..library import Library

    try:
        return (opener or Library.open)(db_path), None
    except InputError as e:
        return None, e.one_line()
    except Exception as e:  # noqa: BLE001
        return None, f"cannot open library {db_path}: {type(e).__name__}: {e}"


def _close_library(lib) -> None:
    if lib is not None:
        try:
            lib.close()
        except Exception:  # noqa: BLE001
            pass


def check_library(db_path: str, opener=None) -> None:
    """InputError (one line) unless the library opens (or is created) and this process can write it."""
    lib, why = _open_library(db_path, opener)
    try:
        if lib is not None and hasattr(lib, "check_writable"):
            lib.check_writable("memorize actions in it")
    except InputError as e:
        why = e.one_line()
    except Exception as e:  # noqa: BLE001
        why = f"cannot write library {db_path}: {type(e).__name__}: {e}"
    finally:
        _close_library(lib)
    if why is not None:
        raise InputError(f"{why} (--db: fix it, or leave it out to only emulate)")


def _memorize_one(lib, why: str | None, a: ClosedAction) -> dict:
    if a.reason == "stop":
        return {"decision": "discarded", "reason": "robot stopped before the action ended"}
    if a.n_frames < 2:
        return {"decision": "skipped", "reason": f"only {a.n_frames} frame(s) received"}
    if lib is None:
        return {"decision": "not_memorized", "reason": why}
    t0 = time.perf_counter()
    try:
        res = lib.memorize(a.counts, a.times_s, name=a.name, source="stream")
    except InputError as e:
        return {"decision": "error", "reason": e.one_line()}
    except Exception as e:  # noqa: BLE001 - log it; the robot keeps running
        return {"decision": "error", "reason": f"{type(e).__name__}: {e}"}
    return {**_result_fields(res), "memorize_ms": round((time.perf_counter() - t0) * 1e3, 3)}


def _memorize_process_main(db_path: str, in_q, out) -> None:
    """Body of the memorization process: normal scheduling, lower priority, owns the library.

    Ctrl-C reaches the whole process group: ignored here, the parent decides when to stop.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass
    try:
        os.nice(5)
    except OSError:
        pass
    _memorize_loop(db_path, None, in_q.get, out.send)


def _memorize_loop(db_path: str | None, opener, get, put) -> None:
    """``put((idx, result))`` for each ``(idx, action)`` that ``get()`` returns, until it returns None."""
    lib, why = _open_library(db_path, opener)
    try:
        while (item := get()) is not None:
            if item[1] is not None:  # None: the warm-up item
                put((item[0], _memorize_one(lib, why, item[1])))
    finally:
        _close_library(lib)


class Memorizer:
    """Memorizes closed actions off the control loop and emits one ``action`` event each.

    A library opened by path lives in its own process, so a long ``memorize`` (hundreds of ms of
    Python and SQLite) never holds the control loop's GIL; an injected ``opener`` (tests) or no
    library at all runs on a worker thread. A process that dies (OOM killer, kill -9) is noticed at
    once (its result pipe ends), said, and started again up to MAX_RESTARTS times with the actions
    it had not answered; the action it was on is retried once, then reported ``not_memorized``.
    """

    def __init__(self, db_path: str | None, events: EventLog, opener=None, warn=None) -> None:
        self.db_path = db_path
        self.events = events
        self._warn = warn or (lambda msg: None)
        self.done = 0  # action events emitted
        self.memorized = 0  # of which the library holds the action (MEMORIZED)
        self.submitted = 0
        self.restarts = 0
        self.stopped: str | None = None  # why memorization stopped for good
        self.pid: int | None = None  # the memorization process
        self._pending: dict[int, tuple[dict, ClosedAction]] = {}  # idx -> (summary, action) until answered
        self._suspect: int | None = None  # the action the last dead process was on
        self._closing = False
        self._lock = threading.Lock()
        self.mode = "thread" if (opener is not None or db_path is None) else "process"
        if self.mode == "process":
            self._start_process()
            self._thread = threading.Thread(target=self._read_results, name="memorize-results", daemon=True)
        else:
            self._q: queue.Queue = queue.Queue()
            args = (db_path, opener, self._q.get, lambda r: self._emit(*r))
            self._thread = threading.Thread(target=_memorize_loop, args=args, name="memorize", daemon=True)
        self._thread.start()

    def _start_process(self) -> None:
        """A new process and queue, sent every action not yet answered (a dead one's queue may be locked)."""
        import multiprocessing as mp

        ctx = mp.get_context("spawn")  # fork in a threaded process is unsafe
        rx, tx = ctx.Pipe(duplex=False)
        in_q = ctx.Queue()
        proc = ctx.Process(target=_memorize_process_main, args=(self.db_path, in_q, tx), name="keyclone-memorize")
        proc.daemon = True
        proc.start()
        tx.close()  # the process holds the only write end: its death ends the pipe
        in_q.put((-1, None))  # starts the queue's feeder thread now, not on the first action
        with self._lock:
            self._proc, self._in, self._rx, self.pid = proc, in_q, rx, proc.pid
            for idx in sorted(self._pending):
                in_q.put((idx, self._pending[idx][1]))
            if self._closing:
                in_q.put(None)

    def submit(self, action: ClosedAction) -> None:
        with self._lock:
            idx = self.submitted
            self.submitted += 1
            self._pending[idx] = (action.summary(), action)
            if self.mode == "thread":
                self._q.put((idx, action))
                return
            answer_here = self.stopped is not None or action.reason == "stop" or action.n_frames < 2
            if not answer_here:
                self._in.put((idx, action))
        if answer_here:  # nothing to store, or nobody to store it
            self._emit(idx, _memorize_one(None, self.stopped, action))

    def _emit(self, idx: int, result: dict) -> None:
        with self._lock:
            item = self._pending.pop(idx, None)
        if item is None:
            return
        self.events.emit("action", **item[0], **result)
        with self._lock:
            self.done += 1
            self.memorized += result.get("decision") in MEMORIZED

    def _read_results(self) -> None:
        while True:
            try:
                idx, result = self._rx.recv()
            except (EOFError, OSError):  # the process ended: asked to (close) or not
                if self._closing or not self._process_died():
                    return
                continue
            self._emit(idx, result)

    def _process_died(self) -> bool:
        """Say so, give up on an action two processes died on, start another (False: memorization stopped)."""
        self._proc.join(1.0)
        self._rx.close()
        self._in.cancel_join_thread()  # its feeder may be stuck on a pipe nobody reads any more
        code = self._proc.exitcode
        how = f"killed by {signal.Signals(-code).name}" if code is not None and code < 0 else f"exit code {code}"
        with self._lock:
            head = min(self._pending, default=None)
        if head is not None and head == self._suspect:
            self._emit(
                head, {"decision": "not_memorized", "reason": f"the memorization process died on it twice ({how})"}
            )
        self._suspect = head
        if self.restarts >= MAX_RESTARTS:
            self.stopped = (
                f"memorization stopped: its process died {self.restarts + 1} times (last {how}); "
                "restart the robot to memorize again"
            )
            self._warn(self.stopped)
            self.events.emit("memorization", state="stopped", reason=self.stopped)
            self._fail_pending(self.stopped)
            return False
        old, n = self._proc.pid, self.restarts + 1
        self._start_process()
        self._warn(
            f"the memorization process (pid {old}) died ({how}); started it again as pid {self.pid} "
            f"(restart {n} of {MAX_RESTARTS}), with the {len(self._pending)} action(s) it had not answered"
        )
        self.events.emit("memorization", state="restarted", reason=how, pid=self.pid, restarts=n)
        self.restarts = n
        return True

    def _fail_pending(self, why: str) -> None:
        with self._lock:
            idxs = sorted(self._pending)
        for idx in idxs:
            self._emit(idx, {"decision": "not_memorized", "reason": why})

    @property
    def busy(self) -> bool:
        with self._lock:
            return bool(self._pending)

    def close(self, timeout_s: float = 30.0) -> None:
        """Finish what was submitted (up to ``timeout_s``), then stop the worker."""
        if self.mode == "thread":
            self._q.put(None)
            self._thread.join(timeout_s)
            return
        t_end = time.monotonic() + timeout_s
        while self.busy and self.stopped is None and time.monotonic() < t_end:
            time.sleep(0.02)  # a process that dies meanwhile is restarted and finishes the work
        with self._lock:
            self._closing = True
            proc, in_q = self._proc, self._in
        try:
            in_q.put(None)
        except (OSError, ValueError):
            pass
        proc.join(max(0.0, t_end - time.monotonic()) + 1.0)
        if proc.is_alive():
            proc.terminate()
            proc.join(5)
        self._thread.join(2)
        self._fail_pending("robot stopped before memorization finished")
        in_q.cancel_join_thread()


class RobotServer:
    """The robot side as an object: ``start()``, ``run()`` (blocks), ``stop()`` (any thread)."""

    def __init__(
        self, config: RobotConfig, backend: MotorBackend | None = None, library_opener=None, warn=None
    ) -> None:
        """``backend``: an unconnected backend object to use instead of ``config.backend``;
        ``library_opener``: callable(db_path) -> library, instead of ``Library.open``;
        ``warn``: callable(message) for operator warnings (default: a line on stderr)."""
        self.config = config
        self._warn = warn or _warn_stderr
        self.reject_warners = {r: RejectWarner(r) for r in REJECT_HINTS}  # one rate limit per kind
        self._library_opener = library_opener
        self._backend_given = backend
        self.backend: MotorBackend | None = backend
        self._stop = threading.Event()
        self.stop_reason: str | None = None
        self.ready = threading.Event()
        self.receiver: PacketReceiver | None = None
        self.summary: dict | None = None
        self._work = np.empty(0)

    # --- life cycle -------------------------------------------------------------------
    @property
    def address(self) -> tuple[str, int]:
        assert self.receiver is not None, "start() first"
        return self.receiver.address

    def stop(self, reason: str = "stop()") -> None:
        if self.stop_reason is None:
            self.stop_reason = reason
        self._stop.set()

    def start(self) -> None:
        cfg = self.config
        if cfg.db_path is not None:
            check_library(cfg.db_path, self._library_opener)
        self.t0 = time.monotonic()
        self.events = EventLog(cfg.events_path, self.t0, self._warn)
        if self.backend is None:
            from .backends import make_backend

            self.backend = make_backend(cfg.backend, **cfg.backend_options)
        log = None
        if cfg.log_commands:
            log = CommandLog(
                cfg.log_commands, t0=0.0 if cfg.log_time == "monotonic" else self.t0, warn=self._log_warning
            )
        try:
            self.receiver = PacketReceiver(cfg.key, cfg.listen, max_clock_skew_s=cfg.max_clock_skew_s)
        except OSError as e:
            if log is not None:
                log.close()
            raise InputError(f"cannot listen on {cfg.listen[0]}:{cfg.listen[1]} ({e}); pick another --listen") from e
        try:
            self.backend.connect()
        except Exception:
            self.receiver.close()
            if log is not None:
                log.close()
            raise
        self.safety = SafetyLayer(self.backend, cfg.safety, log)
        self.emulator = Emulator(self.safety, cfg.emulation)
        self.memorizer = Memorizer(cfg.db_path, self.events, self._library_opener, self._warn)
        host, port = self.address
        sched = set_realtime_priority(cfg.realtime_priority) if cfg.realtime_priority else "normal"
        self.events.emit(
            "ready",
            listen=f"{host}:{port}",
            backend=self.backend.name,
            db=cfg.db_path,
            log_commands=cfg.log_commands,
            scheduling=sched,
            memorize_pid=self.memorizer.pid,
        )
        self.ready.set()

    def run(self) -> dict:
        """Serve until stopped (signal, ``stop()``, max_actions, idle); returns the summary."""
        if self.receiver is None:
            self.start()
        old = {}
        # a waking control loop gets the GIL from a busy helper thread within 0.5 ms, not 5 ms
        old_switch = sys.getswitchinterval()
        sys.setswitchinterval(min(old_switch, 0.0005))
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                old[s] = signal.signal(s, lambda n, f: self.stop(signal.Signals(n).name))
        try:
            self._loop()
        except HardwareError as e:  # the backend put itself in its safe state; say why we stopped
            self.stop(f"hardware error: {e}")
            raise
        finally:
            for s, h in old.items():
                signal.signal(s, h)
            sys.setswitchinterval(old_switch)
            self._shutdown()
        return self.summary

    def _loop(self) -> None:
        cfg, rx, emu = self.config, self.receiver, self.emulator
        sock = rx.sock
        tick_s = TICK_S
        work = np.empty(WORK_SAMPLES)
        n_work = 0
        last_update = last_valid = time.monotonic()
        closed_total = 0
        simulated = bool(getattr(self.backend, "simulated", False))
        # sync writes get no status packet: only a read sees an error bit (overload, overheating)
        health_s = 0.0 if simulated else cfg.health_check_ms / 1000.0
        last_health = last_update
        while not self._stop.is_set():
            readable = rx.wait(tick_s)
            if readable:
                for _ in range(256):
                    try:
                        data, addr = sock.recvfrom(2048)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        rx.stats.rejected["socket"] += 1
                        break
                    t_rx = time.monotonic()
                    w0 = time.perf_counter()
                    p = rx.accept(data, addr)
                    if p is None:
                        continue
                    last_valid = t_rx
                    _, closed = emu.on_packet(p, t_rx)
                    if n_work < work.size:
                        work[n_work] = time.perf_counter() - w0
                        n_work += 1
                    for a in closed:
                        self.memorizer.submit(a)
                    closed_total += len(closed)
                self._warn_rejections(rx.stats.rejected)
            now = time.monotonic()
            if simulated:
                self.backend.update(now - last_update)
            last_update = now
            held_before = emu.stats.holds
            closed = emu.on_tick(now)
            if emu.stats.holds != held_before:
                self.events.emit("hold", reason="watchdog", quiet_ms=round((now - last_valid) * 1e3, 1))
            for a in closed:
                self.memorizer.submit(a)
            closed_total += len(closed)
            if health_s > 0 and now - last_health >= health_s:
                last_health = now
                self.backend.read_positions()  # raises HardwareError (backend in its safe state)
            if cfg.max_actions is not None and closed_total >= cfg.max_actions:
                self.stop(f"max_actions={cfg.max_actions}")
            if cfg.exit_after_idle_s is not None and now - last_valid > cfg.exit_after_idle_s:
                self.stop(f"idle {cfg.exit_after_idle_s:g} s")
        self._work = work[:n_work].copy()

    def _shutdown(self) -> None:
        cfg = self.config
        for a in self.emulator.close_all("stop"):
            self.memorizer.submit(a)
        hold_error: HardwareError | None = None
        try:
            # a backend that failed closed itself (safe state): holding again would only hide why
            if self.safety.last_command is not None and cfg.on_stop == "hold" and self.backend.connected:
                self.safety.hold(extra={"reason": "stop"}, speed_counts_per_s=cfg.emulation.hold_speed_counts_per_s)
        except HardwareError as e:
            hold_error = e
            self.stop(f"hardware error: {e}")
        finally:
            self.backend.disconnect(torque_off=cfg.on_stop == "torque-off")
            self.memorizer.close()
            if self.safety.log is not None:
                self.safety.log.close()
            self.receiver.close()
        w = self._work * 1e3
        self.summary = {
            "stopped_by": self.stop_reason or "loop ended",
            "on_stop": cfg.on_stop,
            "link": self.receiver.stats.as_dict(),
            "emulation": self.emulator.stats.as_dict(),
            "safety": self.safety.stats.as_dict(),
            "work_ms": {
                "packets": int(w.size),
                "median": round(float(np.median(w)), 4) if w.size else None,
                "p99": round(float(np.percentile(w, 99)), 4) if w.size else None,
                "max": round(float(w.max()), 4) if w.size else None,
            },
            "memorized": self.memorizer.memorized,
            "memorize_restarts": self.memorizer.restarts,
            "logs": {"events": self.events.stats()},
        }
        if self.safety.log is not None:
            self.summary["logs"]["commands"] = self.safety.log.stats()
        clipped = int(self.backend.raw_clipped_values) if self.backend is not None else 0
        if clipped:  # goals the servo config's direction/offset put past 0..4095 (a config that loads cannot)
            self.summary["backend"] = {"raw_clipped_values": clipped}
        self.events.emit("stats", **self.summary)
        self.events.close()
        if hold_error is not None:
            raise hold_error

    def _log_warning(self, msg: str) -> None:
        self._warn(msg)
        self.events.emit("warning", reason="log", message=msg)

    def _warn_rejections(self, rejected) -> None:
        """One rate-limited warning (and event) per kind of rejection that grew; "socket" errors are only counted."""
        now = time.monotonic()
        for reason, warner in self.reject_warners.items():
            n = rejected.get(reason, 0)
            if n and (msg := warner.check(n, now)) is not None:
                self.events.emit("warning", reason=reason, rejected=n)
                self._warn(msg)

    def serve_in_thread(self) -> threading.Thread:
        """Start and run on a daemon thread (tests, in-process demo); returns once listening."""
        self.start()
        th = threading.Thread(target=self.run, name="robot", daemon=True)
        th.start()
        return th
