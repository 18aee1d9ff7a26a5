"""Similarity of two actions: LCS over group-ID series (Algorithm 2, equation 3).

Two group IDs match when the similarity table says so (their centroids are within a
tolerance); an empty table (``match=None``) means plain LCS on equal IDs.

- :class:`SearchIndex`: bit-parallel LCS (Allison-Dix / Hyyro: one machine word holds
  64 cells of a DP row, ``V' = (V + (V & M[b])) | (V & ~M[b])``) with a match mask per
  symbol, so any match relation works, compiled with numba and run over every
  stored action at once after length and match-count pruning; :meth:`SearchIndex.candidates`
  returns every action reaching the threshold, best first (the two-stage decision's
  prefilter). tests/ and ``keyclone bench library`` hold it to the plain dynamic
  programme (the standard recurrence: Algorithm 2 as printed overwrites len(i,j) after
  a match);
- :func:`lcss`: LCSS of two pose series (joint tolerance and a relative-time band), the
  two-stage decision's verification on decoded motion.

This module never touches the database or the disk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

NORMALISERS = ("longer", "shorter", "new")


def normaliser_length(m: int, n: int, normaliser: str = "longer") -> int:
    """The ``n`` of equation 3 for a new action of length m against a stored one of length n."""
    if normaliser == "longer":
        return max(m, n)
    if normaliser == "shorter":
        return min(m, n)
    if normaliser == "new":
        return m
    raise ValueError(f"normaliser must be one of {', '.join(NORMALISERS)}, got {normaliser!r}")


def required_lcs(nn: int, threshold: float) -> int:
    """Smallest LCS length L with L / nn >= threshold (exact; shared by both implementations)."""
    return max(0, math.ceil(threshold * nn - 1e-9))


def similarity_rate(lcs_len: int, m: int, n: int, normaliser: str = "longer") -> float:
    """Equation 3: N(LCS) / n; 0 when either action is empty."""
    nn = normaliser_length(m, n, normaliser)
    return lcs_len / nn if nn > 0 else 0.0


# --------------------------------------------------------------------------------------
# verification on the motion itself: LCSS with a pose tolerance and a time band
# --------------------------------------------------------------------------------------
def joint_tolerances(tolerance_counts, n_joints: int) -> np.ndarray:
    """A tolerance per joint (counts, float64) from one number or one per joint."""
    tol = np.asarray(tolerance_counts, dtype=np.float64)
    if tol.ndim == 0:
        return np.full(n_joints, float(tol))
    if tol.shape != (n_joints,):
        raise ValueError(f"need one tolerance or {n_joints}, got shape {tol.shape}")
    return tol.copy()


_LCSS_DP = None


def lcss_of_hits(hits: np.ndarray, window: float) -> int:
    """LCSS length from a bool match matrix: sample i of ``a`` matches sample j of ``b`` where ``hits[i, j]``
    and the two lie at about the same relative time (|t_i/T - t_j/T'| <= window). The numba DP both LCSS of keyclone share (this module's on joint counts,
    ``arm_positions``' on arm points); each builds its own ``hits``."""
    global _LCSS_DP
    if _LCSS_DP is None:
        import numba

        @numba.njit(cache=True)
        def _kernel(hits, window):
            n, m = hits.shape
            prev = np.zeros(m + 1, dtype=np.int64)
            cur = np.zeros(m + 1, dtype=np.int64)
            lim = 2 * window * n * m + 1e-9
            for i in range(n):
                cur[0] = 0
                for j in range(m):
                    if hits[i, j] and abs((2 * i + 1) * m - (2 * j + 1) * n) <= lim:
                        cur[j + 1] = prev[j] + 1
                    else:
                        cur[j + 1] = prev[j + 1] if prev[j + 1] > cur[j] else cur[j]
                for j in range(m + 1):
                    prev[j] = cur[j]
            return prev[m]

        _LCSS_DP = _kernel
    h = np.ascontiguousarray(hits, dtype=np.bool_)
    if h.ndim != 2:
        raise ValueError(f"hits must be a 2-D match matrix, got shape {h.shape}")
    if h.shape[0] == 0 or h.shape[1] == 0:
        return 0
    return int(_LCSS_DP(h, float(window)))


_POSE_LCSS = None


def lcss(a: np.ndarray, b: np.ndarray, tolerance_counts, window: float) -> int:
    """Longest common subsequence of two pose series (rows of joint counts): sample i of ``a`` matches sample j
    of ``b`` when every joint is within ``tolerance_counts`` (one number, or one per joint) and both lie at about
    the same relative time -- a repetition is the same poses in the same order at about the same phase. The DP
    of :func:`lcss_of_hits` with each match decided as it is needed (numba; memory linear in the samples)."""
    global _POSE_LCSS
    if _POSE_LCSS is None:
        import numba

        @numba.njit(cache=True)
        def _kernel(a, b, tol, window):
            n, m = a.shape[0], b.shape[0]
            prev = np.zeros(m + 1, dtype=np.int64)
            cur = np.zeros(m + 1, dtype=np.int64)
            lim = 2 * window * n * m + 1e-9
            for i in range(n):
                for j in range(m):
                    hit = abs((2 * i + 1) * m - (2 * j + 1) * n) <= lim
                    for k in range(a.shape[1] if hit else 0):
                        if abs(a[i, k] - b[j, k]) > tol[k]:
                            hit = False
                            break
                    cur[j + 1] = prev[j] + 1 if hit else max(prev[j + 1], cur[j])
                prev[:] = cur
            return prev[m]

        _POSE_LCSS = _kernel
    a = np.ascontiguousarray(a, dtype=np.int64)
    b = np.ascontiguousarray(b, dtype=np.int64)
    if len(a) == 0 or len(b) == 0:
        return 0
    return int(_POSE_LCSS(a, b, joint_tolerances(tolerance_counts, a.shape[1]), float(window)))


# --------------------------------------------------------------------------------------
# bit-parallel kernels (numba)
# --------------------------------------------------------------------------------------
_KERNELS = None


def _kernels():
    global _KERNELS
    if _KERNELS is not None:
        return _KERNELS
    import numba

    @numba.njit(cache=True, inline="always")
    def _popcount(x):
        x = x - ((x >> np.uint64(1)) & np.uint64(0x5555555555555555))
        x = (x & np.uint64(0x3333333333333333)) + ((x >> np.uint64(2)) & np.uint64(0x3333333333333333))
        x = (x + (x >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
        return int((x * np.uint64(0x0101010101010101)) >> np.uint64(56))

    @numba.njit(cache=True)
    def _lcs_one(pm, row, nwords, m, seq, start, stop, v):
        ones = np.uint64(0xFFFFFFFFFFFFFFFF)
        for w in range(nwords):
            v[w] = ones
        for j in range(start, stop):
            s = row[seq[j]]
            carry = np.uint64(0)
            for w in range(nwords):
                mk = pm[s, w]
                vw = v[w]
                u = vw & mk
                t = vw + u
                c1 = np.uint64(1) if t < vw else np.uint64(0)
                t2 = t + carry
                c2 = np.uint64(1) if t2 < t else np.uint64(0)
                v[w] = t2 | (vw & ~mk)
                carry = c1 | c2
        zeros = 0
        full = m // 64
        for w in range(full):
            zeros += 64 - _popcount(v[w])
        rem = m - full * 64
        if rem:
            lowmask = (np.uint64(1) << np.uint64(rem)) - np.uint64(1)
            zeros += rem - _popcount(v[full] & lowmask)
        return zeros

    @numba.njit(cache=True)
    def _count_postings(syms, ptr, prow, hits):
        for g in syms:
            for p in range(ptr[g], ptr[g + 1]):
                hits[prow[p]] += 1

    @numba.njit(cache=True)
    def _count_direct(row, seq, offsets, lengths, r0, r1, hits):
        for r in range(r0, r1):
            h = 0
            for j in range(offsets[r], offsets[r] + lengths[r]):
                h += row[seq[j]] != 0
            hits[r] = h

    @numba.njit(cache=True)
    def _select(hits, lengths, m, mode, threshold, out):
        # rows whose match-count bound min(hits, m) can reach the threshold, in row order
        k = 0
        for r in range(hits.shape[0]):
            n = lengths[r]
            if mode == 0:
                nn = max(m, n)
            elif mode == 1:
                nn = min(m, n)
            else:
                nn = m
            if nn == 0:
                continue
            need = int(np.ceil(threshold * nn - 1e-9))
            ub = hits[r] if hits[r] < m else m
            if ub >= need and ub > 0:
                out[k] = r
                k += 1
        return k

    @numba.njit(cache=True, parallel=True)
    def _lcs_many(pm, row, nwords, m, seq, offsets, lengths, rows, out):
        for k in numba.prange(rows.shape[0]):
            v = np.empty(nwords, dtype=np.uint64)
            r = rows[k]
            out[k] = _lcs_one(pm, row, nwords, m, seq, offsets[r], offsets[r] + lengths[r], v)

    @numba.njit(cache=True)
    def _lcs_many_serial(pm, row, nwords, m, seq, offsets, lengths, rows, out):
        v = np.empty(nwords, dtype=np.uint64)
        for k in range(rows.shape[0]):
            r = rows[k]
            out[k] = _lcs_one(pm, row, nwords, m, seq, offsets[r], offsets[r] + lengths[r], v)

    @numba.njit(cache=True)
    def _build_csr(seq, offsets, lengths, nsym, ptr, prow):
        # counting sort of (symbol, row) pairs: rows come out in increasing order per symbol
        for r in range(lengths.shape[0]):
            for j in range(offsets[r], offsets[r] + lengths[r]):
                ptr[seq[j] + 1] += 1
        for g in range(nsym):
            ptr[g + 1] += ptr[g]
        fill = ptr[:-1].copy()
        for r in range(lengths.shape[0]):
            for j in range(offsets[r], offsets[r] + lengths[r]):
                g = seq[j]
                prow[fill[g]] = r
                fill[g] += 1

    _KERNELS = (_lcs_one, _count_postings, _count_direct, _select, _lcs_many, _lcs_many_serial, _build_csr)
    return _KERNELS


def match_masks(query: np.ndarray, n_symbols: int, match) -> tuple[np.ndarray, np.ndarray]:
    """``(pm, row)``: bit i of ``pm[row[s]]`` (uint64 words) set when query[i] matches symbol s; row 0 is all zero
    (symbols nothing matches). Memory: matched symbols x words. ``match``: None (equal IDs), a boolean matrix,
    or an object whose ``neighbours(xs)`` lists the symbols each of xs matches (``CentroidMatch``)."""
    q = np.asarray(query, dtype=np.int64)
    nwords = max(1, (len(q) + 63) // 64)
    order = np.argsort(q, kind="stable")
    syms, starts = np.unique(q[order], return_index=True)
    groups = [(x, pos) for x, pos in zip(syms, np.split(order, starts[1:])) if 0 <= x < n_symbols]
    if match is None:
        hits = [np.array([x]) for x, _ in groups]
    elif hasattr(match, "neighbours"):
        hits = [h[h < n_symbols] for h in match.neighbours([x for x, _ in groups])]
    else:
        hits = [np.flatnonzero(np.asarray(match)[x][:n_symbols]) for x, _ in groups]
    used = np.unique(np.concatenate(hits)) if hits else np.zeros(0, dtype=np.int64)
    row = np.zeros(max(n_symbols, 1), dtype=np.int64)
    row[used] = np.arange(1, len(used) + 1)
    pm = np.zeros((len(used) + 1, nwords), dtype=np.uint64)
    for (_, pos), h in zip(groups, hits):
        own = np.zeros(nwords, dtype=np.uint64)
        np.bitwise_or.at(own, pos // 64, np.uint64(1) << (pos % 64).astype(np.uint64))
        pm[row[h]] |= own
    return pm, row


def lcs_bitparallel(a, b, match: np.ndarray | None = None, n_symbols: int | None = None) -> int:
    """One pair through the bit-parallel kernel (for tests and small jobs)."""
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    if len(a) == 0 or len(b) == 0:
        return 0
    if n_symbols is None:
        n_symbols = int(max(a.max(), b.max())) + 1 if match is None else match.shape[0]
    pm, row = match_masks(a, n_symbols, match)
    v = np.empty(pm.shape[1], dtype=np.uint64)
    return int(_kernels()[0](pm, row, pm.shape[1], len(a), b.astype(np.int32), 0, len(b), v))


@dataclass
class SearchResult:
    action_id: int | None  # best stored action with similarity >= threshold (ties: lowest id)
    similarity: float  # its equation-3 similarity, 0.0 when none
    lcs: int  # its LCS length
    candidates: int  # actions left after length pruning
    computed: int  # actions whose LCS was computed (after the match-count bound)


class SearchIndex:
    """All stored match series packed in one flat int32 array, searched at once.

    Rows are kept in increasing action-id order so ties resolve to the lowest id and the
    length band of the "longer" normaliser is found per length bucket.
    """

    def __init__(self):
        self._seq = np.zeros(0, dtype=np.int32)
        self._off = np.zeros(0, dtype=np.int64)
        self._len = np.zeros(0, dtype=np.int64)
        self._ids = np.zeros(0, dtype=np.int64)
        self._pending: list[tuple[int, np.ndarray]] = []
        self._csr_rows = 0
        self._ptr = np.zeros(1, dtype=np.int64)
        self._prow = np.zeros(0, dtype=np.int32)

    @classmethod
    def from_packed(cls, ids: np.ndarray, lengths: np.ndarray, flat: np.ndarray) -> SearchIndex:
        idx = cls()
        order = np.argsort(ids, kind="stable")
        ids = np.asarray(ids, dtype=np.int64)
        lengths = np.asarray(lengths, dtype=np.int64)
        offs = np.zeros(len(ids), dtype=np.int64)
        if len(ids):
            offs[1:] = np.cumsum(lengths)[:-1]
        if not np.all(order == np.arange(len(ids))):
            ids, lengths, offs = ids[order], lengths[order], offs[order]
        idx._seq = np.ascontiguousarray(flat, dtype=np.int32)
        idx._off, idx._len, idx._ids = offs, lengths, ids
        idx._csr_rows = 0
        return idx

    def __len__(self) -> int:
        self._flush()
        return len(self._ids)

    def add(self, action_id: int, series: np.ndarray) -> None:
        self._pending.append((int(action_id), np.asarray(series, dtype=np.int32)))

    def _flush(self) -> None:
        if not self._pending:
            return
        new_ids = np.array([p[0] for p in self._pending], dtype=np.int64)
        new_len = np.array([len(p[1]) for p in self._pending], dtype=np.int64)
        new_off = len(self._seq) + np.concatenate([[0], np.cumsum(new_len)[:-1]]).astype(np.int64)
        self._seq = np.concatenate([self._seq] + [p[1] for p in self._pending])
        self._ids = np.concatenate([self._ids, new_ids])
        self._len = np.concatenate([self._len, new_len])
        self._off = np.concatenate([self._off, new_off])
        if len(self._ids) > 1 and np.any(np.diff(self._ids) <= 0):
            o = np.argsort(self._ids, kind="stable")
            self._ids, self._len, self._off = self._ids[o], self._len[o], self._off[o]
            self._csr_rows = 0  # row numbers changed: rebuild the inverted index
        self._pending = []

    def series(self, action_id: int) -> np.ndarray:
        self._flush()
        r = int(np.searchsorted(self._ids, action_id))
        if r >= len(self._ids) or self._ids[r] != action_id:
            raise KeyError(action_id)
        return self._seq[self._off[r] : self._off[r] + self._len[r]]

    def items(self):
        self._flush()
        for r in range(len(self._ids)):
            yield int(self._ids[r]), self._seq[self._off[r] : self._off[r] + self._len[r]]

    def prepare(self) -> None:
        """Build what the search needs now rather than at the first query."""
        self._flush()
        self._ensure_postings()

    def _ensure_postings(self) -> None:
        """Inverted index (CSR: symbol -> rows holding it, once per occurrence) over the first rows.

        Rows added later are counted directly until they are a quarter of the indexed ones.
        """
        r = len(self._ids)
        tail = r - self._csr_rows
        if self._csr_rows and tail <= max(20_000, self._csr_rows // 4):
            return
        total = int(self._len.sum()) if r else 0
        nsym = int(self._seq.max()) + 1 if total else 1
        self._ptr = np.zeros(nsym + 1, dtype=np.int64)
        self._prow = np.empty(total, dtype=np.int32)
        _kernels()[6](self._seq, self._off, self._len, nsym, self._ptr, self._prow)
        self._csr_rows = r

    def _scan_rows(self, query, match, n_symbols, threshold, normaliser):
        """(ids, lcs, nn, computed) of every row reaching the threshold, in id order."""
        self._flush()
        q = np.asarray(query, dtype=np.int64)
        m = len(q)
        if normaliser not in NORMALISERS:
            raise ValueError(f"normaliser must be one of {', '.join(NORMALISERS)}, got {normaliser!r}")
        mode = NORMALISERS.index(normaliser)
        empty = (np.zeros(0, np.int64),) * 3
        if m == 0 or len(self._ids) == 0:
            return (*empty, 0)
        if n_symbols is None:
            n_symbols = match.shape[0] if match is not None else int(max(q.max(), self._seq.max(initial=0))) + 1
        self._ensure_postings()
        _, count_postings, count_direct, select, lcs_par, lcs_serial, _ = _kernels()
        pm, row = match_masks(q, max(n_symbols, len(self._ptr) - 1, int(self._seq.max(initial=0)) + 1), match)
        nw = pm.shape[1]
        syms = np.flatnonzero(row[: len(self._ptr) - 1]).astype(np.int64)
        r = len(self._ids)
        hits = np.zeros(r, dtype=np.int64)
        count_postings(syms, self._ptr, self._prow, hits)
        if self._csr_rows < r:
            count_direct(row, self._seq, self._off, self._len, self._csr_rows, r, hits)
        rows = np.empty(r, dtype=np.int64)
        k = select(hits, self._len, m, mode, float(threshold), rows)
        rows = rows[:k]
        if k == 0:
            return (*empty, 0)
        out = np.empty(k, dtype=np.int64)
        # threads only pay off on many rows (and stall on a busy 2-core machine otherwise)
        (lcs_par if k >= 20_000 else lcs_serial)(pm, row, nw, m, self._seq, self._off, self._len, rows, out)
        n_ok = self._len[rows]
        nn = {0: np.maximum(m, n_ok), 1: np.minimum(m, n_ok), 2: np.full_like(n_ok, m)}[mode]
        need = np.maximum(0, np.ceil(threshold * nn - 1e-9)).astype(np.int64)
        good = out >= need
        return self._ids[rows[good]], out[good], nn[good], k

    def candidates(
        self,
        query,
        *,
        match=None,
        n_symbols: int | None = None,
        threshold: float = 0.8,
        normaliser: str = "longer",
        limit: int | None = None,
    ) -> list[tuple[int, float]]:
        """Every action with similarity >= threshold as (id, similarity), best first, ties by id.

        Exactly what the plain programme gives (tests/similarity_reference.py) (the first one is :meth:`search`'s
        answer); ``limit`` keeps the first ``limit`` of them.
        """
        ids, lcs, nn, _ = self._scan_rows(query, match, n_symbols, threshold, normaliser)
        if len(ids) == 0:
            return []
        # by lcs/nn descending, then id ascending: the quotient of two small ints is correctly
        # rounded, so equal fractions give equal floats and different ones different floats
        ratio = lcs / nn
        order = np.lexsort((ids, -ratio))
        if limit is not None:
            order = order[:limit]
        return [(int(ids[i]), float(ratio[i])) for i in order]

    def search(
        self, query, *, match=None, n_symbols: int | None = None, threshold: float = 0.8, normaliser: str = "longer"
    ) -> SearchResult:
        """The best action reaching the threshold over every row (ties to the lowest id), exactly."""
        ids, l_g, nn_g, k = self._scan_rows(query, match, n_symbols, threshold, normaliser)
        if len(ids) == 0:
            return SearchResult(None, 0.0, 0, k, k)
        b = int(np.argmax(l_g / nn_g))
        cand = np.nonzero(l_g * nn_g[b] == l_g[b] * nn_g)[0]  # exact ties; rows are in id order
        j = int(cand[0])
        return SearchResult(int(ids[j]), float(l_g[j] / nn_g[j]), int(l_g[j]), k, k)
