"""``keyclone bench replay``: standstills and tracking error with / without the continuous bit over
recordings (MSR Action3D by default) on the sim or mock backend (docs/benchmarks/replay.md)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..cli.common import DEFAULT_MSR_DATA, check_options, check_parent
from ..cli.replay import ADVANCES, REPLAY_CHECKS, add_track_args, replay_config
from ..errors import InputError

UPPER_BODY = "a01,a02,a03,a05,a06,a07,a08,a09,a10,a11,a12,a17,a18"
TUNING = ("s01", "s02", "s03")  # the subjects the replay's constants were chosen on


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
    b.add_argument("--actions", default=UPPER_BODY, help="MSR action classes (upper-body actions by default)")
    b.add_argument("--subjects", default="s01,s02,s03,s04,s05")
    b.add_argument("--executions", default="e01")
    b.add_argument("--backend", choices=("sim", "mock"), default="sim")
    b.add_argument("--push-counts", type=int, default=None)
    b.add_argument("--push-policy", choices=("same_direction", "always"), default="same_direction")
    b.add_argument("--speed", type=float, default=1.0, metavar="F", help="speed factor (the reference time-scaled)")
    b.add_argument("--advance", choices=ADVANCES, default="auto")
    add_track_args(b)
    b.add_argument(
        "--pipeline",
        choices=("stream", "raw"),
        default="stream",
        help="stream (default, what the real system does): IK -> the jitter filter `keyclone stream` "
        "applies -> Library.memorize -> replay, tracked against the filtered counts the robot received "
        "(the raw IK figure beside it); raw: IK counts unfiltered",
    )
    b.add_argument(
        "--json",
        nargs="?",
        const="-",
        metavar="FILE",
        help="every row as JSON: on stdout with --json alone (progress and summary then on stderr), or to FILE",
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
    wanted = [set(x.split(",")) for x in (args.actions, args.subjects, args.executions)]
    return [p for p in sorted(d.glob("*_skeleton3D.txt")) if all(f in w for f, w in zip(p.name.split("_"), wanted))]


def bench_one(path: Path, args, lib) -> list[dict]:
    """Replay one recording (the key poses ``lib`` stores for it) both ways; one row per way."""
    import io

    import numpy as np

    from ..kinematics.filters import lag_ms
    from ..kinematics.joints import DEG_PER_COUNT
    from ..link.stream import stream_counts
    from ..robot.backends import make_backend
    from ..robot.replay import interpolate_counts, run_replay, tracking_rms_deg
    from ..robot.safety import SafetyLayer
    from ..robot.session import load_recording

    raw, t = load_recording(str(path))
    filt = stream_counts(raw, t)
    counts = filt if args.pipeline == "stream" else raw

    def rms_deg(a, b) -> float:
        return float(np.sqrt(np.mean((a - b) ** 2)) * DEG_PER_COUNT)

    # (a) Kinect jitter the filter removes: raw vs filtered on a 20 ms grid, and with the filter's lag removed
    grid = np.arange(0.0, float(t[-1] - t[0]) + 1e-9, 0.02) + float(t[0])
    lag_s = lag_ms(raw, filt, t) / 1000.0
    late = grid[grid >= t[0] + lag_s]
    jitter = rms_deg(interpolate_counts(t, raw, grid), interpolate_counts(t, filt, grid))
    jitter_nolag = rms_deg(interpolate_counts(t, raw, late - lag_s), interpolate_counts(t, filt, late))
    res = lib.memorize(counts, t, name=path.stem, source=str(path), force=True)
    if res.action_id is None:
        raise InputError(f"library refused it: {res.reason}", path=str(path))
    act = lib.get(res.action_id)
    rows = []
    for cont in (True, False):
        cfg = replay_config(args, continuous=cont)
        b = make_backend(args.backend)
        b.connect()
        pos_log = io.StringIO()
        plan = cfg.plan(act.keyposes_counts, act.keyposes_t_s)
        rep = run_replay(b, SafetyLayer(b), plan, cfg, reference_counts=counts, reference_t_s=t, log_positions=pos_log)
        b.disconnect()
        steps = [json.loads(line) for line in pos_log.getvalue().splitlines()]
        m_t = np.array([s["t"] for s in steps])
        m_c = np.array([s["counts"] for s in steps], dtype=np.float64)
        rows.append(
            {
                "file": path.name,
                "subject": path.name.split("_")[1],
                "action": path.name.split("_")[0],
                "keyposes_from": "library",
                "frames": int(len(counts)),
                "pipeline": args.pipeline,
                "jitter_rms_deg": round(jitter, 4),
                "filter_lag_ms": round(lag_s * 1000.0, 1),
                "jitter_rms_lag_removed_deg": round(jitter_nolag, 4),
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
        a, b = on[f], off[f]
        lines.append(
            f"| {f.replace('_skeleton3D.txt', '')} | {a['frames']} | {a['key_poses']} | {a['standstills']} "
            f"| {b['standstills']} | {a['standstills_strict']} | {b['standstills_strict']} "
            f"| {a['tracking_rms_deg']:.2f} | {b['tracking_rms_deg']:.2f} | {a['keypose_rms_deg']:.2f} "
            f"| {a['ideal_rms_deg']:.2f} | {a['tracking_rms_vs_raw_deg']:.2f} | {a['jitter_rms_deg']:.2f} |"
        )
    return "\n".join(lines) + "\n"


def decomposition(rows: list[dict]) -> dict:
    """Medians over replay rows (one way) of the parts of the tracking error, in degrees: against what
    the robot was sent and against the raw IK output, (a) jitter (raw vs filtered IK), (b) key poses
    linear in time vs the reference, (c) the reference through a 55 rpm rate limiter vs itself, the
    ideal MX-28 (b and c together), and (d) what is left for the servo loop: tracking minus the ideal
    floor, and the same in quadrature (sqrt(tracking^2 - ideal^2), 0 when negative)."""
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


def _summary(rows: list[dict], label: str, out) -> None:
    import numpy as np

    on = [r for r in rows if r["continuous"]]
    off = [r for r in rows if not r["continuous"]]
    if not on:
        return

    def total(sel, key):
        return sum(r[key] for r in sel)

    def median(sel):
        return np.median([r["tracking_rms_deg"] for r in sel])

    print(
        f"{label}: {len(on)} actions; standstills total on {total(on, 'standstills')}, "
        f"off {total(off, 'standstills')} (strict count: on {total(on, 'standstills_strict')}, "
        f"off {total(off, 'standstills_strict')}); actions with >0 standstills on "
        f"{sum(r['standstills'] > 0 for r in on)}, off {sum(r['standstills'] > 0 for r in off)}; "
        f"tracking RMS median on {median(on):.2f}, off {median(off):.2f} deg; "
        f"max on {max(r['tracking_rms_deg'] for r in on):.2f} deg; ideal-MX-28 floor median "
        f"{np.median([r['ideal_rms_deg'] for r in on]):.2f} deg; "
        f"on <= 3 deg in {sum(r['tracking_rms_deg'] <= 3 for r in on)}/{len(on)}; "
        f"lower with CB in {sum(a['tracking_rms_deg'] < b['tracking_rms_deg'] for a, b in zip(on, off))}/{len(on)}",
        file=out,
    )
    d = decomposition(on)
    print(
        f"  decomposition (CB on, medians, deg): tracking vs what the robot received {d['tracking']:.2f}, "
        f"vs raw IK {d['tracking_vs_raw']:.2f} (<= 3 deg: {d['n_le3_vs_raw']}/{len(on)}); "
        f"(a) Kinect jitter (raw vs filtered) {d['jitter']:.2f} (filter lag {d['filter_lag_ms']:.0f} ms; "
        f"with the lag removed {d['jitter_lag_removed']:.2f}); (b) key poses vs reference {d['keyposes']:.2f}; "
        f"(c) 55 rpm limit {d['speed_limit']:.2f}; (b+c) ideal MX-28 {d['ideal']:.2f}; "
        f"(d) servo loop: tracking - ideal {d['servo_diff']:.2f}, in quadrature {d['servo_quad']:.2f}",
        file=out,
    )


def cmd_bench_replay(args) -> int:
    import os
    import tempfile

    from ..library import Library

    check_options(args, REPLAY_CHECKS)
    to_stdout = args.json == "-"
    check_parent(None if to_stdout else args.json, "--json")
    check_parent(args.markdown, "--markdown")
    say = sys.stderr if to_stdout else sys.stdout  # progress and summary: stderr when the JSON is on stdout
    files = _bench_files(args)
    if not files:
        raise InputError("no recordings matched --actions/--subjects/--executions")
    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        lib = Library.open(os.path.join(tmp, "bench.db"))
        try:
            for p in files:
                try:
                    on, off = bench_one(p, args, lib)
                except InputError as e:
                    print(f"skipped {p.name}: {e.one_line()}", file=sys.stderr)
                    continue
                rows += [on, off]
                print(
                    f"{p.name:28s} K={on['key_poses']:3d}  standstills on/off {on['standstills']:2d}/{off['standstills']:2d}  "
                    f"RMS on/off {on['tracking_rms_deg']:5.2f}/{off['tracking_rms_deg']:5.2f} deg  "
                    f"(floors: key poses {on['keypose_rms_deg']:4.2f}, 55 rpm {on['speed_limited_rms_deg']:5.2f}, "
                    f"both {on['ideal_rms_deg']:5.2f})",
                    file=say,
                    flush=True,
                )
        finally:
            lib.close()
    if args.json and not to_stdout:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    if args.markdown:
        Path(args.markdown).write_text(markdown_table(rows))
    _summary([r for r in rows if r["subject"] in TUNING], "tuning subjects s01-s03", say)
    _summary([r for r in rows if r["subject"] not in TUNING], "held-out subjects", say)
    if to_stdout:
        print(json.dumps(rows), flush=True)
    return 0
