"""``keyclone record``: a live source saved as a generic CSV that the readers load back; what was captured
is written even on Ctrl-C."""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TextIO

import numpy as np

from ..errors import InputError
from .reader import MAX_FRAMES

PREVIEW_WINDOW = "keyclone record (q to stop)"


@dataclass(frozen=True)
class RecordConfig:
    source: str  # live source spec, e.g. camera:0, video:clip.mp4, realsense, demo:wave
    out: Path  # CSV file to write (parent folders are created)
    seconds: float = 0.0  # stop after this much capture time (0 = until the source ends / Ctrl-C)
    preview: bool = False  # show the colour image with the joints (skipped without a display)
    max_frames: int = 0  # stop after this many recorded frames (0 = MAX_FRAMES, the readers' limit)

    def __post_init__(self) -> None:
        if not self.seconds >= 0:
            raise InputError(f"--seconds must be >= 0, got {self.seconds}")
        if not 0 <= self.max_frames <= MAX_FRAMES:
            raise InputError(f"--max-frames must be 0..{MAX_FRAMES} (the readers' limit), got {self.max_frames}")
        if Path(self.out).suffix.lower() != ".csv":
            raise InputError("--out must name a .csv file (the generic skeleton format)", path=str(self.out))


def finite_for_file(skel):
    """The CSV format refuses NaN: a joint with no position takes its last one (or 0), confidence 0."""
    pos, conf = skel.positions_m.copy(), skel.confidence.copy()
    bad = ~np.isfinite(pos).all(axis=2)
    if not bad.any():
        return skel
    last = np.zeros((pos.shape[1], 3))
    for k in range(pos.shape[0]):
        pos[k][bad[k]] = last[bad[k]]
        last[~bad[k]] = pos[k][~bad[k]]
    conf[bad] = 0.0
    return replace(skel, positions_m=pos, confidence=conf)


class Preview:
    """An OpenCV window showing the colour image and the joints; inactive when it cannot open."""

    def __init__(self, err: TextIO):
        self.active, self.err = False, err
        if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            print("keyclone record: no display (DISPLAY / WAYLAND_DISPLAY unset): preview skipped", file=err)
            return
        from .livebase import MissingExtraError, require

        try:
            self.cv2 = require("cv2", "camera")
        except MissingExtraError as e:
            print(f"keyclone record: preview skipped: {e}", file=err)
            return
        self.active = True

    def show(self, frame) -> bool:
        """Draw one frame; False when the user asked to stop (q or Esc)."""
        if not self.active or frame.image_rgb is None:
            return True
        cv2 = self.cv2
        img = cv2.cvtColor(frame.image_rgb, cv2.COLOR_RGB2BGR)
        if frame.pixels is not None:
            for (u, v), c in zip(frame.pixels, frame.confidence):
                if np.isfinite(u) and np.isfinite(v):
                    cv2.circle(img, (int(u), int(v)), 4, (0, 200, 0) if c >= 0.5 else (0, 0, 255), -1)
        try:
            cv2.imshow(PREVIEW_WINDOW, img)
            key = cv2.waitKey(1) & 0xFF
        except cv2.error as e:  # an OpenCV build without GUI support
            print(f"keyclone record: preview skipped ({e})".splitlines()[0], file=self.err)
            self.active = False
            return True
        return key not in (ord("q"), 27)

    def close(self) -> None:
        if self.active:
            with contextlib.suppress(self.cv2.error):
                self.cv2.destroyWindow(PREVIEW_WINDOW)


def run_record(
    cfg: RecordConfig, *, open_source: Callable | None = None, out: TextIO | None = None, err: TextIO | None = None
) -> int:
    """Record ``cfg.source`` into ``cfg.out``; returns the exit code. ``open_source`` is for tests."""
    from .csvsrc import write_csv
    from .live import frames_to_skeleton, open_live_source, parse_spec
    from .skeleton import IK_JOINTS

    out = sys.stdout if out is None else out  # looked up per call: sys.stdout may be replaced
    err = sys.stderr if err is None else err
    spec = parse_spec(cfg.source)
    opts: dict = {"max_seconds": cfg.seconds} if cfg.seconds else {}
    if cfg.preview and spec.kind in ("camera", "video", "realsense"):
        opts["keep_images"] = True
    if spec.kind in ("file", "demo"):
        opts["realtime"] = False  # a recording converts at full speed
    src = (open_source or open_live_source)(cfg.source, **opts)
    frames, interrupted = [], False
    preview = Preview(err) if cfg.preview else None
    try:
        with src:
            print(
                f"keyclone record: reading {src.spec} ({len(src.joint_names)} joints, ~{src.rate_hz:.0f} Hz); "
                "Ctrl-C stops",
                file=err,
            )
            try:
                for f in src.frames():
                    if cfg.seconds and f.t_s > cfg.seconds:
                        break
                    frames.append(replace(f, image_rgb=None, pixels=None))  # the images only for the preview
                    if preview is not None and not preview.show(f):
                        break
                    if len(frames) >= (cfg.max_frames or MAX_FRAMES):
                        break
            except KeyboardInterrupt:
                interrupted = True
    finally:
        if preview is not None:
            preview.close()
    if not frames:
        raise InputError(
            f"no frame with a person came from {src.spec}; nothing written "
            "(is someone in view, lit, and waist-up or more in the picture?)"
        )
    skel = frames_to_skeleton(frames, src.joint_names, source=src.spec, rate_hz=src.rate_hz)
    path = Path(cfg.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    write_csv(finite_for_file(skel), tmp)
    os.replace(tmp, path)
    ik = [skel.joint_names.index(j) for j in IK_JOINTS if j in skel.joint_names]
    good = float(np.mean(skel.confidence[:, ik] >= 0.5)) if ik else 0.0
    dur = float(skel.times_s[-1]) if skel.n_frames else 0.0
    why = " (stopped by Ctrl-C)" if interrupted else f" (stopped at the {MAX_FRAMES}-frame limit)"
    why *= interrupted or len(frames) == MAX_FRAMES
    print(
        f"{path}: {skel.n_frames} frames over {dur:.2f} s from {src.spec}; "
        f"IK joints confident (>= 0.5) {100 * good:.0f}% of the time" + why,
        file=out,
    )
    return 0
