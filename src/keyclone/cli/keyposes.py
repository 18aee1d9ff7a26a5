"""``keyclone keyposes``, ``keyclone evaluate``, ``keyclone plot`` and ``keyclone bench keyposes``.

Thin: parse arguments, load recordings (``keyclone.source.load`` + ``kinematics.solve``),
call :mod:`keyclone.keypose`, print a table or JSON. Heavy imports happen inside the
handlers. Bad input -> ``InputError`` (the CLI prints one line and exits 2).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .common import expand_inputs

# Table 3 / Table 4 defaults: the paper's detectors, the baselines, keyclone's own.
EVAL_ALGORITHMS = ("keyclone", "keyclone-d1", "uniform", "revised", "revised-live", "original", "condition")
EVAL_BUDGETS = (0.4, 0.28)
# Table 4 threshold grids per detector (--sweep-threshold), in each detector's unit.
SWEEP_GRIDS = {
    "revised": (0.1, 0.15, 0.21, 0.25, 0.3, 0.35, 0.4, 0.5),
    "revised-live": (0.1, 0.15, 0.21, 0.25, 0.3, 0.35, 0.4, 0.5),
    "original": (0.01, 0.02, 0.05, 0.1, 0.21, 0.35, 0.5),
    "original-live": (0.01, 0.02, 0.05, 0.1, 0.21, 0.35, 0.5),
    "condition": (20.0, 40.0, 80.0, 160.0, 240.0, 320.0, 480.0),
    "uniform": (2, 3, 4, 5, 8),
    "keyclone": (3.0, 6.0, 12.0, 25.0, 35.0, 50.0, 100.0),
    "keyclone-d1": (3.0, 6.0, 12.0, 25.0, 35.0, 50.0, 100.0),
    "optimal": (0.5, 1.0, 1.5, 2.0, 3.0),
}


# ---------------------------------------------------------------- argument helpers
def _fraction(text: str) -> float:
    import argparse

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a fraction of the frames in (0, 1], got {text!r}") from None
    if not 0.0 < v <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a fraction of the frames in (0, 1], got {text!r}")
    return v


def _count(text: str) -> int:
    import argparse

    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of key poses >= 2, got {text!r}") from None
    if v < 2:
        raise argparse.ArgumentTypeError(f"expected a whole number of key poses >= 2, got {text!r}")
    return v


def _finite(text: str) -> float:
    import argparse
    import math

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


def _add_source_args(p) -> None:
    p.add_argument(
        "--format", default="auto", help="auto | msr | utkinect | csv | demo (default: auto, by name and content)"
    )
    p.add_argument(
        "--frames",
        default=None,
        metavar="A:B",
        help="frame ids A..B of each input, inclusive (key-pose frames are then counted from A's frame)",
    )


def _add_mode_args(p) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--budget",
        type=_fraction,
        default=None,
        metavar="FRACTION",
        help="keep exactly round(FRACTION x frames) key poses",
    )
    g.add_argument("--count", type=_count, default=None, metavar="K", help="keep exactly K key poses")
    g.add_argument(
        "--threshold",
        type=_finite,
        default=None,
        metavar="T",
        help="the detector's native threshold (default: its tuned default; see docs/keypose.md)",
    )


def _algorithm_name(text: str) -> str:
    import argparse

    from ..keypose import get_detector

    try:
        get_detector(text)
    except KeyError as e:
        raise argparse.ArgumentTypeError(str(e.args[0])) from None
    return text


def register(subparsers, bench_subparsers) -> None:
    p = subparsers.add_parser("keyposes", help="detect key poses in recordings (one line or JSON object per input)")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="recording file, directory, or demo:NAME")
    _add_source_args(p)
    p.add_argument(
        "--algorithm",
        type=_algorithm_name,
        default="keyclone",
        help="keyclone (default) | keyclone-d1 | revised | revised-live | original | original-live | "
        "condition | uniform | optimal; variants NAME:param=value (docs/keypose.md)",
    )
    _add_mode_args(p)
    p.add_argument("--json", action="store_true", help="one JSON object a line per input")
    p.add_argument("--skip-bad", action="store_true", help="skip unreadable inputs with a warning instead of exit 2")
    p.set_defaults(func=cmd_keyposes)

    e = subparsers.add_parser(
        "evaluate", help="Table 3 (equal budgets, ratio to optimal) or Table 4 (--sweep-threshold)"
    )
    e.add_argument("inputs", nargs="+", metavar="INPUT", help="recording files, directories, or demo:NAME")
    _add_source_args(e)
    e.add_argument(
        "--budget",
        type=_fraction,
        action="append",
        default=None,
        metavar="FRACTION",
        help=f"budget as a fraction of the frames (repeatable; default {', '.join(map(str, EVAL_BUDGETS))})",
    )
    e.add_argument(
        "--algorithm",
        type=_algorithm_name,
        action="append",
        default=None,
        metavar="NAME",
        help=f"detector (repeatable; default {', '.join(EVAL_ALGORITHMS)})",
    )
    e.add_argument(
        "--sweep-threshold",
        action="store_true",
        help="Table 4: each detector in threshold mode over a grid of thresholds",
    )
    e.add_argument(
        "--thresholds",
        default=None,
        metavar="T1,T2,...",
        help="the grid for --sweep-threshold (default: one per detector)",
    )
    e.add_argument(
        "--stream-gap",
        action="store_true",
        help="the paper's detectors: running (streaming) against whole-action statistics, same threshold",
    )
    e.add_argument(
        "--tune",
        default=None,
        metavar="PARAM=V1,V2,...",
        help="tuning: evaluate variants NAME:PARAM=V of each --algorithm at the budgets and name the best "
        "(lowest mean ratio to optimal over the budgets); use on training subjects only",
    )
    e.add_argument("--skip-bad", action="store_true", help="skip unreadable inputs with a warning instead of exit 2")
    e.add_argument("--json", action="store_true", help="one JSON object with the rows and per-file results")
    e.set_defaults(func=cmd_evaluate)

    pl = subparsers.add_parser("plot", help="Figures 9-11 for one recording: per joint, original vs key poses")
    pl.add_argument("input", metavar="INPUT", help="one recording file or demo:NAME")
    _add_source_args(pl)
    pl.add_argument("--out", required=True, metavar="FILE.png", help="PNG to write (its folder is created)")
    pl.add_argument(
        "--algorithm",
        type=_algorithm_name,
        default="keyclone",
        help="the detector whose key poses are drawn (default: keyclone; the names of `keyposes --help`)",
    )
    _add_mode_args(pl)
    pl.set_defaults(func=cmd_plot)

    import argparse

    b = bench_subparsers.add_parser(
        "keyposes",
        help="per-frame cost of each streaming key-pose detector",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="""\
