"""One entry point for every skeleton source: ``load(path, fmt="auto", frames=None, max_gap_frames=3)``.

Picks the reader by name and content; anything it cannot read is an ``InputError`` naming the file and,
where it applies, the line. Frame ids (what ``frames=(START, END)`` selects, inclusive): UTKinect's own
``frame_id`` column (30 Hz camera frames); MSR's 0-based frame number; CSV's ``frame_id`` column, else
the 0-based data row; demo: the 0-based frame index.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import InputError
from .reader import finish
from .skeleton import Skeleton

FORMATS = ("auto", "msr", "utkinect", "csv", "demo")


def parse_frames(text: str) -> tuple[int, int]:
    """``"START:END"`` (CLI ``--frames``) -> ``(START, END)``; raises ``InputError`` on anything else."""
    try:
        a, b = text.split(":")
        start, end = int(a), int(b)
    except ValueError:
        raise InputError(f"--frames expects START:END (two integers, inclusive), got {text!r}") from None
    if start < 0 or end < start:
        raise InputError(f"--frames START:END needs 0 <= START <= END, got {text!r}")
    return start, end


def _check_file(p: Path, s: str) -> None:
    if p.is_dir():
        raise InputError("is a directory; expected a skeleton recording file (or demo:NAME)", path=s)
    if not p.is_file():
        raise InputError("no such file (expected a skeleton recording or demo:NAME)", path=s)


def detect_format(path: str | os.PathLike) -> str:
    """``msr``, ``utkinect``, ``csv`` or ``demo`` from the name, then from the first data line."""
    s = str(path)
    if s.startswith("demo:"):
        return "demo"
    name = Path(s).name.lower()
    if name.endswith("_skeleton3d.txt"):
        return "msr"
    if name.startswith("joints_") and name.endswith(".txt"):
        return "utkinect"
    if name.endswith(".csv"):
        return "csv"
    _check_file(Path(s), s)
    try:
        with open(s, encoding="utf-8", errors="replace") as fh:
            lineno, head = next(((i, ln.strip()) for i, ln in enumerate(fh, 1) if ln.strip()), (0, ""))
    except OSError as e:
        raise InputError(f"cannot read file: {e.strerror}", path=s) from e
    if not head:
        raise InputError("empty file: no skeleton frames", path=s)
    if head.lower().startswith("time_s"):
        return "csv"
    tokens = head.replace(",", " ").split()
    if len(tokens) in (4, 61):
        return "msr" if len(tokens) == 4 else "utkinect"
    raise InputError(
        f"unknown skeleton format: first data line has {len(tokens)} fields "
        "(MSR has 4, UTKinect 61, CSV starts with a time_s header); pass --format msr|utkinect|csv",
        path=s,
        line=lineno,
    )


def load(
    path: str | os.PathLike, fmt: str = "auto", frames: tuple[int, int] | None = None, max_gap_frames: int = 3
) -> Skeleton:
    """Read a skeleton sequence. ``max_gap_frames``: the longest run of lost-tracking frames inside the
    sequence that is filled by interpolation; a longer one is an ``InputError``."""
    s = str(path)
    if fmt not in FORMATS:
        raise InputError(f"unknown format {fmt!r}; expected one of {', '.join(FORMATS)}", path=s)
    if max_gap_frames < 0:
        raise InputError(f"max_gap_frames must be >= 0, got {max_gap_frames}", path=s)
    if frames is not None and (len(frames) != 2 or frames[0] < 0 or frames[1] < frames[0]):
        raise InputError(f"frames must be (START, END) with 0 <= START <= END, got {frames}", path=s)
    kind = detect_format(path) if fmt == "auto" else fmt
    if kind == "demo":
        from .demonstrator import load_demo

        return load_demo(s if s.startswith("demo:") else "demo:" + s, frames=frames)
    _check_file(Path(s), s)
    if kind == "msr":
        from .msr import read_msr as read
    elif kind == "utkinect":
        from .utkinect import read_utkinect as read
    else:
        from .csvsrc import read_csv as read
    return finish(path=Path(s), frames=frames, max_gap_frames=max_gap_frames, **read(Path(s))._asdict())
