"""Replay planner (pure) and runner: the continuous bit, standstills, tracking error."""

from __future__ import annotations

import json

import numpy as np
import pytest

from keyclone.errors import InputError
from keyclone.kinematics.joints import MAX_COUNTS, MIN_COUNTS, angles_to_counts_float, clamp_counts
from keyclone.robot.backend import MotorBackend
from keyclone.robot.replay import (
    ReplayConfig,
    count_standstills,
    interpolate_counts,
    plan_replay,
    run_replay,
    tracking_rms_deg,
)
from keyclone.robot.safety import SafetyLayer

KP = np.array(
    [
        [2048, 2048, 2048, 2048, 2048, 2048],
        [2148, 2048, 2248, 2048, 2048, 1948],
        [2248, 2048, 2448, 2048, 2048, 1998],
        [2148, 2048, 2648, 2048, 2048, 1998],
    ]
)
KT = np.array([0.0, 1.0, 2.0, 2.5])


def every_5th(n: int) -> np.ndarray:
    """Every 5th frame as a key pose, first and last included."""
    return np.unique(np.r_[np.arange(0, n, 5), n - 1])


def test_speed_is_distance_over_time():
    p = plan_replay(KP, KT, continuous=False)
    np.testing.assert_allclose(p.speed_counts_per_s[0], [100, 0, 200, 0, 0, 100])
    np.testing.assert_allclose(p.speed_counts_per_s[2], [200, 0, 400, 0, 0, 0])
    np.testing.assert_array_equal(p.goal, p.target)
    assert not p.pushed.any()


def test_speed_factor_scales_time_and_speed():
    p = plan_replay(KP, KT + 10.0, continuous=False, speed_factor=2.0)
    np.testing.assert_allclose(p.keyposes_t_s, KT / 2)
    np.testing.assert_allclose(p.speed_counts_per_s[0], [200, 0, 400, 0, 0, 200])


def test_continuous_bit_pushes_only_same_direction_and_never_the_last():
    p = plan_replay(KP, KT, continuous=True, push_counts=50)
    # joint 0: up, up, down -> pushed in segment 0 only; joint 2: up, up, up -> 0 and 1
    # joint 5: down, up, still -> never pushed (reversal); last segment never pushed
    np.testing.assert_array_equal(p.pushed[:, 0], [True, False, False])
    np.testing.assert_array_equal(p.pushed[:, 2], [True, True, False])
    np.testing.assert_array_equal(p.pushed[:, 5], [False, False, False])
    assert p.goal[0, 0] == 2148 + 50 and p.goal[1, 2] == 2448 + 50
    np.testing.assert_array_equal(p.goal[-1], KP[-1])
    np.testing.assert_array_equal(p.cb, [1, 1, 1])


def test_push_always_policy_and_cb_zero_when_nothing_moves():
    kp = np.vstack([KP[:2], KP[1:2], KP[2:3]])
    p = plan_replay(kp, [0, 1, 2, 3], continuous=True, push_policy="always", push_counts=10)
    assert p.cb.tolist() == [1, 0, 1]
    assert not p.pushed[1].any()  # CB = 0: no push
    assert p.pushed[0, 5]  # moving joint pushed even though it stops next


def test_pushed_goal_is_clipped_to_table6():
    kp = np.array([[2048] * 6, [2048, 2048, 4000, 2048, 2048, 2048], [2048, 2048, 4090, 2048, 2048, 2048]])
    p = plan_replay(kp, [0, 1, 2], push_counts=500)
    assert np.all((p.goal >= MIN_COUNTS) & (p.goal <= MAX_COUNTS))
    assert p.goal[0, 2] == MAX_COUNTS[2]


@pytest.mark.parametrize(
    "kp,t",
    [
        (np.zeros((3, 5)), [0, 1, 2]),
        (np.full((3, 6), 2048), [0, 1]),
        (np.full((3, 6), 2048), [0, 2, 1]),
        (np.array([[2048] * 5 + [np.nan]] * 2), [0, 1]),
    ],
)
def test_bad_input_is_input_error(kp, t):
    with pytest.raises(InputError):
        plan_replay(kp, t)


def test_count_standstills_reference_cases():
    t = np.arange(10) * 0.1
    ref = np.zeros((10, 6))
    ref[:, 0] = np.arange(10) * 10.0  # recording moves all the time
    meas = ref.copy()
    meas[4:, 0] = [40, 40, 40, 50, 60, 70]  # the replay stops for 2 periods
    n, s = count_standstills(t, meas, t, ref, still_counts=1)
    assert n == 1 and s == pytest.approx(0.2)
    assert count_standstills(t, ref, t, ref)[0] == 0
    # the recording itself stands still: not a standstill of the replay
    assert count_standstills(t, np.zeros((10, 6)), t, np.zeros((10, 6)))[0] == 0


