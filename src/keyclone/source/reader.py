"""What every skeleton reader shares: reading text one line at a time, turning token rows into arrays
(both refusing what is no recording, with the line), and ``finish``, the rules applied to the parsed
arrays (selection, trimming, gap filling, re-based times)."""

from __future__ import annotations

import errno
import os
import stat
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import InputError
from .skeleton import Skeleton

# Joints the inverse kinematics reads (plus a pelvis: hips, hip_center or spine). Long
# tracking gaps in these reject the recording; other joints are always filled.
NEEDED_JOINTS: tuple[str, ...] = tuple(
    "shoulder_left shoulder_right elbow_left elbow_right wrist_left wrist_right".split()
)
GAP_CHECKED_JOINTS: tuple[str, ...] = NEEDED_JOINTS + ("hip_left", "hip_right")

#: Longest recording a reader accepts (55 minutes at 30 Hz); the library refuses longer actions too.
MAX_FRAMES = 100_000
#: Largest frame id (UTKinect's id column, a CSV's frame_id).
MAX_FRAME_ID = 2**31 - 1
#: Longest line of a recording (a row of 20 joints' x, y, z, c takes about 1,000).
MAX_LINE_CHARS = 1 << 16
#: Largest coordinate magnitude a source may hold (metres; millimetre data still fits).
MAX_ABS_COORD_M = 1e4
#: Shortest step between two frames (no skeleton tracker runs at 1 kHz) and the longest pause.
MIN_FRAME_STEP_S, MAX_FRAME_GAP_S = 1e-3, 60.0
#: A frame whose arm joints (``NEEDED_JOINTS``) all lie within this of each other holds no person.
MIN_ARM_SPAN_M = 0.01
_CHUNK_ROWS = 4096


class Parsed(NamedTuple):
    """What a reader parses from a file, before ``finish`` (see there; ``rate_hz`` 0: from the times)."""

    positions_m: np.ndarray
    joint_names: tuple[str, ...]
    confidence: np.ndarray
    missing: np.ndarray
    frame_ids: np.ndarray
    times_s: np.ndarray
    lines: np.ndarray
    rate_hz: float
    meta: dict


def read_lines(path: str | os.PathLike) -> Iterator[tuple[int, str]]:
    """``(line number, text)`` of each line, read one at a time from a file or a pipe (a FIFO,
    ``<(...)``), a UTF-8 BOM skipped; ``InputError`` for anything else, undecodable text or an overlong line."""
    s, i = str(path), 0
    try:
        mode = os.stat(s).st_mode
    except OSError as e:
        why = {errno.ENOENT: "no such file (expected a skeleton recording or demo:NAME)", errno.ELOOP: "a symlink loop"}
        raise InputError(why.get(e.errno, f"cannot open: {e.strerror}"), path=s) from None
    if stat.S_ISDIR(mode):
        raise InputError("is a directory; expected a skeleton recording file (or demo:NAME)", path=s)
    if not (stat.S_ISREG(mode) or stat.S_ISFIFO(mode)):
        raise InputError("not a file or a pipe (a device?); expected a skeleton recording", path=s)
    try:
        with open(s, encoding="utf-8-sig") as fh:
            while line := fh.readline(MAX_LINE_CHARS):
                i += 1
                if len(line) == MAX_LINE_CHARS and not line.endswith("\n"):
                    raise InputError(f"line longer than {MAX_LINE_CHARS} characters: not a recording", path=s, line=i)
                yield i, line
    except UnicodeDecodeError:
        raise InputError("not a text file (cannot decode as UTF-8)", path=s) from None
    except OSError as e:
        raise InputError(f"cannot read file: {e.strerror}", path=s) from e


def refuse(mask: np.ndarray, lines: np.ndarray, path: str, message: Callable[..., str]) -> None:
    """``InputError`` on the line of the first row where ``mask`` holds, saying ``message(row, *other indices)``."""
    if mask.any():
        k, *rest = (int(x) for x in np.argwhere(mask)[0])
        raise InputError(message(k, *rest), path=path, line=int(lines[k]))


