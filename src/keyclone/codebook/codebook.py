"""Codebook: agglomerative clustering and incremental assignment.

Distance between two poses is the Chebyshev distance in degrees: the largest
joint difference. "Within a tolerance of T deg" therefore means every joint is
within T deg, which is what a person reading a pose expects.

The assignment searches a spatial index (:mod:`.index`) of the groups within the
tolerance, exactly the plain rule (the nearest group over all, then the tolerance test:
``keyclone bench codebook`` times it against that rule, pose by pose).

Never does I/O and never renumbers or moves an existing group.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..errors import InputError
from ..kinematics.joints import DEG_PER_COUNT, MAX_COUNTS, MIN_COUNTS, N_JOINTS, clamp_counts
from .index import CentroidGrid, assign_indexed, tolerance_counts

MAX_GROUPS = 65535  # group IDs are stored as uint16
MAX_ABS_COUNT = 1e6  # |value| beyond this is not a motor count (Table 6 spans 0..4095): refused, never clamped


def _pose_array(x, what: str, *, single: bool, finite: bool) -> np.ndarray:
    """``x`` as a (6,) (``single``) or (k, 6) array of numbers; anything else is a ValueError saying what was
    expected. ``finite``: NaN, inf and values beyond +-``MAX_ABS_COUNT`` are refused too (every assignment
    and search path; finite values past Table 6 are still clamped like ``clamp_counts``)."""
    a = np.asarray(x)
    if a.dtype.kind not in "biuf":
        raise ValueError(f"{what}: expected motor counts (numbers), got an array of dtype {a.dtype}")
    want = f"({N_JOINTS},)" if single else f"(k, {N_JOINTS})"
    if (a.shape != (N_JOINTS,)) if single else (a.ndim != 2 or a.shape[1] != N_JOINTS):
        raise ValueError(f"{what}: expected shape {want} (one count per joint), got {a.shape}")
    if finite and a.size:
        m = np.abs(a.astype(np.float64)).max()
        if not m <= MAX_ABS_COUNT:  # (NaN fails too)
            bad = ~(np.abs(a.astype(np.float64)) <= MAX_ABS_COUNT)
            k = tuple(int(v) for v in np.argwhere(bad)[0])
            raise ValueError(
                f"{what}: expected finite motor counts within +-{MAX_ABS_COUNT:.0e} (values past "
                f"Table 6 are clamped), got {float(a[k])!r} at index {k if len(k) > 1 else k[0]}"
            )
    return a


@dataclass(frozen=True)
class CodebookConfig:
    tolerance_deg: float = 16.0  # a pose joins a group when every joint is within this of the centroid
    centroid_step: int = 1  # centroids on a grid of this many counts (16: one byte a joint when stored)

    def __post_init__(self):
        if self.centroid_step not in (1, 16):
            raise ValueError(f"centroid_step must be 1 or 16 counts, got {self.centroid_step!r}")
        if not (np.isfinite(self.tolerance_deg) and self.tolerance_deg > 0):
            raise ValueError(f"tolerance_deg must be a positive number, got {self.tolerance_deg!r}")


def clamped_poses(poses_counts) -> np.ndarray:
    """(k, 6) int64 poses rounded and clamped to Table 6: ``clamp_counts``, without its float round trip for integers."""
    a = np.asarray(poses_counts)
    if a.dtype.kind == "i" or (
        a.dtype.kind == "u" and a.dtype.itemsize < 8
    ):  # exact: clipping an integer needs no rounding
        return np.clip(a.reshape(-1, N_JOINTS).astype(np.int64), MIN_COUNTS, MAX_COUNTS)
    return clamp_counts(np.asarray(a, dtype=np.float64).reshape(-1, N_JOINTS))[0]


def chebyshev_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Largest joint difference in degrees between poses ``a`` (..., 6) and ``b`` (..., 6) (counts)."""
    return np.abs(np.asarray(a, dtype=np.int64) - np.asarray(b, dtype=np.int64)).max(axis=-1) * DEG_PER_COUNT


