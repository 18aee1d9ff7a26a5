"""``keyclone bench codebook``: the codebook's indexed assignment against the linear scan, timed and checked.

Builds a synthetic codebook of ``groups`` groups spread like the MSR codebook (a standing
pose plus a normal spread of 300-600 counts a joint, clamped to Table 6) and ``poses``
query poses: half near existing groups (a centroid moved by up to twice the tolerance a
joint), half new poses drawn like the groups. Then, alternating, ``runs`` times each on a
fresh copy of the codebook, :meth:`Codebook.assign_many` through the grid index and
through the linear scan of every group, the poses given ``batch`` at a time
as a library gives them (an action's key poses, then its samples).

Reports medians (ms per 1,000 poses), the speed-up, the groups opened, the IDs on which
the two searches disagree and, on a prefix of the poses, those on which the indexed
search disagrees with the plain rule (:meth:`Codebook.assign_many_reference`); both must be 0.

A pure measurement: writes nothing, opens no file.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from ..cli.common import int_in
from ..codebook import Codebook
from ..errors import InputError
from ..kinematics.joints import DEG_PER_COUNT, N_JOINTS, clamp_counts

MSR_CENTRE_COUNTS = np.array([2300, 1900, 2400, 1800, 2200, 1700], dtype=np.float64)
MSR_STD_COUNTS = np.array([306, 544, 590, 315, 564, 605], dtype=np.float64)  # per-joint spread of the MSR codebook


def synthetic_centroids(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 6) counts spread like the MSR codebook, inside Table 6."""
    return clamp_counts(MSR_CENTRE_COUNTS + MSR_STD_COUNTS * rng.standard_normal((n, N_JOINTS)))[0]


def synthetic_poses(rng: np.random.Generator, centroids: np.ndarray, n: int, tolerance_deg: float) -> np.ndarray:
    """(n, 6) poses in random order: half near a centroid (up to 2x the tolerance a joint), half new."""
    n_near = n // 2
    reach = 2.0 * tolerance_deg / DEG_PER_COUNT
    near = centroids[rng.integers(0, len(centroids), n_near)] + rng.uniform(-reach, reach, (n_near, N_JOINTS))
    new = MSR_CENTRE_COUNTS + MSR_STD_COUNTS * rng.standard_normal((n - n_near, N_JOINTS))
    p = clamp_counts(np.concatenate([near, new]))[0]
    return p[rng.permutation(n)]


def _run(cb: Codebook, poses: np.ndarray, batch: int) -> tuple[float, np.ndarray]:
    out = np.empty(len(poses), dtype=np.int64)
    t0 = time.perf_counter()
    for s in range(0, len(poses), batch):
        out[s : s + batch] = cb.assign_many(poses[s : s + batch])
    return time.perf_counter() - t0, out


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return v


def register(bench_subparsers) -> None:
    b = bench_subparsers.add_parser(
        "codebook",
        help="the codebook's assignment: grid index against the linear scan (exact, timed)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="""\
Time the codebook's assignment rule (a pose joins the nearest group within the
tolerance, else opens a group) through the grid index and through the linear scan of
every group (docs/benchmarks/codebook.md).

Built: a synthetic codebook of --groups groups spread like the MSR codebook (a standing
pose plus 300-600 counts of normal spread a joint, inside Table 6) and --poses poses,
half near existing groups (up to twice the tolerance a joint away), half new poses drawn
like the groups, in random order.

Measured: --runs runs of each search, alternating, each on a fresh copy of the codebook,
the poses given --batch at a time to Codebook.assign_many (a library calls it once
per action's key poses and once per its samples). index_ms_per_1000_poses /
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
    res = bench_codebook(args, progress=lambda text: print(f"bench codebook: {text}", file=sys.stderr, flush=True))
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k}: {v}")
    return 0 if res["mismatches"] == 0 and res["reference_mismatches"] == 0 else 1


def bench_codebook(config, progress=None) -> dict:
    """Time and check the two searches (``config``: the parsed arguments); see the module docstring."""
    say = progress or (lambda text: None)
    rng = np.random.default_rng(config.seed)
    base = Codebook(synthetic_centroids(rng, config.groups), config.tolerance_deg, config.centroid_step)
    poses = synthetic_poses(rng, base.centroids, config.poses, config.tolerance_deg)

    def fresh(search: str) -> Codebook:
        cb = base.copy()
        cb.search = search
        return cb

    def run(cb: Codebook, p: np.ndarray) -> tuple[float, np.ndarray]:
        try:
            return _run(cb, p, config.batch)
        except InputError as e:  # the codebook is full
            raise InputError(
                f"{config.groups} groups plus those the {config.poses} poses open exceed the "
                "codebook's 65,535; use fewer poses or groups"
            ) from e

    run(fresh("index"), poses[: min(len(poses), 2 * config.batch)])  # compile / load the kernels
    run(fresh("linear"), poses[: min(len(poses), 2 * config.batch)])
    t_build = []
    times = {"index": [], "linear": []}
    ids = {}
    groups_after = {}
    for r in range(config.runs):
        for search in ("index", "linear"):
            say(f"run {r + 1} of {config.runs}: {config.poses:,} poses through the {search} search")
            t0 = time.perf_counter()
            cb = fresh(search)
            if search == "index":
                t_build.append(time.perf_counter() - t0)  # the copy: centroids and the grid built again
            dt, out = run(cb, poses)
            times[search].append(dt)
            if search in ids and not np.array_equal(ids[search], out):
                raise AssertionError(f"the {search} search gave different IDs on the same input")  # never expected
            ids[search], groups_after[search] = out, len(cb)
    ref_mismatches = 0
    if config.check:
        say(f"checking {min(config.check, len(poses))} poses against the plain rule")
        ref = base.copy()
        m = min(config.check, len(poses))
        ref_mismatches = int(np.count_nonzero(ref.assign_many_reference(poses[:m]) != ids["index"][:m]))
    per_k = 1000.0 / len(poses)
    ms_index = float(np.median(times["index"])) * 1e3 * per_k
    ms_linear = float(np.median(times["linear"])) * 1e3 * per_k
    grid = base.grid
    return {
        "groups": config.groups,
        "poses": config.poses,
        "tolerance_deg": config.tolerance_deg,
        "centroid_step": config.centroid_step,
        "batch": config.batch,
        "runs": config.runs,
        "index_ms_per_1000_poses": round(ms_index, 3),
        "linear_ms_per_1000_poses": round(ms_linear, 3),
        "speedup": round(ms_linear / ms_index, 1) if ms_index > 0 else None,
        "groups_opened": groups_after["index"] - config.groups,
        "mismatches": int(np.count_nonzero(ids["index"] != ids["linear"]))
        + abs(groups_after["index"] - groups_after["linear"]),
        "reference_checked": min(config.check, len(poses)),
        "reference_mismatches": ref_mismatches,
        "index_build_ms_median": round(float(np.median(t_build)) * 1e3, 3),
        "grid_cells": grid.n_cells,
        "cell_width_counts": grid.width,
    }
