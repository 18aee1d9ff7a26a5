"""Choosing what to store: per-joint piecewise-linear tracks under an error bound.

Two programmes (``TrackConfig.chooser``); both bound the mean equation-4 error of an
action by ``max_error_deg``, one multiplier shared by the six joints (equal marginal
cost, the Lagrangian optimum for the sum) and bisected per action.

``"rate"`` (an option): per joint, in the order the record codes them, breakpoints
minimising ``error + lam * bits``, ``bits`` being the static code length of the joint's
bins under the frozen priors of ``rate_kind`` (the hazard bins with the exact context of
the joints coded before it, the value steps, the signs; the state carries the previous
step's classes, so those contexts are exact too; only the coder's adaptation is left
out). Its grid is clamp-aware (each breakpoint's index is the one whose decoded, clamped
value is nearest; with ``rint`` a joint resting at its limit, as both shoulder pitches
do, sits up to half a grid step off on every frame) and the bound is checked on the
replay itself (union key poses, rounded and clamped), so it holds for what a robot is
commanded. A numba programme (``_rate_dp_nb``) and a plain one (``_rate_dp_ref``) give
the same breakpoints (tests compare them).

``"count"`` (the default, at 1.97 deg since the third session; 1.9 before): breakpoints
minimising ``sum of |track - original| + penalty * breakpoints``; values on a grid of
``quantum`` counts (``rint``), the costs computed with those quantised, clamped values.
With ``value_choice`` > 0 (its option; default 0, see docs/benchmarks/library.md) a
breakpoint's value may also be one grid step (or two) off the nearest grid value of its
frame, chosen by the same programme (state = frame and value option): a line through
slightly different ends often follows the motion with fewer breakpoints; the bound is
then checked on the replay itself; with 0 it is on the per-joint tracks.

Pure: no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from ..errors import InputError
from ..kinematics.joints import DEG_PER_COUNT, MAX_COUNT, MAX_COUNTS, MIN_COUNTS, N_JOINTS
from . import entropy as E
from .coder_classes import _dv_class as _dv_cls  # the coder's context classes (compiled), one definition
from .coder_classes import _iv_class as _iv_cls
from .coder_classes import _prev_class as _prev_cls
from .coder_classes import _t_class as _t_cls
from .encoding import Tracks

CHOOSERS = ("count", "rate")
RATE_PRIORS = {
    0x05: "PRIORS_V3",
    0x06: "PRIORS_V4",
}  # record kind -> the entropy table whose code lengths "rate" minimises


@dataclass(frozen=True)
class TrackConfig:
    max_error_deg: float = 1.97  # mean eq.-4 error the stored motion may have against the input (1.9 before)
    quantum_deg: float = 4.0  # value grid of the breakpoints (0.088 = lossless counts)
    max_segment_frames: int = 48  # longest interval between two breakpoints of a joint
    value_choice: int = 0  # "count": grid steps either side of the nearest grid value a breakpoint may take (0 = nearest only); "rate" ignores it
    chooser: str = "count"  # "count": penalty per breakpoint; "rate" (an option): code length under rate_kind's priors,
    # 5-6 % fewer bytes but a higher replay RMS at the same mean error (docs/benchmarks/library.md section 2)
    rate_kind: int = 0x05  # "rate": the record kind whose frozen priors give the code lengths (0x05 or 0x06)

    def __post_init__(self):
        if not (self.max_error_deg >= 0 and np.isfinite(self.max_error_deg)):
            raise ValueError(f"max_error_deg must be >= 0, got {self.max_error_deg!r}")
        if not (DEG_PER_COUNT * 0.999 <= self.quantum_deg <= 255 * DEG_PER_COUNT):
            raise ValueError(f"quantum_deg must be within 0.088..22.4 deg, got {self.quantum_deg!r}")
        if self.max_segment_frames < 2:
            raise ValueError("max_segment_frames must be >= 2")
        if self.value_choice not in (0, 1, 2):
            raise ValueError(f"value_choice must be 0, 1 or 2 grid steps, got {self.value_choice!r}")
        if self.chooser not in CHOOSERS:
            raise ValueError(f"chooser must be one of {', '.join(CHOOSERS)}, got {self.chooser!r}")
        if self.rate_kind not in RATE_PRIORS:
            raise ValueError(f"rate_kind must be 0x05 or 0x06, got {self.rate_kind!r}")

    @property
    def quantum(self) -> int:
        return max(1, int(round(self.quantum_deg / DEG_PER_COUNT)))


def uniform_grid(counts: np.ndarray, times_s: np.ndarray, where: str = "input") -> tuple[np.ndarray, int]:
    """Counts resampled onto a uniform grid at the median frame period: (frames, 6) float, period_us."""
    c = np.asarray(counts, dtype=np.float64)
    t = np.asarray(times_s, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != N_JOINTS or len(t) != len(c):
        raise InputError(
            f"expected counts (frames, {N_JOINTS}) and times (frames,), got {c.shape} and {t.shape}", path=where
        )
    if len(c) == 0:
        raise InputError("the demonstration has no frames", path=where)
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(t))):
        raise InputError("counts or times contain NaN or inf", path=where)
    if len(c) == 1:
        return c.copy(), 66_667
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise InputError("frame times must increase strictly", path=where)
    period = float(np.median(dt))
    period_us = max(1, int(round(period * 1e6)))
    n = int(round((t[-1] - t[0]) / (period_us * 1e-6))) + 1
    grid = t[0] + np.arange(n) * period_us * 1e-6
    if n == len(t) and np.allclose(grid, t, atol=period * 0.02):
        return c.copy(), period_us
    out = np.stack([np.interp(grid, t, c[:, j]) for j in range(N_JOINTS)], axis=1)
    return out, period_us


def _quantise(x: np.ndarray, q: int) -> tuple[np.ndarray, np.ndarray]:
    """Grid index and the decoded (clamped) value for each sample (frames, 6)."""
    g = np.rint(x / q).astype(np.int64)
    v = np.clip(g * q, MIN_COUNTS, MAX_COUNTS).astype(np.float64)
    return g, v


def _segment_costs(x: np.ndarray, v: np.ndarray, lmax: int) -> np.ndarray:
    """cost[k, l, j]: sum over frames strictly between k-l and k of |line - x| for joint j.

    ``v`` is decoded (inside Table 6), so a line between two of its values is too and the
    clamped form computes the same sums."""
    return _clamped_segment_costs(x, v, lmax)


def _dp(cost: np.ndarray, penalty: float) -> tuple[list[np.ndarray], float]:
    """Per-joint breakpoints minimising cost + penalty*count; returns (frames per joint, total cost)."""
    n, lp1, _ = cost.shape
    frames, total = [], 0.0
    for j in range(N_JOINTS):
        f = np.full(n, np.inf)
        f[0] = 0.0
        back = np.zeros(n, dtype=np.int64)
        cj = cost[:, :, j]
        for k in range(1, n):
            lo = max(0, k - lp1 + 1)
            cand = f[lo:k] + cj[k, k - np.arange(lo, k)] + penalty
            b = int(np.argmin(cand))
            f[k] = cand[b]
            back[k] = lo + b
        idx = [n - 1]
        while idx[-1] != 0:
            idx.append(int(back[idx[-1]]))
        fr = np.array(idx[::-1], dtype=np.int64)
        frames.append(fr)
        total += f[n - 1] - penalty * (len(fr) - 1)
    return frames, total


def _option_costs(xj: np.ndarray, uj: np.ndarray, lo: float, hi: float, lmax: int) -> np.ndarray:
    """cost[k, l, a, b]: sum over frames strictly between k-l and k of |replayed - x| for one joint,
    the replay running from option b's value at k-l to option a's value at k (uj: (frames, options),
    unclamped) and clamped to [lo, hi] afterwards -- exactly what ``Tracks.keyposes`` decodes."""
    n, na = uj.shape
    cost = np.full((n, lmax + 1, na, na), np.inf)
    cost[:, 1] = 0.0
    for length in range(2, lmax + 1):
        k = np.arange(length, n)
        if len(k) == 0:
            break
        i = k - length
        w = (np.arange(1, length) / length)[None, :, None, None]
        ui = uj[i][:, None, None, :]
        line = np.clip(ui + w * (uj[k][:, None, :, None] - ui), lo, hi)  # (m, length-1, a, b)
        mid = xj[i[:, None] + np.arange(1, length)[None, :]][:, :, None, None]
        cost[k, length] = np.abs(line - mid).sum(axis=1)
    return cost


def _option_dp(cost: np.ndarray, ep: np.ndarray, penalty: float) -> tuple[np.ndarray, np.ndarray, float]:
    """One joint: breakpoints and value options minimising error + penalty*count; (frames, options, error)."""
    n, lp1, na, _ = cost.shape
    f = np.full((n, na), np.inf)
    f[0] = ep[0]
    back_i = np.zeros((n, na), dtype=np.int64)
    back_b = np.zeros((n, na), dtype=np.int64)
    rows = np.arange(na)
    for k in range(1, n):
        ii = np.arange(max(0, k - lp1 + 1), k)
        cand = f[ii][:, None, :] + cost[k, k - ii] + ep[k][None, :, None]  # (m, a, b)
        flat = cand.transpose(1, 0, 2).reshape(na, -1)
        best = flat.argmin(axis=1)
        f[k] = flat[rows, best] + penalty
        back_i[k] = ii[best // na]
        back_b[k] = best % na
    k, a = n - 1, int(np.argmin(f[n - 1]))
    fr, op = [k], [a]
    while k != 0:
        k, a = int(back_i[k, a]), int(back_b[k, a])
        fr.append(k)
        op.append(a)
    fr, op = np.array(fr[::-1], dtype=np.int64), np.array(op[::-1], dtype=np.int64)
    err = float(ep[fr, op].sum() + cost[fr[1:], np.diff(fr), op[1:], op[:-1]].sum())
    return fr, op, err


def _choose_with_options(x: np.ndarray, g: np.ndarray, config: TrackConfig) -> tuple[list, list, float]:
    """Breakpoints whose values may sit ``value_choice`` grid steps off the nearest.

    The programme's costs treat each joint on its own (clamped after interpolating, as
    decoded); the bound is checked on the replay itself -- the union key poses, rounded
    and clamped, linear in time -- so it holds for what a robot would be commanded.
    """
    n = len(x)
    q = config.quantum
    offs = np.array([0] + [s * d for d in range(1, config.value_choice + 1) for s in (-1, 1)])
    gg = g[:, :, None] + offs[None, None, :]  # (frames, 6, options) grid indices
    uu = (gg * q).astype(np.float64)  # values as stored; a replay clamps after interpolating
    lo_c, hi_c = MIN_COUNTS[None, :, None], MAX_COUNTS[None, :, None]
    ep = np.abs(np.clip(uu, lo_c, hi_c) - x[:, :, None])
    usable = (gg >= 0) & (uu <= MAX_COUNT) & (uu >= lo_c - q) & (uu <= hi_c + q)  # decodable, near the range
    usable[:, :, 0] = True  # the nearest grid value always is (as with value_choice 0)
    ep[~usable] = np.inf
    lmax = min(config.max_segment_frames, n - 1)
    costs = [_option_costs(x[:, j], uu[:, j, :], MIN_COUNTS[j], MAX_COUNTS[j], lmax) for j in range(N_JOINTS)]
    budget = config.max_error_deg / DEG_PER_COUNT * N_JOINTS * n

    def run(pen):
        out = [_option_dp(costs[j], ep[:, j, :], pen) for j in range(N_JOINTS)]
        frames = [o[0] for o in out]
        values = [gg[o[0], j, o[1]] for j, o in enumerate(out)]
        return frames, values, _replayed_error_sum(Tracks(0, n - 1, q, tuple(frames), tuple(values)), x)

    lo, hi = 0.0, 4.0 * budget + 1.0
    best = run(lo)
    if best[2] <= budget:
        for _ in range(14):  # bisect the penalty: the largest one whose replayed tracks keep the bound
            mid = 0.5 * (lo + hi)
            cand = run(mid)
            if cand[2] <= budget:
                lo, best = mid, cand
            else:
                hi = mid
    return best


# -- the rate-aware chooser ---------------------------------------------------------------
def _clamped_grid(x: np.ndarray, q: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid index whose decoded (clamped) value is nearest each sample (ties: the lower index;
    beyond a limit, the index nearest the range); the stored and the decoded values (frames, 6)."""
    g0 = np.floor(x / q).astype(np.int64)
    d0 = np.clip(g0 * q, MIN_COUNTS, MAX_COUNTS)
    d1 = np.clip((g0 + 1) * q, MIN_COUNTS, MAX_COUNTS)
    g = np.where(np.abs(d1 - x) < np.abs(d0 - x), g0 + 1, g0)
    g = np.where((d0 == d1) & (g0 * q < MIN_COUNTS), g0 + 1, g)
    return g, (g * q).astype(np.float64), np.clip(g * q, MIN_COUNTS, MAX_COUNTS).astype(np.float64)


