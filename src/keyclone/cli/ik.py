"""``keyclone ik-report INPUT...``: how the inverse kinematics fares on recordings.

For: per joint, how often the Table 6 limits clamp the angle and by how much (mean /
max excess in degrees, below / above the range), and what arms at rest read on the
first frames (median over files). Feeds docs/benchmarks/kinematics.md.
Must never: change the IK or its limits; it only measures. Unreadable inputs are
reported (and skipped with --skip-bad) rather than hidden.
"""

from __future__ import annotations

import json
import sys

from .common import expand_inputs


def register(subparsers, bench_subparsers) -> None:
    p = subparsers.add_parser(
        "ik-report", help="inverse kinematics on recordings: clamps per joint (how often, how far), rest-pose reading"
    )
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="recording files, directories, or demo:NAME")
    p.add_argument(
        "--format",
        default="auto",
        choices=("auto", "msr", "utkinect", "csv", "demo"),
        help="input format (default: auto, by name and content)",
    )
    p.add_argument("--frames", default=None, metavar="START:END", help="frame ids to keep, inclusive")
    p.add_argument(
        "--first-frames",
        type=int,
        default=3,
        metavar="N",
        help="frames at the start averaged for the rest-pose reading (default 3)",
    )
    p.add_argument("--skip-bad", action="store_true", help="report unreadable inputs and go on (default: exit 2)")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--json", action="store_true", help="one JSON object")
    out.add_argument("--markdown", action="store_true", help="markdown tables (for docs/benchmarks)")
    p.set_defaults(func=cmd_ik_report)

    b = bench_subparsers.add_parser(
        "ik", help="per-frame cost of the IK: whole-sequence solve and live FrameSolver.step"
    )
    b.add_argument("--repeats", type=int, default=20, help="timed runs of the whole sequence (default 20)")
    b.set_defaults(func=cmd_bench_ik)


def summarize(per_file: list[dict], first_frames: int) -> dict:
    """Pure: per-file angle arrays -> the report (per joint clamp rates, excess, rest reading)."""
    import numpy as np

    from ..kinematics import JOINT_NAMES
    from ..kinematics.ik import LIMITS_HIGH_DEG, LIMITS_LOW_DEG

    if not per_file:
        return {"files": 0, "frames": 0, "joints": list(JOINT_NAMES), "per_joint": [], "rest_median_deg": None}
    A = np.concatenate([f["angles_deg"] for f in per_file])
    low = np.maximum(LIMITS_LOW_DEG - A, 0.0)
    high = np.maximum(A - LIMITS_HIGH_DEG, 0.0)
    exc = low + high
    rest = np.array([f["angles_deg"][:first_frames].mean(axis=0) for f in per_file])
    files_clamped = np.array([(limit_mask(f["angles_deg"])).any(axis=0) for f in per_file])
    rows = []
    for j, name in enumerate(JOINT_NAMES):
        c = exc[:, j] > 0
        rows.append(
            {
                "joint": name,
                "range_deg": [round(float(LIMITS_LOW_DEG[j]), 1) + 0.0, round(float(LIMITS_HIGH_DEG[j]), 1) + 0.0],
                "clamped_frames": int(c.sum()),
                "clamped_pct": round(100.0 * float(c.mean()), 2),
                "below_pct": round(100.0 * float((low[:, j] > 0).mean()), 2),
                "above_pct": round(100.0 * float((high[:, j] > 0).mean()), 2),
                "mean_excess_deg": round(float(exc[c, j].mean()), 2) if c.any() else 0.0,
                "median_excess_deg": round(float(np.median(exc[c, j])), 2) if c.any() else 0.0,
                "max_excess_deg": round(float(exc[:, j].max()), 2),
                "clamped_over_10deg_pct": round(100.0 * float((exc[:, j] > 10.0).mean()), 2),
                "files_with_clamps_pct": round(100.0 * float(files_clamped[:, j].mean()), 1),
                "rest_median_deg": round(float(np.median(rest[:, j])), 1),
                "rest_iqr_deg": [
                    round(float(np.percentile(rest[:, j], 25)), 1),
                    round(float(np.percentile(rest[:, j], 75)), 1),
                ],
            }
        )
    truth = [f for f in per_file if "truth_deg" in f]
    if truth:
        err = np.concatenate([np.abs(f["angles_deg"] - f["truth_deg"]) for f in truth])
        for j, r in enumerate(rows):
            r["truth_mean_abs_err_deg"] = round(float(err[:, j].mean()), 2)
            r["truth_p95_abs_err_deg"] = round(float(np.percentile(err[:, j], 95)), 2)
    return {
        "files": len(per_file),
        "frames": int(A.shape[0]),
        "joints": list(JOINT_NAMES),
        "clamped_values": int((exc > 0).sum()),
        "clamped_pct_of_values": round(100.0 * float((exc > 0).mean()), 2),
        "first_frames": first_frames,
        "per_joint": rows,
    }


