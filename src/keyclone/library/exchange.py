"""Checking an exported action before it is imported, and giving its key poses back exactly.

For ``Library.import_json``: :func:`read_export` reads the file (bounded), :func:`parse_export` turns
the document into key poses, microsecond times and the optional exact record, or raises
:class:`InputError` naming the file and the key pose: no key poses or more than ``MAX_KEYPOSES``, a
count not an integer or outside Table 6 (nothing is clamped: that would replay another motion), a
NaN / inf / huge time, times not increasing by 1 us, an implausible duration or interval (``t_s`` is in
seconds: milliseconds would give an hour-long action). :func:`exact_tracks` builds tracks decoding to
exactly the given key poses. Must never touch the database, guess units or change a key pose.
"""

from __future__ import annotations

import base64
import binascii
import json
import math
import os
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..errors import InputError
from ..kinematics.joints import JOINT_NAMES, MAX_COUNTS, MIN_COUNTS, N_JOINTS, clamp_counts
from ..source.reader import MAX_FRAMES  # frames of one action: the readers' limit, refused here too
from . import encoding as enc
from .encoding import MAX_LAST_FRAME

MAX_KEYPOSES = 100_000  # key poses of one imported action
MAX_EXPORT_BYTES = 64 << 20  # an export file larger than this is refused before it is parsed
MAX_DURATION_S = 3600.0  # longest action an import accepts (MSR actions last 1-5 s; ms taken for s: 1,000-5,000 "s")
MAX_INTERVAL_S = 60.0  # longest gap between two key poses an import accepts
CSV_HEADER = "t_s,interval_ms,group,"  # how `export --csv` starts (cannot be imported)


@dataclass(frozen=True)
class ParsedExport:
    counts: np.ndarray  # (K, 6) int64 counts inside Table 6
    t_us: np.ndarray  # (K,) int64 microseconds from the first key pose
    record: bytes | None  # the exporting library's exact record (None when absent)
    name: str | None  # name to store (None: the library names it action-ID)
    tags: tuple[str, ...]  # tags to store
    source: str  # provenance to store (the export's source, else the import file)
    frames: int  # demonstration frames of the record (0 when unknown)

    @property
    def times_s(self) -> np.ndarray:
        return self.t_us * 1e-6


def check_plausible_seconds(t_s: np.ndarray, *, action: str, item: str, unit_hint: str, where: str) -> None:
    """InputError unless increasing times ``t_s`` look like seconds: at most ``MAX_DURATION_S`` in all and
    ``MAX_INTERVAL_S`` between two ``item``s (milliseconds taken for seconds give hours). The one rule for
    imports (``item`` "key pose") and ``Library.memorize`` ("frame"); the message names the largest step."""
    steps = np.diff(t_s)
    dur = float(t_s[-1] - t_s[0])
    if dur > MAX_DURATION_S or (len(steps) and steps.max() > MAX_INTERVAL_S):
        k = int(np.argmax(steps)) + 1 if len(steps) else 0
        raise InputError(
            f"implausible times: the {action} would last {dur:.6g} s and {item} {k} comes "
            f"{float(steps[k - 1]):.6g} s after {item} {k - 1} (limits {MAX_DURATION_S:g} s and "
            f"{MAX_INTERVAL_S:g} s): {unit_hint} -- if these are milliseconds, divide them by 1000",
            path=where,
        )


def check_size(n: int, limit: int, what: str, where: str) -> None:
    """InputError, before anything is allocated for them, when an action has more than ``limit`` ``what``."""
    if n > limit:
        raise InputError(
            f"{n:,} {what}: more than the {limit:,} one action may have; split the recording into shorter actions",
            path=where,
        )


def read_export(path: str):
    """An export file's JSON document, read in 1 MB chunks up to ``MAX_EXPORT_BYTES`` (a device such as
    /dev/zero is refused after that much); :class:`InputError` naming the file for anything it is not."""
    try:
        with open(path, "rb") as f:
            chunks, size = [], os.fstat(f.fileno()).st_size  # (0 for a device or a pipe: read to find out)
            while size <= MAX_EXPORT_BYTES and (b := f.read(1 << 20)):
                chunks.append(b)
                size = max(size, sum(map(len, chunks)))
        if size > MAX_EXPORT_BYTES:
            raise InputError(f"larger than {MAX_EXPORT_BYTES >> 20} MB: not an export of one action", path=path)
        text = b"".join(chunks).decode("utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read an exported action ({getattr(e, 'strerror', None) or e})", path=path) from e
    try:
        return json.loads(text)
    except RecursionError:
        raise InputError("JSON nested too deep: not an export; `export ID --json` writes one", path=path) from None
    except ValueError as e:
        if text.lstrip("\ufeff \t\r\n").startswith(CSV_HEADER):
            msg = "CSV exports cannot be imported; export with --json (`keyclone library --db DB export ID --json`)"
            raise InputError(msg, path=path) from None
        raise InputError(
            f"not a JSON export ({e}); `keyclone library --db DB export ID --json` writes one", path=path
        ) from None


