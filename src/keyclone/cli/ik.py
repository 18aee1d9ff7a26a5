"""``keyclone ik-report INPUT...``: per joint, how often and how far the Table 6 limits clamp the IK's
angle, and what arms at rest read (``kinematics.report``; docs/benchmarks/kinematics.md)."""

from __future__ import annotations

import json
import sys

from .common import expand_inputs


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "ik-report", help="inverse kinematics on recordings: clamps per joint (how often, how far), rest-pose reading"
    )
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="recording files, directories, or demo:NAME")
    p.add_argument("--format", default="auto", help="auto | msr | utkinect | csv | demo (default: auto)")
    p.add_argument("--frames", default=None, metavar="START:END", help="frame ids to keep, inclusive")
    p.add_argument("--skip-bad", action="store_true", help="report unreadable inputs and go on (default: exit 2)")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--json", action="store_true", help="one JSON object")
    out.add_argument("--markdown", action="store_true", help="markdown tables (for docs/benchmarks)")
    p.set_defaults(func=cmd_ik_report)


def cmd_ik_report(args) -> int:
    from ..errors import InputError
    from ..kinematics import solve
    from ..kinematics.report import clamp_report
    from ..source import load, parse_frames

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
        item = {"angles_deg": solve(sk).angles_deg}
        if "angles_deg" in sk.meta:  # the demonstrator's ground truth
            item["truth_deg"] = sk.meta["angles_deg"]
        per_file.append(item)
    rep = clamp_report(per_file)
    rep["rejected"] = bad
    print(json.dumps(rep) if args.json else _markdown(rep) if args.markdown else _text(rep))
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
            f"{r['clamped_over_10deg_pct']} | {r['mean_excess_deg']} | {r['median_excess_deg']} | "
            f"{r['max_excess_deg']} | {r['files_with_clamps_pct']} | {r['rest_median_deg']} [{q1} .. {q3}] |"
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
