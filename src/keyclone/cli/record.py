"""``keyclone record``: save a live source (camera, video, RealSense, replay) as a generic CSV.

    keyclone record --source camera:0 --out me.csv --seconds 10 [--preview]

The CSV is the generic skeleton format the readers load back (``keyclone.source.load``),
so a recording can be used later like any other file. Recording stops after
``--seconds`` of capture time, at the end of a video, or on Ctrl-C (what was captured
is still written). The preview window is optional and skipped on a headless machine.

This module only composes: the sources live in ``keyclone.source.live``; it must not
import mediapipe, OpenCV or pyrealsense2 except through the source modules.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TextIO

import numpy as np

from ..errors import InputError, KeycloneError

PREVIEW_WINDOW = "keyclone record (q to stop)"


@dataclass(frozen=True)
class RecordConfig:
    """One ``keyclone record`` run."""

    source: str  # live source spec, e.g. camera:0, video:clip.mp4, realsense, demo:wave
    out: Path  # CSV file to write (parent folders are created)
    seconds: float = 0.0  # stop after this much capture time (0 = until the source ends / Ctrl-C)
    preview: bool = False  # show the colour image with the joints (skipped without a display)
    max_frames: int = 0  # stop after this many recorded frames (0 = no limit)

    def __post_init__(self) -> None:
        if not self.seconds >= 0:
            raise InputError(f"--seconds must be >= 0, got {self.seconds}")
        if self.max_frames < 0:
            raise InputError(f"--max-frames must be >= 0, got {self.max_frames}")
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


def display_available() -> bool:
    """False on a headless Linux machine (no X11 / Wayland display)."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


class Preview:
    """An OpenCV window showing the colour image and the joints; inactive when it cannot open."""

    def __init__(self, err: TextIO):
        self.active = False
        self.err = err
        if not display_available():
            print("keyclone record: no display (DISPLAY / WAYLAND_DISPLAY unset): preview skipped", file=err)
            return
        from ..source.live import MissingExtraError, require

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
                    colour = (0, 200, 0) if c >= 0.5 else (0, 0, 255)
                    cv2.circle(img, (int(u), int(v)), 4, colour, -1)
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
            try:
                self.cv2.destroyWindow(PREVIEW_WINDOW)
            except self.cv2.error:
                pass