class Codebook:
    """Groups with IDs 0..n-1 and integer centroids in motor counts (inside Table 6)."""

    def __init__(self, centroids: np.ndarray | None = None, tolerance_deg: float = 12.0, centroid_step: int = 1):
        CodebookConfig(tolerance_deg=tolerance_deg, centroid_step=centroid_step)  # validates
        self.tolerance_deg = float(tolerance_deg)
        self.centroid_step = int(centroid_step)
        c = np.zeros((0, N_JOINTS), dtype=np.int64) if centroids is None else np.asarray(centroids)
        if c.ndim != 2 or c.shape[1] != N_JOINTS:
            raise ValueError(f"centroids must have shape (groups, {N_JOINTS}), got {c.shape}")
        self._c = self.snap(c) if len(c) else np.zeros((0, N_JOINTS), dtype=np.int64)
        self._n = len(self._c)
        self.opened: list[int] = []  # IDs of groups opened by assign() since construction
        self.version = 0  # bumped whenever the set of groups changes (open, truncate)
        self._relation_key: tuple | None = None  # (version, groups, tolerance) of the cached match relation
        self._relation: CentroidMatch | None = None
        self._grid = CentroidGrid(tolerance_counts(self.tolerance_deg), max(16, self._n))  # kept by _open/truncate
        self._grid.insert(self._c, 0, self._n)

    def snap(self, poses: np.ndarray) -> np.ndarray:
        """Poses (..., 6) -> centroid values: on the centroid grid and inside Table 6."""
        return self._on_grid(clamp_counts(np.asarray(poses, dtype=np.float64))[0])  # NaN never passes

    def _on_grid(self, p: np.ndarray) -> np.ndarray:
        """Clamped int64 poses -> the nearest points of the centroid grid inside Table 6."""
        if self.centroid_step == 1:
            return p
        st = self.centroid_step
        k = np.clip(np.rint(p / st), np.ceil(MIN_COUNTS / st), np.floor(MAX_COUNTS / st))
        return (k * st).astype(np.int64)

    # -- queries -------------------------------------------------------------------
    @property
    def grid(self):
        """The grid index of the centroids (its ``n_cells`` and ``width``)."""
        return self._grid

    def __len__(self) -> int:
        return self._n

    @property
    def centroids(self) -> np.ndarray:
        """(groups, 6) int64 centroids in counts (a read-only view)."""
        v = self._c[: self._n]
        v.flags.writeable = False
        return v

    @property
    def tolerance_counts(self) -> float:
        return self.tolerance_deg / DEG_PER_COUNT

    def nearest(self, pose_counts: np.ndarray) -> tuple[int, float]:
        """(group id, Chebyshev distance in degrees) of the nearest group; (-1, inf) when empty."""
        p = _pose_array(pose_counts, "Codebook.nearest", single=True, finite=True)
        if self._n == 0:
            return -1, float("inf")
        d = np.abs(self._c[: self._n] - p.astype(np.int64)).max(axis=1)
        i = int(np.argmin(d))  # ties -> lowest ID
        return i, float(d[i] * DEG_PER_COUNT)

    # -- growth ----------------------------------------------------------------------
    def assign(self, pose_counts: np.ndarray) -> int:
        """Group ID of a pose: the nearest group within the tolerance, else a new group.

        A new group's centroid is the pose itself (rounded, clamped to Table 6). ``pose_counts``
        must be (6,) finite numbers within +-``MAX_ABS_COUNT`` (else ValueError).
        """
        p = _pose_array(pose_counts, "Codebook.assign", single=True, finite=True)
        return int(self.assign_many(p.reshape(1, N_JOINTS))[0])

    def assign_many(self, poses_counts: np.ndarray) -> np.ndarray:
        """:meth:`assign` for each pose in order (later poses see groups opened by earlier ones).

        Exactly the plain rule (each pose: the nearest group over all, ties to the lowest ID, when
        within the tolerance, else a new group), faster: each pose is compared only with the
        groups in the cells of the grid its tolerance box touches (:mod:`.index`), and
        groups are opened inside the same compiled loop. ``poses_counts`` must be (k, 6) finite numbers
        within +-``MAX_ABS_COUNT`` (else ValueError, before any group opens); values past Table 6 are
        clamped as :func:`clamp_counts` does.
        """
        poses_counts = _pose_array(poses_counts, "Codebook.assign_many", single=False, finite=True)
        p = clamped_poses(poses_counts)
        if len(p) == 0:
            return np.zeros(0, dtype=np.int64)
        snapped = self._on_grid(p)
        self._reserve(min(self._n + len(p), MAX_GROUPS))
        n0 = self._n
        out, n1, done = assign_indexed(self._c, n0, p, snapped, self._grid, MAX_GROUPS)
        self._n = n1
        self.version += n1 - n0
        self.opened.extend(range(n0, n1))
        if done < len(p):
            self._open(snapped[done])  # raises: the codebook is full
        return out

    def append(self, centroid_counts: np.ndarray) -> int:
        """Add a group with this centroid (snapped to the grid and Table 6) as the next ID; returns it.

        For building a codebook whose groups are known, or a new group the caller decided on;
        assigning a pose is :meth:`assign`. ``centroid_counts``: (6,) finite numbers within
        +-``MAX_ABS_COUNT`` (else ValueError).
        """
        return self._open(self.snap(_pose_array(centroid_counts, "Codebook.append", single=True, finite=True)))

    def _reserve(self, capacity: int) -> None:
        """Room for ``capacity`` groups in the centroid array and the grid (grown by doubling)."""
        if capacity > len(self._c):
            grown = np.zeros((max(16, capacity, 2 * len(self._c)), N_JOINTS), dtype=np.int64)
            grown[: self._n] = self._c[: self._n]
            self._c = grown
        self._grid.reserve(len(self._c))

    def _open(self, pose: np.ndarray) -> int:
        if self._n >= MAX_GROUPS:
            raise InputError("codebook is full (65,535 groups); raise the tolerance or start a new library")
        self._reserve(self._n + 1)
        self._c[self._n] = pose
        self._grid.insert(self._c, self._n, self._n + 1)
        self._n += 1
        self.version += 1
        self.opened.append(self._n - 1)
        return self._n - 1

    def truncate(self, n_groups: int) -> None:
        """Forget groups >= n_groups (used to roll back a failed transaction only)."""
        if not 0 <= n_groups <= self._n:
            raise ValueError(f"cannot truncate {self._n} groups to {n_groups}")
        self._grid.forget(self._n, n_groups)
        self._n = n_groups
        self.version += 1
        self.opened = [g for g in self.opened if g < n_groups]

    def copy(self) -> Codebook:
        return Codebook(self.centroids.copy(), self.tolerance_deg, self.centroid_step)

    # -- similarity table --------------------------------------------------------------
    def match_relation(self, tolerance_deg: float | None) -> CentroidMatch | None:
        """The similarity table as a lazy relation (rows computed on demand); None = equal IDs."""
        if not tolerance_deg:
            return None
        key = (self.version, self._n, float(tolerance_deg))
        if self._relation_key != key:  # groups opened or dropped: a new relation
            self._relation_key, self._relation = key, CentroidMatch(self._c[: self._n].copy(), tolerance_deg)
        return self._relation

    def match_matrix(self, tolerance_deg: float | None) -> np.ndarray | None:
        """Boolean (groups, groups) similarity table: centroids within ``tolerance_deg``.

        ``None`` (or 0) means the empty table: only equal IDs match (plain LCS).
        """
        if not tolerance_deg:
            return None
        c = self._c[: self._n]
        return (np.abs(c[:, None, :] - c[None, :, :]).max(axis=2) * DEG_PER_COUNT) <= tolerance_deg + 1e-9


