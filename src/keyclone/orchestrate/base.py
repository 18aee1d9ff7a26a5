"""The demo's shared types: its configuration, one demonstration's data, and progress reporting."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError

PAPER_NAMES = ("I", "II", "III", "IV")
PACES = ("realtime", "fast")


@dataclass
class DemoConfig:
    out_dir: Path  # folder for the library, logs, figures, summary.json, replay.mp4, report.html
    inputs: tuple[Path, ...] = ()  # recordings to use instead of the built-in demonstrator
    names: tuple[str, ...] = PAPER_NAMES  # demonstrator actions, in order (ignored with inputs)
    pace: str = "fast"  # "realtime": frames at the source's rate; "fast": as fast as the link allows
    seed: int = 0  # demonstrator seed (noise and natural variation)
    video: bool = True  # write replay.mp4 (skeleton beside the simulated robot)
    report: bool = True  # write the figures and report.html
    video_fps: float = 15.0  # frames a second of replay.mp4

    def __post_init__(self) -> None:
        self.out_dir = Path(self.out_dir)
        self.inputs = tuple(Path(p) for p in self.inputs)
        if self.pace not in PACES:
            raise InputError(f"--pace must be one of {', '.join(PACES)}, got {self.pace!r}")
        for p in self.inputs:
            if not (str(p).startswith("demo:") or p.is_file()):
                raise InputError(
                    "recording not found; give an existing file (e.g. an MSR *_skeleton3D.txt) or demo:NAME",
                    path=str(p),
                )
        if not self.inputs:
            bad = [n for n in self.names if n not in PAPER_NAMES]
            if bad or not self.names:
                raise InputError(f"demonstrator actions are {', '.join(PAPER_NAMES)}; got {', '.join(bad) or 'none'}")


@dataclass
class ActionData:
    """One demonstration as the PC side computed it (for the figures), and the robot's answer."""

    name: str  # "I".."IV" or the recording's file name
    source: str  # "demo:I" or a path
    skeleton: object  # source.Skeleton
    counts: np.ndarray  # (N, 6) int64 motor counts (PC side)
    times_s: np.ndarray  # (N,) seconds
    event: dict = field(default_factory=dict)  # the robot's memorization decision (JSON)


class Progress:
    """What the orchestration reports while it runs (the CLI shows it with rich)."""

    def step(self, text: str) -> None:  # a new stage begins
        pass

    done = step  # a stage finished (one line of result)