def _clamped_segment_costs(x: np.ndarray, u: np.ndarray, lmax: int) -> np.ndarray:
    """cost[k, l, j]: sum over frames strictly between k-l and k of |clamp(line of the stored u) - x| (as decoded)."""
    n = len(x)
    cost = np.full((n, lmax + 1, N_JOINTS), np.inf)
    cost[:, 1, :] = 0.0
    for length in range(2, lmax + 1):
        k = np.arange(length, n)
        if len(k) == 0:
            break
        i = k - length
        w = np.arange(1, length) / length
        line = np.clip(u[i][:, None, :] + w[None, :, None] * (u[k] - u[i])[:, None, :], MIN_COUNTS, MAX_COUNTS)
        mid = x[i[:, None] + np.arange(1, length)[None, :]]
        cost[k, length, :] = np.abs(line - mid).sum(axis=1)
    return cost


@lru_cache(maxsize=8)
def rate_tables(kind: int, max_step: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Static code lengths in bits under kind's priors: hazard 'no' / 'yes' bins [t class, earlier joints,
    previous step class], |value step| m = 0..max_step [interval class, previous |step| class], sign [previous
    sign, long interval, negative]."""
    p = np.asarray(getattr(E, RATE_PRIORS[kind]), dtype=np.float64) / E.PROB_ONE
    b0, b1 = -np.log2(p), -np.log2(1.0 - p)  # a 0 bit, a 1 bit
    haz = E.B_HAZ + np.arange(7 * 4 * 4).reshape(7, 4, 4)
    dv = np.zeros((5, 4, max_step + 1))
    for ic in range(5):
        for dc in range(4):
            base = E.B_DV + (ic * 4 + dc) * E.SET
            for m in range(max_step + 1):
                bits = float(b1[base : base + min(m, E.CAP)].sum())
                if m < E.CAP:
                    bits += b0[base + m]
                else:  # the escape: Elias gamma of m - CAP + 1, its prefix on contexts while they last
                    nb = (m - E.CAP + 1).bit_length() - 1
                    bits += sum(b0[base + E.CAP + i] if i < E.ESC else 1.0 for i in range(nb))
                    bits += (b1[base + E.CAP + nb] if nb < E.ESC else 1.0) + nb
                dv[ic, dc, m] = bits
    sign = np.stack([b0[E.B_SIGN : E.B_SIGN + 6], b1[E.B_SIGN : E.B_SIGN + 6]], axis=1).reshape(3, 2, 2)
    return b0[haz], b1[haz], dv, sign


@njit(cache=True)
def _rate_dp_nb(seg, ep, g, kc, lam, hz_no, hz_yes, dv, sign, lmax):
    """One joint: (breakpoints, their error + lam * bits) minimising that. State (frame, previous step class, previous
    |step| class, previous sign); seg (n, lmax+1) segment costs, ep endpoint errors, g grid indices, kc hazard contexts."""
    n = len(ep)
    last = n - 1
    f = np.full((n, 48), np.inf)
    back_i = np.zeros((n, 48), dtype=np.int64)
    back_s = np.zeros((n, 48), dtype=np.int64)
    f[0, 0] = ep[0]
    for i in range(last):
        for st in range(48):
            fi = f[i, st]
            if fi == np.inf:
                continue
            pc, dc, ps = st // 12, (st // 3) % 4, st % 3
            no_bits = 0.0
            for s in range(1, min(lmax, last - i) + 1):
                k = i + s
                tc = _t_cls(s)
                bits = no_bits + (hz_yes[tc, kc[k], pc] if k < last else 0.0)
                m = abs(g[k] - g[i])
                ic = _iv_cls(s)
                bits += dv[ic, dc, m]
                nps = ps
                if m:
                    neg = 1 if g[k] < g[i] else 0
                    bits += sign[ps, 1 if ic >= 2 else 0, neg]
                    nps = 2 if neg else 1
                c = fi + seg[k, s] + ep[k] + lam * bits
                nst = _prev_cls(s) * 12 + _dv_cls(m) * 3 + nps
                if c < f[k, nst]:
                    f[k, nst] = c
                    back_i[k, nst] = i
                    back_s[k, nst] = st
                no_bits += hz_no[tc, kc[k], pc]
    st = np.argmin(f[last])
    total = f[last, st]
    out = [last]
    k = last
    while k != 0:
        k, st = back_i[k, st], back_s[k, st]
        out.append(k)
    return np.array(out[::-1], dtype=np.int64), total


def _rate_dp_ref(seg, ep, g, kc, lam, hz_no, hz_yes, dv, sign, lmax):
    """The same programme written plainly with the coder's own context rules (the oracle for the tests)."""
    n = len(ep)
    last = n - 1
    best = {(0, 0, 0, 0): (float(ep[0]), None)}  # (frame, previous step class, |step| class, sign) -> (cost, back)
    for i in range(last):
        for (_, pc, dc, ps), (fi, _) in sorted((k, v) for k, v in best.items() if k[0] == i):
            no_bits = 0.0
            for s in range(1, min(lmax, last - i) + 1):
                k = i + s
                tc = E._t_class(s)
                bits = no_bits + (hz_yes[tc, kc[k], pc] if k < last else 0.0)
                m = abs(int(g[k]) - int(g[i]))
                ic = E._iv_class(s)
                bits += dv[ic, dc, m]
                nps = ps
                if m:
                    neg = int(g[k] < g[i])
                    bits += sign[ps, int(ic >= 2), neg]
                    nps = 2 if neg else 1
                c = fi + seg[k, s] + ep[k] + lam * bits
                key = (k, E._prev_class(s), E._dv_class(m), nps)
                if key not in best or c < best[key][0]:  # strict: the first of equal costs stays (as in _rate_dp_nb)
                    best[key] = (c, (i, pc, dc, ps))
                no_bits += hz_no[tc, kc[k], pc]
    key = min((k for k in best if k[0] == last), key=lambda k: (best[k][0], k[1] * 12 + k[2] * 3 + k[3]))
    total = best[key][0]
    out = [last]
    while key[0] != 0:
        key = (best[key][1][0],) + best[key][1][1:]
        out.append(key[0])
    return np.array(out[::-1], dtype=np.int64), total


