"""``keyclone keyposes``, ``evaluate`` and ``plot``: parse, load, call ``keyclone.keypose``, print."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ..errors import InputError
from .common import expand_inputs


def _number(kind, ok, expected: str):
    """An argparse ``type``: ``kind(text)`` when ``ok`` of it, else a usage error saying what was expected."""

    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            v = None
        if v is None or not ok(v):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return v

    return parse


_fraction = _number(float, lambda v: 0.0 < v <= 1.0, "a fraction of the frames in (0, 1]")


def _algorithm_name(text: str) -> str:
    from ..keypose import get_detector

    try:
        get_detector(text)
    except KeyError as e:
        raise argparse.ArgumentTypeError(str(e.args[0])) from None
    return text


def _add_common(p, *, one_detector: bool = True) -> None:
    """--format, --frames and (``one_detector``) --algorithm with --budget | --count | --threshold."""
    p.add_argument(
        "--format", default="auto", help="auto | msr | utkinect | csv | demo (default: auto, by name and content)"
    )
    frames = "frame ids A..B of each input, inclusive (key-pose frames are then counted from A's frame)"
    p.add_argument("--frames", default=None, metavar="A:B", help=frames)
    if not one_detector:
        return
    p.add_argument(
        "--algorithm",
        type=_algorithm_name,
        default="keyclone",
        help="keyclone (default) | keyclone-d1 | revised | revised-live | original | original-live | "
        "condition | uniform | optimal; variants NAME:param=value (docs/keypose.md)",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument("--budget", type=_fraction, metavar="FRACTION", help="keep exactly round(FRACTION x frames)")
    count = _number(int, lambda v: v >= 2, "a whole number of key poses >= 2")
    g.add_argument("--count", type=count, metavar="K", help="keep exactly K key poses")
    finite = _number(float, math.isfinite, "a finite number")
    g.add_argument("--threshold", type=finite, metavar="T", help="the detector's native threshold (docs/keypose.md)")


def register(subparsers) -> None:
    from ..keypose.evaluate import ALGORITHMS, BUDGETS

    p = subparsers.add_parser("keyposes", help="detect key poses in recordings (one line or JSON object per input)")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="recording file, directory, or demo:NAME")
    _add_common(p)
    p.add_argument("--json", action="store_true", help="one JSON object a line per input")
    p.add_argument("--skip-bad", action="store_true", help="skip unreadable inputs with a warning instead of exit 2")
    p.set_defaults(func=cmd_keyposes)

    e = subparsers.add_parser(
        "evaluate", help="Table 3 (equal budgets, ratio to optimal) or Table 4 (--sweep-threshold)"
    )
    e.add_argument("inputs", nargs="+", metavar="INPUT", help="recording files, directories, or demo:NAME")
    _add_common(e, one_detector=False)
    budget = f"budget as a fraction of the frames (repeatable; default {', '.join(map(str, BUDGETS))})"
    e.add_argument("--budget", type=_fraction, action="append", metavar="FRACTION", help=budget)
    algorithm = f"detector (repeatable; default {', '.join(ALGORITHMS)})"
    e.add_argument("--algorithm", type=_algorithm_name, action="append", metavar="NAME", help=algorithm)
    e.add_argument("--sweep-threshold", action="store_true", help="Table 4: each detector over a grid of thresholds")
    grid = _number(lambda s: [float(x) for x in s.split(",") if x.strip()], bool, "numbers separated by commas")
    e.add_argument(
        "--thresholds", type=grid, metavar="T1,T2,...", help="the grid of --sweep-threshold (default: per detector)"
    )
    e.add_argument("--skip-bad", action="store_true", help="skip unreadable inputs with a warning instead of exit 2")
    e.add_argument("--json", action="store_true", help="one JSON object with the rows and per-file results")
    e.set_defaults(func=cmd_evaluate)

    pl = subparsers.add_parser("plot", help="Figures 9-11 for one recording: per joint, original vs key poses")
    pl.add_argument("input", metavar="INPUT", help="one recording file or demo:NAME")
    pl.add_argument("--out", required=True, metavar="FILE.png", help="PNG to write (its folder is created)")
    _add_common(pl)
    pl.set_defaults(func=cmd_plot)


def load_counts(inp: str, fmt: str = "auto", frames: str | None = None):
    """Load one recording and solve it: ``(trajectory, skeleton)``; bad input -> ``InputError``."""
    from ..kinematics import solve
    from ..source import load, parse_frames

    skel = load(inp, fmt=fmt, frames=parse_frames(frames) if frames is not None else None)
    traj = solve(skel)
    if traj.n_frames < 2:
        raise InputError(f"only {traj.n_frames} frame after loading; key poses need at least 2", path=inp)
    return traj, skel


def _detect(traj, args):
    from ..keypose import detect

    try:
        return detect(
            traj.counts, traj.times_s, args.algorithm, count=args.count, budget=args.budget, threshold=args.threshold
        )
    except ValueError as e:
        raise InputError(str(e)) from e


def _each_readable(args):
    """``(input, traj, skel)`` for each input that loads. An unreadable input ends the run unless
    ``--skip-bad``: then it is named on stderr and skipped; none readable is an error."""
    n = 0
    for f in expand_inputs(args.inputs):
        try:
            traj, skel = load_counts(f, args.format, args.frames)
        except InputError as e:
            if not args.skip_bad:
                raise
            print(f"keyclone: warning: skipped {e.one_line()}", file=sys.stderr)
            continue
        n += 1
        yield f, traj, skel
    if not n:
        raise InputError("no readable recordings among the inputs")


def cmd_keyposes(args) -> int:
    from ..keypose import get_detector

    for inp, traj, skel in _each_readable(args):
        kp = _detect(traj, args)
        n, k = traj.n_frames, len(kp.indices)
        if args.json:
            rec = dict(input=inp, frames=n, rate_hz=float(skel.rate_hz), joints=list(traj.joint_names))
            rec.update(algorithm=kp.algorithm, keypose_frames=[int(i) for i in kp.indices])
            rec.update(error_deg=round(float(kp.error_deg), 6), times_s=[round(float(x), 6) for x in traj.times_s])
            rec.update(counts=traj.counts.astype(int).tolist(), clamped=traj.n_clamped, keyposes=k, params=kp.params)
            # keypose_frames count from the first frame of frames_selected
            rec.update(delay_frames=get_detector(kp.algorithm).delay_frames, frames_selected=args.frames)
            print(json.dumps(rec), flush=True)
            continue
        print(
            f"{inp}: {n} frames at {skel.rate_hz:g} Hz, {kp.algorithm} ({kp.params.get('mode', '')}): "
            f"{k} key poses ({100.0 * k / n:.0f}%), error {kp.error_deg:.3f} deg, {traj.n_clamped} clamped values"
        )
        where = f" (counted from the first frame of --frames {args.frames})" if args.frames else ""
        print(f"  key poses at frames{where}: " + " ".join(str(int(i)) for i in kp.indices), flush=True)
    return 0


def cmd_evaluate(args) -> int:
    from rich.console import Console
    from rich.progress import track

    from ..keypose import evaluate as ev

    algorithms = list(dict.fromkeys(args.algorithm or ev.ALGORITHMS))
    budgets = list(dict.fromkeys(args.budget or ev.BUDGETS))
    loaded = [(f, traj.counts, traj.times_s) for f, traj, _ in _each_readable(args)]
    recs = track(loaded, "evaluate", console=Console(stderr=True), transient=True)
    out: dict = {"inputs": len(loaded)}
    if args.sweep_threshold:
        grids = {a: args.thresholds or ev.SWEEP_GRIDS.get(a.partition(":")[0], ()) for a in algorithms}
        out.update(table="4", rows=ev.sweep_thresholds(recs, algorithms, grids))
    else:
        rows, per_file = ev.evaluate_budgets(recs, algorithms, budgets)
        out.update(table="3", rows=rows, per_file=per_file)
    if args.json:
        print(json.dumps(out))
    else:
        _print(out)
    return 0


_COLUMNS = {
    "3": ("budget", "algorithm", "mean key poses", "mean error (deg)", "ratio to optimal", "median file ratio")
    + ("fix-up frames",),
    "4": ("algorithm", "threshold", "mean key poses", "kept", "mean error (deg)", "optimal at same K", "ratio"),
}


def _cells(table: str, r: dict) -> tuple:
    size = f"{r['mean_frames']:.0f} -> {r['mean_keyposes']:.1f}"
    err = f"{r['mean_error_deg']:.3f}"
    if table == "4":
        kept = f"{100 * r['kept_fraction']:.0f}%"
        opt, ratio = f"{r['mean_optimal_deg']:.3f}", f"{r['ratio_to_optimal']:.2f}x"
        return r["algorithm"], f"{r['threshold']:g}", size, kept, err, opt, ratio
    ratio, med = f"{r['ratio_to_optimal']:.3f}x", f"{r['median_file_ratio']:.3f}x"
    return f"{100 * r['budget']:.0f}%", r["algorithm"], size, err, ratio, med, f"{r['mean_fixup_frames']:.1f}"


def _print(out: dict) -> None:
    n, table = out["inputs"], out["table"]
    from rich.console import Console
    from rich.table import Table

    what = "threshold mode" if table == "4" else "equal budgets"
    tab = Table(title=f"Table {table} analogue: {what}, {n} recordings")
    for col in _COLUMNS[table]:
        tab.add_column(col, justify="left" if col == "algorithm" else "right", no_wrap=col == "algorithm")
    for r in out["rows"]:
        tab.add_row(*_cells(table, r))
    Console(width=150).print(tab)


def cmd_plot(args) -> int:
    from ..keypose import get_detector
    from ..report.keypose_plots import plot_keyposes

    if not str(args.out).lower().endswith(".png"):
        raise InputError(f"--out must name a .png file, got {args.out!r}")
    traj, _ = load_counts(args.input, args.format, args.frames)
    kp = _detect(traj, args)
    score, label = None, ""
    if kp.algorithm.partition(":")[0] in ("revised", "revised-live", "original", "original-live"):
        score, label = get_detector(kp.algorithm).score(traj.counts, traj.times_s), "dissimilarity rho"
    k, n = len(kp.indices), traj.n_frames
    name = args.input if args.input.startswith("demo:") else Path(args.input).name
    title = f"{name}: {kp.algorithm}, {n} -> {k} key poses, error {kp.error_deg:.3f} deg"
    try:
        out = plot_keyposes(
            traj.counts, traj.times_s, kp.indices, args.out, title=title, score=score, score_label=label
        )
    except OSError as e:
        raise InputError(f"cannot write the figure: {e.strerror or e}", path=str(args.out)) from e
    print(f"wrote {out} ({kp.algorithm}: {k} key poses of {n}, error {kp.error_deg:.3f} deg)")
    return 0