def test_tracking_rms_and_interpolation():
    rt = np.array([0.0, 1.0])
    rc = np.array([[0.0] * 6, [100.0] * 6])
    np.testing.assert_allclose(interpolate_counts(rt, rc, [0.5, 2.0])[:, 0], [50, 100])
    meas = interpolate_counts(rt, rc, [0, 0.5, 1.0]) + 10
    assert tracking_rms_deg([0, 0.5, 1.0], meas, rt, rc) == pytest.approx(10 * 360 / 4096)


class PointServo(MotorBackend):
    """Test double: a servo that approaches its goal at the commanded speed and, like a
    proportional controller, slows down in the last ``tau * speed`` of the way."""

    name = "point"

    def __init__(self, tau_s=0.06):
        super().__init__()
        self.tau = tau_s
        self.pos = np.full(6, 2048.0)
        self.goal = self.pos.copy()
        self.speed = np.full(6, 3000.0)

    def connect(self):
        self._connected = True

    def disconnect(self, *, torque_off=False):
        self._connected = False

    def write_goals(self, counts, speeds_counts_per_s=None):
        self.goal = np.asarray(counts, dtype=float)
        self.speed = np.full(6, 3000.0) if speeds_counts_per_s is None else np.asarray(speeds_counts_per_s, float)

    def read_positions(self):
        return np.rint(self.pos).astype(np.int64)

    def update(self, dt_s):
        for _ in range(10):
            e = self.goal - self.pos
            self.pos += np.clip(e / self.tau, -self.speed, self.speed) * dt_s / 10


def _wave(seconds=6.0, fps=15):
    t = np.arange(0, seconds, 1 / fps)
    ang = np.zeros((len(t), 6))
    ang[:, 2] = 20 + 60 * t / seconds  # left pitch keeps rising
    ang[:, 5] = 60 + 40 * np.sin(2 * np.pi * 0.4 * t)
    ang[:, 3] = 45 + 35 * np.sin(2 * np.pi * 0.5 * t)
    counts, _ = clamp_counts(angles_to_counts_float(ang))
    return t, counts


def _replay(backend, cb, **cfg):
    t, counts = _wave()
    idx = every_5th(len(t))
    plan = plan_replay(counts[idx], t[idx], continuous=cb)
    backend.connect()
    safety = SafetyLayer(backend)
    rep = run_replay(
        backend, safety, plan, ReplayConfig(continuous=cb, **cfg), reference_counts=counts, reference_t_s=t
    )
    return rep, safety


def test_continuous_bit_removes_standstills_on_a_servo_double():
    on, s_on = _replay(PointServo(), True)
    off, _ = _replay(PointServo(), False)
    assert on.standstills == 0
    assert off.standstills > 0
    assert on.tracking_rms_deg < off.tracking_rms_deg
    assert on.tracking_reference == "original trajectory"
    assert s_on.stats.by_source.get("replay", 0) >= on.commands > 0
    assert on.late_key_poses == 0


def test_replay_log_positions(tmp_path):
    path = tmp_path / "pos.jsonl"
    with open(path, "w") as f:
        t, counts = _wave(2.0)
        idx = every_5th(len(t))
        plan = plan_replay(counts[idx], t[idx])
        b = PointServo()
        b.connect()
        rep = run_replay(b, SafetyLayer(b), plan, log_positions=f)
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    assert len(lines) >= rep.duration_s / 0.02
    assert set(lines[0]) == {"t", "counts"} and len(lines[0]["counts"]) == 6
    assert lines[1]["t"] == pytest.approx(0.02)
    assert rep.tracking_reference.startswith("key poses")


def test_turning_joint_is_not_a_standstill_but_a_real_stop_is():
    t = np.arange(8) * 0.02
    plan = np.zeros((8, 6))
    plan[:, 0] = [0, 10, 20, 30, 20, 10, 0, -10]
    turn = plan.copy()
    turn[:, 0] = [0, 10, 20, 24, 24, 14, 4, -6]  # turns between samples 3 and 4
    assert count_standstills(t, turn, t, plan)[0] == 0
    assert count_standstills(t, turn, t, plan, reversal_exempt=False)[0] == 1
    stop = plan.copy()
    stop[:, 0] = [0, 10, 20, 24, 24, 24, 14, 4]  # stands still for two periods at the turn
    assert count_standstills(t, stop, t, plan)[0] == 1


