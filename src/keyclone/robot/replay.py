"""Replay of a stored action: key poses at their recorded intervals, with the continuous bit.

Section 2.3.3 of the paper. Between two key poses every joint moves at
``speed = distance / time`` over the recorded interval. Without help a servo slows down
and stops at each key pose (Figure 4). The *continuous bit* (CB) fixes that (Figure 7):
CB = 1 while any joint is moving; then the goal of a moving joint is pushed a constant
(``push_counts``) beyond the key pose in its direction of motion, so the motor keeps its
speed, and once the key pose is *taken* (reached or passed) the goal is set to the true
next key pose -- or, at the last key pose or a reversal, to the true key pose itself.

Two parts:

- :func:`plan_replay` -- pure: key poses and times in, a :class:`ReplayPlan` out (per
  segment goals, speeds, CB bits; :meth:`ReplayPlan.step_schedule` expands it to
  per-control-step goals and speeds for a timed, open-loop run).
- :func:`run_replay` -- drives a backend through ``SafetyLayer.command(..., source="replay")``
  (never the backend directly) and returns a :class:`ReplayReport`: standstills, tracking
  error against the demonstration's original trajectory (or, if not given, the key poses
  linear in time), two floors (what a perfect servo / an ideal 55 rpm MX-28 could do),
  duration, commands.

When does a joint go on to its next key pose (``advance``)? ``"joint"``: each joint by
itself, once it has *taken* its key pose -- passed a pushed one going its way, or come
within one control period of a turn or stop (cutting at most half of the next segment),
or stopped within ``droop_counts`` of it once its time has come -- never more than
``max_early_s`` before its recorded time (the paper's per-motor "check"; ROBOTIS's OP3
action module does the same for motion pages). ``"taken"``: the whole pose first, every
joint arrived (the paper's robot without the CB). ``"timed"``: on the clock, open loop.
``"track"``: time-aligned goals -- every control step commands the key-pose trajectory
``track_lead_s`` ahead of now (leading the servo by its lag), optionally its 55 rpm-feasible
version (:func:`speed_feasible`, ``track_anticipate``); with the CB the goal runs on through
key poses, without it it waits at each key pose until its time.
``"auto"`` (default): track with the CB (foresighted, its goal pushed ``push_counts`` on in
the direction of motion while the joint keeps going that way, and a keep-moving guard: while
the recording moves, the joint it moves most never crawls), taken without (the paper's robot
without the CB). ``"joint"`` is the paper's continuous bit to the letter, key pose by key pose
(docs/benchmarks/replay.md compares them). In the key-pose modes each segment's speed is the
time left to its scheduled end into the distance left (``lock_schedule``), so the replay
keeps the recording's clock.

This module never sends a goal around the safety layer and never reads files: the CLI
(``keyclone.cli.replay``) loads actions and recordings.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import asdict, dataclass, field
from typing import IO

import numpy as np

from ..errors import InputError
from ..kinematics.joints import DEG_PER_COUNT, JOINT_NAMES, MAX_COUNTS, MIN_COUNTS, N_JOINTS
from .backend import MotorBackend
from .replay_measure import (  # the measuring functions live there; re-exported from here
    count_standstills,
    interpolate_counts,
    rate_limited,
    speed_feasible,
    speed_feasible_reference,
    tracking_rms_deg,
)
from .safety import SafetyLayer

PUSH_POLICIES = ("same_direction", "always")
MX28_NO_LOAD_COUNTS_PER_S = 55.0 * 4096 / 60.0  # 55 rpm at 12 V (ROBOTIS e-manual, MX-28)
ADVANCE_MODES = ("auto", "taken", "joint", "timed", "track")
TRACK_SPEEDS = ("arrive", "max")


@dataclass(frozen=True)
class ReplayConfig:
    continuous: bool = True  # use the continuous bit (goal pushed beyond the key pose while CB = 1)
    speed_factor: float = 1.0  # > 1 replays faster than recorded, < 1 slower
    push_counts: int = 120  # the CB constant: how far beyond the key pose the goal is pushed (counts)
    push_policy: str = "same_direction"  # push only joints that keep their direction ("always": every moving joint)
    control_period_s: float = 0.02  # one control step (read, decide, command)
    advance: str = "auto"  # "taken": next key pose once every joint took this one; "joint": each joint
    #                         on its own; "timed": on the clock; "track": time-aligned goals;
    #                         "auto": track with CB, taken without
    arrive_tol_counts: int = 3  # a joint within this of its key pose has taken it
    still_counts: int = 1  # a joint that moved at most this in one control period stands still
    moving_counts: int = 3  # the recorded motion moves when some joint moves more than this in one period
    settle_counts: int = 8  # ... and is more than this short of its key pose (servo compliance, 0.7 deg)
    lead_s: float = 0.0  # a moving joint this close in time (plus one period) to its key pose turns there
    max_early_s: float = 0.1  # a joint takes a key pose at most this long before its recorded time
    droop_counts: int = 20  # a joint stopped this close to its key pose has taken it (load, backlash)
    max_wait_s: float = 1.0  # give up waiting for a key pose this long after its scheduled time
    lock_schedule: bool = True  # a late/early segment sets its speed from the time left to its scheduled end
    start_speed_counts_per_s: float = 600.0  # speed of the unrecorded move to the first key pose
    start_timeout_s: float = 5.0  # longest wait for the first key pose before the clock starts
    track_lead_s: float = 0.05  # advance="track": goal = the key-pose trajectory this far ahead (servo lag; s01-s03)
    track_speed: str = "arrive"  # track: "arrive" = reach the goal at its time, "max" = no-load speed
    track_anticipate: bool = True  # track: follow a 55 rpm-feasible version of the trajectory (uses foresight)

    def plan(self, kp_counts, kp_t_s) -> ReplayPlan:
        """``plan_replay`` with this config's continuous bit, speed factor and push settings."""
        return plan_replay(
            kp_counts,
            kp_t_s,
            continuous=self.continuous,
            speed_factor=self.speed_factor,
            push_counts=self.push_counts,
            push_policy=self.push_policy,
        )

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
        if self.arrive_tol_counts < 0 or self.still_counts < 0 or self.moving_counts < self.still_counts:
            raise ValueError("need arrive_tol_counts >= 0 and 0 <= still_counts <= moving_counts")
        if not (0 <= self.max_early_s <= 10.0):
            raise ValueError(f"max_early_s must be within 0..10 s, got {self.max_early_s}")
        if not (0 <= self.lead_s <= 1.0):
            raise ValueError(f"lead_s must be within 0..1 s, got {self.lead_s}")
        if not (0 < self.track_lead_s <= 1.0):
            raise ValueError(f"track_lead_s must be within 0..1 s (> 0), got {self.track_lead_s}")
        if self.track_speed not in TRACK_SPEEDS:
            raise ValueError(f"track_speed must be one of {TRACK_SPEEDS}, got {self.track_speed!r}")
        if not (self.max_wait_s >= 0 and self.start_timeout_s >= 0 and self.start_speed_counts_per_s > 0):
            raise ValueError("max_wait_s, start_timeout_s must be >= 0 and start_speed_counts_per_s > 0")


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

    def step_schedule(self, control_period_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Open-loop expansion: ``(t_s (M,), goals (M,6), speeds (M,6), segment (M,))``.

        Step m at ``t = m * control_period_s`` commands the segment whose interval
        contains t; the last steps hold the final key pose (true goal).
        """
        if not control_period_s > 0:
            raise ValueError("control_period_s must be > 0")
        m = int(np.floor(self.duration_s / control_period_s + 1e-9)) + 1
        t = np.arange(m) * control_period_s
        if self.n_segments == 0:
            g = np.repeat(self.keyposes_counts[:1], m, axis=0)
            return t, g, np.full((m, N_JOINTS), np.nan), np.full(m, -1)
        seg = np.clip(np.searchsorted(self.keyposes_t_s, t, side="right") - 1, 0, self.n_segments - 1)
        return t, self.goal[seg], self.speed_counts_per_s[seg], seg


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
    """Plan the replay of key poses ``kp_counts`` (K, 6) recorded at ``kp_t_s`` (K,).

    Speed per joint and segment = |distance| / (interval / speed_factor), at most
    ``max_speed_counts_per_s`` (MX-28 no-load speed); an interval of 0 gets that maximum.
    With ``continuous``, a moving joint's goal is ``target + direction * push_counts``
    (clipped to Table 6) when CB = 1 and, for ``push_policy="same_direction"``, the joint
    keeps its direction into the next segment; the last segment is never pushed.
    """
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
    if not (np.isfinite(speed_factor) and 0.05 <= speed_factor <= 20.0):
        raise InputError(f"speed factor must be in [0.05, 20] (20x slower to 20x faster), got {speed_factor}")
    if push_policy not in PUSH_POLICIES:
        raise InputError(f"push policy must be one of {', '.join(PUSH_POLICIES)}, got {push_policy!r}")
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
        if push_policy == "always":
            pushed[:-1] = moving[:-1]
        else:
            pushed[:-1] = moving[:-1] & (direction[1:] == direction[:-1])
        pushed &= cb[:, None].astype(bool)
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


__all__ = [
    "ADVANCE_MODES",
    "MX28_NO_LOAD_COUNTS_PER_S",
    "PUSH_POLICIES",
    "ReplayConfig",
    "ReplayPlan",
    "ReplayReport",
    "count_standstills",
    "interpolate_counts",
    "plan_replay",
    "rate_limited",
    "run_replay",
    "speed_feasible",
    "speed_feasible_reference",
    "tracking_rms_deg",
    "uniform_keyposes",
]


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
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, float):
                d[k] = round(v, 4)
        d["per_joint_rms_deg"] = {k: round(v, 4) for k, v in self.per_joint_rms_deg.items()}
        return d


class _Clock:
    """Absolute deadlines for hardware; simulated backends advance by ``update`` instead."""

    def __init__(self, backend: MotorBackend, period_s: float) -> None:
        self.backend, self.period = backend, period_s
        self.t0 = time.monotonic()
        self.k = 0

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
    n = max(1, int(np.ceil(cfg.start_timeout_s / cfg.control_period_s)))
    prev = np.asarray(backend.read_positions(), dtype=np.int64)
    speeds = np.full(N_JOINTS, cfg.start_speed_counts_per_s)
    for _ in range(n):
        safety.command(start, speeds, source="replay")
        clock.tick()
        pos = np.asarray(backend.read_positions(), dtype=np.int64)
        err = np.abs(pos - start)
        still = np.all(np.abs(pos - prev) <= cfg.still_counts)
        prev = pos
        # there, or stopped close to it (a loaded servo droops a few counts below its goal)
        if np.all(err <= cfg.arrive_tol_counts) or (still and np.all(err <= cfg.droop_counts)):
            return


def _track_reference(plan: ReplayPlan, cfg: ReplayConfig) -> tuple[np.ndarray, np.ndarray]:
    """advance="track": the trajectory the goal follows, sampled every control period
    (the key poses linear in time, or with ``track_anticipate`` its 55 rpm-feasible version)."""
    dt = cfg.control_period_s
    end = plan.duration_s + cfg.track_lead_s + dt
    tg = np.arange(int(np.ceil(end / dt)) + 1) * dt
    kp = plan.keyposes_counts.astype(np.float64)
    if cfg.track_anticipate:
        return tg, speed_feasible(tg, plan.keyposes_t_s, kp, MX28_NO_LOAD_COUNTS_PER_S)
    return tg, interpolate_counts(plan.keyposes_t_s, kp, tg)


def _track_goal(plan: ReplayPlan, cfg: ReplayConfig, track, t: float, pos, goal_now, speed_now, prev=None) -> None:
    """advance="track": time-aligned goals. Each control step commands the trajectory
    ``track_lead_s`` ahead of now (leading the servo by its lag), at the speed that gets
    there on time (``track_speed="arrive"``) or flat out ("max"). With the continuous bit
    the goal runs on through key poses; without it the goal never passes the key pose the
    segment ends at before its time (the servo slows into each key pose: Figure 4)."""
    tg, traj = track
    ahead = t + cfg.track_lead_s  # the same instant for every joint
    if plan.n_segments:
        s_ = min(plan.n_segments - 1, max(0, int(np.searchsorted(plan.keyposes_t_s, t + 1e-9, side="right")) - 1))
        # without the CB the goal stops at the key pose until its time. (With the CB, holding back
        # only the joints that turn there was tried: 9-11 standstills on s01-s03 instead of 1-2.)
        if not plan.continuous:
            ahead = min(ahead, float(plan.keyposes_t_s[s_ + 1]))
    # the tracked point now and one control period later
    g, g2 = interpolate_counts(tg, traj, [ahead, ahead + cfg.control_period_s])
    goal = g.copy()
    if plan.continuous and cfg.push_counts > 0:
        # the continuous bit: a joint still moving the same way one period later has its goal pushed
        # push_counts further, so the servo keeps its speed instead of slowing into the goal
        d = np.where(np.abs(g2 - g) > 0.5, np.sign(g2 - g), 0.0) * (np.sign(g - pos) == np.sign(g2 - g))
        goal = g + d * cfg.push_counts
    if cfg.track_speed == "max":
        speed = np.full(N_JOINTS, MX28_NO_LOAD_COUNTS_PER_S)
    else:
        speed = np.clip(np.abs(g - pos) / cfg.track_lead_s, 1.0, MX28_NO_LOAD_COUNTS_PER_S)
    if plan.continuous and prev is not None and plan.n_segments:
        # keep-moving guard (the continuous bit's promise): while the recorded motion moves, the joint
        # it moves most never crawls slower than crawl_c counts a period -- its goal pushed on its
        # way (the foresighted trajectory's way, or the recording's where that trajectory holds), so
        # the arm never stands still while the recording moves (a foresighted goal turns or settles
        # early, and a servo sampled once a period at a slow crawl can look stopped).
        dt = cfg.control_period_s
        t0 = max(t, 0.0)  # before the clock starts (the run-up): the recording's first period
        r0, r1 = interpolate_counts(plan.keyposes_t_s, plan.keyposes_counts, [t0, t0 + dt])
        r = r1 - r0
        crawl_c = cfg.still_counts + 2
        if np.max(np.abs(r)) > cfg.moving_counts and t + dt < plan.duration_s:
            j = int(np.argmax(np.abs(r)))
            step = g2[j] - g[j]  # the foresighted trajectory's own way (it may turn before the recording)
            way = np.sign(step) if abs(step) >= 0.5 else np.sign(r[j])
            if speed[j] * dt < crawl_c:  # only a joint commanded to crawl (near its tracked goal)
                goal[j] = pos[j] + way * max(cfg.push_counts, abs(g[j] - pos[j]))
                speed[j] = min(max(speed[j], crawl_c / dt), MX28_NO_LOAD_COUNTS_PER_S)
    goal_now[:] = np.clip(np.rint(goal), MIN_COUNTS, MAX_COUNTS).astype(np.int64)
    speed_now[:] = speed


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
    """Play ``plan`` on a connected backend through ``safety``; measure it.

    Standstills are counted against the plan (the recorded key poses and intervals:
    what the robot was told to do), the tracking error against the reference below.

    ``reference_counts`` (N, 6) / ``reference_t_s`` (N,): the demonstration's original
    trajectory, on its recorded clock (scaled by the plan's speed factor here). Without
    them the reference is the key poses interpolated linearly in time.
    ``log_positions``: an open text file; one JSON line per control step,
    ``{"t": s, "counts": [6 measured ints]}``.
    """
    cfg = config or ReplayConfig(continuous=plan.continuous, speed_factor=plan.speed_factor)
    if cfg.continuous != plan.continuous or not np.isclose(cfg.speed_factor, plan.speed_factor):
        raise ValueError(
            "config and plan disagree on the continuous bit or the speed factor; make the plan with config.plan(...)"
        )
    if cfg.advance == "auto":  # with CB time-aligned foresighted goals; without, the paper's pose by pose
        cfg = dataclasses.replace(cfg, advance="track" if plan.continuous else "taken")
    dt = cfg.control_period_s
    if reference_counts is not None:
        rc = np.asarray(reference_counts, dtype=np.float64)
        rt = np.asarray(reference_t_s, dtype=np.float64).reshape(-1)
        if rc.ndim != 2 or rc.shape[1] != N_JOINTS or rt.shape != (rc.shape[0],) or len(rt) < 1:
            raise InputError(f"reference must be (N, {N_JOINTS}) counts with N times")
        rt = (rt - rt[0]) / plan.speed_factor
        ref_name = "original trajectory"
    else:
        rc, rt = plan.keyposes_counts.astype(np.float64), plan.keyposes_t_s
        ref_name = "key poses (linear in time)"

    if go_to_start:
        _move_to_start(backend, safety, plan, cfg)
    commands0 = safety.stats.commands
    clock = _Clock(backend, dt)
    K = plan.n_segments
    track = _track_reference(plan, cfg) if cfg.advance == "track" else None
    if track is not None and K > 0:
        # time-aligned goals lead the servo by its lag; from rest it also needs a period or two to
        # get going, so the track starts two control periods before the clock (goals for t = -2, -1
        # periods, the recording held at its first pose before 0): at t = 0 the arm is under way
        p0 = np.asarray(backend.read_positions(), dtype=np.int64)
        for k in (2, 1):
            pre_goal, pre_speed = plan.keyposes_counts[0].copy(), np.full(N_JOINTS, np.nan)
            _track_goal(plan, cfg, track, -k * dt, p0, pre_goal, pre_speed, prev=p0)
            safety.command(pre_goal, pre_speed, source="replay")
            clock.tick()
            p0 = np.asarray(backend.read_positions(), dtype=np.int64)
    seg = np.zeros(N_JOINTS, dtype=np.int64)  # each joint's current segment (all equal unless advance="joint")
    late = 0
    last_sent: tuple | None = None
    ts: list[float] = []
    meas: list[np.ndarray] = []
    prev = np.asarray(backend.read_positions(), dtype=np.int64)
    done_t: float | None = None if K > 0 else 0.0
    max_steps = int(np.ceil((plan.duration_s + (K + 1) * cfg.max_wait_s + 1.0) / dt)) + 2
    tol, still_c = cfg.arrive_tol_counts, cfg.still_counts
    cols = np.arange(N_JOINTS)
    final = plan.keyposes_counts[-1]
    speed_now = np.full(N_JOINTS, np.nan)
    goal_now = final.copy()
    fresh = np.ones(N_JOINTS, dtype=bool)  # joints whose segment just changed: recompute speed
    for k in range(max_steps):
        t = k * dt
        pos = np.asarray(backend.read_positions(), dtype=np.int64)
        ts.append(t)
        meas.append(pos)
        if log_positions is not None:
            log_positions.write(json.dumps({"t": round(t, 6), "counts": [int(c) for c in pos]}) + "\n")
        if done_t is not None:
            break
        # -- which key pose is each joint heading for? ---------------------------------------
        if cfg.advance in ("timed", "track"):
            s_new = np.full(N_JOINTS, min(K, int(np.searchsorted(plan.keyposes_t_s, t + 1e-9, side="right")) - 1))
            fresh |= s_new != seg
            seg = s_new
        else:
            while True:
                active = seg < K
                if not active.any():
                    break
                s_ = np.minimum(seg, K - 1)
                target = plan.target[s_, cols]
                end_t = plan.keyposes_t_s[s_ + 1]
                due = t + dt > end_t + 1e-9  # its time comes before the next control step
                # a moving joint within one control period of its key pose has reached it (it turns
                # or stops there now rather than creeping in); a standing joint waits for its time
                moving = plan.direction[s_, cols] != 0
                # (per-joint advance only: the paper's pose-by-pose player waits for arrival)
                reach = tol
                if cfg.advance == "joint":
                    # ... but never cut more than half of the next segment (a small turn stays a turn)
                    nxt = np.minimum(s_ + 1, K - 1)
                    after = np.where(s_ + 1 < K, np.abs(plan.target[nxt, cols] - target), np.inf)
                    v_seg = np.where(fresh, plan.speed_counts_per_s[s_, cols], np.nan_to_num(speed_now))
                    lead = np.minimum(v_seg * (dt + cfg.lead_s), 0.5 * after)
                    reach = np.where(moving, np.maximum(tol, lead), tol)
                near = np.abs(pos - target) <= reach
                d_seg = plan.direction[s_, cols]
                passed = plan.pushed[s_, cols] & (d_seg * (pos - target) >= -tol) & (d_seg * (pos - prev) >= 0)
                # a loaded servo may stop a little short of its goal (gravity droop, backlash)
                stopped = (np.abs(pos - prev) <= still_c) & (np.abs(pos - target) <= cfg.droop_counts)
                # never more than max_early_s before its time (tiny segments must not collapse)
                soon = t + dt > end_t - cfg.max_early_s
                taken = soon & (passed | (near & (due | moving)) | (stopped & due))
                timeout = t > end_t + cfg.max_wait_s
                if cfg.advance == "taken":  # the paper's check: the whole pose, all joints together
                    if np.all(taken | ~active):
                        step = active
                    elif np.any(timeout & active):
                        late += 1
                        step = active
                    else:
                        break
                else:  # "joint": each joint goes on by itself (OP3 action module style)
                    late += int(np.sum(timeout & active & ~taken))
                    step = active & (taken | timeout)
                    if not step.any():
                        break
                seg = seg + step
                fresh |= step
        if np.all(seg >= K):
            if cfg.advance in ("timed", "track") and t + 1e-9 < plan.duration_s:
                pass
            elif (
                np.all(np.abs(pos - final) <= tol)
                or (t > plan.duration_s + cfg.max_wait_s)
                or (
                    np.all(np.abs(pos - prev) <= still_c)
                    and np.all(np.abs(pos - final) <= cfg.droop_counts)
                    and t + 0.5 * dt >= plan.duration_s
                )
            ):
                done_t = t
        # -- command -------------------------------------------------------------------------
        if cfg.advance == "track":
            _track_goal(plan, cfg, track, t, pos, goal_now, speed_now, prev=prev)
            fresh[:] = False
        for j in np.flatnonzero(fresh):
            s_j = int(seg[j])
            if s_j >= K:
                goal_now[j] = final[j]
                speed_now[j] = plan.speed_counts_per_s[-1, j] if K else np.nan
                continue
            goal_now[j] = plan.goal[s_j, j]
            v = plan.speed_counts_per_s[s_j, j]
            if cfg.lock_schedule and cfg.advance != "timed":
                # keep the clock: cover what is left to the target in the time left (catch up when late)
                left = plan.keyposes_t_s[s_j + 1] - t
                dist = abs(float(plan.target[s_j, j] - pos[j]))
                v = max(dist / left, 1.0) if left > dt else max(dist / dt, v)
            speed_now[j] = v
        fresh[:] = False
        speed = None if np.all(np.isnan(speed_now)) else np.where(np.isnan(speed_now), 0.0, speed_now)
        key = (tuple(int(g) for g in goal_now), None if speed is None else tuple(np.round(speed, 3)))
        if key != last_sent or not np.array_equal(safety.last_command, goal_now):
            safety.command(goal_now, speed, source="replay")
            last_sent = key
        prev = pos
        clock.tick()
    if done_t is None:
        done_t = ts[-1]
        late += 1
    t_arr, m_arr = np.asarray(ts), np.asarray(meas)
    rec_c, rec_t = plan.keyposes_counts, plan.keyposes_t_s
    n_still, still_s = count_standstills(
        t_arr,
        m_arr,
        rec_t,
        rec_c,
        cfg.still_counts,
        cfg.moving_counts,
        cfg.droop_counts,
        reversal_exempt=True,
        settle_counts=cfg.settle_counts,
    )
    n_strict, _ = count_standstills(
        t_arr,
        m_arr,
        rec_t,
        rec_c,
        cfg.still_counts,
        cfg.moving_counts,
        cfg.droop_counts,
        reversal_exempt=False,
        settle_counts=0,
    )
    kp_at = interpolate_counts(rec_t, rec_c, t_arr)
    ref_at = interpolate_counts(rt, rc, t_arr)
    err = (m_arr - ref_at) * DEG_PER_COUNT
    per_joint = {name: float(np.sqrt(np.mean(err[:, j] ** 2))) for j, name in enumerate(JOINT_NAMES)}
    return ReplayReport(
        standstills=n_still,
        standstill_s=still_s,
        standstills_strict=n_strict,
        tracking_rms_deg=float(np.sqrt(np.mean(err**2))),
        tracking_max_deg=float(np.max(np.abs(err))) if err.size else 0.0,
        tracking_reference=ref_name,
        keypose_rms_deg=float(np.sqrt(np.mean((kp_at - ref_at) ** 2)) * DEG_PER_COUNT),
        speed_limited_rms_deg=float(
            np.sqrt(np.mean((rate_limited(t_arr, rt, rc, MX28_NO_LOAD_COUNTS_PER_S) - ref_at) ** 2)) * DEG_PER_COUNT
        ),
        ideal_rms_deg=float(
            np.sqrt(np.mean((rate_limited(t_arr, rec_t, rec_c, MX28_NO_LOAD_COUNTS_PER_S) - ref_at) ** 2))
            * DEG_PER_COUNT
        ),
        duration_s=float(done_t),
        scheduled_s=plan.duration_s,
        commands=safety.stats.commands - commands0,
        key_poses=int(plan.keyposes_counts.shape[0]),
        late_key_poses=late,
        continuous=plan.continuous,
        advance=cfg.advance,
        speed_factor=plan.speed_factor,
        control_period_s=dt,
        backend=getattr(backend, "name", type(backend).__name__),
        per_joint_rms_deg=per_joint,
    )


def uniform_keyposes(n_frames: int, every: int = 5) -> np.ndarray:
    """Fallback key-pose choice: every ``every``-th frame, first and last included."""
    if n_frames < 1:
        raise InputError("a recording needs at least one frame")
    idx = np.arange(0, n_frames, max(1, int(every)))
    if idx[-1] != n_frames - 1:
        idx = np.append(idx, n_frames - 1)
    return idx.astype(np.int64)
