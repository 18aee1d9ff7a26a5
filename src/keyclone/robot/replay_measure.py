"""Measuring a replay, as plain functions of arrays: the recorded motion at any instant, standstills,
tracking error, a 55 rpm rate limiter (causal) and the closest 55 rpm-feasible trajectory (foresight)."""

from __future__ import annotations

import numpy as np

from ..kinematics.joints import DEG_PER_COUNT


def interpolate_counts(ref_t_s, ref_counts, t_s) -> np.ndarray:
    """Linear interpolation in time of a (N, 6) trajectory at times ``t_s`` (held at the ends)."""
    rt = np.asarray(ref_t_s, dtype=np.float64)
    rc = np.asarray(ref_counts, dtype=np.float64)
    t = np.asarray(t_s, dtype=np.float64)
    return np.stack([np.interp(t, rt, rc[:, j]) for j in range(rc.shape[1])], axis=1)


def count_standstills(
    t_s,
    measured,
    ref_t_s,
    ref_counts,
    still_counts: int = 1,
    moving_counts: int = 3,
    final_tol_counts: int = 3,
    reversal_exempt: bool = True,
    settle_counts: int = 0,
) -> tuple[int, float]:
    """Standstills -> ``(number of runs, total seconds)``: maximal runs of control periods in which
    every joint moved at most ``still_counts`` while the recorded motion (``ref``: the key poses at
    their recorded times, linear in between) moved more than ``moving_counts`` in some joint, within
    the recording and before the robot is within ``final_tol_counts`` of the last key pose.

    With ``reversal_exempt`` a joint turning round (one way the period before, the other way after)
    is not still for that period; with ``settle_counts`` > 0 the recorded motion of a joint already
    that close to the key pose it heads for does not count (a loaded servo's compliance).
    ``reversal_exempt=False, settle_counts=0`` is the strict count (docs/benchmarks/replay.md).
    """
    t = np.asarray(t_s, dtype=np.float64)
    pos = np.asarray(measured, dtype=np.float64)
    if len(t) < 2:
        return 0, 0.0
    ref = interpolate_counts(ref_t_s, ref_counts, t)
    rt = np.asarray(ref_t_s, dtype=np.float64)
    rc = np.asarray(ref_counts, dtype=np.float64)
    end = float(rt[-1])
    final = rc[-1]
    runs, total, inside = 0, 0.0, False
    d = np.diff(pos, axis=0)  # d[k-1] = displacement over period k
    for k in range(1, len(t)):
        joint_still = np.abs(d[k - 1]) <= still_counts
        if reversal_exempt and 2 <= k < len(t) - 1:
            before, after = d[k - 2], d[k]
            turning = (before * after < 0) & (np.abs(before) > still_counts) & (np.abs(after) > still_counts)
            joint_still &= ~turning
        still = bool(np.all(joint_still))
        ref_move = np.abs(ref[k] - ref[k - 1]) > moving_counts
        if settle_counts > 0:
            heading = rc[min(int(np.searchsorted(rt, t[k] - 1e-9, side="left")), len(rc) - 1)]
            ref_move &= np.abs(pos[k] - heading) > settle_counts
        ref_moves = bool(np.any(ref_move))
        mid = t[k] < end - 1e-9 and not np.all(np.abs(pos[k] - final) <= final_tol_counts)
        if still and ref_moves and mid:
            if not inside:
                runs += 1
            inside = True
            total += t[k] - t[k - 1]
        else:
            inside = False
    return runs, float(total)


def rate_limited(t_s, ref_t_s, ref_counts, max_speed_counts_per_s: float) -> np.ndarray:
    """The reference as a servo capped at ``max_speed_counts_per_s`` with no other lag
    would follow it (causal rate limiter at the instants ``t_s``): the best any MX-28 could do."""
    t = np.asarray(t_s, dtype=np.float64)
    ref = interpolate_counts(ref_t_s, ref_counts, t)
    out = np.empty_like(ref)
    if len(t) == 0:
        return out
    out[0] = ref[0]
    for k in range(1, len(t)):
        lim = max_speed_counts_per_s * (t[k] - t[k - 1])
        out[k] = out[k - 1] + np.clip(ref[k] - out[k - 1], -lim, lim)
    return out


