"""Plain oracles the codebook's compiled searches are held to (test-only)."""

import numpy as np

from keyclone.codebook.index import CentroidGrid
from keyclone.kinematics.joints import N_JOINTS


def search_reference(c: np.ndarray, n: int, q: np.ndarray, grid: CentroidGrid) -> tuple[int, int]:
    """The grid search in plain Python: every listed group of every cell of q's tolerance box."""
    T = grid.tol_counts
    ranges = []
    for j in range(N_JOINTS):
        lo_c = max(0, (int(q[j]) - T - int(grid.lo[j])) // grid.width)
        hi_c = min(int(grid.ncell[j]) - 1, (int(q[j]) + T - int(grid.lo[j])) // grid.width)
        ranges.append(range(lo_c, hi_c + 1))
    cand = []
    for cell in np.ndindex(*[len(r) for r in ranges]):
        key = sum((ranges[j][cell[j]]) * int(grid.strides[j]) for j in range(N_JOINTS))
        g = int(grid.head[key])
        while g >= 0:
            assert g < n
            cand.append(g)
            g = int(grid.nxt[g])
    best = (T + 1, -1)
    for g in cand:
        m = int(np.abs(c[g] - q).max())
        if m <= T and (m, g) < best:
            best = (m, g)
    return best[1], best[0]


def assign_indexed_reference(
    c: np.ndarray, n: int, p: np.ndarray, snapped: np.ndarray, grid: CentroidGrid, max_groups: int
) -> tuple[np.ndarray, int, int]:
    """``index.assign_indexed`` in plain Python (same arguments, same results, same updates)."""
    out = np.full(len(p), -1, dtype=np.int64)
    for k in range(len(p)):
        g, _ = search_reference(c, n, np.asarray(p[k], dtype=np.int64), grid)
        if g < 0:
            if n >= max_groups:
                return out, n, k
            c[n] = snapped[k]
            key = grid.cell_key(c[n])
            grid.nxt[n] = grid.head[key]
            grid.head[key] = n
            grid.cell_of[n] = key
            g = n
            n += 1
        out[k] = g
    return out, n, len(p)
