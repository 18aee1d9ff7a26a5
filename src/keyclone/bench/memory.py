"""``keyclone bench memory``: peak memory and wall time of the commands that take a whole recording or export.

Each case runs in its own child process (its peak RSS, VmHWM, read as it exits) on synthetic inputs the bench
writes: CSV recordings of smooth random arm motion at 30 Hz (``keyclone.source.write_csv``) and
exports of N key poses. Figures: docs/benchmarks/library.md.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

LIMIT_MB = 500.0
RATE_HZ = 30.0


def register(bench_subparsers) -> None:
    b = bench_subparsers.add_parser(
        "memory",
        help="peak RSS and wall time of keyposes, library add / import and the robot's memorization",
        description="Peak RSS (each case in a child process) and wall time of `keyclone keyposes FILE`, "
        "`library add FILE` into a non-empty library, `library import EXPORT` and the robot's memorization "
        "(Library.memorize on a streamed action) on 10^3 .. --max-frames frames (key poses for import); "
        f"checks that every accepted case stays within {LIMIT_MB:g} MB, that time per frame stays roughly "
        "flat, and that every refused case is refused in one line.",
    )
    b.add_argument("--max-frames", type=int, default=100_000, help="largest input, a power of 10 (default 10^5)")
    b.add_argument("--json", action="store_true", help="one JSON object: rows (case, n, rc, mb, s, refused, out)")
    b.set_defaults(func=cmd_bench_memory)


def arm_angles(n: int, seed: int = 0):
    """(n, 6) smooth random arm angles in degrees: a sum of slow sines per joint, inside the arm's range."""
    import numpy as np

    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE_HZ
    lo, hi = np.array([5, 10, -60, 5, 10, -60]), np.array([120, 80, 120, 120, 80, 120])
    out = np.zeros((n, 6))
    for j in range(6):
        f, ph = rng.uniform(0.05, 0.5, 3), rng.uniform(0, 2 * np.pi, 3)
        out[:, j] = np.sin(2 * np.pi * f[:, None] * t + ph[:, None]).sum(axis=0) / 3
    return (lo + hi) / 2 + (hi - lo) / 2 * 0.9 * out


def write_recording(path: str, n: int) -> None:
    import numpy as np

    from ..source import write_csv
    from ..source.demonstrator import KINECT_JOINTS, body_positions
    from ..source.skeleton import Skeleton

    angles = arm_angles(n, 0)
    for k in range(0, n, 100_000):  # in slices: a 10^6-frame skeleton would hold 0.5 GB
        m = min(100_000, n - k)
        pos, conf = body_positions(angles[k : k + m], np.random.default_rng(0), False, RATE_HZ)
        part = path + ".part"
        write_csv(Skeleton(pos, KINECT_JOINTS, (k + np.arange(m)) / RATE_HZ + 1e-3, conf, "bench"), part)
        with open(part) as src, open(path, "a" if k else "w") as dst:
            lines = iter(src)
            if k:
                next(lines)  # the header once
            dst.writelines(lines)
        os.remove(part)