def test_settling_into_a_key_pose_is_not_a_standstill():
    t = np.arange(10) * 0.02
    kp_t = np.array([0.0, 0.1, 0.3])
    kp = np.zeros((3, 6))
    kp[1:, 0] = 50.0  # 10 counts a period toward 50, then a pause there
    meas = np.zeros((10, 6))
    meas[:, 0] = [0, 10, 20, 30, 44, 44, 44, 44, 44, 44]  # settles 6 counts short (droop)
    assert count_standstills(t, meas, kp_t, kp, settle_counts=0, final_tol_counts=0)[0] == 1
    assert count_standstills(t, meas, kp_t, kp, settle_counts=8, final_tol_counts=0)[0] == 0
    meas[:, 0] = [0, 10, 20, 20, 20, 30, 40, 50, 50, 50]  # a real stop on the way is still one
    assert count_standstills(t, meas, kp_t, kp, settle_counts=8, final_tol_counts=0)[0] == 1


def test_config_and_plan_must_agree():
    cfg = ReplayConfig(continuous=False, speed_factor=2.0)
    plan = cfg.plan(KP, KT)
    assert not plan.continuous and plan.speed_factor == 2.0
    b = PointServo()
    b.connect()
    with pytest.raises(ValueError, match="disagree"):
        run_replay(b, SafetyLayer(b), plan_replay(KP, KT, continuous=True), cfg)


# -- time-aligned goals (advance="track") and the 55 rpm-feasible trajectory -------------------
def test_speed_feasible_is_feasible_and_beats_the_causal_limiter():
    from keyclone.robot.replay import rate_limited, speed_feasible

    t = np.arange(0.0, 1.0 + 1e-9, 0.02)
    kt = np.array([0.0, 0.4, 0.5, 1.0])
    kp = np.repeat(np.array([[2048], [2048], [2900], [2048]]), 6, axis=1).astype(np.float64)
    kp[:, 0] = 2048.0  # a joint that never moves stays exactly where it is
    vmax = 3000.0
    y = speed_feasible(t, kt, kp, vmax)
    ref = interpolate_counts(kt, kp, t)
    assert np.all(np.abs(np.diff(y, axis=0)) <= vmax * 0.02 + 1e-6)
    np.testing.assert_allclose(y[:, 0], 2048.0)
    causal = rate_limited(t, kt, kp, vmax)
    backward = rate_limited((1.0 - t)[::-1], (1.0 - kt)[::-1], kp[::-1], vmax)[::-1]
    both = 0.5 * (causal + backward)
    assert np.all(np.abs(np.diff(both, axis=0)) <= vmax * 0.02 + 1e-6)  # another feasible candidate
    err = lambda z: float(np.sum((z - ref) ** 2))  # noqa: E731
    assert err(y) <= err(causal) + 1e-6 and err(y) <= err(both) + 1e-6
    assert err(y) < 0.5 * err(causal)  # foresight: it starts the too-fast move early
    slow = kp.copy()
    slow[2] = 2100.0  # within the limit: the trajectory itself
    np.testing.assert_allclose(speed_feasible(t, kt, slow, vmax), interpolate_counts(kt, slow, t), atol=1e-9)


def test_track_goal_leads_with_cb_and_stops_at_the_key_pose_without():
    from keyclone.robot.replay import TrackAdvance

    kt = np.array([0.0, 0.5, 1.0])
    base = (MIN_COUNTS + MAX_COUNTS) // 2 - 250
    kp = base + np.array([[0], [250], [500]])
    for cb in (True, False):
        cfg = ReplayConfig(continuous=cb, advance="track", track_lead_s=0.1)
        plan = cfg.plan(kp, kt)
        track = TrackAdvance(plan, cfg)
        push = cfg.push_counts if cb else 0  # the CB pushes a joint that keeps its way push_counts on
        goal, speed = track.goal(0.2, base + 100)
        np.testing.assert_array_equal(goal, base + 150 + push)  # the trajectory 0.1 s ahead
        np.testing.assert_allclose(speed, 500.0)  # there on time: 50 counts in 0.1 s
        goal, speed = track.goal(0.45, base + 225)
        # with the CB the goal runs on past the key pose at 0.5 s; without, it waits there
        np.testing.assert_array_equal(goal, base + (275 + push if cb else 250))
        goal, speed = track.goal(0.95, base + 490)
        np.testing.assert_array_equal(goal, base + 500)  # the last key pose: never pushed past it
    with pytest.raises(ValueError):
        ReplayConfig(track_lead_s=0.0)


def test_track_replay_commands_every_step_through_the_safety_layer():
    t, counts = _wave(3.0)
    idx = every_5th(len(t))
    cfg = ReplayConfig(advance="track")
    plan = cfg.plan(counts[idx], t[idx])
    b = PointServo()
    b.connect()
    safety = SafetyLayer(b)
    rep = run_replay(b, safety, plan, cfg, reference_counts=counts, reference_t_s=t)
    assert rep.advance == "track" and rep.standstills == 0
    off, _ = _replay(PointServo(), True)  # the default (per-joint advance) on the same servo
    assert rep.tracking_rms_deg < off.tracking_rms_deg + 1.0
    assert rep.commands >= 0.8 * plan.duration_s / cfg.control_period_s  # a fresh goal nearly every step
    assert abs(rep.duration_s - rep.scheduled_s) < 0.5


