"""``keyclone bench codebook``: the codebook's indexed assignment against the plain rule (:func:`assign_plain`),
timed and checked on a synthetic codebook (what is measured: the command's ``--help``). Writes nothing."""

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


def assign_plain(cb: Codebook, poses_counts) -> np.ndarray:
    """The codebook's rule pose by pose, through its public calls: the nearest group over all (ties to the
    lowest ID) when within the tolerance, else a new group at the pose (``Codebook.append``)."""
    p = np.asarray(poses_counts, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != N_JOINTS:
        raise ValueError(f"assign_plain: expected shape (k, 6), got {p.shape}")
    out = np.empty(len(p), dtype=np.int64)
    for k, x in enumerate(p):
        pose = clamp_counts(x)[0]
        i, d = cb.nearest(pose)
        out[k] = i if i >= 0 and d <= cb.tolerance_deg + 1e-9 else cb.append(pose)
    return out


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
        help="the codebook's assignment: grid index against the plain rule (exact, timed)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="""\
Time the codebook's assignment rule (a pose joins the nearest group within the tolerance,
else opens a group) through the grid index and through the plain rule, pose by pose
(docs/benchmarks/codebook.md). A synthetic codebook of --groups groups spread like the
MSR codebook; --poses poses, half near existing groups, half new; --runs runs of each,
alternating, on fresh copies, --batch poses a call. mismatches (poses given another
group, or another number of groups opened) must be 0.""",
        epilog="""\
examples:
  keyclone bench codebook                                  # 10,000 groups, 20,000 poses
  keyclone bench codebook --groups 65000 --poses 2000 --json

Groups plus those the poses open must stay within the codebook's 65,535.""",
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
    return 0 if res["mismatches"] == 0 else 1


def bench_codebook(config, progress=None) -> dict:
    """Time and check the two rules (``config``: the parsed arguments); see the module docstring."""
    say = progress or (lambda text: None)
    rng = np.random.default_rng(config.seed)
    base = Codebook(synthetic_centroids(rng, config.groups), config.tolerance_deg, config.centroid_step)
    poses = synthetic_poses(rng, base.centroids, config.poses, config.tolerance_deg)
    rules = {"index": Codebook.assign_many, "reference": assign_plain}

    def run(rule: str, p: np.ndarray) -> tuple[float, np.ndarray, int]:
        cb = base.copy()
        out = np.empty(len(p), dtype=np.int64)
        t0 = time.perf_counter()
        try:
            for s in range(0, len(p), config.batch):
                out[s : s + config.batch] = rules[rule](cb, p[s : s + config.batch])
        except InputError as e:  # the codebook is full
            raise InputError(
                f"{config.groups} groups plus those the {config.poses} poses open exceed the "
                "codebook's 65,535; use fewer poses or groups"
            ) from e
        return time.perf_counter() - t0, out, len(cb)

    run("index", poses[: min(len(poses), 2 * config.batch)])  # compile / load the kernels
    times: dict = {"index": [], "reference": []}
    got: dict = {}
    for r in range(config.runs):
        for rule in rules:
            say(f"run {r + 1} of {config.runs}: {config.poses:,} poses through the {rule} rule")
            dt, out, n = run(rule, poses)
            times[rule].append(dt)
            got[rule] = (out, n)
    t0 = time.perf_counter()
    base.copy()  # centroids and the grid built again
    build_ms = (time.perf_counter() - t0) * 1e3
    ms = {k: float(np.median(v)) * 1e6 / len(poses) for k, v in times.items()}
    (ids_i, n_i), (ids_r, n_r) = got["index"], got["reference"]
    return {
        "groups": config.groups,
        "poses": config.poses,
        "tolerance_deg": config.tolerance_deg,
        "centroid_step": config.centroid_step,
        "batch": config.batch,
        "runs": config.runs,
        "index_ms_per_1000_poses": round(ms["index"], 3),
        "reference_ms_per_1000_poses": round(ms["reference"], 3),
        "speedup": round(ms["reference"] / ms["index"], 1) if ms["index"] > 0 else None,
        "groups_opened": n_i - config.groups,
        "mismatches": int(np.count_nonzero(ids_i != ids_r)) + abs(n_i - n_r),
        "index_build_ms": round(build_ms, 3),
        "grid_cells": base.grid.n_cells,
        "cell_width_counts": base.grid.width,
    }