def write_export(path: str, n: int) -> None:
    """An export of ``n`` key poses over 3,000 s (at most, 1 ms apart at least)."""
    import numpy as np

    from ..kinematics.joints import MAX_COUNTS, MIN_COUNTS

    step_us = max(1000, 3_000_000_000 // n)
    c = np.clip(2048 + (arm_angles(n, 1) * 11.4).astype(np.int64) - 600, MIN_COUNTS, MAX_COUNTS)
    with open(path, "w") as f:
        f.write('{"name": "bench", "keyposes": [')
        f.write(", ".join(f'{{"t_s": {k * step_us / 1e6:.6f}, "counts": {list(map(int, c[k]))}}}' for k in range(n)))
        f.write("]}\n")


WRITE = """
import sys
from keyclone.bench.memory import write_export, write_recording
write_recording(sys.argv[1], int(sys.argv[3]))
write_export(sys.argv[2], int(sys.argv[3]))
"""
# every case reports its own peak (VmHWM) at exit: a child's ru_maxrss counts its parent's memory at the fork
PEAK = """import atexit, sys
atexit.register(lambda: print("peak_kb", *[x.split()[1] for x in open("/proc/self/status") if x[:6] == "VmHWM:"]))
"""
CLI = PEAK + "from keyclone.cli.main import main\nsys.exit(main(sys.argv[1:]))"
MEMORIZE = (
    PEAK
    + """
import sys, numpy as np
from keyclone.bench.memory import arm_angles
from keyclone.library import Library
n = int(sys.argv[2])
c = np.clip(2048 + arm_angles(n, 2) * 11.4 - 600, 0, 4095)
res = Library.open(sys.argv[1]).memorize(c, np.arange(n) / 30.0, source="stream")
print(res.decision, res.reason)
sys.exit(0 if res.decision != "rejected" else 2)
"""
)


def run_case(argv: list[str]) -> dict:
    """rc, peak RSS (MB), wall seconds and output lines (stdout and stderr) of one child process."""
    t0 = time.perf_counter()
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = p.stdout.read()
    _, status, ru = os.wait4(p.pid, 0)
    lines = [x for x in out.splitlines() if x.strip() and not x.startswith("peak_kb")]
    peak = [float(x.split()[1]) for x in out.splitlines() if x.startswith("peak_kb ")] or [ru.ru_maxrss]
    return dict(rc=os.waitstatus_to_exitcode(status), mb=peak[-1] / 1024, s=time.perf_counter() - t0, out=lines)


def bench_memory(max_frames: int, folder: str) -> list[dict]:
    import shutil

    kc = [sys.executable, "-c", CLI]
    seed_db = os.path.join(folder, "seed.sqlite")
    subprocess.run([*kc, "library", "--db", seed_db, "add", "demo:I", "demo:II"], check=True, capture_output=True)
    rows = []
    n = 1000
    while n <= max_frames:
        rec, exp, db = (os.path.join(folder, f"{x}-{n}") for x in ("rec.csv", "export.json", "lib.sqlite"))
        # written by a child too: a child's peak RSS starts at its parent's at the fork
        subprocess.run([sys.executable, "-c", WRITE, rec, exp, str(n)], check=True)
        cases = [
            ("keyposes FILE", [*kc, "keyposes", rec]),
            ("library add FILE", [*kc, "library", "--db", db, "add", rec]),
            ("library import EXPORT", [*kc, "library", "--db", db, "import", exp]),
            ("robot memorize", [sys.executable, "-c", MEMORIZE, db, str(n)]),
        ]
        for case, argv in cases:
            shutil.copy(seed_db, db)
            r = run_case(argv)
            rows.append(dict(case=case, n=n, **r, refused=r["rc"] == 2))
        for p in (rec, exp, db):
            os.remove(p)
        n *= 10
    return rows


def check(rows: list[dict]) -> list[str]:
    """What breaks the rules: an accepted case over the limit, a crash, a refusal in more than one line, time
    growing more than 1.5x faster than the input between two accepted sizes (start-up dominates the smallest)."""
    bad = []
    for r in rows:
        if r["rc"] not in (0, 2) or (r["refused"] and len(r["out"]) != 1):
            bad.append(f"{r['case']} n={r['n']}: rc {r['rc']} {r['out'][-3:]}")
        elif not r["refused"] and r["mb"] > LIMIT_MB:
            bad.append(f"{r['case']} n={r['n']}: {r['mb']:.0f} MB > {LIMIT_MB:g} MB")
    for case in dict.fromkeys(r["case"] for r in rows):
        ok = [r for r in rows if r["case"] == case and not r["refused"]]
        for a, b in zip(ok, ok[1:]):
            if b["s"] / a["s"] > 1.5 * b["n"] / a["n"]:
                bad.append(f"{case}: {a['s']:.1f} s at {a['n']:,}, {b['s']:.1f} s at {b['n']:,}: not linear")
    return bad


def cmd_bench_memory(args) -> int:
    import tempfile

    from ..errors import InputError

    if args.max_frames < 1000:
        raise InputError(f"--max-frames must be at least 1000, got {args.max_frames}")
    with tempfile.TemporaryDirectory(prefix="keyclone-bench-memory-") as d:
        rows = bench_memory(args.max_frames, d)
    bad = check(rows)
    if args.json:
        print(json.dumps({"bench": "memory", "limit_mb": LIMIT_MB, "rows": rows, "failures": bad}))
    else:
        print(f"{'case':<24}{'n':>9}{'rc':>4}{'MB':>8}{'s':>8}{'us/frame':>10}  refused")
        for r in rows:
            why = r["out"][-1][-90:] if r["refused"] and r["out"] else ""
            us = r["s"] / r["n"] * 1e6
            print(f"{r['case']:<24}{r['n']:>9}{r['rc']:>4}{r['mb']:>8.0f}{r['s']:>8.2f}{us:>10.1f}  {why}")
        print("\n".join(bad) if bad else f"every accepted case within {LIMIT_MB:g} MB, time linear")
    return 1 if bad else 0
