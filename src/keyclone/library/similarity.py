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


_POSE_HITS = None


def lcss(a: np.ndarray, b: np.ndarray, tolerance_counts, window: float) -> int:
    """Longest common subsequence of two pose series (rows of joint counts): sample i of ``a`` matches sample j
    of ``b`` when every joint is within ``tolerance_counts`` (one number, or one per joint) and both lie at about
    the same relative time -- a repetition is the same poses in the same order at about the same phase (numba:
    which samples are within tolerance, then :func:`lcss_of_hits`);
    ``tolerance_counts`` one number or one per joint."""
    global _POSE_HITS
    if _POSE_HITS is None:
        import numba

        @numba.njit(cache=True)
        def _kernel(a, b, tol):
            hits = np.ones((a.shape[0], b.shape[0]), dtype=np.bool_)
            for i in range(a.shape[0]):
                for j in range(b.shape[0]):
                    for k in range(a.shape[1]):
                        if abs(a[i, k] - b[j, k]) > tol[k]:
                            hits[i, j] = False
                            break
            return hits

        _POSE_HITS = _kernel
    a = np.ascontiguousarray(a, dtype=np.int64)
    b = np.ascontiguousarray(b, dtype=np.int64)
    if len(a) == 0 or len(b) == 0:
        return 0
    return lcss_of_hits(_POSE_HITS(a, b, joint_tolerances(tolerance_counts, a.shape[1])), window)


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
    def _lcs_one(pm, nwords, m, seq, start, stop, v):
        ones = np.uint64(0xFFFFFFFFFFFFFFFF)
        for w in range(nwords):
            v[w] = ones
        for j in range(start, stop):
            s = seq[j]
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

    @numba.njit(cache=True, parallel=True)
    def _scan(pm, nwords, m, seq, offsets, lengths, cand, mode, threshold, out):
        # out[k] = LCS of candidate cand[k], or -1 when a bound proves it cannot reach threshold
        nc = cand.shape[0]
        for k in numba.prange(nc):
            v = np.empty(nwords, dtype=np.uint64)
            r = cand[k]
            n = lengths[r]
            if mode == 0:
                nn = max(m, n)
            elif mode == 1:
                nn = min(m, n)
            else:
                nn = m
            need = int(np.ceil(threshold * nn - 1e-9))
            if need < 0:
                need = 0
            start = offsets[r]
            hits = 0
            for j in range(start, start + n):
                s = seq[j]
                for w in range(nwords):
                    if pm[s, w] != 0:
                        hits += 1
                        break
            ub = hits if hits < m else m
            if ub < need or nn == 0:
                out[k] = -1
                continue
            out[k] = _lcs_one(pm, nwords, m, seq, start, start + n, v)

    @numba.njit(cache=True)
    def _count_postings(syms, ptr, prow, hits):
        for g in syms:
            for p in range(ptr[g], ptr[g + 1]):
                hits[prow[p]] += 1

    @numba.njit(cache=True)
    def _count_direct(pm, nwords, seq, offsets, lengths, r0, r1, hits):
        for r in range(r0, r1):
            h = 0
            for j in range(offsets[r], offsets[r] + lengths[r]):
                s = seq[j]
                for w in range(nwords):
                    if pm[s, w] != 0:
                        h += 1
                        break
            hits[r] = h

    @numba.njit(cache=True)
    def _select(hits, lengths, alive, m, mode, threshold, out):
        # rows whose match-count bound min(hits, m) can reach the threshold, in row order
        k = 0
        for r in range(hits.shape[0]):
            if not alive[r]:
                continue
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
    def _lcs_many(pm, nwords, m, seq, offsets, lengths, rows, out):
        for k in numba.prange(rows.shape[0]):
            v = np.empty(nwords, dtype=np.uint64)
            r = rows[k]
            out[k] = _lcs_one(pm, nwords, m, seq, offsets[r], offsets[r] + lengths[r], v)

    @numba.njit(cache=True)
    def _lcs_many_serial(pm, nwords, m, seq, offsets, lengths, rows, out):
        v = np.empty(nwords, dtype=np.uint64)
        for k in range(rows.shape[0]):
            r = rows[k]
            out[k] = _lcs_one(pm, nwords, m, seq, offsets[r], offsets[r] + lengths[r], v)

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

    _KERNELS = (_lcs_one, _scan, _count_postings, _count_direct, _select, _lcs_many, _lcs_many_serial, _build_csr)
    return _KERNELS


