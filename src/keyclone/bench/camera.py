"""``keyclone bench camera``: MediaPipe Pose and the depth lifting per frame (docs/benchmarks/camera.md)."""

from __future__ import annotations

import sys


def register(bench_subparsers) -> None:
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

    import numpy as np

    ts = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1000.0 * float(np.median(ts))


def cmd_bench_camera(args) -> int:
    import os
    import platform

    import numpy as np

    from ..errors import KeycloneError
    from ..source.lifting import Intrinsics, lift_landmarks

    n = max(1, int(args.frames))
    rng = np.random.default_rng(0)
    intr = Intrinsics(640, 480, 600.0, 600.0, 320.0, 240.0)
    depth = rng.integers(1500, 2500, (480, 640)).astype(np.uint16)
    uv = np.column_stack([rng.uniform(0, 640, 33), rng.uniform(0, 480, 33)])
    lift = _median_ms(lambda: lift_landmarks(uv, np.ones(33), depth, intr), n)
    rows = [("depth lifting, 33 landmarks, 5x5 window", lift)]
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
    print("| what | median ms / frame | frames / s |\n|---|---|---|")
    for what, ms in rows:
        print(f"| {what} | {ms:.2f} | {1000.0 / ms:.0f} |")
    return 0