def _number(x, what: str, where: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise InputError(f"{what} must be a number, got {x!r}", path=where)
    v = float(x) if not isinstance(x, int) or abs(x) < 2**1000 else math.inf
    if not math.isfinite(v):
        raise InputError(f"{what} is {x!r:.40} (NaN, inf or too large); give a finite number", path=where)
    return v


def parse_export(doc, where: str) -> ParsedExport:
    """An export document's key poses, checked; :class:`InputError` (path ``where``) naming the key pose otherwise."""
    if not isinstance(doc, dict):
        raise InputError(
            f"not an exported action (a JSON object with 'keyposes'), got a {type(doc).__name__}", path=where
        )
    kps = doc.get("keyposes")
    if not isinstance(kps, list):
        raise InputError(
            "not an exported action: no 'keyposes' list; `keyclone library export ID --json` writes one", path=where
        )
    if not kps:
        raise InputError("the action has no key poses ('keyposes' is empty): nothing to store", path=where)
    check_size(len(kps), MAX_KEYPOSES, "key poses", where)
    counts = np.zeros((len(kps), N_JOINTS), dtype=np.int64)
    t_s = np.zeros(len(kps))
    for k, kp in enumerate(kps):
        if not isinstance(kp, dict) or "counts" not in kp or "t_s" not in kp:
            raise InputError(
                f'key pose {k}: expected {{"t_s": seconds, "counts": [6 ints]}}, got {kp!r:.80}', path=where
            )
        c = kp["counts"]
        if not isinstance(c, list) or len(c) != N_JOINTS:
            raise InputError(f"key pose {k}: 'counts' must be a list of {N_JOINTS} integers, got {c!r:.80}", path=where)
        for j, x in enumerate(c):
            v = _number(x, f"key pose {k}: count of {JOINT_NAMES[j]}", where)
            if v != int(v):
                raise InputError(f"key pose {k}: count of {JOINT_NAMES[j]} is {x!r}; counts are integers", path=where)
            if not MIN_COUNTS[j] <= v <= MAX_COUNTS[j]:
                raise InputError(
                    f"key pose {k}: count {int(v)} of {JOINT_NAMES[j]} is outside Table 6 "
                    f"({MIN_COUNTS[j]}..{MAX_COUNTS[j]}); an export holds only counts a replay commands: "
                    "fix the file (nothing is clamped on import)",
                    path=where,
                )
            counts[k, j] = int(v)
        t_s[k] = _number(kp["t_s"], f"key pose {k}: t_s", where)
    span = np.abs(t_s - t_s[0])
    if np.any(span > 1e12):  # (far past any limit below; keeps the microseconds inside int64)
        raise InputError(
            f"key-pose times span {span.max():.3g} s: t_s is in seconds from the action's start", path=where
        )
    t_us = np.rint((t_s - t_s[0]) * 1e6).astype(np.int64)
    steps = np.diff(t_us)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise InputError(
            f"key pose {k}: t_s {float(t_s[k])!r} is not after key pose {k - 1}'s ({float(t_s[k - 1])!r}); "
            "times must increase (by at least 1 us)",
            path=where,
        )
    check_plausible_seconds(t_us * 1e-6, action="action", item="key pose", unit_hint="t_s is in seconds", where=where)
    record = None
    if doc.get("record") is not None:
        r = doc["record"]
        try:
            record = base64.b64decode(r, validate=True) if isinstance(r, str) else None
        except (binascii.Error, ValueError):
            record = None
        if not record:
            raise InputError(
                "'record' is not the base64 of a record; remove it to import from the key poses", path=where
            )
    name = doc.get("name")
    if name is not None and (not isinstance(name, str) or not name.strip()):
        raise InputError(f"'name' must be a non-blank string, got {name!r}", path=where)
    tags = doc.get("tags", [])
    if not isinstance(tags, list) or not all(isinstance(x, str) for x in tags):
        raise InputError(f"'tags' must be a list of strings, got {tags!r:.80}", path=where)
    source = doc.get("source") or where
    if not isinstance(source, str):
        raise InputError(f"'source' must be a string, got {source!r:.80}", path=where)
    frames = doc.get("frames", 0) or 0
    if isinstance(frames, bool) or not isinstance(frames, int) or not 0 <= frames <= MAX_FRAMES:
        raise InputError(f"'frames' must be an integer 0..{MAX_FRAMES:,}, got {frames!r:.40}", path=where)
    return ParsedExport(counts, t_us, record, name, tuple(tags), source, int(frames))


def record_keyposes(record: bytes, counts: np.ndarray, t_us: np.ndarray, where: str):
    """``((K, 6) counts, (K,) seconds)`` as ``record`` decodes them when it is a track record giving exactly
    these key poses and times, else ``(None, why)``."""
    try:
        if enc.blob_kind(record, where) != enc.KIND_TRACKS:
            return None, "its record is not a track record"
        kp, kt = enc.decode_tracks(record, where).keyposes()
    except InputError as e:
        return None, f"its record does not decode ({e.message})"
    if kp.shape != counts.shape or not np.array_equal(kp, counts) or not np.array_equal(np.rint(kt * 1e6), t_us):
        return None, "its record does not give these key poses (edited?)"
    return (kp, kt), ""


@njit(cache=True)
def _joint_breakpoints(frames, v, lo, hi, must):
    """Indices (into ``frames``) a joint needs so that its linear interpolation, rounded and clamped, is ``v``
    exactly (a line spans at most 64 key poses: time linear in them; ``exact_tracks`` checks the result)."""
    n = len(frames)
    keep = np.zeros(n, dtype=np.bool_)
    keep[0] = True
    a = 0
    for i in range(1, n):
        ok = not (must[i] or i == n - 1 or i - a >= 64)
        slope = (v[i + 1] - v[a]) / (frames[i + 1] - frames[a]) if ok else 0.0
        for m in range(a + 1, i + 1 if ok else a + 1):  # would a line a -> i+1 give back every point between?
            if min(max(np.rint(slope * (frames[m] - frames[a]) + v[a]), lo), hi) != v[m]:
                ok = False
                break
        if not ok:
            keep[i] = True
            a = i
    return np.flatnonzero(keep)


def exact_tracks(counts: np.ndarray, t_us: np.ndarray, where: str) -> tuple[enc.Tracks, str]:
    """Tracks (quantum 1) whose ``keyposes()`` are exactly ``counts`` at ``t_us``; and a warning ("" when exact).

    The grid is the largest period every time is a multiple of (an MSR export: its 33,333 us);
    when that grid would be finer than the record format allows, 1 ms (times rounded: warned).
    """
    c = np.asarray(counts, dtype=np.int64)
    t = np.asarray(t_us, dtype=np.int64) - int(t_us[0])
    warning = ""
    period = int(np.gcd.reduce(t[1:])) if len(t) > 1 else 1000
    if period <= 0 or int(t[-1]) // period > MAX_LAST_FRAME:
        period = 1000
        if np.any(t % 1000):
            warning = "key-pose times rounded to 1 ms (their microsecond grid is too fine for the record format)"
        if np.any(np.diff(np.rint(t / 1000.0)) <= 0):
            raise InputError("key-pose times must be at least 1 ms apart on this long an action", path=where)
    fr = np.rint(t / period).astype(np.int64)
    full = enc.Tracks(
        period,
        int(fr[-1]),
        1,
        tuple(fr.copy() for _ in range(N_JOINTS)),
        tuple(c[:, j].copy() for j in range(N_JOINTS)),
    )
    if len(fr) <= 2:
        return full, warning
    covered = np.zeros(len(fr), dtype=bool)
    keeps = []
    for j in range(N_JOINTS):  # the last joint keeps every time no other joint kept (the union stays the same)
        must = ~covered if j == N_JOINTS - 1 else np.zeros(len(fr), dtype=bool)
        kj = _joint_breakpoints(fr, c[:, j].astype(np.float64), float(MIN_COUNTS[j]), float(MAX_COUNTS[j]), must)
        covered[kj] = True
        keeps.append(kj)
    lean = enc.Tracks(period, int(fr[-1]), 1, tuple(fr[k] for k in keeps), tuple(c[k, j] for j, k in enumerate(keeps)))
    kp, kt = lean.keyposes()
    if (
        kp.shape == c.shape
        and np.array_equal(kp, clamp_counts(c)[0])
        and np.array_equal(np.rint(kt * 1e6), fr * period)
    ):
        return lean, warning
    return full, warning  # (every breakpoint on every joint is exact by construction)
