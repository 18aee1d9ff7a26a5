"""keyclone's own streaming key-pose detector: ``sum |error| + lam * (key poses)`` minimised online, frame i
decided when frame i + D arrives, segments at most W frames (docs/keypose.md). Pure."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..kinematics.joints import DEG_PER_COUNT
from .optimal import segment_cost_nb
from .types import check_frame


@dataclass(frozen=True)
class LookaheadConfig:
    threshold: float = 35.0  # lam in degrees of summed |error| (joints x frames) a key pose must save
    delay_frames: int = 3  # D: frame i is decided when frame i + D arrives (>= 1)
    max_segment_frames: int = 48  # W: longest gap between key poses, in frames (> delay_frames)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.threshold) and self.threshold >= 0):
            raise ValueError(f"threshold must be a finite number >= 0, got {self.threshold}")
        if self.delay_frames < 1:
            raise ValueError(f"delay_frames must be >= 1, got {self.delay_frames}")
        if self.max_segment_frames <= self.delay_frames:
            raise ValueError(
                f"max_segment_frames ({self.max_segment_frames}) must exceed delay_frames ({self.delay_frames})"
            )

    @property
    def lam_counts(self) -> float:
        return float(self.threshold) / DEG_PER_COUNT


@njit(cache=True)
def _relax_nb(c, t, F, B, alive, last, q, lam, W):
    best = np.inf
    arg = -1
    lo = max(last, q - W)
    for a in range(lo, q):
        if not alive[a] or F[a] == np.inf:
            continue
        v = F[a] + segment_cost_nb(c, t, a, q) + lam
        if v < best:
            best = v
            arg = a
    F[q] = best
    B[q] = arg


@njit(cache=True)
def _step_nb(c, t, F, B, alive, keep, st, b, lam, D, W, out):
    """Process frame b (0-based, already stored in c, t). st = [last]. Returns #new keys in out."""
    n_out = 0
    if b == 0:
        F[0] = 0.0
        B[0] = -1
        alive[0] = True
        keep[0] = True
        st[0] = 0
        out[0] = 0
        return 1
    last = st[0]
    alive[b] = True
    _relax_nb(c, t, F, B, alive, last, b, lam, W)
    f = b - D  # the frame finalised now
    if f <= last:
        return 0
    n_out = _trace_nb(B, b, last, f, out)
    if n_out == 0 and b - last >= W:
        out[0] = f  # forced: the segment may not grow longer
        n_out = 1
    if n_out > 0:
        for i in range(n_out):
            keep[out[i]] = True
        new_last = out[n_out - 1]
        for a in range(last + 1, f + 1):
            if not keep[a]:
                alive[a] = False
        st[0] = new_last
        for q in range(f + 1, b + 1):
            _relax_nb(c, t, F, B, alive, new_last, q, lam, W)
    else:
        alive[f] = False
        # F of frames after f may have used f as predecessor: recompute them
        for q in range(f + 1, b + 1):
            if B[q] >= f:  # its predecessor is f or a frame whose F may change
                _relax_nb(c, t, F, B, alive, last, q, lam, W)
    return n_out


@njit(cache=True)
def _trace_nb(B, b, last, f, out):
    """The key poses <= f of the best path ending at b, back to ``last``, in increasing order in out."""
    n = 0
    p = b
    while p != last and p != -1:
        if p <= f:
            out[n] = p
            n += 1
        p = B[p]
    out[:n] = out[:n][::-1].copy()
    return n


@njit(cache=True)
def _finish_nb(F, B, keep, st, n, out):
    """End of the action: the last frame is a key pose; commit the best path to it."""
    n_out = _trace_nb(B, n - 1, st[0], n - 1, out)
    for i in range(n_out):
        keep[out[i]] = True
    if n_out > 0:
        st[0] = out[n_out - 1]
    return n_out


@njit(cache=True)
def _run_nb(c, t, lam, D, W):
    n = c.shape[0]
    F = np.full(n, np.inf)
    B = np.full(n, -1, dtype=np.int64)
    alive = np.zeros(n, dtype=np.bool_)
    keep = np.zeros(n, dtype=np.bool_)
    st = np.zeros(1, dtype=np.int64)
    out = np.zeros(n + 1, dtype=np.int64)
    for b in range(n):
        _step_nb(c, t, F, B, alive, keep, st, b, lam, D, W, out)
    _finish_nb(F, B, keep, st, n, out)
    return np.nonzero(keep)[0].astype(np.int64)


def lookahead_indices(counts: np.ndarray, times_s: np.ndarray, cfg: LookaheadConfig = LookaheadConfig()) -> np.ndarray:
    """Offline run of the streaming decisions over a whole action (same answer as streaming)."""
    c = np.ascontiguousarray(counts, dtype=np.float64)
    t = np.ascontiguousarray(times_s, dtype=np.float64)
    return _run_nb(c, t, cfg.lam_counts, cfg.delay_frames, cfg.max_segment_frames)


class LookaheadStream:
    """Streaming form (``StreamingDetector``): decides frame i when frame i + D arrives."""

    def __init__(self, cfg: LookaheadConfig = LookaheadConfig(), n_joints: int = 6, capacity: int = 256):
        self.cfg, self.delay_frames, self._lam, self._m = cfg, cfg.delay_frames, cfg.lam_counts, n_joints
        self._alloc(max(capacity, 8))
        self._n, self._st, self._done, self._last_t = 0, np.zeros(1, dtype=np.int64), False, 0.0

    def _alloc(self, cap: int) -> None:
        n = getattr(self, "_n", 0)
        new = [np.zeros((cap, self._m)), np.zeros(cap), np.full(cap, np.inf), np.full(cap, -1, dtype=np.int64)]
        new += [np.zeros(cap, dtype=np.bool_), np.zeros(cap, dtype=np.bool_)]
        for a, old in zip(new, getattr(self, "_arrays", ())):
            a[:n] = old[:n]
        self._arrays = new
        self._c, self._t, self._F, self._B, self._alive, self._keep = new
        self._out = np.zeros(cap + 1, dtype=np.int64)

    def push(self, counts: np.ndarray, t_s: float) -> list[int]:
        if self._done:
            raise RuntimeError("push() after finish(): start a new detector for a new action")
        b = self._n
        t = self._last_t = check_frame(counts, t_s, b, self._last_t, self._m)
        if b == self._c.shape[0]:
            self._alloc(2 * b)
        self._c[b] = counts
        self._t[b] = t
        self._n = b + 1
        cfg = self.cfg
        k = _step_nb(*self._arrays, self._st, b, self._lam, cfg.delay_frames, cfg.max_segment_frames, self._out)
        return self._out[:k].tolist()

    def finish(self) -> list[int]:
        if self._done or self._n == 0:
            self._done = True
            return []
        self._done = True
        k = _finish_nb(self._F, self._B, self._keep, self._st, self._n, self._out)
        return self._out[:k].tolist()
