"""Live skeleton sources behind one interface, ``with open_live_source(SPEC, **opts) as src: for frame in
src.frames(): ...``; frames without a person are not yielded."""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ..errors import InputError
from .livebase import LiveFrame, LiveSource, MissingExtraError, SourceSpec, require  # noqa: F401 (public here too)
from .skeleton import Skeleton

SPEC_FORMS = ("camera:INDEX", "video:PATH", "realsense[:SERIAL]", "file:PATH", "demo:NAME")


def parse_spec(spec: str) -> SourceSpec:
    """``"camera:0"`` -> SourceSpec("camera", "0"); raises InputError listing the forms."""
    s = str(spec).strip()
    kind, _, arg = s.partition(":")
    kind, arg = kind.lower(), arg or ("0" if kind.lower() == "camera" else "")
    need = {"video": "give a path, as in video:recording.mp4", "file": "give a path, as in file:recording.csv"}
    need["demo"] = "name the demonstration, as in demo:wave"
    if kind == "camera" and not arg.isdigit():
        raise InputError(f"--source {s!r}: the camera index must be a whole number, as in camera:0")
    if kind in need and not arg:
        raise InputError(f"--source {s!r}: {need[kind]}")
    if kind not in ("camera", "realsense", *need):
        raise InputError(f"--source {s!r} is not a live source; expected one of: {', '.join(SPEC_FORMS)}")
    return SourceSpec(kind, arg)


def build_config(cls, opts: dict, spec: str):
    """``cls(**opts)`` with an InputError (listing the valid options) instead of a TypeError."""
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(opts) - names)
    if unknown:
        raise InputError(f"--source {spec}: unknown option(s) {', '.join(unknown)}; valid: {', '.join(sorted(names))}")
    try:
        return cls(**opts)
    except ValueError as e:
        raise InputError(f"--source {spec}: {e}") from e


def open_live_source(spec: str, **opts) -> LiveSource:
    """The live source for ``spec`` (not yet opened: use it in a ``with`` block)."""
    s = parse_spec(spec)
    if s.kind in ("camera", "video"):
        from .camera import CameraConfig, CameraSource

        if s.kind == "video" and not Path(s.arg).is_file():
            raise InputError("video file not found; check the path after video:", path=s.arg)
        return CameraSource(s, build_config(CameraConfig, opts, spec))
    if s.kind == "realsense":
        from .realsense import RealSenseConfig, RealSenseSource

        return RealSenseSource(build_config(RealSenseConfig, {"serial": s.arg, **opts}, spec))
    # file: / demo: replay a recording (or the demonstrator) through the readers
    cfg = build_config(ReplayConfig, opts, spec)
    from .loader import load

    path = s.arg if s.kind == "file" else f"demo:{s.arg}"
    return SkeletonReplaySource(load(path), cfg, spec=f"{s.kind}:{s.arg}")


@dataclass(frozen=True)
class ReplayConfig:
    """How a recorded skeleton is replayed as a live source."""

    realtime: bool = True  # pace frames to their timestamps (False: as fast as the consumer reads)
    max_seconds: float = 0.0  # stop after this much source time (0 = the whole recording)

    def __post_init__(self) -> None:
        if not self.max_seconds >= 0:
            raise ValueError(f"max_seconds must be >= 0, got {self.max_seconds}")


class SkeletonReplaySource(LiveSource):
    """A recorded :class:`Skeleton` served frame by frame, paced on absolute deadlines."""

    def __init__(self, skel: Skeleton, cfg: ReplayConfig = ReplayConfig(), spec: str = ""):
        self.skel, self.cfg, self.spec = skel, cfg, spec or (skel.source or "replay")
        self.joint_names, self.rate_hz = skel.joint_names, float(skel.rate_hz)

    def frames(self) -> Iterator[LiveFrame]:
        t = self.skel.times_s - (self.skel.times_s[0] if self.skel.n_frames else 0.0)
        start = time.monotonic()
        for k in range(self.skel.n_frames):
            if self.cfg.max_seconds and t[k] > self.cfg.max_seconds:
                return
            if self.cfg.realtime:
                delay = start + float(t[k]) - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            yield LiveFrame(float(t[k]), self.skel.positions_m[k].copy(), self.skel.confidence[k].copy())


def frames_to_skeleton(
    frames: list[LiveFrame], joint_names: tuple[str, ...], *, source: str = "", rate_hz: float = 0.0
) -> Skeleton:
    """Collect live frames into a :class:`Skeleton` (times re-based, non-increasing ones dropped)."""
    t_all = np.array([f.t_s for f in frames], dtype=np.float64)
    kept = [f for f, ok in zip(frames, t_all > np.maximum.accumulate(np.r_[-np.inf, t_all[:-1]])) if ok]
    n, j = len(kept), len(joint_names)
    pos = np.array([f.positions_m for f in kept], dtype=np.float64).reshape(n, j, 3)
    conf = np.array([f.confidence for f in kept], dtype=np.float64).reshape(n, j)
    t = np.array([f.t_s - kept[0].t_s for f in kept], dtype=np.float64)
    if not rate_hz and n > 1:
        rate_hz = float((n - 1) / (t[-1] - t[0]))
    return Skeleton(pos, tuple(joint_names), t, conf, source, float(rate_hz), np.arange(n))
