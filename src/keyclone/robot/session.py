"""A replay session (``keyclone replay`` / ``render``): what to replay, then connect -> safety ->
replay -> hold -> disconnect on one backend.

What replays: a stored action (``action_id`` + ``db``: the key poses the library keeps) or a recording
(``input``: skeleton -> IK -> key poses by ``keyclone.keypose``). The tracking error is measured against
the recording when there is one (with both, the stored action is replayed and compared with it),
otherwise against the key poses linear in time -- the report says which.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..kinematics.joints import DEG_PER_COUNT
from .backend import MotorBackend
from .replay import ReplayConfig, ReplayReport, interpolate_counts, run_replay
from .safety import CommandLog, LineLog, SafetyLayer

DURATION_WARN = (0.5, 0.25)  # warn when --input and the stored action differ by > 0.5 s and > 25 % of the longer
# ... or when the key poses are this far (RMS, deg) from --input at their times: an action's own MSR
# recording is at most 4.4 deg away, 97 % of the others over it (docs/benchmarks/replay.md)
KEYPOSE_WARN_DEG = 12.0


def load_recording(path: str):
    """Recording -> (counts (N,6) int64, times_s (N,))."""
    from ..kinematics import solve
    from ..source import load

    traj = solve(load(path))
    return traj.counts, traj.times_s


def choose_keyposes(counts, times_s, algorithm: str | None = None):
    """Key-pose frame indices of a trajectory by keyclone.keypose.detect -> (indices, algorithm)."""
    from ..keypose import detect

    try:
        kp = detect(counts, times_s, **({} if algorithm is None else {"algorithm": algorithm}))
    except (KeyError, ValueError) as e:
        raise InputError(f"key-pose detector: {e}") from e
    return kp.indices, kp.algorithm


def duration_mismatch(d_input_s: float, d_action_s: float) -> bool:
    """The durations differ by more than DURATION_WARN (seconds and fraction of the longer)."""
    diff = abs(d_input_s - d_action_s)
    return diff > DURATION_WARN[0] and diff > DURATION_WARN[1] * max(d_input_s, d_action_s)


def keypose_distance_deg(ref_c, ref_t, kp_c, kp_t) -> float:
    """RMS (deg) of the key poses against the recording at their times (from each one's start)."""
    ref_t, kp_t = np.asarray(ref_t, dtype=np.float64), np.asarray(kp_t, dtype=np.float64)
    at = np.clip(kp_t - kp_t[0] + ref_t[0], ref_t[0], ref_t[-1])
    return float(np.sqrt(np.mean((interpolate_counts(ref_t, ref_c, at) - np.asarray(kp_c)) ** 2)) * DEG_PER_COUNT)


def mismatch_warning(input_name: str, ref_c, ref_t, label: str, kp_c, kp_t) -> str | None:
    """Why the recording to compare against is probably not the one the stored action came from (its
    duration differs a lot, or the key poses are far from it at their times), else None. A heuristic:
    a different person doing the same action may pass."""
    d_in = float(ref_t[-1] - ref_t[0]) if len(ref_t) else 0.0
    d_act = float(kp_t[-1] - kp_t[0]) if len(kp_t) else 0.0
    tail = "is it the recording this action came from? the tracking error compares the two"
    if duration_mismatch(d_in, d_act):
        diff = d_in - d_act
        return (
            f"--input {input_name} lasts {d_in:.2f} s but {label} lasts {d_act:.2f} s "
            f"({diff:+.2f} s, {abs(diff) / max(d_in, d_act):.0%} of the longer): {tail}"
        )
    if len(ref_t) < 2 or len(kp_t) < 1:
        return None
    far = keypose_distance_deg(ref_c, ref_t, kp_c, kp_t)
    if far <= KEYPOSE_WARN_DEG:
        return None
    return (
        f"the key poses of {label} are {far:.1f} deg RMS away from --input {input_name} at their times "
        f"(its own recording: within ~{KEYPOSE_WARN_DEG:g} deg): {tail}"
    )


@dataclass
class ReplaySource:
    """What a session replays and what it compares with."""

    kp_counts: np.ndarray
    kp_t_s: np.ndarray
    ref_counts: np.ndarray | None = None
    ref_t_s: np.ndarray | None = None
    label: str = ""
    warnings: list[str] = field(default_factory=list)


def replay_source(
    action_id: int | None = None, db: str | None = None, input: str | None = None, keyposes: str | None = None
) -> ReplaySource:
    """A stored action (``action_id`` in library ``db``) and/or a recording (``input``)."""
    ref_c = ref_t = None
    if input:
        ref_c, ref_t = load_recording(input)
    if action_id is not None:
        if not db:
            raise InputError("ACTION_ID needs --db PATH (the action library)")
        from ..library import Library

        lib = Library.open(db, create=False)
        try:
            act = lib.get(action_id)
        finally:
            lib.close()
        kp_c, kp_t = np.asarray(act.keyposes_counts), np.asarray(act.keyposes_t_s)
        src = ReplaySource(kp_c, kp_t, ref_c, ref_t, f"action {act.id} ({act.name})")
        if ref_t is not None and (w := mismatch_warning(input, ref_c, np.asarray(ref_t), src.label, kp_c, kp_t)):
            src.warnings.append(w)
        return src
    if ref_c is None:
        raise InputError("give ACTION_ID --db PATH, or --input FILE")
    idx, alg = choose_keyposes(ref_c, ref_t, keyposes)
    return ReplaySource(ref_c[idx], ref_t[idx], ref_c, ref_t, f"{input} ({len(idx)} key poses, {alg})")


@dataclass
class Video:
    """Film the simulated robot during the replay: an MP4 and/or one PNG a frame."""

    out: str | None = None
    frames_dir: str | None = None
    fps: float = 30.0
    size: tuple[int, int] = (640, 480)
    camera: str = "oblique"
    progress: Callable[[int, float], None] | None = None  # (frames, simulated s) now and then


@dataclass
class SessionConfig:
    source: ReplaySource
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    backend: str | MotorBackend = "sim"  # a backends.make_backend name, or an unconnected backend
    backend_options: dict = field(default_factory=dict)
    video: Video | None = None  # sim only
    log_positions: str | None = None  # JSON line per control step: t, measured counts
    log_commands: str | None = None  # JSON line per motor command: t, counts, source
    torque_off: bool = False  # relax the motors at the end (default: hold)


@dataclass
class SessionResult:
    report: ReplayReport
    label: str
    raw_clipped_values: int = 0  # goals a servo config's direction/offset put outside 0..4095


@contextlib.contextmanager
def sigterm_as_interrupt():
    """Within: SIGTERM raises KeyboardInterrupt like Ctrl-C (main thread only), so both stop the same way."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _raise(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def raw_clipped_warning(n: int) -> str | None:
    """The warning for goals a servo config's direction/offset put outside the servo's 0..4095
    (a config that loads cannot: this is the last line of defence reporting itself)."""
    if not n:
        return None
    return (
        f"{n} goal value(s) fell outside the servo's 0..4095 after the servo config's direction/offset_counts "
        "and were sent as the nearest end (the arm did not reach them); check offset_counts in the servo "
        "config (docs/hardware.md, section 3)"
    )


def run_session(cfg: SessionConfig, warn: Callable[[str], None] = lambda msg: None) -> SessionResult:
    """Connect, replay through the safety layer, hold (or relax), disconnect. Ctrl-C / SIGTERM stop
    the arms where they are (a ``hold`` of the measured position), then re-raise."""
    from .backends import make_backend

    src = cfg.source
    plan = cfg.replay.plan(src.kp_counts, src.kp_t_s)
    backend = make_backend(cfg.backend, **cfg.backend_options) if isinstance(cfg.backend, str) else cfg.backend
    # a log that cannot be written (full disk) is said once and counted: the replay goes on
    log = CommandLog(cfg.log_commands, warn=warn) if cfg.log_commands else None
    pos_f = (
        LineLog(cfg.log_positions, f"--log-positions {cfg.log_positions}", warn, "wb") if cfg.log_positions else None
    )
    try:
        backend.connect()
        v = cfg.video
        if v is not None:
            from .render import attach_recorder

            attach_recorder(
                backend,
                video=v.out,
                frames_dir=v.frames_dir,
                fps=v.fps,
                width=v.size[0],
                height=v.size[1],
                camera=v.camera,
                progress=v.progress,
            )
        safety = SafetyLayer(backend, log=log)
        with sigterm_as_interrupt():
            try:
                rep = run_replay(
                    backend,
                    safety,
                    plan,
                    cfg.replay,
                    reference_counts=src.ref_counts,
                    reference_t_s=src.ref_t_s,
                    log_positions=pos_f,
                )
            except KeyboardInterrupt:  # stop where the arms are, not at the last goal
                if backend.connected:
                    try:
                        safety.hold_here()
                    except Exception as e:  # the backend may be what failed; say so, keep stopping
                        warn(f"could not hold position on stop: {e}")
                raise
        if backend.connected:
            safety.hold()
    finally:
        try:
            backend.disconnect(torque_off=cfg.torque_off)
        finally:
            if pos_f:
                pos_f.close()
            if log:
                log.close()
            if msg := raw_clipped_warning(int(backend.raw_clipped_values)):
                warn(msg)
    return SessionResult(rep, src.label, int(backend.raw_clipped_values))