# -- foresight (speed_feasible) and the keep-moving guard ------------------------------------
def speed_feasible_reference(t_s, ref_t_s, ref_counts, vmax: float) -> np.ndarray:
    """The oracle: one dense bounded least-squares problem over the whole trajectory per joint,
    y = y0 + cumsum(d) with |d_k| <= vmax * dt_k (O(n^2) memory: short motions only)."""
    from scipy.optimize import lsq_linear

    t = np.asarray(t_s, dtype=np.float64)
    ref = interpolate_counts(ref_t_s, ref_counts, t)
    lim = vmax * np.diff(t)
    n = len(t)
    a = np.hstack([np.ones((n, 1)), np.tril(np.ones((n, n - 1)), -1)])
    bounds = (np.concatenate([[-np.inf], -lim]), np.concatenate([[np.inf], lim]))
    out = ref.copy()
    for j in range(ref.shape[1]):
        if np.any(np.abs(np.diff(ref[:, j])) > lim + 1e-9):
            out[:, j] = a @ lsq_linear(a, ref[:, j], bounds=bounds, method="bvls").x
    return out


def test_speed_feasible_matches_its_reference_and_is_always_feasible():
    from keyclone.robot.replay import MX28_NO_LOAD_COUNTS_PER_S as vmax
    from keyclone.robot.replay import speed_feasible

    rng = np.random.default_rng(7)
    for trial in range(6):
        dur = float(rng.uniform(1.0, 6.0))
        kt = np.sort(np.concatenate([[0.0, dur], rng.uniform(0, dur, int(rng.integers(3, 25)))]))
        kc = np.clip(2048 + np.cumsum(rng.normal(0, 250, (len(kt), 6)), axis=0), MIN_COUNTS, MAX_COUNTS)
        t = np.arange(0.0, dur, 0.02)
        fast = speed_feasible(t, kt, kc, vmax)
        ref = speed_feasible_reference(t, kt, kc, vmax)
        lim = vmax * np.diff(t)[:, None] + 1e-6
        assert np.all(np.abs(np.diff(fast, axis=0)) <= lim), trial
        assert np.all(np.abs(np.diff(ref, axis=0)) <= lim), trial
        np.testing.assert_allclose(fast, ref, atol=0.05)  # the same least-squares answer
    # a motion the servo can follow is returned unchanged
    kt = np.array([0.0, 1.0, 2.0])
    kc = np.array([[2000] * 6, [2300] * 6, [2100] * 6], dtype=float)
    t = np.arange(0.0, 2.0, 0.02)
    np.testing.assert_allclose(speed_feasible(t, kt, kc, vmax), interpolate_counts(kt, kc, t))


def test_speed_feasible_handles_a_long_action_without_a_dense_problem():
    from keyclone.robot.replay import MX28_NO_LOAD_COUNTS_PER_S as vmax
    from keyclone.robot.replay import speed_feasible

    rng = np.random.default_rng(3)
    kt = np.arange(0.0, 300.0, 0.1)  # five minutes: the dense reference would need 15,000^2 floats
    kc = np.clip(2048 + np.cumsum(rng.normal(0, 150, (len(kt), 6)), axis=0), MIN_COUNTS, MAX_COUNTS)
    t = np.arange(0.0, 300.0, 0.02)
    y = speed_feasible(t, kt, kc, vmax)
    assert y.shape == (len(t), 6) and np.all(np.isfinite(y))
    assert np.all(np.abs(np.diff(y, axis=0)) <= vmax * 0.02 + 1e-6)
    # it stays close where the motion was feasible: most samples are the reference itself
    assert np.mean(np.all(np.abs(y - interpolate_counts(kt, kc, t)) < 1e-6, axis=1)) > 0.3


def test_default_replay_never_stands_still_where_foresight_turns_early():
    """A too-fast jump followed by a slow creep the same way: the foresighted goal starts the
    jump early and arrives early, so it would wait while the recording still creeps on; the
    keep-moving guard keeps the arm going, and the default (track) has no standstill."""
    base = 1900
    kt = np.array([0.0, 0.5, 0.6, 1.4, 2.0])
    col = np.array([base, base, base + 180, base + 300, base + 300])  # 180 counts in 0.1 s: too fast
    kp = np.tile(col[:, None], (1, 6))
    kp[:, 1:] = 2048
    cfg = ReplayConfig()
    plan = cfg.plan(kp, kt)
    b = PointServo()
    b.connect()
    rep = run_replay(b, SafetyLayer(b), plan, cfg)
    assert rep.advance == "track"
    assert rep.standstills == 0
