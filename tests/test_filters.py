"""Jitter filter: vector One Euro equals the scalar reference; it smooths, stays in range, measures lag."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from keyclone.kinematics.filters import (
    MIN_DT_S,
    NoFilter,
    OneEuroConfig,
    OneEuroFilter,
    filter_counts,
    jitter_rms,
    lag_ms,
    make_filter,
)


def alpha(cutoff_hz, dt_s):
    return 1.0 / (1.0 + 1.0 / (2.0 * math.pi * cutoff_hz) / dt_s)


class OneEuroScalar:
    """Reference: the One Euro filter on one value, written out plainly."""

    def __init__(self, config: OneEuroConfig) -> None:
        self.cfg = config
        self.x_hat: float | None = None
        self.dx_hat = 0.0
        self.t_prev: float | None = None

    def push(self, x: float, t_s: float) -> float:
        cfg = self.cfg
        if self.x_hat is None:
            self.x_hat, self.t_prev = float(x), float(t_s)
            return self.x_hat
        dt = t_s - self.t_prev
        if not dt >= MIN_DT_S:  # same (or absurdly close) time stamps: assume the nominal rate
            dt = 1.0 / cfg.default_rate_hz
        self.t_prev = t_s
        dx = (x - self.x_hat) / dt
        a_d = alpha(cfg.d_cutoff_hz, dt)
        self.dx_hat = a_d * dx + (1 - a_d) * self.dx_hat
        cutoff = cfg.min_cutoff_hz + cfg.beta * abs(self.dx_hat)
        a = alpha(cutoff, dt)
        self.x_hat = a * x + (1 - a) * self.x_hat
        return self.x_hat


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.lists(st.floats(0, 4095), min_size=6, max_size=6), min_size=2, max_size=40),
    st.floats(0.1, 10),
    st.floats(0, 0.05),
    st.lists(st.floats(0.0, 0.2), min_size=40, max_size=40),
)
def test_vector_filter_equals_scalar_reference_and_stays_in_range(rows, mc, beta, dts):
    cfg = OneEuroConfig(min_cutoff_hz=mc, beta=beta)
    x = np.array(rows)
    t = np.cumsum(dts[: len(rows)])  # zero steps allowed (same time stamp)
    vec = OneEuroFilter(cfg)
    refs = [OneEuroScalar(cfg) for _ in range(6)]
    for i in range(len(rows)):
        out = vec.push(x[i], t[i])
        ref = [refs[j].push(x[i, j], t[i]) for j in range(6)]
        assert np.allclose(out, ref, rtol=1e-12, atol=1e-9)
        assert np.all(out >= x[: i + 1].min(axis=0) - 1e-9) and np.all(out <= x[: i + 1].max(axis=0) + 1e-9)


def test_filter_reduces_jitter_of_a_noisy_still_pose():
    rng = np.random.default_rng(0)
    t = np.arange(300) / 15
    x = 2000 + rng.normal(0, 15, (300, 6))
    f = filter_counts(x, t)
    assert jitter_rms(f) < 0.5 * jitter_rms(x)
    assert np.abs(f[50:].mean(axis=0) - 2000).max() < 5  # no bias


def test_lag_ms_recovers_a_known_delay():
    t = np.arange(0, 10, 1 / 15)
    sig = 2000 + 300 * np.sin(2 * np.pi * 0.3 * t)[:, None] * np.ones(6)
    delayed = 2000 + 300 * np.sin(2 * np.pi * 0.3 * (t - 0.2))[:, None] * np.ones(6)
    assert lag_ms(sig, delayed, t) == pytest.approx(200, abs=4)
    assert lag_ms(sig, sig, t) == 0.0
    assert lag_ms(np.full((50, 6), 2000.0), np.full((50, 6), 2000.0), t[:50]) == 0.0


def test_jitter_rms_definition():
    x = np.zeros((5, 6))
    x[2, 0] = 6.0  # one spike: second differences 6, -12, 6 on one joint
    assert jitter_rms(x) == pytest.approx(np.sqrt((36 + 144 + 36) / 18))
    assert jitter_rms(x[:2]) == 0.0


def test_make_filter_and_config_validation():
    assert isinstance(make_filter("none"), NoFilter)
    assert np.array_equal(filter_counts(np.ones((3, 6)), np.arange(3.0), "none"), np.ones((3, 6)))
    with pytest.raises(ValueError, match="one-euro"):
        make_filter("kalman")
    for bad in (dict(min_cutoff_hz=0), dict(beta=-1), dict(d_cutoff_hz=float("nan"))):
        with pytest.raises(ValueError):
            OneEuroConfig(**bad)


@pytest.mark.shared_data
def test_filter_reduces_jitter_on_real_msr_data(msr_files):
    from keyclone.kinematics import solve
    from keyclone.source import load

    ratios = []
    for f in [p for p in msr_files if "_s04_" in p.name][:12]:  # held-out subject
        tr = solve(load(f))
        c = tr.counts.astype(float)
        ratios.append(jitter_rms(np.rint(filter_counts(c, tr.times_s))) / max(jitter_rms(c), 1e-9))
    assert np.median(ratios) < 0.8