Per-frame cost of each streaming key-pose detector on one --frames-frame action, the median
of --repeats runs, and its ratio to uniform sampling timed in the same process (the
baseline); also each detector's delay in frames (docs/benchmarks/keypose.md). The
detectors' accuracy on real people is `keyclone evaluate` (Tables 3 and 4).""",
        epilog="""\
examples:
  keyclone bench keyposes              # 250 frames, as the paper
  keyclone bench keyposes --json""",
    )
    b.add_argument("--frames", type=int, default=250, help="frames in the benchmark action (default 250, as the paper)")
    b.add_argument("--repeats", type=int, default=15, help="timed repeats; the median is reported (default 15)")
    b.add_argument("--json", action="store_true", help="one JSON object on stdout")
    b.set_defaults(func=cmd_bench_keyposes)


# ---------------------------------------------------------------- loading


def load_counts(inp: str, fmt: str = "auto", frames: str | None = None):
    """Load one recording and solve it: ``(trajectory, skeleton)``; bad input -> ``InputError``."""
    from ..errors import InputError
    from ..kinematics import solve
    from ..source import load, parse_frames

    sel = parse_frames(frames) if frames is not None else None
    try:
        skel = load(inp, fmt=fmt, frames=sel)
    except FileNotFoundError as e:
        raise InputError("file not found: check the path", path=inp) from e
    except (ValueError, OSError) as e:
        raise InputError(f"cannot read this recording: {e}", path=inp) from e
    traj = solve(skel)
    if traj.n_frames < 2:
        raise InputError(f"only {traj.n_frames} frame after loading; key poses need at least 2", path=inp)
    return traj, skel


def _run(traj, algorithm: str, budget=None, count=None, threshold=None):
    from ..errors import InputError
    from ..keypose import detect

    try:
        return detect(traj.counts, traj.times_s, algorithm, count=count, budget=budget, threshold=threshold)
    except ValueError as e:
        raise InputError(str(e)) from e


