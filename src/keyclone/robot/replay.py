"""Replay of a stored action (section 2.3.3): key poses at their recorded intervals, with the continuous bit.

:func:`plan_replay` is pure; :func:`run_replay` drives a backend only through ``SafetyLayer.command(...,
source="replay")`` and measures the run. When a joint goes on to its next key pose is one strategy per
``advance`` mode (docs/replay.md). This module never reads files (``robot.session`` does).
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import asdict, dataclass, field
from typing import IO

import numpy as np

from ..errors import InputError
from ..kinematics.joints import DEG_PER_COUNT, JOINT_NAMES, MAX_COUNTS, MIN_COUNTS, MX28_NO_LOAD_COUNTS_PER_S, N_JOINTS
from .backend import MotorBackend
from .replay_measure import (  # noqa: F401 - the measuring functions, re-exported
    count_standstills,
    interpolate_counts,
    rate_limited,
    speed_feasible,
    tracking_rms_deg,
)
from .safety import SafetyLayer

PUSH_POLICIES = ("same_direction", "always")
ADVANCE_MODES = ("auto", "taken", "joint", "track")


@dataclass(frozen=True)
class ReplayConfig:
    continuous: bool = True  # use the continuous bit (goal pushed beyond the key pose while CB = 1)
    speed_factor: float = 1.0  # > 1 replays faster than recorded, < 1 slower
    push_counts: int = 120  # the CB constant: how far beyond the key pose the goal is pushed (counts)
    push_policy: str = "same_direction"  # push only joints that keep their direction ("always": every moving joint)
    control_period_s: float = 0.02  # one control step (read, decide, command)
    advance: str = "auto"  # one of ADVANCE_MODES; "auto": track with CB, taken without
    arrive_tol_counts: int = 3  # a joint within this of its key pose has taken it
    still_counts: int = 1  # a joint that moved at most this in one control period stands still
    moving_counts: int = 3  # the recorded motion moves when some joint moves more than this in one period
    settle_counts: int = 8  # ... and is more than this short of its key pose (servo compliance, 0.7 deg)
    max_early_s: float = 0.1  # a joint takes a key pose at most this long before its recorded time
    droop_counts: int = 20  # a joint stopped this close to its key pose has taken it (load, backlash)
    max_wait_s: float = 1.0  # give up waiting for a key pose this long after its scheduled time
    start_speed_counts_per_s: float = 600.0  # speed of the unrecorded move to the first key pose
    start_timeout_s: float = 5.0  # longest wait for the first key pose before the clock starts
    track_lead_s: float = 0.05  # advance="track": goal = the key-pose trajectory this far ahead (servo lag; s01-s03)

    def plan(self, kp_counts, kp_t_s) -> ReplayPlan:
        """``plan_replay`` with this config's continuous bit, speed factor and push settings."""
        return plan_replay(kp_counts, kp_t_s, self.continuous, self.speed_factor, self.push_counts, self.push_policy)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.speed_factor) and 0.05 <= self.speed_factor <= 20.0):
            raise ValueError(f"speed_factor must be in [0.05, 20] (20x slower to 20x faster), got {self.speed_factor}")
        if self.push_counts < 0:
            raise ValueError(f"push_counts must be >= 0, got {self.push_counts}")
        if self.push_policy not in PUSH_POLICIES:
            raise ValueError(f"push_policy must be one of {PUSH_POLICIES}, got {self.push_policy!r}")
        if self.advance not in ADVANCE_MODES:
            raise ValueError(f"advance must be one of {ADVANCE_MODES}, got {self.advance!r}")
        if not (np.isfinite(self.control_period_s) and 0.001 <= self.control_period_s <= 1.0):
            raise ValueError(f"control_period_s must be in [0.001, 1.0] s, got {self.control_period_s}")
        if not (0 < self.track_lead_s <= 1.0):
            raise ValueError(f"track_lead_s must be within 0..1 s (> 0), got {self.track_lead_s}")


