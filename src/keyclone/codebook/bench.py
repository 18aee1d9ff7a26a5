"""``keyclone bench codebook``: the indexed assignment against the linear scan, timed and checked.

Builds a synthetic codebook of ``groups`` groups spread like the MSR codebook (a standing
pose plus a normal spread of 300-600 counts a joint, clamped to Table 6) and ``poses``
query poses: half near existing groups (a centroid moved by up to twice the tolerance a
joint), half new poses drawn like the groups. Then, alternating, ``runs`` times each on a
fresh copy of the codebook, :meth:`Codebook.assign_many` through the grid index and
through the linear scan (the code before the index), the poses given ``batch`` at a time
as a library's reindex gives them (an action's key poses, then its samples).

Reports medians (ms per 1,000 poses), the speed-up, the groups opened, the IDs on which
the two searches disagree and, on a prefix of the poses, those on which the indexed
search disagrees with the plain rule (:meth:`Codebook.assign_many_reference`); both must be 0.

A pure measurement: writes nothing, opens no file.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..kinematics.joints import N_JOINTS, clamp_counts
from .codebook import Codebook

MSR_CENTRE_COUNTS = np.array([2300, 1900, 2400, 1800, 2200, 1700], dtype=np.float64)  # as library/bench.py
MSR_STD_COUNTS = np.array([306, 544, 590, 315, 564, 605], dtype=np.float64)  # per-joint spread of the MSR codebook


@dataclass(frozen=True)
class CodebookBenchConfig:
    groups: int = 10_000  # groups in the synthetic codebook before the timed calls
    poses: int = 20_000  # poses assigned in each timed run
    tolerance_deg: float = 16.0  # the codebook's tolerance (the library default)
    runs: int = 5  # timed runs of each search (alternating); medians are reported
    batch: int = 50  # poses per assign_many call (a reindex calls it once per action's key poses / samples)
    check: int = 500  # poses also assigned by the plain rule (assign_many_reference); 0 = none
    centroid_step: int = 1  # the codebook's centroid grid (1 or 16 counts)
    seed: int = 0  # seed of the synthetic codebook and poses

    def __post_init__(self):
        for name in ("groups", "poses", "runs", "batch"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.groups > 65535:
            raise ValueError(f"groups must be at most 65,535 (the codebook's cap), got {self.groups}")
        if self.check < 0:
            raise ValueError(f"check must be >= 0, got {self.check}")
        if not (np.isfinite(self.tolerance_deg) and self.tolerance_deg > 0):
            raise ValueError(f"tolerance_deg must be a positive number, got {self.tolerance_deg!r}")
        if self.centroid_step not in (1, 16):
            raise ValueError(f"centroid_step must be 1 or 16 counts, got {self.centroid_step!r}")


def synthetic_centroids(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 6) counts spread like the MSR codebook, inside Table 6."""
    return clamp_counts(MSR_CENTRE_COUNTS + MSR_STD_COUNTS * rng.standard_normal((n, N_JOINTS)))[0]


def synthetic_poses(rng: np.random.Generator, centroids: np.ndarray, n: int, tolerance_deg: float) -> np.ndarray:
    """(n, 6) poses in random order: half near a centroid (up to 2x the tolerance a joint), half new."""
    from ..kinematics.joints import DEG_PER_COUNT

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


def bench_codebook(config: CodebookBenchConfig = CodebookBenchConfig(), progress=None) -> dict:
    """Time and check the two searches; see the module docstring for the fields. ``progress(text)``
    (optional) hears each run as it starts."""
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
    grid = base._grid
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