# ---------------------------------------------------------------- keyposes
def keyposes_record(inp: str, traj, skel, kp) -> dict:
    """The JSON object of ``keyclone keyposes --json`` (other tools read these fields)."""
    from ..keypose import get_detector

    det = get_detector(kp.algorithm)
    return {
        "input": inp,
        "frames": int(traj.n_frames),
        "rate_hz": float(skel.rate_hz),
        "joints": list(traj.joint_names),
        "algorithm": kp.algorithm,
        "keypose_frames": [int(i) for i in kp.indices],
        "error_deg": round(float(kp.error_deg), 6),
        "times_s": [round(float(x), 6) for x in traj.times_s],
        "counts": traj.counts.astype(int).tolist(),
        "clamped": int(traj.n_clamped),
        "keyposes": int(len(kp.indices)),
        "params": kp.params,
        "delay_frames": det.delay_frames,
    }


def cmd_keyposes(args) -> int:
    for inp, traj, skel in _each_readable(args, expand_inputs(args.inputs)):
        kp = _run(traj, args.algorithm, args.budget, args.count, args.threshold)
        if args.json:
            rec = keyposes_record(inp, traj, skel, kp)
            rec["frames_selected"] = args.frames  # keypose_frames count from the selection's first frame
            print(json.dumps(rec), flush=True)
        else:
            n, k = traj.n_frames, len(kp.indices)
            mode = kp.params.get("mode", "")
            print(
                f"{inp}: {n} frames at {skel.rate_hz:g} Hz, {kp.algorithm} ({mode}): "
                f"{k} key poses ({100.0 * k / n:.0f}%), error {kp.error_deg:.3f} deg, {traj.n_clamped} clamped values",
                flush=True,
            )
            where = f" (counted from the first frame of --frames {args.frames})" if args.frames else ""
            print(f"  key poses at frames{where}: " + " ".join(str(int(i)) for i in kp.indices), flush=True)
    return 0


# ---------------------------------------------------------------- evaluate
def _progress():
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    return Progress(
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=True,
    )


def _each_readable(args, files):
    """``(input, traj, skel)`` for each input that loads, in order. An unreadable input ends the run
    (InputError, exit 2) unless ``--skip-bad``: then it is named on stderr and skipped; none readable is an error."""
    from ..errors import InputError

    n = 0
    for f in files:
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


def _load_all(args, files):
    return [(f, traj) for f, traj, _ in _each_readable(args, files)]


def evaluate_budgets(loaded, algorithms, budgets, progress=None):
    """Table 3 rows and per-file results for ``(name, traj)`` pairs (pure computation)."""
    import numpy as np

    from ..keypose import detect, optimal_many
    from ..keypose.budget import k_from_budget

    per_file = []
    task = progress.add_task("evaluate", total=len(loaded)) if progress else None
    for name, traj in loaded:
        c, t = traj.counts, traj.times_s
        n = traj.n_frames
        ks = {b: k_from_budget(n, budget=b) for b in budgets}
        opt = optimal_many(c, t, ks.values())
        for b in budgets:
            k = ks[b]
            per_file.append(
                dict(
                    input=name,
                    frames=n,
                    algorithm="optimal",
                    budget=b,
                    keyposes=k,
                    error_deg=opt[k][1],
                    optimal_deg=opt[k][1],
                    fixup_frames=0,
                )
            )
            for a in algorithms:
                if a == "optimal":
                    continue
                kp = detect(c, t, a, budget=b)
                per_file.append(
                    dict(
                        input=name,
                        frames=n,
                        algorithm=a,
                        budget=b,
                        keyposes=int(len(kp.indices)),
                        error_deg=float(kp.error_deg),
                        optimal_deg=opt[k][1],
                        fixup_frames=int(kp.params.get("fixup_frames", 0)),
                    )
                )
        if progress:
            progress.advance(task)
    rows = []
    order = ["optimal"] + [a for a in algorithms if a != "optimal"]
    for b in budgets:
        for a in order:
            sel = [r for r in per_file if r["algorithm"] == a and r["budget"] == b]
            err = np.array([r["error_deg"] for r in sel])
            opt = np.array([r["optimal_deg"] for r in sel])
            ok = opt > 0
            rows.append(
                dict(
                    algorithm=a,
                    budget=b,
                    files=len(sel),
                    mean_frames=float(np.mean([r["frames"] for r in sel])),
                    mean_keyposes=float(np.mean([r["keyposes"] for r in sel])),
                    mean_error_deg=float(err.mean()),
                    mean_optimal_deg=float(opt.mean()),
                    ratio_to_optimal=float(err.mean() / opt.mean()) if opt.mean() > 0 else float("nan"),
                    median_file_ratio=float(np.median(err[ok] / opt[ok])) if ok.any() else float("nan"),
                    mean_fixup_frames=float(np.mean([r["fixup_frames"] for r in sel])),
                )
            )
    return rows, per_file


