"""The safety layer: the only way a goal reaches a motor backend.

Every goal (emulation, replay, hold) passes here just before the backend: non-finite values are
replaced by the last safe command, counts are rounded and clamped to the Table 6 limits, and the
change per command is bounded; every intervention is counted. ``CommandLog`` writes each command as
one JSON line (``--log-commands``): ``{"t": s, "counts": [6 ints], "source": "emulate"|"hold"|...}``.
"""

from __future__ import annotations

import errno
import json
import os
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from math import isfinite
from pathlib import Path
from typing import IO

import numpy as np

from ..errors import HardwareError, InputError
from ..kinematics.joints import CENTER_COUNT, MAX_COUNTS, MIN_COUNTS, N_JOINTS
from .backend import MotorBackend

COMMAND_SOURCES = ("emulate", "hold", "replay", "init")


@dataclass
class SafetyConfig:
    max_step_counts: int = 400  # largest change of one goal per command (counts); 0 = unbounded
    max_speed_counts_per_s: float = 7000.0  # cap on commanded speed (MX-28 no-load ~ 55 rpm = 3750 c/s at 12 V)
    min_speed_counts_per_s: float = 8.0  # a speed of 0 means "maximum" on an MX-28: never send it

    def __post_init__(self) -> None:
        if self.max_step_counts < 0:
            raise ValueError(f"max_step_counts must be >= 0, got {self.max_step_counts}")
        if not (0 < self.min_speed_counts_per_s <= self.max_speed_counts_per_s):
            raise ValueError("need 0 < min_speed_counts_per_s <= max_speed_counts_per_s")


@dataclass
class SafetyStats:
    commands: int = 0
    clamped_values: int = 0  # values moved into the Table 6 range
    nonfinite_values: int = 0  # NaN / inf replaced by the last safe goal
    step_limited_values: int = 0  # values whose change was cut to max_step_counts
    by_source: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "commands": self.commands,
            "clamped_values": self.clamped_values,
            "nonfinite_values": self.nonfinite_values,
            "step_limited_values": self.step_limited_values,
            "by_source": dict(self.by_source),
        }


def _json_value(v) -> str:
    if type(v) is int:
        return str(v)
    if type(v) is str and v.isidentifier():
        return '"' + v + '"'
    return json.dumps(v)


class LineLog:
    """Appends lines to a file (thread-safe, unbuffered), or to stdout when ``path`` is None.

    A full disk or a file-size limit never raises: the line is lost (a partly written line is cut off,
    so the file holds whole lines), counted, and said once through ``warn``; the next lines try again,
    so writing resumes when space comes back (said once too). ``stats()`` gives the counts.
    """

    def __init__(
        self, path: str | Path | None, what: str, warn: Callable[[str], None] | None = None, mode="ab"
    ) -> None:
        self.what = what  # how the messages name this log, e.g. "--log-commands FILE"
        self._warn = warn or (lambda msg: None)
        try:
            self._f: IO = sys.stdout if path is None else open(path, mode, buffering=0)
        except OSError as e:
            raise InputError(f"{what}: cannot write it ({e.strerror or e})") from e
        self._end = None if path is None else self._f.seek(0, 2)  # where the next line starts
        self._lock = threading.Lock()
        self.lines = self.bytes = self.lost = 0
        self._failing = self._said_fail = self._said_resume = False

    def write_line(self, line: str) -> None:
        with self._lock:
            try:
                if self._end is None:
                    self._f.write(line + "\n")
                    self._f.flush()
                    n = len(line) + 1
                else:
                    data = memoryview((line + "\n").encode())
                    n = 0
                    while n < len(data):
                        k = self._f.write(data[n:])
                        if not k:
                            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
                        n += k
                    self._end += n
            except (OSError, ValueError) as e:
                self._lost(e)
                return
            self.lines += 1
            self.bytes += n
            if self._failing:
                self._failing = False
                if not self._said_resume:
                    self._said_resume = True
                    self._warn(f"{self.what}: writing again after {self.lost} lost line(s)")

    def write(self, text: str) -> None:
        """As a text file's: ``text`` is one line (its newline is added if missing)."""
        self.write_line(text.rstrip("\n"))

    def _lost(self, e: Exception) -> None:
        self.lost += 1
        self._failing = True
        if self._end is not None:
            try:
                self._f.truncate(self._end)  # no half line: the next one starts clean
            except OSError:
                pass  # a device (/dev/full) has no length
        if not self._said_fail:
            self._said_fail = True
            why = getattr(e, "strerror", None) or str(e)
            self._warn(f"{self.what}: cannot write ({why}); lines are lost (and counted) until it can again")

    def stats(self) -> dict:
        return {"lines": self.lines, "bytes": self.bytes, "lost": self.lost}

    def close(self) -> None:
        if self._end is not None:
            with self._lock:
                self._f.close()