@dataclass(frozen=True)
class ReplayPlan:
    """Per segment i (key pose i -> i+1); times on the replay clock (0 = first key pose)."""

    keyposes_counts: np.ndarray  # (K, 6) int64, the true key poses
    keyposes_t_s: np.ndarray  # (K,) float64, replay clock (recorded times / speed_factor, from 0)
    target: np.ndarray  # (K-1, 6) int64, true goal of each segment = key pose i+1
    goal: np.ndarray  # (K-1, 6) int64, commanded goal (target pushed by CB where applicable)
    speed_counts_per_s: np.ndarray  # (K-1, 6) float64, |distance| / interval
    direction: np.ndarray  # (K-1, 6) int64, -1 / 0 / +1
    pushed: np.ndarray  # (K-1, 6) bool, goal pushed beyond the target
    cb: np.ndarray  # (K-1,) int64, continuous bit: 1 while any joint moves in the segment
    continuous: bool
    speed_factor: float

    @property
    def n_segments(self) -> int:
        return int(self.target.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.keyposes_t_s[-1])


def plan_replay(
    kp_counts,
    kp_t_s,
    continuous: bool = True,
    speed_factor: float = 1.0,
    push_counts: int = 120,
    push_policy: str = "same_direction",
    max_speed_counts_per_s: float = MX28_NO_LOAD_COUNTS_PER_S,
    deadband_counts: int = 2,
) -> ReplayPlan:
    """Plan the replay of key poses ``kp_counts`` (K, 6) recorded at ``kp_t_s`` (K,): speed = distance /
    (interval / speed_factor), at most the MX-28's; with ``continuous`` a moving joint's goal is pushed
    ``push_counts`` beyond its key pose while CB = 1 (``same_direction``: if it keeps its way), never the last."""
    kp = np.asarray(kp_counts)
    t = np.asarray(kp_t_s, dtype=np.float64).reshape(-1)
    if kp.ndim != 2 or kp.shape[1] != N_JOINTS or kp.shape[0] < 1:
        raise InputError(f"key poses must be (K, {N_JOINTS}) motor counts with K >= 1, got shape {kp.shape}")
    if t.shape != (kp.shape[0],):
        raise InputError(f"need one time per key pose: {kp.shape[0]} key poses, {t.size} times")
    kpf = kp.astype(np.float64)
    if not (np.all(np.isfinite(kpf)) and np.all(np.isfinite(t))):
        raise InputError("key poses and times must be finite (found NaN or inf)")
    if np.any(np.diff(t) < 0):
        i = int(np.argmax(np.diff(t) < 0))
        raise InputError(f"key-pose times must not decrease (key pose {i + 1} at {t[i + 1]} s after {t[i]} s)")
    kpi = np.clip(np.rint(kpf), MIN_COUNTS, MAX_COUNTS).astype(np.int64)  # the safety layer would anyway
    tt = (t - t[0]) / float(speed_factor)
    delta = np.diff(kpi, axis=0)
    interval = np.diff(tt)[:, None]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # inf is clipped to the max speed below
        speed = np.where(interval > 0, np.abs(delta) / interval, max_speed_counts_per_s)
    speed = np.minimum(speed, max_speed_counts_per_s)
    # a change of at most deadband_counts is noise, not motion: such a joint holds (no push, no turn)
    direction = np.where(np.abs(delta) > deadband_counts, np.sign(delta), 0).astype(np.int64)
    moving = direction != 0
    cb = moving.any(axis=1).astype(np.int64)
    pushed = np.zeros_like(moving)
    if continuous and len(delta) > 1:
        pushed[:-1] = moving[:-1] & ((direction[1:] == direction[:-1]) | (push_policy == "always"))
    goal = np.clip(kpi[1:] + np.where(pushed, direction * int(push_counts), 0), MIN_COUNTS, MAX_COUNTS)
    return ReplayPlan(
        keyposes_counts=kpi,
        keyposes_t_s=tt,
        target=kpi[1:],
        goal=goal.astype(np.int64),
        speed_counts_per_s=speed,
        direction=direction,
        pushed=pushed,
        cb=cb,
        continuous=bool(continuous),
        speed_factor=float(speed_factor),
    )


@dataclass
class ReplayReport:
    standstills: int  # runs of >= 1 control period with every joint still while the recording moved
    standstill_s: float  # their total time
    standstills_strict: int  # the same without the turning and settling exemptions
    tracking_rms_deg: float  # measured vs reference, RMS over joints and control steps
    tracking_max_deg: float  # largest single-joint deviation
    tracking_reference: str  # "original trajectory" or "key poses (linear in time)"
    keypose_rms_deg: float  # a floor: key poses linear in time vs the same reference (a perfect servo)
    speed_limited_rms_deg: float  # a floor: the reference through a 55 rpm rate limiter vs itself
    ideal_rms_deg: float  # a floor: the key poses (linear in time) through a 55 rpm rate limiter vs reference
    duration_s: float  # replay clock when the last key pose was taken
    scheduled_s: float  # the recorded duration / speed factor
    commands: int  # goals sent through the safety layer (after the move to the first key pose)
    key_poses: int
    late_key_poses: int  # key poses given up on after max_wait_s
    continuous: bool
    advance: str
    speed_factor: float
    control_period_s: float
    backend: str
    per_joint_rms_deg: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = {k: round(v, 4) if isinstance(v, float) else v for k, v in asdict(self).items()}
        d["per_joint_rms_deg"] = {k: round(v, 4) for k, v in self.per_joint_rms_deg.items()}
        return d