def sweep_thresholds(loaded, algorithms, grids, progress=None):
    """Table 4 rows: each detector in threshold mode at each threshold (pure computation)."""
    import numpy as np

    from ..keypose import detect, optimal_many

    per = {}
    task = progress.add_task("sweep", total=len(loaded)) if progress else None
    for _name, traj in loaded:
        c, t = traj.counts, traj.times_s
        runs = []
        for a in algorithms:
            for th in grids[a]:
                kp = detect(c, t, a, threshold=float(th))
                runs.append((a, th, len(kp.indices), kp.error_deg))
        opt = optimal_many(c, t, {r[2] for r in runs})
        for a, th, k, e in runs:
            per.setdefault((a, th), []).append((traj.n_frames, k, e, opt[k][1]))
        if progress:
            progress.advance(task)
    rows = []
    for (a, th), vals in per.items():
        v = np.array(vals, dtype=np.float64)
        rows.append(
            dict(
                algorithm=a,
                threshold=float(th),
                files=len(vals),
                mean_frames=float(v[:, 0].mean()),
                mean_keyposes=float(v[:, 1].mean()),
                kept_fraction=float((v[:, 1] / v[:, 0]).mean()),
                mean_error_deg=float(v[:, 2].mean()),
                mean_optimal_deg=float(v[:, 3].mean()),
                ratio_to_optimal=float(v[:, 2].mean() / v[:, 3].mean()) if v[:, 3].mean() > 0 else float("nan"),
            )
        )
    return rows


STREAM_PAIRS = (("revised", "revised-live"), ("original", "original-live"))


def stream_gap(loaded, thresholds=None, progress=None):
    """Offline (whole-action means) vs streaming (running means) at the same threshold, per pair."""
    import numpy as np

    from ..keypose import detect, get_detector

    rows = []
    task = progress.add_task("stream gap", total=len(loaded) * len(STREAM_PAIRS)) if progress else None
    for off, live in STREAM_PAIRS:
        for th in thresholds or (get_detector(off).default_threshold,):
            vals = []
            for _, traj in loaded:
                c, t, n = traj.counts, traj.times_s, traj.n_frames
                a = detect(c, t, off, threshold=th)
                b = detect(c, t, live, threshold=th)
                differ = len(set(a.indices.tolist()) ^ set(b.indices.tolist()))
                vals.append((n, len(a.indices), len(b.indices), differ, a.error_deg, b.error_deg))
            if progress:
                progress.advance(task)
            v = np.array(vals, dtype=np.float64)
            rows.append(
                dict(
                    offline=off,
                    streaming=live,
                    threshold=float(th),
                    files=len(vals),
                    mean_keyposes_offline=float(v[:, 1].mean()),
                    mean_keyposes_streaming=float(v[:, 2].mean()),
                    decisions_differ_fraction=float(v[:, 3].sum() / v[:, 0].sum()),
                    mean_error_offline_deg=float(v[:, 4].mean()),
                    mean_error_streaming_deg=float(v[:, 5].mean()),
                )
            )
    return rows


