"""``keyclone bench keyposes``: per-frame cost of each streaming key-pose detector (docs/benchmarks/keypose.md)."""

from __future__ import annotations

import json


def register(bench_subparsers) -> None:
    b = bench_subparsers.add_parser(
        "keyposes",
        help="per-frame cost of each streaming key-pose detector",
        description="Per-frame cost of each streaming key-pose detector on one --frames-frame action, the median "
        "of --repeats runs, its ratio to uniform sampling timed in the same process, and each detector's delay "
        "in frames. Accuracy on real people is `keyclone evaluate` (Tables 3 and 4).",
    )
    b.add_argument("--frames", type=int, default=250, help="frames in the benchmark action (default 250, as the paper)")
    b.add_argument("--repeats", type=int, default=15, help="timed repeats; the median is reported (default 15)")
    b.add_argument("--json", action="store_true", help="one JSON object on stdout")
    b.set_defaults(func=cmd_bench_keyposes)


def bench_action(n_frames: int = 250, seed: int = 0):
    """A deterministic 6-joint action for timing: smooth strokes plus Kinect-like jitter (counts, times_s)."""
    import numpy as np

    from ..kinematics.joints import MAX_COUNTS, MIN_COUNTS

    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / 15.0
    lo, hi = MIN_COUNTS + 100, MAX_COUNTS - 100
    phase, freq = rng.uniform(0, 2 * np.pi, 6), rng.uniform(0.15, 0.6, 6)
    c = (lo + hi) / 2 + (hi - lo) / 3 * np.sin(2 * np.pi * freq * t[:, None] + phase) + rng.normal(0, 6, (n_frames, 6))
    return np.rint(np.clip(c, MIN_COUNTS, MAX_COUNTS)).astype(np.int64), t


def bench_keyposes(n_frames: int = 250, repeats: int = 15) -> list[dict]:
    """Per-frame cost (median of ``repeats`` runs after one warm-up) of every streaming detector."""
    import statistics
    import time

    from ..keypose import ALGORITHMS, get_detector

    c, t = bench_action(n_frames)
    rows_c, ts = list(c), [float(x) for x in t]
    rows = []
    for name in ALGORITHMS:
        det = get_detector(name)
        if not det.streaming:
            continue
        times = []
        for _ in range(repeats + 1):  # the first run warms caches (numba, numpy)
            s = det.stream()
            t0 = time.perf_counter()
            for i in range(n_frames):
                s.push(rows_c[i], ts[i])
            s.finish()
            times.append(time.perf_counter() - t0)
        us = statistics.median(times[1:]) / n_frames * 1e6
        rows.append(
            dict(algorithm=name, delay_frames=det.delay_frames, frames=n_frames, repeats=repeats, us_per_frame=us)
        )
    base = next(r["us_per_frame"] for r in rows if r["algorithm"] == "uniform")
    for r in rows:
        r["ratio_to_uniform"] = r["us_per_frame"] / base
    return rows


def cmd_bench_keyposes(args) -> int:
    from ..errors import InputError

    if args.frames < 2 or args.repeats < 1:
        raise InputError(f"--frames must be >= 2 and --repeats >= 1, got {args.frames} and {args.repeats}")
    rows = bench_keyposes(args.frames, args.repeats)
    if args.json:
        print(json.dumps({"bench": "keyposes", "rows": rows}))
        return 0
    print(f"streaming key-pose detectors, {args.frames}-frame action, median of {args.repeats} runs:")
    for r in rows:
        print(
            f"  {r['algorithm']:<14} delay {r['delay_frames']} frame(s)  {r['us_per_frame']:8.2f} us/frame  "
            f"{r['ratio_to_uniform']:6.1f}x uniform"
        )
    return 0