@njit(cache=True)
def _within(c, xs, tol, ptr, out, fill):
    k = 0
    for a in range(xs.shape[0]):
        for g in range(c.shape[0]):
            j = 0
            while j < c.shape[1] and abs(c[g, j] - c[xs[a], j]) <= tol:
                j += 1
            if j == c.shape[1]:
                if fill:
                    out[k] = g
                k += 1
        ptr[a + 1] = k


class CentroidMatch:
    """Similarity table of a codebook: ``rel[x, y]`` True when centroids x and y are within tolerance.

    ``row(x)`` computes one row when it is asked for (never the groups x groups table); ``neighbours`` keeps
    each group's list of neighbours once computed (the centroids are fixed: memory is the matching pairs).
    """

    def __init__(self, centroids: np.ndarray, tolerance_deg: float):
        self.c = np.asarray(centroids, dtype=np.int64)
        self.tol_counts = tolerance_deg / DEG_PER_COUNT + 1e-9
        self.shape = (len(self.c), len(self.c))
        self._neighbours: dict[int, np.ndarray] = {}

    def row(self, x: int) -> np.ndarray:
        return np.abs(self.c - self.c[x]).max(axis=1) <= self.tol_counts

    def neighbours(self, xs) -> list[np.ndarray]:
        """For each group x of ``xs`` the groups within tolerance of it, in ID order (compiled, two passes)."""
        xs = np.asarray(xs, dtype=np.int64)
        new = np.array(sorted({int(x) for x in xs} - self._neighbours.keys()), dtype=np.int64)
        if len(new):
            ptr = np.zeros(len(new) + 1, dtype=np.int64)
            _within(self.c, new, self.tol_counts, ptr, ptr, False)
            out = np.empty(int(ptr[-1]), dtype=np.int64)
            _within(self.c, new, self.tol_counts, ptr, out, True)
            self._neighbours.update(zip(new.tolist(), np.split(out, ptr[1:-1])))
        return [self._neighbours[int(x)] for x in xs]

    def __getitem__(self, key):
        x, y = key
        if isinstance(y, slice):
            return self.row(int(x))[y]
        return bool(np.abs(self.c[int(x)] - self.c[int(y)]).max() <= self.tol_counts)