def cmd_evaluate(args) -> int:
    from ..errors import InputError

    files = expand_inputs(args.inputs)
    algorithms = list(dict.fromkeys(args.algorithm or EVAL_ALGORITHMS))
    with _progress() as progress:
        loaded = _load_all(args, files)
        if args.stream_gap:
            rows = stream_gap(loaded, None, progress)
            if args.json:
                print(json.dumps({"inputs": len(loaded), "table": "stream-gap", "rows": rows}))
            else:
                for r in rows:
                    print(
                        f"{r['offline']} vs {r['streaming']} at threshold {r['threshold']:g}, {r['files']} recordings: "
                        f"key poses {r['mean_keyposes_offline']:.1f} vs {r['mean_keyposes_streaming']:.1f}, "
                        f"{100 * r['decisions_differ_fraction']:.1f}% of frames decided differently, error "
                        f"{r['mean_error_offline_deg']:.3f} vs {r['mean_error_streaming_deg']:.3f} deg"
                    )
            return 0
        if args.tune is not None:
            return _cmd_tune(args, loaded, algorithms, progress)
        if args.sweep_threshold:
            if args.thresholds is not None:
                try:
                    grid = tuple(float(x) for x in args.thresholds.split(",") if x.strip())
                except ValueError:
                    raise InputError(
                        f"--thresholds expects numbers separated by commas, got {args.thresholds!r}"
                    ) from None
                grids = {a: grid for a in algorithms}
            else:
                grids = {a: SWEEP_GRIDS.get(a.partition(":")[0], ()) for a in algorithms}
            rows = sweep_thresholds(loaded, algorithms, grids, progress)
            per_file = None
        else:
            rows, per_file = evaluate_budgets(
                loaded, algorithms, list(dict.fromkeys(args.budget or EVAL_BUDGETS)), progress
            )
    if args.json:
        out = {"inputs": len(loaded), "table": "4" if args.sweep_threshold else "3", "rows": rows}
        if per_file is not None:
            out["per_file"] = per_file
        print(json.dumps(out))
        return 0
    _print_table(rows, len(loaded), args.sweep_threshold)
    return 0


def _cmd_tune(args, loaded, algorithms, progress) -> int:
    from ..errors import InputError
    from ..keypose import get_detector

    param, eq, vals = args.tune.partition("=")
    try:
        values = [float(v) for v in vals.split(",") if v.strip()]
    except ValueError:
        values = []
    if not eq or not param.strip() or not values:
        raise InputError(f"--tune expects PARAM=V1,V2,... (e.g. deadband_deg=1,2,3), got {args.tune!r}")
    budgets = list(dict.fromkeys(args.budget or EVAL_BUDGETS))
    variants = [f"{a}:{param.strip()}={v:g}" for a in algorithms for v in values]
    for v in variants:
        try:
            get_detector(v)
        except KeyError as e:
            raise InputError(str(e.args[0])) from None
    rows, _ = evaluate_budgets(loaded, variants, budgets, progress)
    result = []
    for a in algorithms:
        scores = []
        for v in values:
            name = f"{a}:{param.strip()}={v:g}"
            r = [x for x in rows if x["algorithm"] == name]
            scores.append(
                dict(
                    value=v,
                    mean_ratio=sum(x["ratio_to_optimal"] for x in r) / len(r),
                    by_budget={str(x["budget"]): x["ratio_to_optimal"] for x in r},
                    fixup_frames={str(x["budget"]): x["mean_fixup_frames"] for x in r},
                )
            )
        best = min(scores, key=lambda x: x["mean_ratio"])
        result.append(dict(algorithm=a, param=param.strip(), best=best["value"], values=scores))
    if args.json:
        print(json.dumps({"inputs": len(loaded), "table": "tune", "rows": result}))
        return 0
    for r in result:
        print(f"{r['algorithm']}: {r['param']} over {len(loaded)} recordings, budgets {', '.join(map(str, budgets))}")
        for v in r["values"]:
            per = "  ".join(f"{b}: {x:.3f}x" for b, x in v["by_budget"].items())
            mark = "  <- best" if v["value"] == r["best"] else ""
            print(f"  {r['param']}={v['value']:g}  mean ratio {v['mean_ratio']:.3f}x  ({per}){mark}")
    return 0


