"""The paper's key-pose detectors: Algorithm 1 with equation 2 (``revised``) or 1 (``original``), ``condition``
(ref [17]) and ``uniform`` sampling, as read in docs/keypose.md. Pure."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..kinematics.joints import DEG_PER_COUNT
from .types import FrameStream, check_frame

_EPS = 1e-12


@dataclass(frozen=True)
class Algorithm1Config:
    threshold: float = 0.35  # rho >= threshold -> action state (the paper's final value is 0.35)
    deadband_deg: float = 0.0  # direction rule ignores per-step joint changes of at most this (deg)
    formula: str = "eq2"  # "eq2" (revised) or "eq1" (original, ref [18])
    stats: str = "offline"  # "offline": means over the whole action; "running": over frames seen so far

    def __post_init__(self) -> None:
        if not np.isfinite(self.threshold):
            raise ValueError(f"threshold must be finite, got {self.threshold}")
        if not (np.isfinite(self.deadband_deg) and self.deadband_deg >= 0):
            raise ValueError(f"deadband_deg must be >= 0, got {self.deadband_deg}")
        for name, ok in (("formula", ("eq1", "eq2")), ("stats", ("offline", "running"))):
            if getattr(self, name) not in ok:
                raise ValueError(f"{name} must be one of {', '.join(ok)}, got {getattr(self, name)!r}")


def _rho(x: np.ndarray, y: np.ndarray, n: int, absolute: bool) -> np.ndarray:
    """``1 - sum x y / (n sigma_x sigma_y)`` with ``sigma(v) = sqrt(sum v^2 / n)`` (0 where a norm is 0)."""
    den = n * np.sqrt(np.sum(x * x, axis=-1) / n) * np.sqrt(np.sum(y * y, axis=-1) / n)
    r = np.where(den > _EPS, 1.0 - np.sum(x * y, axis=-1) / np.where(den > _EPS, den, 1.0), 0.0)
    return np.abs(r) if absolute else r


def algorithm1_scores(counts: np.ndarray, cfg: Algorithm1Config) -> np.ndarray:
    """rho_i for every frame (0 at the first and last frame, which are always kept)."""
    a = np.asarray(counts, dtype=np.float64) * DEG_PER_COUNT
    n = a.shape[0]
    rho = np.zeros(n)
    if n < 3:
        return rho
    i = np.arange(1, n - 1)
    if cfg.formula == "eq2":
        d = np.diff(a, axis=0)
        if cfg.stats == "offline":
            mu = np.broadcast_to(d.mean(axis=0), (n - 2, a.shape[1]))
        else:  # mean of d[0..i] = (a[i+1] - a[0]) / (i+1): what was seen when frame i+1 arrived
            mu = (a[i + 1] - a[0]) / (i + 1)[:, None]
        rho[1:-1] = _rho(np.abs(d[i - 1] - mu), np.abs(d[i] - mu), a.shape[1], False)
    else:
        if cfg.stats == "offline":
            mu = np.broadcast_to(a.mean(axis=0), (n - 2, a.shape[1]))
        else:
            mu = np.cumsum(a, axis=0)[i + 1] / (i + 2)[:, None]  # mean of a[0..i+1]
        rho[1:-1] = _rho(a[i - 1] - mu, a[i] - mu, a.shape[1] - 1, True)
    return rho


def direction_changes(counts: np.ndarray, deadband_deg: float) -> np.ndarray:
    """(n,) bool: the direction rule at each interior frame (vectorised)."""
    a = np.asarray(counts, dtype=np.float64) * DEG_PER_COUNT
    n, m = a.shape
    out = np.zeros(n, dtype=bool)
    if n < 3:
        return out
    d = np.diff(a, axis=0)
    dirs = np.where(np.abs(d) > deadband_deg, np.sign(d), 0.0)  # (n-1, m), step s
    # last step <= s with a non-zero direction, per joint (-1: none yet)
    pos = np.where(dirs != 0, np.arange(n - 1)[:, None], -1)
    last = np.maximum.accumulate(pos, axis=0)
    prev = last[:-1]  # for step s = 1..n-2: the last non-zero step before s
    hold = np.where(prev >= 0, np.take_along_axis(dirs, np.maximum(prev, 0), axis=0), 0.0)
    cur = dirs[1:]
    out[1:-1] = np.any((cur != 0) & (hold != 0) & (cur != hold), axis=1)
    return out


def algorithm1_from_parts(rho: np.ndarray, dir_keys: np.ndarray, threshold: float) -> np.ndarray:
    """Algorithm 1 given the scores and the direction rule (both threshold-independent)."""
    n = rho.shape[0]
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[n - 1] = True
    if n >= 3:
        state = np.zeros(n, dtype=bool)
        state[1:-1] = rho[1:-1] >= threshold
        same = state[1:-1] == state[:-2]  # S_i vs S_{i-1}, S_0 = static
        keep[1:-1] |= ~same | dir_keys[1:-1]
    return np.flatnonzero(keep).astype(np.int64)


def algorithm1_indices(counts: np.ndarray, cfg: Algorithm1Config) -> np.ndarray:
    """Offline Algorithm 1 (with ``stats="running"`` it equals the streaming result)."""
    return algorithm1_from_parts(
        algorithm1_scores(counts, cfg), direction_changes(counts, cfg.deadband_deg), cfg.threshold
    )


def _sign(x: float) -> float:
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


class Algorithm1Stream(FrameStream):
    """Streaming Algorithm 1, exactly ``algorithm1_indices(stats="running")``: the offline operations in their
    order on plain floats (numpy's per-call overhead dominates six values)."""

    def __init__(self, cfg: Algorithm1Config):
        super().__init__()
        self.cfg = Algorithm1Config(cfg.threshold, cfg.deadband_deg, cfg.formula, "running")
        self._first = self._prev2 = self._prev = self._sum = self._hold = []  # a[0], a[i-1], a[i], sum a[0..b]
        self._state = False

    def _rho(self, a: list[float], i: int) -> float:
        m = len(a)
        if self.cfg.formula == "eq2":
            x = [abs((p - q) - (c - f) / (i + 1)) for p, q, c, f in zip(self._prev, self._prev2, a, self._first)]
            y = [abs((c - p) - (c - f) / (i + 1)) for c, p, f in zip(a, self._prev, self._first)]
            nn = m
        else:
            mu = [s / (i + 2) for s in self._sum]
            x = [p - u for p, u in zip(self._prev2, mu)]
            y = [p - u for p, u in zip(self._prev, mu)]
            nn = m - 1
        sxx = syy = sxy = 0.0
        for xv, yv in zip(x, y):
            sxx += xv * xv
            syy += yv * yv
            sxy += xv * yv
        den = nn * math.sqrt(sxx / nn) * math.sqrt(syy / nn)
        if den <= _EPS:
            return 0.0
        r = 1.0 - sxy / den
        return r if self.cfg.formula == "eq2" else abs(r)

    def _step(self, a: list[float], t: float, b: int) -> list[int]:
        if b == 0:
            self._first, self._sum, self._prev = a, list(a), a
            self._hold = [0.0] * len(a)
            return [0]
        self._sum = [s + v for s, v in zip(self._sum, a)]
        db = self.cfg.deadband_deg
        dirs = [_sign(v - p) if abs(v - p) > db else 0.0 for v, p in zip(a, self._prev)]
        out: list[int] = []
        if b >= 2:
            st = self._rho(a, b - 1) >= self.cfg.threshold
            if st != self._state or any(dv != 0 and h != 0 and dv != h for dv, h in zip(dirs, self._hold)):
                out.append(b - 1)
            self._state = st
        self._hold = [dv if dv != 0 else h for dv, h in zip(dirs, self._hold)]
        self._prev2, self._prev = self._prev, a
        return out


@dataclass(frozen=True)
class ConditionConfig:
    threshold: float = 240.0  # deg/s: a joint faster than this is "moving"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.threshold) and self.threshold >= 0):
            raise ValueError(f"threshold must be a speed >= 0 deg/s, got {self.threshold}")


def joint_speeds_deg_s(counts: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """(n-1, joints) speed of each step in deg/s."""
    a = np.asarray(counts, dtype=np.float64) * DEG_PER_COUNT
    return np.diff(a, axis=0) / np.diff(np.asarray(times_s, dtype=np.float64))[:, None]


def condition_scores(counts: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """Per frame max_j |v[i] - v[i-1]| (deg/s), the ranking used by the budget fix-up."""
    v = joint_speeds_deg_s(counts, times_s)
    s = np.zeros(v.shape[0] + 1)
    if len(s) >= 3:
        s[1:-1] = np.max(np.abs(v[1:] - v[:-1]), axis=1)
    return s


def condition_indices(counts: np.ndarray, times_s: np.ndarray, cfg: ConditionConfig) -> np.ndarray:
    n = np.asarray(counts).shape[0]
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[n - 1] = True
    if n >= 3:
        v = joint_speeds_deg_s(counts, times_s)
        vp, vn = v[:-1], v[1:]
        mp, mn = np.abs(vp) >= cfg.threshold, np.abs(vn) >= cfg.threshold
        keep[1:-1] |= np.any((mp != mn) | (mp & mn & (np.sign(vp) != np.sign(vn))), axis=-1)
    return np.flatnonzero(keep).astype(np.int64)


class ConditionStream(FrameStream):
    """Streaming condition detector; decides frame i when frame i+1 arrives (plain floats)."""

    def __init__(self, cfg: ConditionConfig):
        super().__init__()
        self.cfg, self._prev, self._v = cfg, [], None

    def _step(self, a: list[float], t: float, b: int) -> list[int]:
        out = [0] if b == 0 else []
        if b >= 1:
            v = [(x - p) / (t - self._t) for x, p in zip(a, self._prev)]
            th = self.cfg.threshold
            for vp, vn in zip(self._v or (), v):
                mp, mn = abs(vp) >= th, abs(vn) >= th
                if mp != mn or (mp and mn and _sign(vp) != _sign(vn)):
                    out.append(b - 1)
                    break
            self._v = v
        self._prev = a
        return out


def uniform_indices(n: int, k: int) -> np.ndarray:
    """Exactly ``k`` frames evenly spaced over 0..n-1 (first and last included)."""
    if n == 1:
        return np.zeros(1, dtype=np.int64)
    return np.unique(np.rint(np.linspace(0, n - 1, k)).astype(np.int64))


def uniform_step_indices(n: int, step: int) -> np.ndarray:
    """Every ``step``-th frame plus the last one (threshold mode)."""
    idx = np.arange(0, n, max(1, int(step)), dtype=np.int64)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


class UniformStream(FrameStream):
    """Keeps every ``step``-th frame as it arrives (delay 0); ``finish`` adds the last frame."""

    delay_frames = 0

    def __init__(self, step: int):
        if int(step) < 1:
            raise ValueError(f"step must be >= 1 frame, got {step}")
        super().__init__()
        self.step = int(step)

    def push(self, counts, t_s: float) -> list[int]:  # (no angles needed: the baseline of bench keyposes)
        self._t = check_frame(counts, t_s, self._n, self._t)
        b, self._n = self._n, self._n + 1
        return [b] if b % self.step == 0 else []

    def finish(self) -> list[int]:
        n = self._n
        self._done = True
        return [n - 1] if n > 0 and (n - 1) % self.step != 0 else []
