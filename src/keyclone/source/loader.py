"""One entry point for every skeleton source, ``load(path, fmt="auto", frames=None, max_gap_frames=3)``: picks
the reader by name and content; what it cannot read is an ``InputError`` naming the file and line."""

from __future__ import annotations

import os
from collections.abc import Iterator
from itertools import chain
from pathlib import Path

from ..errors import InputError
from .csvsrc import read_csv
from .msr import read_msr
from .reader import finish, read_lines
from .skeleton import Skeleton
from .utkinect import read_utkinect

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


def _by_name(s: str) -> str | None:
    name = Path(s).name.lower()
    if name.endswith("_skeleton3d.txt"):
        return "msr"
    if name.startswith("joints_") and name.endswith(".txt"):
        return "utkinect"
    return "csv" if name.endswith(".csv") else None


def _by_content(lines: Iterator[tuple[int, str]], s: str) -> tuple[str, Iterator[tuple[int, str]]]:
    """The format from the first data line, and the lines with the ones read put back (a pipe reads once)."""
    head = []
    for i, text in lines:
        head.append((i, text))
        if text.strip() and not text.lstrip().startswith("#"):
            break
    else:
        raise InputError("empty file: no skeleton frames", path=s)
    text = text.strip()
    n = len(text.replace(",", " ").split())
    kind = "csv" if text.lower().startswith("time_s") else {4: "msr", 61: "utkinect"}.get(n)
    if kind is None:
        raise InputError(
            f"unknown skeleton format: first data line has {n} fields "
            "(MSR has 4, UTKinect 61, CSV starts with a time_s header); pass --format msr|utkinect|csv",
            path=s,
            line=i,
        )
    return kind, chain(head, lines)


def load(
    path: str | os.PathLike, fmt: str = "auto", frames: tuple[int, int] | None = None, max_gap_frames: int = 3
) -> Skeleton:
    """Read a skeleton sequence (from a file or a pipe). ``max_gap_frames``: the longest run of lost-tracking
    frames inside the sequence that is filled by interpolation; a longer one is an ``InputError``."""
    s = str(path)
    if fmt not in FORMATS:
        raise InputError(f"unknown format {fmt!r}; expected one of {', '.join(FORMATS)}", path=s)
    if max_gap_frames < 0:
        raise InputError(f"max_gap_frames must be >= 0, got {max_gap_frames}", path=s)
    if frames is not None and (len(frames) != 2 or frames[0] < 0 or frames[1] < frames[0]):
        raise InputError(f"frames must be (START, END) with 0 <= START <= END, got {frames}", path=s)
    kind = fmt if fmt != "auto" else "demo" if s.startswith("demo:") else _by_name(s)
    if kind == "demo":
        from .demonstrator import load_demo

        return load_demo(s if s.startswith("demo:") else "demo:" + s, frames=frames)
    lines = read_lines(s)
    if kind is None:
        kind, lines = _by_content(lines, s)
    read = {"msr": read_msr, "utkinect": read_utkinect, "csv": read_csv}[kind]
    return finish(path=s, frames=frames, max_gap_frames=max_gap_frames, **read(lines, s)._asdict())