def _choose_rate(x: np.ndarray, period_us: int, config: TrackConfig, dp=_rate_dp_nb) -> Tracks:
    """The rate-aware tracks of one uniform-grid demonstration (n >= 2 frames) under the bound on the replay."""
    n = len(x)
    q = config.quantum
    g, u, v = _clamped_grid(x, q)
    lmax = min(config.max_segment_frames, n - 1)
    cost = _clamped_segment_costs(x, u, lmax)
    ep = np.abs(v - x)
    span = int((g.max(axis=0) - g.min(axis=0)).max())  # the largest value step any segment can take
    tabs = rate_tables(config.rate_kind, max(E.CAP + 1, 1 << span.bit_length()))
    budget = config.max_error_deg / DEG_PER_COUNT * N_JOINTS * n
    arm = np.arange(N_JOINTS) // 3

    def run(lam):
        n_brk = np.zeros(n, dtype=np.int64)  # earlier-coded joints breaking on each frame, and their arms
        arms = np.zeros(n, dtype=np.int64)
        frames = []
        for j in range(N_JOINTS):
            kc = np.where(n_brk == 0, 0, np.where(n_brk >= 2, 3, 1 + ((arms >> arm[j]) & 1)))
            fr, _ = dp(
                np.ascontiguousarray(cost[:, :, j]),
                np.ascontiguousarray(ep[:, j]),
                np.ascontiguousarray(g[:, j]),
                kc.astype(np.int64),
                float(lam),
                *tabs,
                lmax,
            )
            frames.append(fr)
            n_brk[fr[1:-1]] += 1
            arms[fr[1:-1]] |= 1 << arm[j]
        tr = Tracks(period_us, n - 1, q, tuple(frames), tuple(g[f, j] for j, f in enumerate(frames)))
        return tr, _replayed_error_sum(tr, x)

    best = run(0.0)
    if best[1] > budget:
        return best[0]  # the grid alone misses the bound: the finest tracks it allows
    lo, hi = -6.0, 12.0  # lam = 2^e: the largest keeping the bound, e bisected
    top = run(2.0**hi)
    if top[1] <= budget:
        return top[0]
    for _ in range(18):
        mid = 0.5 * (lo + hi)
        cand = run(2.0**mid)
        if cand[1] <= budget:
            lo, best = mid, cand
        else:
            hi = mid
    return best[0]