class _Clock:
    """Absolute deadlines for hardware; simulated backends advance by ``update`` instead."""

    def __init__(self, backend: MotorBackend, period_s: float) -> None:
        self.backend, self.period, self.t0, self.k = backend, period_s, time.monotonic(), 0

    def tick(self) -> None:
        self.k += 1
        self.backend.update(self.period)
        if not self.backend.simulated:
            delay = self.t0 + self.k * self.period - time.monotonic()
            if delay > 0:
                time.sleep(delay)


def _move_to_start(backend: MotorBackend, safety: SafetyLayer, plan: ReplayPlan, cfg: ReplayConfig) -> None:
    start = plan.keyposes_counts[0]
    clock = _Clock(backend, cfg.control_period_s)
    prev = np.asarray(backend.read_positions(), dtype=np.int64)
    speeds = np.full(N_JOINTS, cfg.start_speed_counts_per_s)
    for _ in range(max(1, int(np.ceil(cfg.start_timeout_s / cfg.control_period_s)))):
        safety.command(start, speeds, source="replay")
        clock.tick()
        pos = np.asarray(backend.read_positions(), dtype=np.int64)
        err = np.abs(pos - start)
        still = np.all(np.abs(pos - prev) <= cfg.still_counts)
        prev = pos
        # there, or stopped close to it (a loaded servo droops a few counts below its goal)
        if np.all(err <= cfg.arrive_tol_counts) or (still and np.all(err <= cfg.droop_counts)):
            return


class _Steps:
    """What the control loop keeps between steps: each joint's segment (all equal unless advance="joint"),
    the goal and speed in force, the joints whose segment just changed, the key poses given up on."""

    def __init__(self, plan: ReplayPlan, prev: np.ndarray) -> None:
        self.seg, self.fresh = np.zeros(N_JOINTS, dtype=np.int64), np.ones(N_JOINTS, dtype=bool)
        self.goal, self.speed = plan.keyposes_counts[-1].copy(), np.full(N_JOINTS, np.nan)
        self.prev, self.late = prev, 0