def _print_table(rows, n_inputs, sweep) -> None:
    from rich.console import Console
    from rich.table import Table

    if sweep:
        tab = Table(title=f"Table 4 analogue: threshold mode, {n_inputs} recordings")
        for col in (
            "algorithm",
            "threshold",
            "mean key poses",
            "kept",
            "mean error (deg)",
            "optimal at same K",
            "ratio",
        ):
            tab.add_column(col, justify="left" if col == "algorithm" else "right", no_wrap=col == "algorithm")
        for r in rows:
            tab.add_row(
                r["algorithm"],
                f"{r['threshold']:g}",
                f"{r['mean_frames']:.0f} -> {r['mean_keyposes']:.1f}",
                f"{100 * r['kept_fraction']:.0f}%",
                f"{r['mean_error_deg']:.3f}",
                f"{r['mean_optimal_deg']:.3f}",
                f"{r['ratio_to_optimal']:.2f}x",
            )
    else:
        tab = Table(title=f"Table 3 analogue: equal budgets, {n_inputs} recordings")
        for col in (
            "budget",
            "algorithm",
            "mean key poses",
            "mean error (deg)",
            "ratio to optimal",
            "median file ratio",
            "fix-up frames",
        ):
            tab.add_column(col, justify="left" if col == "algorithm" else "right", no_wrap=col == "algorithm")
        for r in rows:
            tab.add_row(
                f"{100 * r['budget']:.0f}%",
                r["algorithm"],
                f"{r['mean_frames']:.0f} -> {r['mean_keyposes']:.1f}",
                f"{r['mean_error_deg']:.3f}",
                f"{r['ratio_to_optimal']:.3f}x",
                f"{r['median_file_ratio']:.3f}x",
                f"{r['mean_fixup_frames']:.1f}",
            )
    Console(width=150).print(tab)


# ---------------------------------------------------------------- plot
def cmd_plot(args) -> int:
    from ..errors import InputError
    from ..keypose import get_detector
    from ..report.keypose_plots import plot_keyposes

    if not str(args.out).lower().endswith(".png"):
        raise InputError(f"--out must name a .png file, got {args.out!r}")
    traj, skel = load_counts(args.input, args.format, args.frames)
    kp = _run(traj, args.algorithm, args.budget, args.count, args.threshold)
    det = get_detector(kp.algorithm)
    score = None
    label = ""
    if kp.algorithm.partition(":")[0] in ("revised", "revised-live", "original", "original-live"):
        score, label = det.score(traj.counts, traj.times_s), "dissimilarity rho"
    k, n = len(kp.indices), traj.n_frames
    title = (
        f"{Path(args.input).name if not args.input.startswith('demo:') else args.input}: {kp.algorithm}, "
        f"{n} -> {k} key poses, error {kp.error_deg:.3f} deg"
    )
    try:
        out = plot_keyposes(
            traj.counts, traj.times_s, kp.indices, args.out, title=title, score=score, score_label=label
        )
    except OSError as e:
        raise InputError(f"cannot write the figure: {e.strerror or e}", path=str(args.out)) from e
    print(f"wrote {out} ({kp.algorithm}: {k} key poses of {n}, error {kp.error_deg:.3f} deg)")
    return 0


# ---------------------------------------------------------------- bench
def bench_action(n_frames: int = 250, seed: int = 0):
    """A deterministic 6-joint action for timing: smooth strokes plus Kinect-like jitter (counts, times_s)."""
    import numpy as np

    from ..kinematics.joints import MAX_COUNTS, MIN_COUNTS

    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / 15.0
    lo, hi = MIN_COUNTS + 100, MAX_COUNTS - 100
    mid, amp = (lo + hi) / 2, (hi - lo) / 3
    phase = rng.uniform(0, 2 * np.pi, 6)
    freq = rng.uniform(0.15, 0.6, 6)
    c = mid + amp * np.sin(2 * np.pi * freq * t[:, None] + phase) + rng.normal(0, 6, (n_frames, 6))
    return np.rint(np.clip(c, MIN_COUNTS, MAX_COUNTS)).astype(np.int64), t


def bench_keyposes(n_frames: int = 250, repeats: int = 15) -> list[dict]:
    """Per-frame cost (median of repeats) of every streaming detector on one action."""
    import statistics
    import time

    from ..keypose import ALGORITHMS, get_detector

    c, t = bench_action(n_frames)
    rows = []
    for name in ALGORITHMS:
        det = get_detector(name)
        if not det.streaming:
            continue
        times = []
        for r in range(repeats + 1):  # the first run warms caches (numba, numpy)
            s = det.stream()
            rows_c = [c[i] for i in range(n_frames)]
            ts = [float(x) for x in t]
            t0 = time.perf_counter()
            for i in range(n_frames):
                s.push(rows_c[i], ts[i])
            s.finish()
            dt = time.perf_counter() - t0
            if r:
                times.append(dt)
        med = statistics.median(times)
        rows.append(
            dict(
                algorithm=name,
                delay_frames=det.delay_frames,
                frames=n_frames,
                repeats=repeats,
                us_per_frame=med / n_frames * 1e6,
            )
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
