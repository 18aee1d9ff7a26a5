"""``keyclone bench replay``: standstills and tracking error with / without the continuous bit over
recordings (MSR Action3D by default) on the sim or mock backend (docs/benchmarks/replay.md)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..cli.common import DEFAULT_MSR_DATA, check_options, check_parent
from ..cli.replay import ADVANCES, REPLAY_CHECKS, add_track_args, replay_config
from ..errors import InputError


def register(bench_sub) -> None:
    b = bench_sub.add_parser("replay", help="standstills and tracking error with / without the continuous bit")
    b.add_argument("inputs", nargs="*", metavar="FILE", help="recordings (default: MSR Action3D in ../shared)")
    b.add_argument(
        "--msr-dir",
        "--msr",
        "--data",
        dest="msr_dir",
        metavar="DIR",
        help="folder of *_skeleton3D.txt files (default $KEYCLONE_MSR_DIR or ../shared/data/msr-action3d)",
    )
    b.add_argument(
        "--actions",
        default="a01,a02,a03,a05,a06,a07,a08,a09,a10,a11,a12,a17,a18",
        help="MSR action classes (upper-body actions by default)",
    )
    b.add_argument("--subjects", default="s01,s02,s03,s04,s05")
    b.add_argument("--executions", default="e01")
    b.add_argument("--backend", choices=("sim", "mock"), default="sim")
    b.add_argument("--push-counts", type=int, default=None)
    b.add_argument("--push-policy", choices=("same_direction", "always"), default="same_direction")
    b.add_argument(
        "--speed", type=float, default=1.0, metavar="F", help="speed factor (tracking vs the original, time-scaled)"
    )
    b.add_argument("--advance", choices=ADVANCES, default="auto")
    add_track_args(b)
    b.add_argument(
        "--source",
        choices=("library", "detector"),
        default="library",
        help="library: key poses as Library.memorize stores them; detector: keyclone.keypose.detect",
    )
    b.add_argument(
        "--pipeline",
        choices=("stream", "raw"),
        default="stream",
        help="stream (default, what the real system does): IK -> the jitter filter `keyclone stream` "
        "applies by default -> Library.memorize -> replay, tracked against the filtered counts "
        "the robot received (the raw IK figure is reported beside it); raw: IK counts unfiltered",
    )
    b.add_argument(
        "--json",
        nargs="?",
        const="-",
        metavar="FILE",
        help="every row as JSON: on stdout with --json alone (the progress and summary lines then go to "
        "stderr), or written to FILE",
    )
    b.add_argument("--markdown", metavar="FILE", help="also write the per-action table (Markdown)")
    b.set_defaults(func=cmd_bench_replay)


def _bench_files(args) -> list[Path]:
    if args.inputs:
        return [Path(p) for p in args.inputs]
    import os

    d = Path(args.msr_dir or os.environ.get("KEYCLONE_MSR_DIR") or DEFAULT_MSR_DATA)
    if not d.is_dir():
        raise InputError("MSR Action3D folder not found; pass --msr-dir DIR or recordings", path=str(d))
    acts = set(args.actions.split(","))
    subs = set(args.subjects.split(","))
    exes = set(args.executions.split(","))
    out = []
    for p in sorted(d.glob("*_skeleton3D.txt")):
        a, s, e = p.name.split("_")[:3]
        if a in acts and s in subs and e in exes:
            out.append(p)
    return out


def bench_one(path: Path, args, lib=None) -> list[dict]:
    """Replay one recording both ways; one row per way."""
    import io

    import numpy as np

    from ..kinematics.filters import lag_ms
    from ..kinematics.joints import DEG_PER_COUNT
    from ..link.stream import stream_counts
    from ..robot.backends import make_backend
    from ..robot.replay import interpolate_counts, run_replay, tracking_rms_deg
    from ..robot.safety import SafetyLayer
    from ..robot.session import choose_keyposes, load_recording

    raw, t = load_recording(str(path))
    pipeline = args.pipeline
    counts = stream_counts(raw, t) if pipeline == "stream" else raw
    # (a) Kinect jitter the filter removes: raw IK vs its filtered version, on a 20 ms grid
    t_grid = np.arange(0.0, float(t[-1] - t[0]) + 1e-9, 0.02) + float(t[0])
    filt = stream_counts(raw, t) if pipeline == "raw" else counts
    jitter_deg = float(
        np.sqrt(np.mean((interpolate_counts(t, raw, t_grid) - interpolate_counts(t, filt, t_grid)) ** 2))
        * DEG_PER_COUNT
    )
    # ... of which the filter's delay: raw shifted by the best lag vs filtered
    lag_s = lag_ms(raw, filt, t) / 1000.0
    keep = t_grid >= t[0] + lag_s
    jitter_nolag_deg = float(
        np.sqrt(
            np.mean((interpolate_counts(t, raw, t_grid[keep] - lag_s) - interpolate_counts(t, filt, t_grid[keep])) ** 2)
        )
        * DEG_PER_COUNT
    )
    if args.source == "library" and lib is not None:
        res = lib.memorize(counts, t, name=path.stem, source=str(path), force=True)
        if res.action_id is None:
            raise InputError(f"library refused it: {res.reason}", path=str(path))
        act = lib.get(res.action_id)
        kp_c, kp_t = np.asarray(act.keyposes_counts), np.asarray(act.keyposes_t_s)
        how = "library"
    else:
        idx, how = choose_keyposes(counts, t)
        kp_c, kp_t = counts[idx], t[idx]
    rows = []
    for cont in (True, False):
        cfg = replay_config(args, continuous=cont)
        plan = cfg.plan(kp_c, kp_t)
        b = make_backend(args.backend)
        b.connect()
        pos_log = io.StringIO()
        rep = run_replay(b, SafetyLayer(b), plan, cfg, reference_counts=counts, reference_t_s=t, log_positions=pos_log)
        b.disconnect()
        steps = [json.loads(line) for line in pos_log.getvalue().splitlines()]
        m_t = np.array([s_["t"] for s_ in steps])
        m_c = np.array([s_["counts"] for s_ in steps], dtype=np.float64)
        rows.append(
            {
                "file": path.name,
                "subject": path.name.split("_")[1],
                "action": path.name.split("_")[0],
                "keyposes_from": how,
                "frames": int(len(counts)),
                "pipeline": pipeline,
                "jitter_rms_deg": round(jitter_deg, 4),
                "filter_lag_ms": round(lag_s * 1000.0, 1),
                "jitter_rms_lag_removed_deg": round(jitter_nolag_deg, 4),
                # the raw figure, never hidden: measured vs the unfiltered IK output
                "tracking_rms_vs_raw_deg": round(tracking_rms_deg(m_t, m_c, (t - t[0]) / args.speed, raw), 4),
                **rep.to_dict(),
            }
        )
    return rows


def markdown_table(rows: list[dict]) -> str:
    """Per action, both ways: standstills, tracking RMS (and the floors)."""
    on = {r["file"]: r for r in rows if r["continuous"]}
    off = {r["file"]: r for r in rows if not r["continuous"]}
    lines = [
        "| recording | frames | key poses | standstills CB on | CB off | strict on | strict off "
        "| RMS deg CB on | CB off | floor: key poses | floor: ideal MX-28 | CB on vs raw IK | jitter (raw vs filtered) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for f in sorted(on):
        a, b = on[f], off.get(f, {})
        lines.append(
            f"| {f.replace('_skeleton3D.txt', '')} | {a['frames']} | {a['key_poses']} | {a['standstills']} "
            f"| {b.get('standstills', '')} | {a['standstills_strict']} | {b.get('standstills_strict', '')} "
            f"| {a['tracking_rms_deg']:.2f} | {b.get('tracking_rms_deg', float('nan')):.2f} "
            f"| {a['keypose_rms_deg']:.2f} | {a['ideal_rms_deg']:.2f} "
            f"| {a.get('tracking_rms_vs_raw_deg', float('nan')):.2f} | {a.get('jitter_rms_deg', float('nan')):.2f} |"
        )
    return "\n".join(lines) + "\n"


def decomposition(rows: list[dict]) -> dict:
    """Medians over replay rows (one way) of the parts of the tracking error, in degrees:
    the tracking error against what the robot was sent and against the raw IK output,
    (a) jitter (raw vs filtered IK), (b) key poses linear in time vs the reference,
    (c) the reference through a 55 rpm rate limiter vs itself, the ideal MX-28 (b and c
    together), and (d) what is left for the servo loop: tracking minus the ideal floor,
    and the same in quadrature (sqrt(tracking^2 - ideal^2), 0 when negative)."""
    import numpy as np

    def med(key):
        return float(np.median([r[key] for r in rows]))

    tr = np.array([r["tracking_rms_deg"] for r in rows])
    ideal = np.array([r["ideal_rms_deg"] for r in rows])
    return {
        "tracking": med("tracking_rms_deg"),
        "tracking_vs_raw": med("tracking_rms_vs_raw_deg"),
        "n_le3_vs_raw": int(sum(r["tracking_rms_vs_raw_deg"] <= 3 for r in rows)),
        "jitter": med("jitter_rms_deg"),
        "jitter_lag_removed": med("jitter_rms_lag_removed_deg"),
        "filter_lag_ms": med("filter_lag_ms"),
        "keyposes": med("keypose_rms_deg"),
        "speed_limit": med("speed_limited_rms_deg"),
        "ideal": med("ideal_rms_deg"),
        "servo_diff": float(np.median(tr - ideal)),
        "servo_quad": float(np.median(np.sqrt(np.maximum(tr**2 - ideal**2, 0.0)))),
    }


def cmd_bench_replay(args) -> int:
    import os
    import tempfile

    import numpy as np

    check_options(args, REPLAY_CHECKS)
    to_stdout = args.json == "-"
    if args.json and not to_stdout:
        check_parent(args.json, "--json")
    check_parent(args.markdown, "--markdown")
    say = sys.stderr if to_stdout else sys.stdout  # progress and summary: stderr when the JSON is on stdout
    files = _bench_files(args)
    if not files:
        raise InputError("no recordings matched --actions/--subjects/--executions")
    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        lib = None
        if args.source == "library":
            from ..library import Library

            lib = Library.open(os.path.join(tmp, "bench.db"))
        try:
            for p in files:
                try:
                    r = bench_one(p, args, lib)
                except InputError as e:
                    print(f"skipped {p.name}: {e.one_line()}", file=sys.stderr)
                    continue
                rows.extend(r)
                on, off = r
                print(
                    f"{p.name:28s} K={on['key_poses']:3d}  standstills on/off {on['standstills']:2d}/{off['standstills']:2d}  "
                    f"RMS on/off {on['tracking_rms_deg']:5.2f}/{off['tracking_rms_deg']:5.2f} deg  "
                    f"(floors: key poses {on['keypose_rms_deg']:4.2f}, 55 rpm {on['speed_limited_rms_deg']:5.2f}, "
                    f"both {on['ideal_rms_deg']:5.2f})",
                    file=say,
                    flush=True,
                )
        finally:
            if lib is not None:
                lib.close()
    if args.json and not to_stdout:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    if args.markdown:
        Path(args.markdown).write_text(markdown_table(rows))

    def summary(sel, label):
        on = [r for r in sel if r["continuous"]]
        off = [r for r in sel if not r["continuous"]]
        if not on:
            return
        print(
            f"{label}: {len(on)} actions; standstills total on {sum(r['standstills'] for r in on)}, "
            f"off {sum(r['standstills'] for r in off)} (strict count: on "
            f"{sum(r['standstills_strict'] for r in on)}, off {sum(r['standstills_strict'] for r in off)}); "
            f"actions with >0 standstills on "
            f"{sum(r['standstills'] > 0 for r in on)}, off {sum(r['standstills'] > 0 for r in off)}; "
            f"tracking RMS median on {np.median([r['tracking_rms_deg'] for r in on]):.2f}, "
            f"off {np.median([r['tracking_rms_deg'] for r in off]):.2f} deg; "
            f"max on {max(r['tracking_rms_deg'] for r in on):.2f} deg; ideal-MX-28 floor median "
            f"{np.median([r['ideal_rms_deg'] for r in on]):.2f} deg; "
            f"on <= 3 deg in {sum(r['tracking_rms_deg'] <= 3 for r in on)}/{len(on)}; "
            f"lower with CB in {sum(a['tracking_rms_deg'] < b['tracking_rms_deg'] for a, b in zip(on, off))}/{len(on)}",
            file=say,
        )
        d = decomposition(on)
        print(
            f"  decomposition (CB on, medians, deg): tracking vs what the robot received {d['tracking']:.2f}, "
            f"vs raw IK {d['tracking_vs_raw']:.2f} (<= 3 deg: {d['n_le3_vs_raw']}/{len(on)}); "
            f"(a) Kinect jitter (raw vs filtered) {d['jitter']:.2f} (filter lag {d['filter_lag_ms']:.0f} ms; "
            f"with the lag removed {d['jitter_lag_removed']:.2f}); (b) key poses vs reference {d['keyposes']:.2f}; "
            f"(c) 55 rpm limit {d['speed_limit']:.2f}; (b+c) ideal MX-28 {d['ideal']:.2f}; "
            f"(d) servo loop: tracking - ideal {d['servo_diff']:.2f}, in quadrature {d['servo_quad']:.2f}",
            file=say,
        )

    summary([r for r in rows if r["subject"] in ("s01", "s02", "s03")], "tuning subjects s01-s03")
    summary([r for r in rows if r["subject"] not in ("s01", "s02", "s03")], "held-out subjects")
    if to_stdout:
        print(json.dumps(rows), flush=True)
    return 0