def parse_float(token: str, path: str, line: int, what: str = "value") -> float:
    """One finite float, or an ``InputError`` naming the line."""
    try:
        v = float(token)
    except ValueError:
        raise InputError(f"{what} {token!r} is not a number", path=path, line=line) from None
    if not np.isfinite(v):
        raise InputError(f"{what} is {token!r}; expected a finite number", path=path, line=line)
    return v


def table(
    rows: Iterable[tuple[int, list[str]]], path: str, rows_per_frame: int = 1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(line, tokens)`` rows, all of one length -> ``(values (n, k) float64, empty (n, k) bool, lines
    (n,))``; an empty token reads 0 and is marked in ``empty``. Refuses a non-numeric or non-finite token
    and more than ``MAX_FRAMES`` frames (``rows_per_frame`` rows each) before storing them."""
    vals, empty, lines, buf, at = [], [], [], [], []

    def convert() -> None:
        a = np.array(buf, dtype=str)
        e = a == ""
        a[e] = "0"
        try:
            v = a.astype(np.float64)
        except ValueError:
            v = None
        if v is None or not np.isfinite(v).all():
            for tok, i in zip(buf, at):  # find the first bad value to name its line
                for t in tok:
                    parse_float(t or "0", path, i)
        vals.append(v), empty.append(e), lines.append(np.asarray(at, dtype=np.int64))
        buf.clear(), at.clear()

    limit = MAX_FRAMES * rows_per_frame
    for n, (i, tok) in enumerate(rows):
        if n == limit:
            raise InputError(
                f"longer than {MAX_FRAMES} frames (the limit, 55 minutes at 30 Hz): split the recording",
                path=path,
                line=i,
            )
        buf.append(tok), at.append(i)
        if len(buf) == _CHUNK_ROWS:
            convert()
    if buf:
        convert()
    if not lines:
        raise InputError("empty: no skeleton frames in the file", path=path)
    return np.concatenate(vals), np.concatenate(empty), np.concatenate(lines)


def frame_ids(ids: np.ndarray, lines: np.ndarray, path: str, what: str) -> np.ndarray:
    """Float ids -> int64, refusing one that is not a whole number in 0..``MAX_FRAME_ID`` (with its line)."""
    bad = ~((ids >= 0) & (ids <= MAX_FRAME_ID) & (ids == np.floor(ids)))
    refuse(bad, lines, path, lambda k: f"{what} {ids[k]:g} is not an integer in 0..{MAX_FRAME_ID}")
    return ids.astype(np.int64)


def finish(
    *,
    path: Path | str,
    positions_m: np.ndarray,
    joint_names: tuple[str, ...],
    confidence: np.ndarray,
    missing: np.ndarray,
    frame_ids: np.ndarray,
    times_s: np.ndarray,
    lines: np.ndarray,
    rate_hz: float,
    frames: tuple[int, int] | None,
    max_gap_frames: int,
    meta: dict | None = None,
) -> Skeleton:
    """The rules every reader shares, on ``Parsed``'s fields: select ``frames`` (ids, inclusive), trim lost
    frames at both ends, interpolate inner gaps up to ``max_gap_frames`` (confidence 0), refuse longer ones
    of ``GAP_CHECKED_JOINTS``; ``lines`` (each frame's first line) name the line of an error."""
    path = str(path)
    pos = np.asarray(positions_m, dtype=np.float64)
    conf = np.asarray(confidence, dtype=np.float64)
    ids = np.asarray(frame_ids, dtype=np.int64)
    t = np.asarray(times_s, dtype=np.float64)
    ln = np.asarray(lines, dtype=np.int64)

    def bad(msg: str, frame: int | None = None) -> InputError:  # on the first line of that frame
        return InputError(msg, path=path, line=None if frame is None else int(ln[frame]))

    far = ~(np.abs(pos) <= MAX_ABS_COORD_M)  # overflow in the IK's norms, a unit or exponent typo: not a person
    where = f"is not a position in metres (|value| > {MAX_ABS_COORD_M:g}) in the frame starting on this line"
    refuse(far, ln, path, lambda f, j, k: f"joint {joint_names[j]} coordinate {pos[f, j, k]:g} {where}")
    arm = pos[:, [joint_names.index(n) for n in NEEDED_JOINTS]]
    miss = np.asarray(missing, dtype=bool) | (np.ptp(arm, axis=1).max(axis=1) < MIN_ARM_SPAN_M)[:, None]
    if frames is not None:
        sel = (ids >= frames[0]) & (ids <= frames[1])
        if not sel.any():
            raise bad(f"no frames with ids {frames[0]}..{frames[1]} (the file has ids {ids[0]}..{ids[-1]})")
        pos, conf, miss, ids, t, ln = pos[sel], conf[sel], miss[sel], ids[sel], t[sel], ln[sel]
    lost = miss.all(axis=1)
    if lost.all():
        what = "the selected frames are" if frames is not None else "the file is"
        raise bad(f"{what} all zeros or arm joints at one point: no person tracked", 0)
    keep = np.flatnonzero(~lost)
    a, b = int(keep[0]), int(keep[-1]) + 1
    pos, conf, miss, ids, t, ln = pos[a:b].copy(), conf[a:b].copy(), miss[a:b], ids[a:b], t[a:b], ln[a:b]
    lost = lost[a:b]
    _check_runs(lost, max_gap_frames, ln, path, "frames lost (all zeros or arm joints at one point)")
    dt = np.diff(t)  # (a Skeleton's times increase: say where, not a ValueError)

    rule = f"times must increase, by at least {MIN_FRAME_STEP_S * 1e3:g} ms (no skeleton tracker runs at 1 kHz)"
    how = lambda k: "not" if not dt[k] > 0 else f"only {dt[k]:.3g} s"  # noqa: E731
    msg = lambda k: f"frame time {t[k + 1]:g} s is {how(k)} after the previous frame's ({t[k]:g} s); {rule}"  # noqa: E731
    refuse(~(dt >= MIN_FRAME_STEP_S), ln[1:], path, msg)
    msg = f"pass between this frame and the one before (at most {MAX_FRAME_GAP_S:g} s); cut the recording with --frames"
    refuse(~(dt <= MAX_FRAME_GAP_S), ln[1:], path, lambda k: f"{dt[k]:g} s {msg}")  # stream/replay would wait that long
    for j, name in enumerate(joint_names):
        m = miss[:, j]
        if not m.any():
            continue
        if m.all():
            if name in NEEDED_JOINTS:
                raise bad(f"joint {name} is never tracked (always zero)", 0)
            pos[:, j], conf[:, j] = 0.0, 0.0
            continue
        if name in GAP_CHECKED_JOINTS:
            _check_runs(m & ~lost, max_gap_frames, ln, path, f"frames without {name}")
        good = ~m
        for k in range(3):
            pos[m, j, k] = np.interp(t[m], t[good], pos[good, j, k])
        conf[m, j] = 0.0
    rate = rate_hz or (float(1.0 / np.median(dt)) if dt.size else 0.0)
    return Skeleton(pos, tuple(joint_names), t - t[0], conf, path, rate, ids, dict(meta or {}))


def _check_runs(mask: np.ndarray, max_gap: int, lines: np.ndarray, path: str, what: str) -> None:
    """``InputError`` at the first run of True longer than ``max_gap``."""
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    fill = f"at most {max_gap} are filled by interpolation; cut the recording around it with --frames A:B"
    fill += "; in Python, load(..., max_gap_frames=N) fills longer gaps"
    n = ends - starts
    refuse(n > max_gap, lines[starts], path, lambda k: f"{n[k]} consecutive {what} from here ({fill})")