def run_record(
    cfg: RecordConfig, *, open_source: Callable | None = None, out: TextIO | None = None, err: TextIO | None = None
) -> int:
    """Record ``cfg.source`` into ``cfg.out``; returns the exit code. ``open_source`` is for tests."""
    out = sys.stdout if out is None else out  # looked up per call: sys.stdout may be replaced
    err = sys.stderr if err is None else err
    from ..source.live import frames_to_skeleton, open_live_source, parse_spec

    spec = parse_spec(cfg.source)
    opts: dict = {}
    if cfg.seconds:
        opts["max_seconds"] = cfg.seconds
    if cfg.preview and spec.kind in ("camera", "video", "realsense"):
        opts["keep_images"] = True
    if spec.kind in ("file", "demo"):
        opts["realtime"] = False  # a recording converts at full speed
    src = (open_source or open_live_source)(cfg.source, **opts)
    frames = []
    interrupted = False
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
                    frames.append(f)
                    if preview is not None and not preview.show(f):
                        break
                    if cfg.max_frames and len(frames) >= cfg.max_frames:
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
    # drop the images before collecting: only positions go to the file
    skel = frames_to_skeleton(frames, src.joint_names, source=src.spec, rate_hz=src.rate_hz)
    path = Path(cfg.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    from ..source.csvsrc import write_csv

    write_csv(finite_for_file(skel), tmp)
    os.replace(tmp, path)
    from ..source.skeleton import IK_JOINTS

    ik = [skel.joint_names.index(j) for j in IK_JOINTS if j in skel.joint_names]
    good = float(np.mean(skel.confidence[:, ik] >= 0.5)) if ik else 0.0
    dur = float(skel.times_s[-1]) if skel.n_frames else 0.0
    print(
        f"{path}: {skel.n_frames} frames over {dur:.2f} s from {src.spec}; "
        f"IK joints confident (>= 0.5) {100 * good:.0f}% of the time" + (" (stopped by Ctrl-C)" if interrupted else ""),
        file=out,
    )
    return 0


def cmd_record(args) -> int:
    cfg = RecordConfig(
        source=args.source, out=Path(args.out), seconds=args.seconds, preview=args.preview, max_frames=args.max_frames
    )
    return run_record(cfg)


def register(subparsers, bench_subparsers) -> None:
    p = subparsers.add_parser(
        "record",
        help="record a live source (camera, video, RealSense) to a skeleton CSV",
        description="Record a live skeleton source into the generic CSV format. Sources: camera:INDEX, "
        "video:PATH, realsense[:SERIAL] (need the camera extra: make camera), file:PATH, demo:NAME.",
    )
    p.add_argument(
        "--source",
        required=True,
        metavar="SPEC",
        help="camera:INDEX | video:PATH | realsense[:SERIAL] | file:PATH | demo:NAME",
    )
    p.add_argument("--out", required=True, metavar="FILE.csv", help="CSV file to write")
    p.add_argument(
        "--seconds",
        type=float,
        default=0.0,
        metavar="S",
        help="stop after S seconds of capture time (default: until the source ends or Ctrl-C)",
    )
    p.add_argument("--max-frames", type=int, default=0, metavar="N", help="stop after N recorded frames")
    p.add_argument("--preview", action="store_true", help="show a preview window (skipped without a display)")
    p.set_defaults(func=cmd_record)

    b = bench_subparsers.add_parser(
        "camera",
        help="time MediaPipe Pose per frame (camera extra) and the depth lifting",
        description="Median time per frame of MediaPipe Pose (model_complexity=1, CPU) on skimage's astronaut "
        "photo, in detection and tracking mode, and of the RealSense depth lifting of 33 landmarks.",
    )
    b.add_argument("--frames", type=int, default=30, help="frames timed per measurement (default 30)")
    b.set_defaults(func=cmd_bench_camera)


def _median_ms(fn, n: int) -> float:
    import time

    ts = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1000.0 * float(np.median(ts))


def cmd_bench_camera(args) -> int:
    import os
    import platform

    from ..source.lifting import Intrinsics, lift_landmarks

    n = max(1, int(args.frames))
    rng = np.random.default_rng(0)
    intr = Intrinsics(640, 480, 600.0, 600.0, 320.0, 240.0)
    depth = rng.integers(1500, 2500, (480, 640)).astype(np.uint16)
    uv = np.column_stack([rng.uniform(0, 640, 33), rng.uniform(0, 480, 33)])
    rows = [
        ("depth lifting, 33 landmarks, 5x5 window", _median_ms(lambda: lift_landmarks(uv, np.ones(33), depth, intr), n))
    ]
    try:
        from skimage import data

        from ..source.camera import PoseConfig, PoseEstimator

        img = data.astronaut()
        for static in (True, False):
            with PoseEstimator(PoseConfig(static_image_mode=static)) as est:
                est.process(img)  # warm-up (graph start, first detection)
                ms = _median_ms(lambda: est.process(img), n)
            rows.append((f"MediaPipe Pose 512x512, {'detect every frame' if static else 'tracking'}", ms))
    except (ImportError, KeycloneError) as e:
        print(f"MediaPipe not timed: {e}", file=sys.stderr)
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, python {platform.python_version()}, "
        f"numpy {np.__version__}; {n} frames each"
    )
    print("| what | median ms / frame | frames / s |")
    print("|---|---|---|")
    for what, ms in rows:
        print(f"| {what} | {ms:.2f} | {1000.0 / ms:.0f} |")
    return 0
