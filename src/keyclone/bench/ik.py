"""``keyclone bench ik``: per-frame cost of the inverse kinematics, or (``--branches DIR``) what its branch
hysteresis trades: shoulder jumps against pointing error on recordings (docs/benchmarks/kinematics.md)."""

from __future__ import annotations

HYSTERESIS_DEG = (0.0, 10.0, 25.0, 45.0, 90.0, float("inf"))


def register(bench_subparsers) -> None:
    b = bench_subparsers.add_parser(
        "ik", help="per-frame cost of the IK (whole-sequence solve, live FrameSolver.step), or --branches"
    )
    b.add_argument("--repeats", type=int, default=20, help="timed runs of the whole sequence (default 20)")
    b.add_argument(
        "--branches",
        metavar="DIR",
        help="instead: per branch_hysteresis_deg, shoulder jumps > 120 deg and the angle between the person's "
        "upper arm and the robot's, over the recordings in DIR",
    )
    b.set_defaults(func=cmd_bench_ik)


def branch_rows(skeletons) -> list[dict]:
    """Per hysteresis: jumps > 120 deg between frames in a shoulder of the stored counts, the recordings
    with one, and the angle (deg) between the person's upper arm and the robot's (forward kinematics of
    the counts, after the limits), over every frame of both arms."""
    from dataclasses import replace

    import numpy as np

    from ..kinematics.ik import ARMS, DEFAULT_CONFIG, arm_vectors, forward_arms, solve, torso_frames
    from ..kinematics.joints import JOINT_NAMES, counts_to_angles

    shoulders = [i for i, n in enumerate(JOINT_NAMES) if "shoulder" in n]
    rows = []
    for h in HYSTERESIS_DEG:
        jumps = recordings = 0
        errs = []
        for sk in skeletons:
            a = counts_to_angles(solve(sk, replace(DEFAULT_CONFIG, branch_hysteresis_deg=h)).counts)
            n = int((np.abs(np.diff(a, axis=0))[:, shoulders] > 120).sum())
            jumps, recordings = jumps + n, recordings + (n > 0)
            fk = forward_arms(a)
            person = arm_vectors(sk.positions_m, sk.joint_names, torso_frames(sk.positions_m, sk.joint_names))
            for arm, (d, _) in zip(ARMS, person):
                u = fk[arm[5]] / np.linalg.norm(fk[arm[5]], axis=1, keepdims=True)
                ok = np.all(np.isfinite(d), axis=1)
                errs.append(np.degrees(np.arccos(np.clip(np.sum(u[ok] * d[ok], axis=1), -1, 1))))
        e = np.concatenate(errs)
        rows.append(dict(hysteresis_deg=h, jumps=jumps, recordings=recordings, median_deg=float(np.median(e))))
        rows[-1].update(mean_deg=float(e.mean()), p95_deg=float(np.percentile(e, 95)))
    return rows


def cmd_bench_ik(args) -> int:
    """Median per-frame cost on demo:I (249 frames, noisy): ``solve_angles`` and ``FrameSolver.step``."""
    import time

    import numpy as np

    from ..errors import InputError
    from ..kinematics import FrameSolver, solve_angles
    from ..source import demo_action, load

    if args.branches is not None:
        from ..cli.common import expand_inputs

        skeletons = []
        for f in expand_inputs([args.branches]):
            try:
                skeletons.append(load(f))
            except InputError:
                pass
        print(f"{len(skeletons)} recordings")
        print("| branch_hysteresis_deg | shoulder jumps > 120 deg | recordings with one |", end="")
        print(" direction off the person's: median / mean / p95 (deg) |\n| --- | ---: | ---: | --- |")
        for r in branch_rows(skeletons):
            print(
                f"| {r['hysteresis_deg']:g} | {r['jumps']} | {r['recordings']} | "
                f"{r['median_deg']:.2f} / {r['mean_deg']:.2f} / {r['p95_deg']:.1f} |"
            )
        return 0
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