class CommandLog(LineLog):
    """JSON-lines record of every command sent to the motors."""

    def __init__(self, path: str | Path, t0: float | None = None, warn: Callable[[str], None] | None = None) -> None:
        super().__init__(path, f"--log-commands {path}", warn)
        self._t0 = time.monotonic() if t0 is None else t0

    def write(self, counts: np.ndarray, source: str, t: float | None = None, extra: dict | None = None) -> None:
        """One line; ``extra`` adds keys (e.g. the packet's session and seq) after the three fixed ones."""
        t_s = (time.monotonic() - self._t0) if t is None else t
        # formatted by hand (3x faster than json.dumps; same JSON): this runs once per motor command
        c = [int(v) for v in counts]
        line = f'{{"t": {round(float(t_s), 6)!r}, "counts": [{", ".join(map(str, c))}], "source": {_json_value(source)}'
        if extra:
            line += "".join(
                f", {_json_value(str(k))}: {_json_value(v)}"
                for k, v in extra.items()
                if k not in ("t", "counts", "source")
            )
        self.write_line(line + "}")


_LO = tuple(int(x) for x in MIN_COUNTS)
_HI = tuple(int(x) for x in MAX_COUNTS)
_SAFE_CENTER = tuple(min(max(CENTER_COUNT, lo), hi) for lo, hi in zip(_LO, _HI))


def sanitize_fast(vals, ref, max_step_counts: int) -> tuple[list[int], int, int, int]:
    """The same rule on six Python floats (no numpy: ~10x faster per command)."""
    out = []
    nbad = nclamp = nlim = 0
    for k in range(N_JOINTS):
        x = vals[k]
        rk = ref[k]
        if not isfinite(x):
            x = rk
            nbad += 1
        r = round(x)
        lo, hi = _LO[k], _HI[k]
        o = lo if r < lo else (hi if r > hi else r)
        if o != r:
            nclamp += 1
        if max_step_counts > 0:
            a, b = rk - max_step_counts, rk + max_step_counts
            if o < a or o > b:
                nlim += 1
                o = a if o < a else b
                o = lo if o < lo else (hi if o > hi else o)
        out.append(int(o))
    return out, nbad, nclamp, nlim


def _as_six_floats(counts) -> list[float]:
    if isinstance(counts, np.ndarray):
        vals = counts.reshape(-1).tolist()
    elif (
        isinstance(counts, (list, tuple))
        and len(counts) == N_JOINTS
        and all(isinstance(v, (int, float)) for v in counts)
    ):
        vals = list(counts)
    else:
        vals = np.asarray(counts, dtype=np.float64).reshape(-1).tolist()
    if len(vals) != N_JOINTS:
        raise ValueError(f"a goal has {N_JOINTS} counts, got shape {np.shape(counts)}")
    try:
        return [float(v) for v in vals]
    except (TypeError, ValueError, OverflowError) as e:
        raise ValueError(f"a goal must be {N_JOINTS} numbers, got {counts!r}") from e