def _replayed_error_sum(tr: Tracks, x: np.ndarray) -> float:
    """sum over the frame grid and joints of |replay of tr's key poses - x| in counts (rounding and clamping included)."""
    kp, _ = tr.keyposes()
    union = np.unique(np.concatenate(tr.frames))
    grid = np.arange(len(x))
    return float(sum(np.abs(np.interp(grid, union, kp[:, j]) - x[:, j]).sum() for j in range(N_JOINTS)))


def choose_tracks(
    counts: np.ndarray, times_s: np.ndarray, config: TrackConfig = TrackConfig(), where: str = "input"
) -> tuple[Tracks, float]:
    """Tracks for one demonstration and their mean eq.-4 error in degrees (on the frame grid)."""
    x, period_us = uniform_grid(counts, times_s, where)
    n = len(x)
    q = config.quantum
    g, v = _quantise(x, q)
    if config.chooser == "rate":
        g, _, v = _clamped_grid(x, q)
    if n == 1:
        tr = Tracks(
            period_us,
            0,
            q,
            tuple(np.zeros(1, np.int64) for _ in range(N_JOINTS)),
            tuple(g[0:1, j] for j in range(N_JOINTS)),
        )
        return tr, float(np.abs(v[0] - x[0]).mean() * DEG_PER_COUNT)
    if config.chooser == "rate":
        tr = _choose_rate(x, period_us, config)
        return tr, float(_replayed_error_sum(tr, x) * DEG_PER_COUNT / (N_JOINTS * n))
    if config.value_choice:
        frames, values, err = _choose_with_options(x, g, config)
        tr = Tracks(period_us, n - 1, q, tuple(frames), tuple(values))
        return tr, float(err * DEG_PER_COUNT / (N_JOINTS * n))
    cost = _segment_costs(x, v, min(config.max_segment_frames, n - 1))
    endpoint_err = np.abs(v - x)  # breakpoints carry their own quantisation error
    budget = config.max_error_deg / DEG_PER_COUNT * N_JOINTS * n

    def err_of(frames):
        c = 0.0
        for j, fr in enumerate(frames):
            seg = cost[fr[1:], np.diff(fr), j].sum()
            c += seg + endpoint_err[fr, j].sum()
        return c

    lo, hi = 0.0, 4.0 * budget + 1.0
    best = _dp(cost, lo)[0]
    if err_of(best) <= budget:
        for _ in range(14):  # bisect the penalty: the largest one whose tracks keep the bound
            mid = 0.5 * (lo + hi)
            fr = _dp(cost, mid)[0]
            if err_of(fr) <= budget:
                lo, best = mid, fr
            else:
                hi = mid
    tr = Tracks(period_us, n - 1, q, tuple(best), tuple(g[best[j], j] for j in range(N_JOINTS)))
    return tr, float(err_of(best) * DEG_PER_COUNT / (N_JOINTS * n))