def match_masks(query: np.ndarray, n_symbols: int, match) -> np.ndarray:
    """Per-symbol match masks (n_symbols, words) uint64: bit i of M[s] set when query[i] matches s.

    ``match`` is None (equal IDs), a boolean matrix, or an object with ``rows(ids)``
    returning the (len(ids), n) boolean rows of the relation (``CentroidMatch``).
    """
    q = np.asarray(query, dtype=np.int64)
    m = len(q)
    nwords = max(1, (m + 63) // 64)
    pm = np.zeros((max(n_symbols, 1), nwords), dtype=np.uint64)
    if match is None:
        for i, x in enumerate(q):
            if 0 <= x < n_symbols:
                pm[x, i // 64] |= np.uint64(1) << np.uint64(i % 64)
        return pm
    rows = match.rows(q) if hasattr(match, "rows") else np.asarray(match)[q]
    rows = np.asarray(rows, dtype=bool)[:, :n_symbols]
    weights = np.uint64(1) << np.arange(64, dtype=np.uint64)
    for w in range(nwords):
        block = rows[64 * w : 64 * (w + 1)]  # (<=64, n)
        nz = np.nonzero(block.any(axis=0))[0]
        if len(nz):
            pm[nz, w] = (block[:, nz].astype(np.uint64) * weights[: len(block), None]).sum(axis=0, dtype=np.uint64)
    return pm


def lcs_bitparallel(a, b, match: np.ndarray | None = None, n_symbols: int | None = None) -> int:
    """One pair through the bit-parallel kernel (for tests and small jobs)."""
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    if len(a) == 0 or len(b) == 0:
        return 0
    if n_symbols is None:
        n_symbols = int(max(a.max(), b.max())) + 1 if match is None else match.shape[0]
    pm = match_masks(a, n_symbols, match)
    lcs_one = _kernels()[0]
    v = np.empty(pm.shape[1], dtype=np.uint64)
    return int(lcs_one(pm, pm.shape[1], len(a), b.astype(np.int32), 0, len(b), v))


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
        self._alive = np.zeros(0, dtype=bool)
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
        idx._alive = np.ones(len(ids), dtype=bool)
        idx._csr_rows = 0
        return idx

    def __len__(self) -> int:
        self._flush()
        return int(self._alive.sum())

    def add(self, action_id: int, series: np.ndarray) -> None:
        self._pending.append((int(action_id), np.asarray(series, dtype=np.int32)))

    def remove(self, action_id: int) -> None:
        self._flush()
        hit = np.nonzero(self._ids == action_id)[0]
        self._alive[hit] = False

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
        self._alive = np.concatenate([self._alive, np.ones(len(new_ids), dtype=bool)])
        if len(self._ids) > 1 and np.any(np.diff(self._ids) <= 0):
            o = np.argsort(self._ids, kind="stable")
            self._ids, self._len, self._off, self._alive = self._ids[o], self._len[o], self._off[o], self._alive[o]
            self._csr_rows = 0  # row numbers changed: rebuild the inverted index
        self._pending = []

    def series(self, action_id: int) -> np.ndarray:
        self._flush()
        r = int(np.searchsorted(self._ids, action_id))
        if r >= len(self._ids) or self._ids[r] != action_id or not self._alive[r]:
            raise KeyError(action_id)
        return self._seq[self._off[r] : self._off[r] + self._len[r]]

    def items(self):
        self._flush()
        for r in np.nonzero(self._alive)[0]:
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
        _kernels()[7](self._seq, self._off, self._len, nsym, self._ptr, self._prow)
        self._csr_rows = r

    def _scan_rows(self, query, match, n_symbols, threshold, normaliser):
        """(ids, lcs, nn, computed) of every live row reaching the threshold, in id order."""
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
        _, _, count_postings, count_direct, select, lcs_par, lcs_serial, _ = _kernels()
        pm = match_masks(q, max(n_symbols, len(self._ptr) - 1), match)
        nw = pm.shape[1]
        syms = np.nonzero(pm[: len(self._ptr) - 1].any(axis=1))[0].astype(np.int64)
        r = len(self._ids)
        hits = np.zeros(r, dtype=np.int64)
        count_postings(syms, self._ptr, self._prow, hits)
        if self._csr_rows < r:
            count_direct(pm, nw, self._seq, self._off, self._len, self._csr_rows, r, hits)
        rows = np.empty(r, dtype=np.int64)
        k = select(hits, self._len, self._alive, m, mode, float(threshold), rows)
        rows = rows[:k]
        if k == 0:
            return (*empty, 0)
        out = np.empty(k, dtype=np.int64)
        # threads only pay off on many rows (and stall on a busy 2-core machine otherwise)
        (lcs_par if k >= 20_000 else lcs_serial)(pm, nw, m, self._seq, self._off, self._len, rows, out)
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
        """Every live action with similarity >= threshold as (id, similarity), best first, ties by id.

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
        """The best action reaching the threshold over every live row (ties to the lowest id), exactly."""
        ids, l_g, nn_g, k = self._scan_rows(query, match, n_symbols, threshold, normaliser)
        if len(ids) == 0:
            return SearchResult(None, 0.0, 0, k, k)
        b = int(np.argmax(l_g / nn_g))
        cand = np.nonzero(l_g * nn_g[b] == l_g[b] * nn_g)[0]  # exact ties; rows are in id order
        j = int(cand[0])
        return SearchResult(int(ids[j]), float(l_g[j] / nn_g[j]), int(l_g[j]), k, k)
