"""What every skeleton reader shares: reading text with line numbers, parsing numbers, and ``finish``,
the rules applied to the parsed arrays (selection, trimming, gap filling, re-based times)."""

from __future__ import annotations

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


class Parsed(NamedTuple):
    """What a reader parses from a file, before ``finish`` (see there)."""

    positions_m: np.ndarray
    joint_names: tuple[str, ...]
    confidence: np.ndarray
    missing: np.ndarray
    frame_ids: np.ndarray
    times_s: np.ndarray
    lines: np.ndarray
    rate_hz: float
    meta: dict


def read_text(path: Path) -> list[str]:
    """The file's lines (for line-numbered errors); ``InputError`` when unreadable."""
    try:
        with open(path, encoding="utf-8", errors="strict") as fh:
            return fh.read().splitlines()
    except UnicodeDecodeError as e:
        raise InputError("not a text file (cannot decode as UTF-8)", path=str(path)) from e
    except OSError as e:
        raise InputError(f"cannot read file: {e.strerror}", path=str(path)) from e


def parse_float(token: str, path: Path, line: int, what: str = "value") -> float:
    """One finite float, or an ``InputError`` naming the line."""
    try:
        v = float(token)
    except ValueError:
        raise InputError(f"{what} {token!r} is not a number", path=str(path), line=line) from None
    if not np.isfinite(v):
        raise InputError(f"{what} is {token!r}; expected a finite number", path=str(path), line=line)
    return v


def rows_to_array(rows: list[list[str]], linenos: list[int], path: Path, what: str = "value") -> np.ndarray:
    """Token rows -> a float array; a non-numeric or non-finite token -> ``InputError`` naming its line."""
    if not rows:
        raise InputError("empty file: no skeleton rows", path=str(path))
    try:
        arr = np.array(rows, dtype=np.float64)
    except ValueError:
        arr = None
    if arr is None or not np.isfinite(arr).all():
        for tok, i in zip(rows, linenos):  # find the first bad value to name its line
            for t in tok:
                parse_float(t, path, i, what)
        raise AssertionError("unreachable: a bad value was found but not located")
    return arr


#: Largest coordinate magnitude a source may hold (metres; millimetre data still fits).
MAX_ABS_COORD_M = 1e4
#: Longest pause between two consecutive frames of one recording (seconds).
MAX_FRAME_GAP_S = 60.0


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
    """The rules every reader shares, applied to parsed arrays (``Parsed``'s fields). ``missing`` (frames,
    joints) marks joints not tracked; a frame with every joint missing is lost; ``lines`` holds each frame's
    first line for errors. Selection by ``frames`` (ids, inclusive) comes first; then leading and trailing
    lost frames are trimmed; inner gaps up to ``max_gap_frames`` are interpolated in time (confidence 0) and
    longer ones of ``GAP_CHECKED_JOINTS`` are rejected; other joints are always filled."""
    path = str(path)
    pos = np.asarray(positions_m, dtype=np.float64)
    conf = np.asarray(confidence, dtype=np.float64)
    miss = np.asarray(missing, dtype=bool)
    ids = np.asarray(frame_ids, dtype=np.int64)
    t = np.asarray(times_s, dtype=np.float64)
    ln = np.asarray(lines, dtype=np.int64)

    def bad(msg: str, frame: int | None = None) -> InputError:  # on the first line of that frame
        return InputError(msg, path=path, line=None if frame is None else int(ln[frame]))

    if pos.shape[0] == 0:
        raise InputError("no skeleton frames in the file", path=path)
    far = ~(np.abs(pos) <= MAX_ABS_COORD_M)
    if far.any():  # overflow in the IK's norms, a unit or exponent typo: not a person
        f, j, k = (int(x[0]) for x in np.nonzero(far))
        what = f"joint {joint_names[j]} coordinate {pos[f, j, k]:g} is not a position in metres"
        raise bad(f"{what} (|value| > {MAX_ABS_COORD_M:g}) in the frame starting on this line", f)
    if frames is not None:
        sel = (ids >= frames[0]) & (ids <= frames[1])
        if not sel.any():
            raise bad(f"no frames with ids {frames[0]}..{frames[1]} (the file has ids {ids[0]}..{ids[-1]})")
        pos, conf, miss, ids, t, ln = pos[sel], conf[sel], miss[sel], ids[sel], t[sel], ln[sel]
    lost = miss.all(axis=1)
    if lost.all():
        what = "the selected frames are" if frames is not None else "the file is"
        raise bad(f"{what} all zeros: no tracked skeleton", 0)
    keep = np.flatnonzero(~lost)
    a, b = int(keep[0]), int(keep[-1]) + 1
    pos, conf, miss, ids, t, ln = pos[a:b].copy(), conf[a:b].copy(), miss[a:b], ids[a:b], t[a:b], ln[a:b]
    lost = lost[a:b]
    _check_runs(lost, max_gap_frames, ln, path, "frames lost (all zeros)")
    dt = np.diff(t)
    if dt.size and not np.all(dt > 0):  # (a Skeleton's times increase: say where, not a ValueError)
        k = int(np.argmax(~(dt > 0)))
        raise bad(
            f"frame time {t[k + 1]:g} s is not after the previous frame's ({t[k]:g} s); times must increase", k + 1
        )
    if dt.size and not np.all(dt <= MAX_FRAME_GAP_S):  # stream/replay would wait that long
        k = int(np.argmax(~(dt <= MAX_FRAME_GAP_S)))
        what = f"{dt[k]:g} s pass between this frame and the one before (at most {MAX_FRAME_GAP_S:g} s)"
        raise bad(f"{what}; cut the recording with --frames", k + 1)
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
    np.clip(conf, 0.0, 1.0, out=conf)
    return Skeleton(pos, tuple(joint_names), t - t[0], conf, path, float(rate_hz), ids, dict(meta or {}))


def _check_runs(mask: np.ndarray, max_gap: int, lines: np.ndarray, path: str, what: str) -> None:
    """``InputError`` at the first run of True longer than ``max_gap``."""
    if not mask.any():
        return
    m = np.concatenate([[False], mask, [False]])
    d = np.diff(m.astype(np.int8))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1)
    for s, e in zip(starts, ends):
        if e - s > max_gap:
            raise InputError(
                f"{e - s} consecutive {what} from here (at most {max_gap} are filled by interpolation; "
                "cut the recording around it with --frames A:B; in Python, load(..., max_gap_frames=N) "
                "fills longer gaps)",
                path=path,
                line=int(lines[s]),
            )