class TrackAdvance:
    """advance="track": every step commands the key-pose trajectory's 55 rpm-feasible version
    ``track_lead_s`` ahead of now. With the continuous bit the goal runs on through key poses, pushed
    while the joint keeps its way; without it the goal waits at each key pose until its time (Figure 4)."""

    on_clock = True  # the replay ends no earlier than its duration

    def __init__(self, plan: ReplayPlan, cfg: ReplayConfig) -> None:
        self.plan, self.cfg, dt = plan, cfg, cfg.control_period_s
        self.tg = np.arange(int(np.ceil((plan.duration_s + cfg.track_lead_s + dt) / dt)) + 1) * dt
        kp = plan.keyposes_counts.astype(np.float64)
        self.traj = speed_feasible(self.tg, plan.keyposes_t_s, kp, MX28_NO_LOAD_COUNTS_PER_S)

    def _segment_at(self, t: float) -> int:
        return int(np.searchsorted(self.plan.keyposes_t_s, t + 1e-9, side="right")) - 1

    def advance(self, st: _Steps, t: float, pos) -> None:
        st.seg[:] = min(self.plan.n_segments, self._segment_at(t))

    def start(self, backend, safety, clock) -> None:
        """From rest a servo needs a period or two to get going: the track starts two control periods
        before the clock (the recording held at its first pose before 0), so at t = 0 the arm is under way."""
        if not self.plan.n_segments:
            return
        p0 = np.asarray(backend.read_positions(), dtype=np.int64)
        for k in (2, 1):
            goal, speed = self.goal(-k * self.cfg.control_period_s, p0, prev=p0)
            safety.command(goal, speed, source="replay")
            clock.tick()
            p0 = np.asarray(backend.read_positions(), dtype=np.int64)

    def command(self, st: _Steps, t: float, pos) -> None:
        st.goal[:], st.speed[:] = self.goal(t, pos, st.prev)
        st.fresh[:] = False

    def goal(self, t: float, pos, prev=None) -> tuple[np.ndarray, np.ndarray]:
        """(goal counts, speeds) at time ``t`` for measured ``pos`` (``prev``: the step before; None = no guard)."""
        plan, cfg = self.plan, self.cfg
        dt = cfg.control_period_s
        ahead = t + cfg.track_lead_s  # the same instant for every joint
        if plan.n_segments and not plan.continuous:  # without the CB the goal waits at the key pose
            s_ = min(plan.n_segments - 1, max(0, self._segment_at(t)))
            ahead = min(ahead, float(plan.keyposes_t_s[s_ + 1]))
        g, g2 = interpolate_counts(self.tg, self.traj, [ahead, ahead + dt])  # the tracked point now and a period on
        goal = g.copy()
        if plan.continuous and cfg.push_counts > 0:
            # a joint still moving the same way one period later has its goal pushed push_counts further
            d = np.where(np.abs(g2 - g) > 0.5, np.sign(g2 - g), 0.0) * (np.sign(g - pos) == np.sign(g2 - g))
            goal = g + d * cfg.push_counts
        speed = np.clip(np.abs(g - pos) / cfg.track_lead_s, 1.0, MX28_NO_LOAD_COUNTS_PER_S)
        if plan.continuous and prev is not None and plan.n_segments:
            # keep-moving guard: while the recorded motion moves, the joint it moves most is never commanded
            # to crawl (a foresighted goal turns or settles early; a slow crawl sampled once a period looks
            # stopped): its goal is pushed on the foresighted trajectory's way (the recording's where that holds)
            t0 = max(t, 0.0)  # before the clock starts (the run-up): the recording's first period
            r0, r1 = interpolate_counts(plan.keyposes_t_s, plan.keyposes_counts, [t0, t0 + dt])
            r = r1 - r0
            crawl_c = cfg.still_counts + 2
            if np.max(np.abs(r)) > cfg.moving_counts and t + dt < plan.duration_s:
                j = int(np.argmax(np.abs(r)))
                step = g2[j] - g[j]
                way = np.sign(step) if abs(step) >= 0.5 else np.sign(r[j])
                if speed[j] * dt < crawl_c:
                    goal[j] = pos[j] + way * max(cfg.push_counts, abs(g[j] - pos[j]))
                    speed[j] = min(max(speed[j], crawl_c / dt), MX28_NO_LOAD_COUNTS_PER_S)
        return np.clip(np.rint(goal), MIN_COUNTS, MAX_COUNTS).astype(np.int64), speed


class TakenAdvance:
    """advance="taken": the next key pose once every joint has taken this one (the paper's robot without
    the CB). A joint has taken its key pose when it passed a pushed one going its way, came within
    ``arrive_tol_counts`` of it (moving, or its time come), or stopped within ``droop_counts`` of it once
    its time has come -- never more than ``max_early_s`` before its recorded time."""

    on_clock = False

    def __init__(self, plan: ReplayPlan, cfg: ReplayConfig) -> None:
        self.plan, self.cfg = plan, cfg

    def start(self, backend, safety, clock) -> None:
        pass

    def command(self, st: _Steps, t: float, pos) -> None:
        """The planned goal of each joint whose segment changed, at the speed that covers what is left to
        the key pose in the time left (a late segment catches up)."""
        plan, K, dt = self.plan, self.plan.n_segments, self.cfg.control_period_s
        for j in np.flatnonzero(st.fresh):
            s_j = int(st.seg[j])
            if s_j >= K:
                st.goal[j] = plan.keyposes_counts[-1, j]
                st.speed[j] = plan.speed_counts_per_s[-1, j] if K else np.nan
                continue
            st.goal[j] = plan.goal[s_j, j]
            left = plan.keyposes_t_s[s_j + 1] - t
            dist = abs(float(plan.target[s_j, j] - pos[j]))
            v = plan.speed_counts_per_s[s_j, j]
            st.speed[j] = max(dist / left, 1.0) if left > dt else max(dist / dt, v)
        st.fresh[:] = False

    def reach(self, st: _Steps, s_, target, moving):
        return self.cfg.arrive_tol_counts

    def step(self, st: _Steps, taken, timeout, active):
        """Which joints go on (None: none); counts the key poses given up on."""
        if np.all(taken | ~active):
            return active
        if np.any(timeout & active):
            st.late += 1
            return active
        return None

    def advance(self, st: _Steps, t: float, pos) -> None:
        plan, cfg = self.plan, self.cfg
        K, dt, tol = plan.n_segments, cfg.control_period_s, cfg.arrive_tol_counts
        cols = np.arange(N_JOINTS)
        while (active := st.seg < K).any():
            s_ = np.minimum(st.seg, K - 1)
            target = plan.target[s_, cols]
            end_t = plan.keyposes_t_s[s_ + 1]
            due = t + dt > end_t + 1e-9  # its time comes before the next control step
            moving = plan.direction[s_, cols] != 0
            near = np.abs(pos - target) <= self.reach(st, s_, target, moving)
            d_seg = plan.direction[s_, cols]
            passed = plan.pushed[s_, cols] & (d_seg * (pos - target) >= -tol) & (d_seg * (pos - st.prev) >= 0)
            # a loaded servo may stop a little short of its goal (gravity droop, backlash)
            stopped = (np.abs(pos - st.prev) <= cfg.still_counts) & (np.abs(pos - target) <= cfg.droop_counts)
            soon = t + dt > end_t - cfg.max_early_s  # tiny segments must not collapse
            taken = soon & (passed | (near & (due | moving)) | (stopped & due))
            step = self.step(st, taken, t > end_t + cfg.max_wait_s, active)
            if step is None:
                break
            st.seg = st.seg + step
            st.fresh |= step


