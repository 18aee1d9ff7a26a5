"""Spatial index over the codebook's centroids: the groups within the assignment tolerance.

The assignment rule (:meth:`Codebook.assign`) only needs the nearest group *within* the
tolerance: if any group is within it, the nearest group overall is one of them; if none
is, a group is opened. So instead of scanning every group for every pose, a uniform grid
over the six joints lists the groups whose centroid lies in each cell, and a pose visits
only the cells its tolerance box ``[q - T, q + T]`` (``T`` whole counts, every joint)
touches: at most two a joint when the cells are at least ``2T + 1`` counts wide (1.5T + 1 by default: two or three a joint).

Exactness (what the tests hold the kernel to): among the groups within ``T`` of the pose
the search returns the least Chebyshev distance and, at equal distance, the lowest ID --
what a scan of all groups returns whenever its answer passes the tolerance test.
``T`` is the largest whole number of counts ``d`` with ``d * DEG_PER_COUNT <=
tolerance_deg + 1e-9`` in floating point, the very test the plain rule applies.

Each cell is a singly linked list, newest group first (``head[cell]``, ``nxt[group]``),
so opening a group and forgetting the newest groups (a rolled-back transaction) are O(1)
a group and never move an existing one.

:func:`assign_indexed` (numba) does the search and opens groups in one compiled loop (the
tests hold it to the same walk in plain Python). Never does I/O, never renumbers or moves a group, and never decides anything the
plain rule would decide differently.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..kinematics.joints import DEG_PER_COUNT, MAX_COUNTS, MIN_COUNTS, N_JOINTS

MAX_CELLS = 1 << 18  # cap on the grid's cells (two int32 a cell: 1 MB of heads at most)
CELL_FACTOR = 1.5  # cells are at least CELL_FACTOR * T + 1 counts wide (measured in docs/benchmarks/codebook.md)


def tolerance_counts(tolerance_deg: float) -> int:
    """Largest whole number of counts ``d`` with ``d * DEG_PER_COUNT <= tolerance_deg + 1e-9`` (floats, as the rule)."""
    lim = float(tolerance_deg) + 1e-9
    d = max(0, int(np.floor(lim / DEG_PER_COUNT)) + 2)
    while d > 0 and d * DEG_PER_COUNT > lim:
        d -= 1
    return d


def cell_width_counts(tol_counts: int, factor: float = CELL_FACTOR, max_cells: int = MAX_CELLS) -> int:
    """The grid's cell width: at least ``factor * T + 1`` counts, and wide enough for ``max_cells`` cells."""
    span = [int(x) for x in MAX_COUNTS - MIN_COUNTS]
    w = max(1, int(np.ceil(factor * tol_counts)) + 1)
    while math.prod(s // w + 1 for s in span) > max_cells:  # Python ints: 2,048^6 overflows int64
        w += max(1, w // 16)
    return w


class CentroidGrid:
    """Uniform grid over the six joints listing group IDs by cell (the arrays the kernels share).

    ``head[cell]``: newest group in the cell (-1: empty); ``nxt[g]``: the next older group of
    g's cell (-1: none); ``cell_of[g]``: g's cell. Rows past the codebook's groups are unused.
    """

    def __init__(self, tol_counts: int, capacity: int = 16, *, factor: float = CELL_FACTOR, max_cells: int = MAX_CELLS):
        if tol_counts < 0:
            raise ValueError(f"tolerance must be >= 0 counts, got {tol_counts}")
        self.tol_counts = int(tol_counts)  # T: a group is a candidate when every joint is within T counts
        self.width = cell_width_counts(self.tol_counts, factor, max_cells)  # counts a cell spans on every joint
        self.lo = MIN_COUNTS.astype(np.int64).copy()  # cell 0 starts at the Table 6 lower limit
        self.ncell = ((MAX_COUNTS - MIN_COUNTS) // self.width + 1).astype(np.int64)
        self.strides = np.ones(N_JOINTS, dtype=np.int64)
        for j in range(N_JOINTS - 2, -1, -1):
            self.strides[j] = self.strides[j + 1] * self.ncell[j + 1]
        self.head = np.full(int(np.prod(self.ncell)), -1, dtype=np.int32)
        self.nxt = np.full(capacity, -1, dtype=np.int32)
        self.cell_of = np.zeros(capacity, dtype=np.int64)

    @property
    def n_cells(self) -> int:
        return len(self.head)

    def reserve(self, capacity: int) -> None:
        """Make room for group IDs below ``capacity``."""
        if capacity > len(self.nxt):
            new = max(capacity, 2 * len(self.nxt))
            nxt = np.full(new, -1, dtype=np.int32)
            nxt[: len(self.nxt)] = self.nxt
            cell = np.zeros(new, dtype=np.int64)
            cell[: len(self.cell_of)] = self.cell_of
            self.nxt, self.cell_of = nxt, cell

    def insert(self, centroids: np.ndarray, g0: int, g1: int) -> None:
        """List groups ``g0 <= g < g1`` (rows of ``centroids``), in ascending ID order."""
        if g1 > g0:
            self.reserve(g1)
            _insert_range(
                np.ascontiguousarray(centroids, dtype=np.int64),
                g0,
                g1,
                self.head,
                self.nxt,
                self.cell_of,
                self.lo,
                self.width,
                self.ncell,
                self.strides,
            )

    def forget(self, n_from: int, n_to: int) -> None:
        """Unlist groups ``n_to <= g < n_from`` (the newest ones, as :meth:`Codebook.truncate`)."""
        for g in range(n_from - 1, n_to - 1, -1):  # newest first: each is its cell's head
            cell = self.cell_of[g]
            assert self.head[cell] == g
            self.head[cell] = self.nxt[g]
            self.nxt[g] = -1

    def cell_key(self, x: np.ndarray) -> int:
        """The cell of a pose (counts; outside Table 6 goes to the edge cell)."""
        i = np.clip((np.asarray(x, dtype=np.int64) - self.lo) // self.width, 0, self.ncell - 1)
        return int((i * self.strides).sum())


# -- compiled kernels ------------------------------------------------------------------
@njit(cache=True)
def _cell_key(x, lo, w, ncell, strides):
    key = 0
    for j in range(x.shape[0]):
        i = (x[j] - lo[j]) // w
        if i < 0:
            i = 0
        elif i >= ncell[j]:
            i = ncell[j] - 1
        key += i * strides[j]
    return key


@njit(cache=True)
def _insert_range(c, g0, g1, head, nxt, cell_of, lo, w, ncell, strides):
    for g in range(g0, g1):
        key = _cell_key(c[g], lo, w, ncell, strides)
        nxt[g] = head[key]
        head[key] = g
        cell_of[g] = key


@njit(cache=True)
def _search(c, q, T, head, nxt, lo, w, ncell, strides, a, b, idx):
    """(ID, distance) of the nearest group within T of q (lowest ID on ties); (-1, T + 1) when none.

    ``a``, ``b``, ``idx``: scratch arrays of N_JOINTS int64 (the box of cells and an odometer).
    """
    nj = q.shape[0]
    key = 0
    for j in range(nj):
        lo_c = (q[j] - T - lo[j]) // w
        hi_c = (q[j] + T - lo[j]) // w
        if lo_c < 0:
            lo_c = 0
        if hi_c >= ncell[j]:
            hi_c = ncell[j] - 1
        if lo_c > hi_c:  # the pose is outside the grid by more than T: nothing is within T
            return -1, T + 1
        a[j] = lo_c
        b[j] = hi_c
        idx[j] = lo_c
        key += lo_c * strides[j]
    best = T + 1
    bi = -1
    while True:
        g = head[key]
        while g >= 0:
            m = 0
            for j in range(nj):
                x = abs(c[g, j] - q[j])
                if x > m:
                    m = x
                    if m > best:  # cannot win (at equal distance a lower ID still can)
                        break
            if m < best or (m == best and g < bi):
                best = m
                bi = g
            if nxt[g] >= g:  # lists run newest first; anything else is a broken index (never loop on it)
                raise RuntimeError("codebook grid index is corrupt (a cell's list does not descend)")
            g = nxt[g]
        # next cell of the box (odometer, last joint fastest)
        j = nj - 1
        while j >= 0:
            if idx[j] < b[j]:
                idx[j] += 1
                key += strides[j]
                break
            key -= (idx[j] - a[j]) * strides[j]
            idx[j] = a[j]
            j -= 1
        if j < 0:
            return bi, best


@njit(cache=True)
def _assign_kernel(c, n, p, snapped, T, head, nxt, cell_of, lo, w, ncell, strides, max_groups):
    nj = p.shape[1]
    out = np.empty(p.shape[0], dtype=np.int64)
    a = np.empty(nj, dtype=np.int64)
    b = np.empty(nj, dtype=np.int64)
    idx = np.empty(nj, dtype=np.int64)
    for k in range(p.shape[0]):
        bi, _ = _search(c, p[k], T, head, nxt, lo, w, ncell, strides, a, b, idx)
        if bi >= 0:
            out[k] = bi
            continue
        if n >= max_groups:
            return out, n, k
        for j in range(nj):
            c[n, j] = snapped[k, j]
        _insert_range(c, n, n + 1, head, nxt, cell_of, lo, w, ncell, strides)  # list it: later poses see it
        out[k] = n
        n += 1
    return out, n, p.shape[0]


def assign_indexed(
    c: np.ndarray, n: int, p: np.ndarray, snapped: np.ndarray, grid: CentroidGrid, max_groups: int
) -> tuple[np.ndarray, int, int]:
    """Assign poses ``p`` (k, 6; clamped) in order, opening groups at ``snapped[k]``; compiled.

    ``c`` must have room for ``min(n + k, max_groups)`` rows and ``grid`` for as many IDs.
    Returns ``(ids, groups now, poses done)``; poses done < k when the next pose would open
    group ``max_groups`` (its ID and the later ones are then undefined).
    """
    out, n1, done = _assign_kernel(
        c,
        n,
        p,
        snapped,
        grid.tol_counts,
        grid.head,
        grid.nxt,
        grid.cell_of,
        grid.lo,
        grid.width,
        grid.ncell,
        grid.strides,
        max_groups,
    )
    return out, int(n1), int(done)
