"""``keyclone bench codebook``: the codebook's indexed assignment against the linear scan.

A thin wrapper over :func:`keyclone.codebook.bench.bench_codebook`; prints, never writes.
"""

from __future__ import annotations

import argparse
import json
import sys

from .common import int_in


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return v


def register(subparsers, bench_subparsers) -> None:
    b = bench_subparsers.add_parser(
        "codebook",
        help="the codebook's assignment: grid index against the linear scan (exact, timed)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="""\
Time the codebook's assignment rule (a pose joins the nearest group within the
tolerance, else opens a group) through the grid index and through the linear scan of
every group, the code before the index (issue #3; docs/benchmarks/codebook.md).

Built: a synthetic codebook of --groups groups spread like the MSR codebook (a standing
pose plus 300-600 counts of normal spread a joint, inside Table 6) and --poses poses,
half near existing groups (up to twice the tolerance a joint away), half new poses drawn
like the groups, in random order.

Measured: --runs runs of each search, alternating, each on a fresh copy of the codebook,
the poses given --batch at a time to Codebook.assign_many (a library reindex calls it
once per action's key poses and once per its samples). index_ms_per_1000_poses /
linear_ms_per_1000_poses are medians; speedup their ratio; groups_opened the groups one
run opens; index_build_ms_median the copy (centroids and grid built again).

Checked: mismatches counts the poses whose group ID differs between the two searches
(and any difference in the groups opened); reference_mismatches those of the first
--check poses whose ID differs from the plain rule, pose by pose
(Codebook.assign_many_reference). Both must be 0.""",
        epilog="""\
examples:
  keyclone bench codebook                                  # 10,000 groups, 20,000 poses: ~10 s
  keyclone bench codebook --groups 65000 --poses 2000 --json
  keyclone bench codebook --groups 1000 --tolerance-deg 25

The poses of a run may open groups; groups plus those opened must stay within the
codebook's 65,535 (at 65,000 groups keep --poses to a few thousand).""",
    )
    b.add_argument(
        "--groups",
        type=int_in(1, 65535),
        default=10_000,
        help="groups in the synthetic codebook (default 10000, at most 65535)",
    )
    b.add_argument("--poses", type=int_in(1), default=20_000, help="poses assigned in each timed run (default 20000)")
    b.add_argument(
        "--tolerance-deg",
        type=_positive_float,
        default=16.0,
        help="the codebook's tolerance in degrees (default 16, the library's)",
    )
    b.add_argument("--runs", type=int_in(1), default=5, help="timed runs of each search (default 5)")
    b.add_argument("--batch", type=int_in(1), default=50, help="poses per assign_many call (default 50)")
    b.add_argument(
        "--check",
        type=int_in(0),
        default=500,
        help="poses also assigned by the plain rule to check exactness (default 500; 0 = none)",
    )
    b.add_argument(
        "--centroid-step",
        type=int,
        choices=(1, 16),
        default=1,
        help="centroid grid in counts (default 1; 16 = one byte a joint)",
    )
    b.add_argument("--seed", type=int, default=0, help="seed of the synthetic codebook and poses (default 0)")
    b.add_argument("--json", action="store_true", help="one JSON object on stdout")
    b.set_defaults(func=cmd_bench_codebook)


def cmd_bench_codebook(args) -> int:
    from ..codebook.bench import CodebookBenchConfig, bench_codebook

    cfg = CodebookBenchConfig(
        groups=args.groups,
        poses=args.poses,
        tolerance_deg=args.tolerance_deg,
        runs=args.runs,
        batch=args.batch,
        check=args.check,
        centroid_step=args.centroid_step,
        seed=args.seed,
    )
    res = bench_codebook(cfg, progress=lambda text: print(f"bench codebook: {text}", file=sys.stderr, flush=True))
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k}: {v}")
    return 0 if res["mismatches"] == 0 and res["reference_mismatches"] == 0 else 1