def tracks_from_keyposes(
    kp_counts: np.ndarray, kp_times_s: np.ndarray, quantum: int = 1, where: str = "input"
) -> Tracks:
    """Every given key pose becomes a breakpoint of every joint (times on a 1 ms grid)."""
    c = np.asarray(kp_counts, dtype=np.float64)
    t = np.asarray(kp_times_s, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != N_JOINTS or len(t) != len(c) or len(c) == 0:
        raise InputError(
            f"expected key poses (K>=1, {N_JOINTS}) and times (K,), got {c.shape} and {t.shape}", path=where
        )
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(t))):
        raise InputError("key poses or times contain NaN or inf", path=where)
    ms = np.rint((t - t[0]) * 1000).astype(np.int64)
    if np.any(np.diff(ms) <= 0):
        raise InputError("key-pose times must increase by at least 1 ms", path=where)
    g, _ = _quantise(c, quantum)
    return Tracks(
        1000, int(ms[-1]), quantum, tuple(ms.copy() for _ in range(N_JOINTS)), tuple(g[:, j] for j in range(N_JOINTS))
    )


def replay_error_deg(kp_counts: np.ndarray, kp_times_s: np.ndarray, counts: np.ndarray, times_s: np.ndarray) -> float:
    """Equation 4: mean |linear-in-time replay of the key poses - original| in degrees."""
    t = np.asarray(times_s, dtype=np.float64) - float(times_s[0])
    c = np.asarray(counts, dtype=np.float64)
    rec = np.stack([np.interp(t, kp_times_s, kp_counts[:, j]) for j in range(N_JOINTS)], axis=1)
    return float(np.abs(rec - c).mean() * DEG_PER_COUNT)
