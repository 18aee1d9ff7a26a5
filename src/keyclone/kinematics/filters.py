"""Jitter filters for commanded motor counts: the One Euro filter (Casiez, Roussel, Vogel, CHI 2012), whose
output never leaves its inputs' range, and the measures ``jitter_rms`` and ``lag_ms``. Pure."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .joints import N_JOINTS

FILTERS = ("none", "one-euro")
MIN_DT_S = 1e-4  # frames closer than this in time are taken as one nominal period apart


@dataclass(frozen=True)
class OneEuroConfig:
    min_cutoff_hz: float = 2.5  # cutoff when the joint is still: lower = smoother, more lag (tuned s01-s03)
    beta: float = 0.0  # cutoff rise per count/s of speed; 0 won on MSR s01-s03 (docs/benchmarks/link.md)
    d_cutoff_hz: float = 2.0  # cutoff of the speed estimate that drives the adaptation
    default_rate_hz: float = 15.0  # assumed when two frames share a time stamp (MSR: ~15 Hz)

    def __post_init__(self) -> None:
        for name in ("min_cutoff_hz", "d_cutoff_hz", "default_rate_hz"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        if not (math.isfinite(self.beta) and self.beta >= 0):
            raise ValueError(f"beta must be finite and >= 0, got {self.beta}")


def _alpha(cutoff_hz, dt_s):
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    return 1.0 / (1.0 + tau / dt_s)


class OneEuroFilter:
    """The One Euro filter on six joints at once: ``push(counts (6,), t_s) -> (6,) float``."""

    def __init__(self, config: OneEuroConfig = OneEuroConfig(), n: int = N_JOINTS) -> None:
        self.cfg, self.n = config, n
        self.x_hat: np.ndarray | None = None
        self.dx_hat = np.zeros(n)
        self.t_prev: float | None = None

    def push(self, counts, t_s: float) -> np.ndarray:
        x = np.asarray(counts, dtype=np.float64).reshape(self.n)
        cfg = self.cfg
        if self.x_hat is None or not np.all(np.isfinite(self.x_hat)):
            self.x_hat, self.t_prev = x.copy(), float(t_s)
            self.dx_hat = np.zeros(self.n)
            return self.x_hat.copy()
        dt = t_s - self.t_prev
        if not dt >= MIN_DT_S:  # same (or absurdly close) time stamps: assume the nominal rate
            dt = 1.0 / cfg.default_rate_hz
        self.t_prev = t_s
        dx = (x - self.x_hat) / dt
        a_d = _alpha(cfg.d_cutoff_hz, dt)
        self.dx_hat = a_d * dx + (1 - a_d) * self.dx_hat
        a = _alpha(cfg.min_cutoff_hz + cfg.beta * np.abs(self.dx_hat), dt)
        self.x_hat = a * x + (1 - a) * self.x_hat
        return self.x_hat.copy()


class NoFilter:
    """Pass-through with the same interface."""

    def push(self, counts, t_s: float) -> np.ndarray:
        return np.asarray(counts, dtype=np.float64).reshape(-1).copy()


def make_filter(name: str, config: OneEuroConfig | None = None):
    if name == "none":
        return NoFilter()
    if name == "one-euro":
        return OneEuroFilter(config or OneEuroConfig())
    raise ValueError(f"unknown filter {name!r}; expected one of {', '.join(FILTERS)}")


def filter_counts(
    counts: np.ndarray, times_s: np.ndarray, name: str = "one-euro", config: OneEuroConfig | None = None
) -> np.ndarray:
    """Filter a whole (N, 6) sequence causally, frame by frame; float (N, 6)."""
    c = np.asarray(counts, dtype=np.float64)
    f = make_filter(name, config)
    out = np.empty_like(c)
    for i in range(c.shape[0]):
        out[i] = f.push(c[i], float(times_s[i]))
    return out


def jitter_rms(counts: np.ndarray) -> float:
    """RMS over joints and frames of the second difference of a (N, 6) sequence (counts/frame^2)."""
    c = np.asarray(counts, dtype=np.float64)
    if c.shape[0] < 3:
        return 0.0
    d2 = c[2:] - 2 * c[1:-1] + c[:-2]
    return float(np.sqrt(np.mean(d2 * d2)))


def lag_ms(
    raw: np.ndarray, filtered: np.ndarray, times_s: np.ndarray, max_ms: float = 400.0, step_ms: float = 2.0
) -> float:
    """The delay (ms) minimising mean |filtered(t) - raw(t - s)| over the joints that move (> 20 counts)."""
    r = np.asarray(raw, dtype=np.float64)
    f = np.asarray(filtered, dtype=np.float64)
    t = np.asarray(times_s, dtype=np.float64)
    moving = (r.max(axis=0) - r.min(axis=0)) > 20
    if not moving.any() or t.size < 4:
        return 0.0
    r, f = r[:, moving], f[:, moving]
    keep = t >= t[0] + max_ms / 1000.0  # compare where a shifted raw value exists
    if keep.sum() < 3:
        return 0.0
    best_s, best_e = 0.0, math.inf
    for s_ms in np.arange(0.0, max_ms + 1e-9, step_ms):
        ts = t[keep] - s_ms / 1000.0
        shifted = np.stack([np.interp(ts, t, r[:, j]) for j in range(r.shape[1])], axis=1)
        e = float(np.mean(np.abs(f[keep] - shifted)))
        if e < best_e - 1e-12:
            best_s, best_e = s_ms, e
    return best_s
