"""``keyclone bench ik``: per-frame cost of the inverse kinematics (docs/benchmarks/kinematics.md)."""

from __future__ import annotations


def register(bench_subparsers) -> None:
    b = bench_subparsers.add_parser(
        "ik", help="per-frame cost of the IK: whole-sequence solve and live FrameSolver.step"
    )
    b.add_argument("--repeats", type=int, default=20, help="timed runs of the whole sequence (default 20)")
    b.set_defaults(func=cmd_bench_ik)


def cmd_bench_ik(args) -> int:
    """Median per-frame cost on demo:I (249 frames, noisy): ``solve_angles`` and ``FrameSolver.step``."""
    import time

    import numpy as np

    from ..errors import InputError
    from ..kinematics import FrameSolver, solve_angles
    from ..source import demo_action

    if args.repeats < 1:
        raise InputError(f"--repeats must be >= 1, got {args.repeats}")
    sk = demo_action("I")
    seq, step = [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        solve_angles(sk.positions_m, sk.joint_names)
        seq.append((time.perf_counter() - t0) / sk.n_frames)
    for _ in range(max(1, args.repeats // 5)):
        fs = FrameSolver()
        for k in range(sk.n_frames):
            t0 = time.perf_counter()
            fs.step(sk.positions_m[k], sk.joint_names)
            step.append(time.perf_counter() - t0)
    print(f"demo:I, {sk.n_frames} frames")
    print(f"solve_angles (sequence):  {1e6 * float(np.median(seq)):7.1f} us a frame (median of {len(seq)} runs)")
    print(f"FrameSolver.step (live):  {1e6 * float(np.median(step)):7.1f} us a frame (median of {len(step)} frames)")
    return 0