def build_codebook(poses_counts: np.ndarray, config: CodebookConfig = CodebookConfig()) -> Codebook:
    """Agglomerative hierarchical clustering of poses (k, 6) cut at ``config.tolerance_deg``.

    Complete linkage with the Chebyshev metric guarantees every pair inside a group is
    within the tolerance. Centroids are the rounded means; groups are numbered by first
    appearance of a member in the input, so the result does not depend on scipy's labels.
    """
    from scipy.cluster.hierarchy import fcluster, linkage

    p = _pose_array(poses_counts, "build_codebook", single=False, finite=False).astype(np.float64)
    if len(p) == 0:
        return Codebook(None, config.tolerance_deg, config.centroid_step)
    if not np.all(np.isfinite(p)):
        raise InputError("poses for the codebook contain NaN or inf")
    if np.abs(p).max() > MAX_ABS_COUNT:
        raise InputError(f"poses for the codebook contain a value beyond +-{MAX_ABS_COUNT:.0e}: not motor counts")
    if len(p) == 1:
        return Codebook(p, config.tolerance_deg, config.centroid_step)
    deg = p * DEG_PER_COUNT
    z = linkage(deg, "complete", metric="chebyshev")
    labels = fcluster(z, t=config.tolerance_deg, criterion="distance")
    _, first = np.unique(labels, return_index=True)
    order = labels[np.sort(first)]
    cents = np.stack([p[labels == lab].mean(axis=0) for lab in order])
    return Codebook(cents, config.tolerance_deg, config.centroid_step)