def limit_mask(angles_deg):
    from ..kinematics.ik import limit_excess_deg

    return limit_excess_deg(angles_deg) > 0


def cmd_ik_report(args) -> int:
    from ..errors import InputError
    from ..kinematics import solve
    from ..source import load, parse_frames

    if args.first_frames < 1:
        raise InputError(f"--first-frames must be >= 1, got {args.first_frames}")
    frames = parse_frames(args.frames) if args.frames else None
    per_file: list[dict] = []
    bad: list[str] = []
    for inp in expand_inputs(args.inputs):
        try:
            sk = load(inp, fmt=args.format, frames=frames)
        except InputError as e:
            if not args.skip_bad:
                raise
            bad.append(e.one_line())
            continue
        tr = solve(sk)
        item = {"input": inp, "angles_deg": tr.angles_deg, "clamped": tr.n_clamped}
        if "angles_deg" in sk.meta:  # the demonstrator's ground truth
            item["truth_deg"] = sk.meta["angles_deg"]
        per_file.append(item)
    rep = summarize(per_file, args.first_frames)
    rep["rejected"] = bad
    if args.json:
        print(json.dumps(rep))
    elif args.markdown:
        print(_markdown(rep))
    else:
        print(_text(rep))
    if bad and not args.json:
        print(f"{len(bad)} input(s) rejected:", file=sys.stderr)
        for b in bad:
            print("  " + b, file=sys.stderr)
    return 0


def _markdown(rep: dict) -> str:
    lines = [
        f"{rep['files']} files, {rep['frames']} frames; {rep.get('clamped_values', 0)} clamped values "
        f"({rep.get('clamped_pct_of_values', 0)}% of frames x joints); {len(rep['rejected'])} rejected.",
        "",
        "| joint | range (deg) | clamped % of frames | below % | above % | > 10 deg out % | mean excess (deg) | median | max | "
        f"files with clamps % | rest reading, first {rep.get('first_frames', 3)} frames: median [IQR] (deg) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rep["per_joint"]:
        lo, hi = r["range_deg"]
        q1, q3 = r["rest_iqr_deg"]
        lines.append(
            f"| {r['joint']} | {lo:g} .. {hi:g} | {r['clamped_pct']} | {r['below_pct']} | {r['above_pct']} | "
            f"{r['clamped_over_10deg_pct']} | "
            f"{r['mean_excess_deg']} | {r['median_excess_deg']} | {r['max_excess_deg']} | "
            f"{r['files_with_clamps_pct']} | {r['rest_median_deg']} [{q1} .. {q3}] |"
        )
    if rep["per_joint"] and "truth_mean_abs_err_deg" in rep["per_joint"][0]:
        lines += ["", "| joint | IK vs ground truth: mean abs error (deg) | 95th percentile (deg) |", "|---|---|---|"]
        for r in rep["per_joint"]:
            lines.append(f"| {r['joint']} | {r['truth_mean_abs_err_deg']} | {r['truth_p95_abs_err_deg']} |")
    return "\n".join(lines)


def _text(rep: dict) -> str:
    out = [f"{rep['files']} files, {rep['frames']} frames, {rep.get('clamped_values', 0)} clamped values"]
    out.append(f"{'joint':18s} {'clamp%':>7s} {'below%':>7s} {'above%':>7s} {'mean':>6s} {'max':>7s} {'rest':>6s}")
    for r in rep["per_joint"]:
        out.append(
            f"{r['joint']:18s} {r['clamped_pct']:7.2f} {r['below_pct']:7.2f} {r['above_pct']:7.2f} "
            f"{r['mean_excess_deg']:6.2f} {r['max_excess_deg']:7.2f} {r['rest_median_deg']:6.1f}"
        )
    return "\n".join(out)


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
    seq = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        solve_angles(sk.positions_m, sk.joint_names)
        seq.append((time.perf_counter() - t0) / sk.n_frames)
    step = []
    for _ in range(max(1, args.repeats // 5)):
        fs = FrameSolver()
        for k in range(sk.n_frames):
            t0 = time.perf_counter()
            fs.step(sk.positions_m[k], sk.joint_names)
            step.append(time.perf_counter() - t0)
    print(f"demo:I, {sk.n_frames} frames")
    print(
        f"solve_angles (sequence, vectorised):  {1e6 * float(np.median(seq)):7.1f} us a frame (median of {len(seq)} runs)"
    )
    print(
        f"FrameSolver.step (live, reference):   {1e6 * float(np.median(step)):7.1f} us a frame (median of {len(step)} frames)"
    )
    return 0