class JointAdvance(TakenAdvance):
    """advance="joint": each joint goes on by itself once it took its key pose (the paper's per-motor
    "check", as ROBOTIS's OP3 action module plays motion pages); a moving joint within one control
    period of its key pose has reached it (it turns or stops there rather than creeping in), never
    cutting more than half of the next segment."""

    def reach(self, st: _Steps, s_, target, moving):
        plan, cfg, K = self.plan, self.cfg, self.plan.n_segments
        cols = np.arange(N_JOINTS)
        nxt = np.minimum(s_ + 1, K - 1)
        after = np.where(s_ + 1 < K, np.abs(plan.target[nxt, cols] - target), np.inf)
        v_seg = np.where(st.fresh, plan.speed_counts_per_s[s_, cols], np.nan_to_num(st.speed))
        lead = np.minimum(v_seg * cfg.control_period_s, 0.5 * after)
        return np.where(moving, np.maximum(cfg.arrive_tol_counts, lead), cfg.arrive_tol_counts)

    def step(self, st: _Steps, taken, timeout, active):
        st.late += int(np.sum(timeout & active & ~taken))
        step = active & (taken | timeout)
        return step if step.any() else None


ADVANCES = {"taken": TakenAdvance, "joint": JointAdvance, "track": TrackAdvance}