def _feasible_window(ref: np.ndarray, lim: np.ndarray) -> np.ndarray:
    """Bounded least squares on the per-step increments of one joint's samples ``ref`` (n,):
    ``y = y0 + cumsum(d)``, ``|d_k| <= lim_k`` (``scipy.optimize.lsq_linear``, dense: short windows)."""
    from scipy.optimize import lsq_linear

    n = len(ref)
    a = np.hstack([np.ones((n, 1)), np.tril(np.ones((n, n - 1)), -1)])
    lo = np.concatenate([[-np.inf], -lim])
    hi = np.concatenate([[np.inf], lim])
    sol = lsq_linear(a, ref, bounds=(lo, hi), method="bvls")
    return a @ sol.x


def speed_feasible(
    t_s, ref_t_s, ref_counts, max_speed_counts_per_s: float, margin_s: float = 1.5, max_window: int = 400
) -> np.ndarray:
    """The trajectory closest (least squares, at the instants ``t_s``) to the reference that
    never moves faster than ``max_speed_counts_per_s``: what a servo that knows the motion in
    advance (a replay does) can follow -- it starts a too-fast move early instead of only
    lagging behind it (compare :func:`rate_limited`, causal).

    The least-squares answer differs from the reference only around its too-fast parts, so it
    is solved per window (each too-fast stretch plus ``margin_s`` and the time its excess needs
    at full speed, either side; at most ``max_window`` steps) and equals the reference
    elsewhere; a last pass clips any step still too fast at a window's edge, so the result is
    always feasible. Long actions cost what their too-fast parts cost, not O(n^2)."""
    t = np.asarray(t_s, dtype=np.float64)
    ref = interpolate_counts(ref_t_s, ref_counts, t)
    n = len(t)
    if n < 2:
        return ref.copy()
    lim = max_speed_counts_per_s * np.diff(t)
    dt = float(np.median(np.diff(t))) or 1e-3
    out = ref.copy()
    for j in range(ref.shape[1]):
        inc = np.diff(ref[:, j])
        bad = np.flatnonzero(np.abs(inc) > lim + 1e-9)
        if not len(bad):
            continue
        # windows: each too-fast step widened by the margin plus the steps its excess needs
        need = int(margin_s / dt) + (np.abs(inc[bad]) / np.maximum(lim[bad], 1e-9)).astype(np.int64)
        lo_w = np.maximum(bad - need, 0)
        hi_w = np.minimum(bad + 1 + need, n - 1)
        spans: list[list[int]] = []
        for a_, b_ in sorted(zip(lo_w.tolist(), hi_w.tolist())):
            if spans and a_ <= spans[-1][1]:
                spans[-1][1] = max(spans[-1][1], b_)
            else:
                spans.append([a_, b_])
        for a_, b_ in spans:
            for s0 in range(a_, b_, max_window // 2) if b_ - a_ + 1 > max_window else [a_]:
                s1 = min(b_, s0 + max_window - 1) if b_ - a_ + 1 > max_window else b_
                out[s0 : s1 + 1, j] = _feasible_window(out[s0 : s1 + 1, j], lim[s0:s1])
        # feasibility at the seams: clip forward, then backward (a no-op where already feasible)
        y = out[:, j]
        for k in range(1, n):
            y[k] = y[k - 1] + np.clip(y[k] - y[k - 1], -lim[k - 1], lim[k - 1])
    return out


def tracking_rms_deg(t_s, measured, ref_t_s, ref_counts) -> float:
    """RMS over steps and joints of (measured - reference at the same instant), in degrees."""
    ref = interpolate_counts(ref_t_s, ref_counts, t_s)
    err = np.asarray(measured, dtype=np.float64) - ref
    return float(np.sqrt(np.mean(err**2)) * DEG_PER_COUNT) if err.size else float("nan")