class SafetyLayer:
    """Wraps a backend; ``command()`` is the single path to ``backend.write_goals``."""

    def __init__(self, backend: MotorBackend, config: SafetyConfig | None = None, log: CommandLog | None = None):
        self.backend = backend
        self.config = config or SafetyConfig()
        self.log = log
        self.stats = SafetyStats()
        self._last: np.ndarray | None = None
        self._last_list: list[int] | None = None
        self._adjusted: tuple[int, int, int] | None = None  # what sanitize changed in the last goal

    @property
    def last_command(self) -> np.ndarray | None:
        return None if self._last is None else self._last.copy()

    def _ref(self) -> list[int]:
        if self._last_list is not None:
            return self._last_list
        try:
            pos = np.asarray(self.backend.read_positions(), dtype=np.float64).reshape(-1)
            if pos.shape != (N_JOINTS,) or not np.all(np.isfinite(pos)):
                raise ValueError("bad reading")
            ref = [int(round(v)) for v in pos.tolist()]
        except HardwareError:  # the backend failed (and put itself in its safe state): say so, do not guess
            raise
        except Exception:  # no usable reading: fall back to the centre of each range
            ref = list(_SAFE_CENTER)
        return [min(max(v, lo), hi) for v, lo, hi in zip(ref, _LO, _HI)]

    def sanitize(self, counts, *, update_stats: bool = True) -> np.ndarray:
        """The counts that ``command`` would send for ``counts`` now (int64, within limits)."""
        return np.array(self._sanitize_list(counts, update_stats), dtype=np.int64)

    def _sanitize_list(self, counts, update_stats: bool) -> list[int]:
        out, nbad, nclamp, nlim = sanitize_fast(_as_six_floats(counts), self._ref(), self.config.max_step_counts)
        self._adjusted = (nbad, nclamp, nlim) if (nbad or nclamp or nlim) else None
        if update_stats:
            self.stats.nonfinite_values += nbad
            self.stats.clamped_values += nclamp
            self.stats.step_limited_values += nlim
        return out

    def _speeds(self, speeds_counts_per_s) -> np.ndarray | None:
        if speeds_counts_per_s is None:
            return None
        s = _as_six_floats(speeds_counts_per_s)
        lo, hi = self.config.min_speed_counts_per_s, self.config.max_speed_counts_per_s
        return np.array([min(max(abs(v), lo), hi) if isfinite(v) else hi for v in s], dtype=np.float64)

    def command(self, counts, speeds_counts_per_s=None, *, source: str, extra: dict | None = None) -> np.ndarray:
        """Sanitize, send and log one goal. Returns the counts actually sent.

        ``extra``: more keys for the command-log line (not interpreted here).
        """
        if source not in COMMAND_SOURCES:
            raise ValueError(f"source must be one of {COMMAND_SOURCES}, got {source!r}")
        return self._send(self._sanitize_list(counts, True), self._speeds(speeds_counts_per_s), source, extra)

    def _send(self, out_list: list[int], speeds: np.ndarray | None, source: str, extra: dict | None) -> np.ndarray:
        # the invariant of this module, checked on what is actually sent
        if not all(lo <= v <= hi for v, lo, hi in zip(out_list, _LO, _HI)):  # pragma: no cover
            raise AssertionError(f"safety invariant broken: {out_list}")
        out = np.array(out_list, dtype=np.int64)
        self.backend.write_goals(out, speeds)
        self._last = out
        self._last_list = out_list
        self.stats.commands += 1
        self.stats.by_source[source] = self.stats.by_source.get(source, 0) + 1
        if self.log is not None:
            adj = getattr(self, "_adjusted", None)
            if adj is not None:  # say so when the layer changed the requested goal
                extra = {**(extra or {}), "adjusted": {"nonfinite": adj[0], "clamped": adj[1], "step_limited": adj[2]}}
            self.log.write(out_list, source, extra=extra)
        return out

    def command_arriving_in(self, counts, duration_s: float, *, source: str, extra: dict | None = None) -> np.ndarray:
        """Command ``counts`` with per-joint speeds that reach the (sanitized) goal in ``duration_s``.

        The speed is measured from the last command (where the motor should be by now);
        the first command, with no last one, goes at the maximum speed.
        """
        if not (duration_s > 0 and isfinite(duration_s)):
            raise ValueError(f"duration_s must be finite and > 0, got {duration_s}")
        if source not in COMMAND_SOURCES:
            raise ValueError(f"source must be one of {COMMAND_SOURCES}, got {source!r}")
        last = self._last_list
        goal = self._sanitize_list(counts, True)
        if last is None:
            return self._send(goal, None, source, extra)
        return self._send(goal, self._speeds([abs(g - l) / duration_s for g, l in zip(goal, last)]), source, extra)

    def hold(self, extra: dict | None = None, speed_counts_per_s: float | None = None) -> np.ndarray | None:
        """Command the last goal again (or the measured position) as a ``hold``.

        ``speed_counts_per_s``: one speed for all joints (None = the backend's maximum).
        """
        target = self._last
        if target is None:
            try:
                target = np.asarray(self.backend.read_positions(), dtype=np.int64)
            except Exception:
                return None
        speeds = None if speed_counts_per_s is None else [speed_counts_per_s] * N_JOINTS
        return self.command(target, speeds, source="hold", extra=extra)

    def hold_here(self, extra: dict | None = None) -> np.ndarray:
        """Stop where the arms are: command the measured position as a ``hold``.

        The step bound is taken from that position (commanding where a servo already is
        moves nothing), so it does not pull the goal back towards the previous one; the
        limits and the NaN guard still apply. A failed reading raises (the caller is
        stopping anyway and should say why).
        """
        pos = np.asarray(self.backend.read_positions(), dtype=np.float64).reshape(-1)
        if pos.shape != (N_JOINTS,) or not np.all(np.isfinite(pos)):
            raise ValueError(f"cannot hold here: the backend read {pos.tolist()}")
        here = [min(max(int(round(v)), lo), hi) for v, lo, hi in zip(pos.tolist(), _LO, _HI)]
        self._last_list = here
        return self.command(here, None, source="hold", extra=extra)