def run_replay(
    backend: MotorBackend,
    safety: SafetyLayer,
    plan: ReplayPlan,
    config: ReplayConfig | None = None,
    *,
    reference_counts=None,
    reference_t_s=None,
    log_positions: IO[str] | None = None,
    go_to_start: bool = True,
) -> ReplayReport:
    """Play ``plan`` on a connected backend through ``safety``; measure it: standstills against the plan, the
    tracking error against ``reference_counts`` (N, 6) at ``reference_t_s`` (the demonstration on its clock;
    without it, the key poses linear in time). ``log_positions``: one JSON line ``{"t", "counts"}`` a step."""
    cfg = config or ReplayConfig(continuous=plan.continuous, speed_factor=plan.speed_factor)
    if cfg.continuous != plan.continuous or not np.isclose(cfg.speed_factor, plan.speed_factor):
        raise ValueError(
            "config and plan disagree on the continuous bit or the speed factor; make the plan with config.plan(...)"
        )
    if cfg.advance == "auto":  # with CB time-aligned foresighted goals; without, the paper's pose by pose
        cfg = dataclasses.replace(cfg, advance="track" if plan.continuous else "taken")
    if reference_counts is not None:
        rc = np.asarray(reference_counts, dtype=np.float64)
        rt = np.asarray(reference_t_s, dtype=np.float64).reshape(-1)
        if rc.ndim != 2 or rc.shape[1] != N_JOINTS or rt.shape != (rc.shape[0],) or len(rt) < 1:
            raise InputError(f"reference must be (N, {N_JOINTS}) counts with N times")
        reference = ((rt - rt[0]) / plan.speed_factor, rc, "original trajectory")
    else:
        reference = (plan.keyposes_t_s, plan.keyposes_counts.astype(np.float64), "key poses (linear in time)")
    if go_to_start:
        _move_to_start(backend, safety, plan, cfg)
    commands0 = safety.stats.commands
    dt, K = cfg.control_period_s, plan.n_segments
    clock = _Clock(backend, dt)
    mode = ADVANCES[cfg.advance](plan, cfg)
    mode.start(backend, safety, clock)
    st = _Steps(plan, np.asarray(backend.read_positions(), dtype=np.int64))
    final, tol = plan.keyposes_counts[-1], cfg.arrive_tol_counts
    last_sent: tuple | None = None
    ts: list[float] = []
    meas: list[np.ndarray] = []
    done_t: float | None = None if K > 0 else 0.0
    max_steps = int(np.ceil((plan.duration_s + (K + 1) * cfg.max_wait_s + 1.0) / dt)) + 2
    for k in range(max_steps):
        t = k * dt
        pos = np.asarray(backend.read_positions(), dtype=np.int64)
        ts.append(t)
        meas.append(pos)
        if log_positions is not None:
            log_positions.write(json.dumps({"t": round(t, 6), "counts": [int(c) for c in pos]}) + "\n")
        if done_t is not None:
            break
        mode.advance(st, t, pos)
        if np.all(st.seg >= K) and not (mode.on_clock and t + 1e-9 < plan.duration_s):
            still = np.all(np.abs(pos - st.prev) <= cfg.still_counts)
            if (
                np.all(np.abs(pos - final) <= tol)
                or t > plan.duration_s + cfg.max_wait_s
                or (still and np.all(np.abs(pos - final) <= cfg.droop_counts) and t + 0.5 * dt >= plan.duration_s)
            ):
                done_t = t
        mode.command(st, t, pos)
        speed = None if np.all(np.isnan(st.speed)) else np.where(np.isnan(st.speed), 0.0, st.speed)
        key = (tuple(int(g) for g in st.goal), None if speed is None else tuple(np.round(speed, 3)))
        if key != last_sent or not np.array_equal(safety.last_command, st.goal):
            safety.command(st.goal, speed, source="replay")
            last_sent = key
        st.prev = pos
        clock.tick()
    if done_t is None:
        done_t = ts[-1]
        st.late += 1
    t_arr, m_arr, (rt, rc, ref_name) = np.asarray(ts), np.asarray(meas), reference
    rec_c, rec_t = plan.keyposes_counts, plan.keyposes_t_s
    thresholds = (cfg.still_counts, cfg.moving_counts, cfg.droop_counts)
    n_still, still_s = count_standstills(
        t_arr, m_arr, rec_t, rec_c, *thresholds, reversal_exempt=True, settle_counts=cfg.settle_counts
    )
    n_strict, _ = count_standstills(t_arr, m_arr, rec_t, rec_c, *thresholds, reversal_exempt=False, settle_counts=0)
    ref_at = interpolate_counts(rt, rc, t_arr)
    err = (m_arr - ref_at) * DEG_PER_COUNT

    def rms_deg(x) -> float:
        return float(np.sqrt(np.mean((x - ref_at) ** 2)) * DEG_PER_COUNT)

    return ReplayReport(
        standstills=n_still,
        standstill_s=still_s,
        standstills_strict=n_strict,
        tracking_rms_deg=float(np.sqrt(np.mean(err**2))),
        tracking_max_deg=float(np.max(np.abs(err))) if err.size else 0.0,
        tracking_reference=ref_name,
        keypose_rms_deg=rms_deg(interpolate_counts(rec_t, rec_c, t_arr)),
        speed_limited_rms_deg=rms_deg(rate_limited(t_arr, rt, rc, MX28_NO_LOAD_COUNTS_PER_S)),
        ideal_rms_deg=rms_deg(rate_limited(t_arr, rec_t, rec_c, MX28_NO_LOAD_COUNTS_PER_S)),
        duration_s=float(done_t),
        scheduled_s=plan.duration_s,
        commands=safety.stats.commands - commands0,
        key_poses=int(rec_c.shape[0]),
        late_key_poses=st.late,
        continuous=plan.continuous,
        advance=cfg.advance,
        speed_factor=plan.speed_factor,
        control_period_s=cfg.control_period_s,
        backend=getattr(backend, "name", type(backend).__name__),
        per_joint_rms_deg={name: float(np.sqrt(np.mean(err[:, j] ** 2))) for j, name in enumerate(JOINT_NAMES)},
    )
