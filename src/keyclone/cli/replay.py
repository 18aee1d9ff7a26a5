"""``keyclone replay | render | servos scan`` and ``keyclone bench replay``: thin wrappers
over ``robot.replay``, ``robot.sim``, ``robot.render`` and ``robot.dynamixel`` (the bench's
body is in ``cli.replay_bench``).

What replays: a stored action (``ACTION_ID --db PATH``, the key poses the library keeps)
or a recording (``--input FILE``: skeleton -> IK -> key poses by ``keyclone.keypose``).
The tracking error is measured against the demonstration's original trajectory when
one is at hand (``--input``; with ``ACTION_ID --db`` and ``--input`` together, the stored
action is replayed and compared with the recording it came from), otherwise against
the key poses interpolated linearly in time -- the report says which.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
import threading

from ..errors import InputError
from .common import check_options, check_parent

BACKENDS = ("sim", "mock", "dynamixel")
PIPELINES = ("stream", "raw")
ADVANCES = ("auto", "taken", "joint", "timed", "track")
FPS_RANGE = (1.0, 120.0)  # render --fps (simulated-time frames a second)
# option checks worded as typed: (attribute, option, lo, hi, lo exclusive, unit); ReplayConfig checks again
REPLAY_CHECKS = (
    ("speed", "--speed", 0.05, 20.0, False, ""),
    ("push_counts", "--push-counts", 0, None, False, "counts"),
    ("control_period_ms", "--control-period-ms", 1.0, 1000.0, False, "ms"),
    ("track_lead_ms", "--track-lead-ms", 0.0, 1000.0, True, "ms"),
    ("fps", "--fps", *FPS_RANGE, False, "frames/s"),
)
# ReplayConfig field -> the option that sets it (a config message that gets past REPLAY_CHECKS)
CONFIG_OPTIONS = {
    "speed_factor": "--speed",
    "push_counts": "--push-counts",
    "control_period_s": "--control-period-ms (in s)",
    "track_lead_s": "--track-lead-ms (in s)",
}
DURATION_WARN = (0.5, 0.25)  # warn when --input and the stored action differ by > 0.5 s and > 25 % of the longer
# ... or when the key poses are this far (RMS, deg) from --input at their times. Measured over MSR
# (scripts/measure_replay_warning.py, docs/benchmarks/replay.md): an action's own recording at most 4.4 deg
# (default storage, s01-s05) and 10.0 deg (the paper's group IDs, held-out s04-s05); 97 % of the other
# held-out recordings that pass the duration check are over it
KEYPOSE_WARN_DEG = 12.0
# servos scan: the rates robot.dynamixel accepts (a copy, so --help needs no SDK import; a test keeps them equal)
SCAN_BAUD_RATES = (9600, 57600, 115200, 1000000, 2000000, 3000000, 4000000)
SCAN_LATENCY_MS = (0.0, 100.0)  # --latency-ms: > 0 and <= 100, as the servo config's latency_timer_ms
SERVO_CHECKS = (("latency_ms", "--latency-ms", *SCAN_LATENCY_MS, True, "ms"),)  # servos scan and servos read
SCAN_PROGRESS_EVERY = 32  # IDs between two progress lines (about 1 s at --latency-ms 16)


def _add_track_args(p) -> None:
    p.add_argument(
        "--track-lead-ms",
        type=float,
        default=None,
        metavar="MS",
        help="--advance track: how far ahead of now the goal is taken (servo lag), > 0 and <= 1000 (default 50)",
    )
    p.add_argument(
        "--track-speed",
        choices=("arrive", "max"),
        default=None,
        help="--advance track: moving speed that reaches the goal on time, or the no-load speed",
    )
    p.add_argument(
        "--track-anticipate",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="--advance track: follow the 55 rpm-feasible version of the motion, starting too-fast "
        "moves early (default: on)",
    )


def _config_extra(args) -> dict:
    """ReplayConfig keyword arguments from the optional CLI flags that were given."""
    extra = {} if args.push_counts is None else {"push_counts": args.push_counts}
    if getattr(args, "track_lead_ms", None) is not None:
        extra["track_lead_s"] = args.track_lead_ms / 1000.0
    if getattr(args, "track_speed", None) is not None:
        extra["track_speed"] = args.track_speed
    if getattr(args, "track_anticipate", None) is not None:
        extra["track_anticipate"] = bool(args.track_anticipate)
    return extra


def _add_replay_args(p, *, backend: bool = True) -> None:
    p.add_argument("action_id", nargs="?", type=int, metavar="ACTION_ID", help="stored action (with --db)")
    p.add_argument("--db", metavar="PATH", help="action library (keyclone library)")
    p.add_argument("--input", metavar="FILE", help="a recording (or demo:NAME) to replay / to compare against")
    p.add_argument(
        "--keyposes",
        default=None,
        metavar="ALG",
        help="key-pose detector for --input (keyclone.keypose; default its default)",
    )
    if backend:
        p.add_argument("--backend", choices=BACKENDS, default="sim", help="default %(default)s")
        p.add_argument("--config", metavar="FILE", help="dynamixel: servo config (.json/.toml, docs/hardware.md)")
        p.add_argument("--port", help="dynamixel: serial port (overrides the config)")
        p.add_argument("--baud", type=int, help="dynamixel: baud rate (overrides the config)")
        p.add_argument("--protocol", type=int, choices=(1, 2), help="dynamixel: protocol (overrides the config)")
    p.add_argument("--no-continuous", action="store_true", help="replay without the continuous bit")
    p.add_argument(
        "--speed",
        type=float,
        default=1.0,
        metavar="F",
        help="speed factor, 0.05..20 (2 = twice as fast; default %(default)g)",
    )
    p.add_argument(
        "--push-counts",
        type=int,
        default=None,
        metavar="N",
        help="continuous-bit constant: how far beyond a key pose the goal is pushed, counts >= 0 (default 120)",
    )
    p.add_argument(
        "--push-policy",
        choices=("same_direction", "always"),
        default="same_direction",
        help="push only joints that keep their direction, or every moving joint (default %(default)s)",
    )
    p.add_argument(
        "--advance",
        choices=ADVANCES,
        default="auto",
        help="joint: each joint goes on once it took its key pose; taken: the whole pose first; "
        "timed: on the clock; track: time-aligned goals (the trajectory --track-lead-ms ahead, "
        "every step, foresighted by default); auto (default): track with the continuous bit, "
        "taken without (the paper's robot without it)",
    )
    _add_track_args(p)
    p.add_argument(
        "--control-period-ms",
        type=float,
        default=20.0,
        metavar="MS",
        help="one control step (read the servos, decide, command), 1..1000 ms (default %(default)g)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--log-positions", metavar="FILE", help="JSON line per control step: t, measured counts")
    p.add_argument("--log-commands", metavar="FILE", help="JSON line per motor command: t, counts, source")


def register(sub, bench_sub) -> None:
    p = sub.add_parser("replay", help="replay a stored action (or a recording) on sim, mock or the real servos")
    _add_replay_args(p)
    p.add_argument("--video", metavar="FILE.mp4", help="sim only: write an MP4 of the replay")
    p.add_argument("--torque-off", action="store_true", help="relax the motors at the end (default: hold)")
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser("render", help="replay on the simulated robot and write an MP4 (and/or PNG frames)")
    _add_replay_args(p, backend=False)
    p.add_argument("--out", metavar="FILE.mp4", help="the video file")
    p.add_argument("--frames", metavar="DIR", help="also write one PNG per frame here")
    p.add_argument(
        "--fps",
        type=float,
        default=30.0,
        help=f"frames per second of simulated time, {FPS_RANGE[0]:g}..{FPS_RANGE[1]:g} "
        "(default %(default)g; rendering time grows with it)",
    )
    p.add_argument(
        "--size", default="640x480", metavar="WxH", help="frame size in pixels, 16x16 .. 1280x720 (default %(default)s)"
    )
    p.add_argument("--camera", default="oblique", choices=("oblique", "front"), help="viewpoint (default %(default)s)")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("servos", help="Dynamixel servo tools")
    ss = p.add_subparsers(dest="servos_command", metavar="WHAT")
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])
    s = ss.add_parser(
        "scan",
        help="ping IDs on a bus and list what answers (model, firmware)",
        epilog="progress goes to stderr while scanning (the default 253 IDs take ~9 s at "
        "--latency-ms 16: each silent ID waits out its status timeout)",
    )
    s.add_argument("--port", required=True, help="serial port, e.g. /dev/ttyUSB0")
    s.add_argument(
        "--baud",
        type=int,
        default=1000000,
        help=f"bus speed in bps, one of {', '.join(map(str, SCAN_BAUD_RATES))} (default %(default)s)",
    )
    s.add_argument(
        "--protocol",
        type=int,
        choices=(1, 2),
        default=1,
        help="1 = MX-28 firmware (Protocol 1.0), 2 = MX-28 (2.0) firmware (default %(default)s)",
    )
    s.add_argument(
        "--ids",
        default="0-252",
        help="IDs to ping, within 0..252: a range 1-20, a list 1,2,3 or both 1-6,10 (default %(default)s)",
    )
    s.add_argument(
        "--latency-ms",
        type=float,
        default=16.0,
        help="USB latency timer used for status timeouts, > 0 and <= 100 ms (default %(default)g)",
    )
    s.add_argument("--json", action="store_true", help="print what answered as JSON")
    s.set_defaults(func=cmd_servos_scan)
    r = ss.add_parser("read", help="read each joint's present position (torque untouched): for calibration")
    r.add_argument("--config", metavar="FILE", help="servo config (.json/.toml); default: OP2 IDs")
    r.add_argument("--port", help="serial port (overrides the config)")
    r.add_argument("--baud", type=int)
    r.add_argument("--protocol", type=int, choices=(1, 2))
    r.add_argument(
        "--latency-ms", type=float, help="USB latency timer used for timeouts, > 0 and <= 100 ms (overrides the config)"
    )
    r.add_argument("--json", action="store_true")
    r.set_defaults(func=cmd_servos_read)

    b = bench_sub.add_parser("replay", help="standstills and tracking error with / without the continuous bit")
    b.add_argument("inputs", nargs="*", metavar="FILE", help="recordings (default: MSR Action3D in ../shared)")
    b.add_argument(
        "--msr-dir",
        "--msr",
        "--data",
        dest="msr_dir",
        metavar="DIR",
        help="folder of *_skeleton3D.txt files (default $KEYCLONE_MSR_DIR or ../shared/data/msr-action3d)",
    )
    b.add_argument(
        "--actions",
        default="a01,a02,a03,a05,a06,a07,a08,a09,a10,a11,a12,a17,a18",
        help="MSR action classes (upper-body actions by default)",
    )
    b.add_argument("--subjects", default="s01,s02,s03,s04,s05")
    b.add_argument("--executions", default="e01")
    b.add_argument("--backend", choices=("sim", "mock"), default="sim")
    b.add_argument("--push-counts", type=int, default=None)
    b.add_argument("--push-policy", choices=("same_direction", "always"), default="same_direction")
    b.add_argument(
        "--speed", type=float, default=1.0, metavar="F", help="speed factor (tracking vs the original, time-scaled)"
    )
    b.add_argument("--advance", choices=ADVANCES, default="auto")
    _add_track_args(b)
    b.add_argument(
        "--source",
        choices=("library", "detector"),
        default="library",
        help="library: key poses as Library.memorize stores them; detector: keyclone.keypose.detect",
    )
    b.add_argument(
        "--pipeline",
        choices=PIPELINES,
        default="stream",
        help="stream (default, what the real system does): IK -> the jitter filter `keyclone stream` "
        "applies by default -> Library.memorize -> replay, tracked against the filtered counts "
        "the robot received (the raw IK figure is reported beside it); raw: IK counts unfiltered",
    )
    b.add_argument(
        "--json",
        nargs="?",
        const="-",
        metavar="FILE",
        help="every row as JSON: on stdout with --json alone (the progress and summary lines then go to "
        "stderr, as the other benches do), or also written to FILE",
    )
    b.add_argument("--markdown", metavar="FILE", help="also write the per-action table (Markdown)")
    b.set_defaults(func=cmd_bench_replay)


# -- loading what to replay -------------------------------------------------------------------
def load_recording(path: str):
    """Recording -> (counts (N,6) int64, times_s (N,))."""
    from ..kinematics import solve
    from ..source import load

    traj = solve(load(path))
    return traj.counts, traj.times_s


def stream_counts(counts, times_s):
    """The counts ``keyclone stream`` puts on the wire for one action, by default: engineer D's
    ``link.stream.ActionPipeline`` with its default ``StreamConfig`` (the One Euro jitter filter,
    rounded and clipped to Table 6). Only the counts are used here, so the stand-in detector
    (which only sets KP bits) is enough. -> (N, 6) int64, one row per input frame."""
    import numpy as np

    from ..link.stream import ActionPipeline, FallbackDetector, StreamConfig

    pipe = ActionPipeline(FallbackDetector(), StreamConfig())
    frames = []
    for c, t in zip(np.asarray(counts), np.asarray(times_s, dtype=np.float64)):
        frames.extend(pipe.push(c, float(t)))
    frames.extend(pipe.finish())
    out = np.array([f.counts for f in sorted(frames, key=lambda f: f.index)], dtype=np.int64)
    if out.shape != np.asarray(counts).shape:  # pragma: no cover - the pipeline emits every frame once
        raise InputError(f"stream pipeline emitted {len(out)} frames for {len(counts)}")
    return out


def choose_keyposes(counts, times_s, algorithm: str | None = None):
    """Key-pose frame indices of a trajectory: keyclone.keypose.detect, else every 5th frame."""
    try:
        from ..keypose import detect
    except ImportError:  # pragma: no cover - the keypose package is part of keyclone
        from ..robot.replay import uniform_keyposes

        return uniform_keyposes(len(counts), 5), "uniform (every 5th frame)"
    kw = {} if algorithm is None else {"algorithm": algorithm}
    try:
        kp = detect(counts, times_s, **kw)
    except (KeyError, ValueError) as e:
        raise InputError(f"key-pose detector: {e}") from e
    return kp.indices, kp.algorithm


def _what_to_replay(args):
    """-> (kp_counts, kp_t_s, ref_counts|None, ref_t_s|None, label)."""
    import numpy as np

    ref_c = ref_t = None
    if args.input:
        ref_c, ref_t = load_recording(args.input)
    if args.action_id is not None:
        if not args.db:
            raise InputError("ACTION_ID needs --db PATH (the action library)")
        from ..library import Library

        lib = Library.open(args.db, create=False)
        try:
            act = lib.get(args.action_id)
        finally:
            lib.close()
        label = f"action {act.id} ({act.name})"
        if ref_t is not None:
            _warn_mismatch(
                args.input,
                ref_c,
                np.asarray(ref_t),
                label,
                np.asarray(act.keyposes_counts),
                np.asarray(act.keyposes_t_s),
            )
        return np.asarray(act.keyposes_counts), np.asarray(act.keyposes_t_s), ref_c, ref_t, label
    if ref_c is None:
        raise InputError("give ACTION_ID --db PATH, or --input FILE")
    idx, alg = choose_keyposes(ref_c, ref_t, args.keyposes)
    return ref_c[idx], ref_t[idx], ref_c, ref_t, f"{args.input} ({len(idx)} key poses, {alg})"


def duration_mismatch(d_input_s: float, d_action_s: float) -> bool:
    """The durations differ by more than DURATION_WARN (seconds and fraction of the longer)."""
    diff = d_input_s - d_action_s
    return abs(diff) > DURATION_WARN[0] and abs(diff) > DURATION_WARN[1] * max(d_input_s, d_action_s)


def keypose_distance_deg(ref_c, ref_t, kp_c, kp_t) -> float:
    """RMS (deg) of the key poses against the recording at their times (from each one's start)."""
    import numpy as np

    from ..kinematics.joints import DEG_PER_COUNT
    from ..robot.replay import interpolate_counts

    ref_t, kp_t = np.asarray(ref_t, dtype=np.float64), np.asarray(kp_t, dtype=np.float64)
    at = np.clip(kp_t - kp_t[0] + ref_t[0], ref_t[0], ref_t[-1])
    return float(
        np.sqrt(np.mean((interpolate_counts(ref_t, np.asarray(ref_c, dtype=np.float64), at) - np.asarray(kp_c)) ** 2))
        * DEG_PER_COUNT
    )


def _warn_mismatch(input_name: str, ref_c, ref_t, label: str, kp_c, kp_t) -> None:
    """Warn (stderr) when the recording to compare against is probably not the one the stored action came
    from: its duration differs a lot, or the key poses are far from it at their times. The tracking error
    would then mean little. A heuristic: a different person doing the same action may pass."""
    d_in = float(ref_t[-1] - ref_t[0]) if len(ref_t) else 0.0
    d_act = float(kp_t[-1] - kp_t[0]) if len(kp_t) else 0.0
    diff = d_in - d_act
    if duration_mismatch(d_in, d_act):
        print(
            f"keyclone: warning: --input {input_name} lasts {d_in:.2f} s but {label} lasts {d_act:.2f} s "
            f"({diff:+.2f} s, {abs(diff) / max(d_in, d_act):.0%} of the longer): is it the recording this action "
            "came from? the tracking error compares the two",
            file=sys.stderr,
            flush=True,
        )
        return
    if len(ref_t) < 2 or len(kp_t) < 1:
        return
    far_deg = keypose_distance_deg(ref_c, ref_t, kp_c, kp_t)
    if far_deg > KEYPOSE_WARN_DEG:
        print(
            f"keyclone: warning: the key poses of {label} are {far_deg:.1f} deg RMS away from --input "
            f"{input_name} at their times (its own recording: within ~{KEYPOSE_WARN_DEG:g} deg): is it the "
            "recording this action came from? the tracking error compares the two",
            file=sys.stderr,
            flush=True,
        )


def _plan_and_config(args, kp_c, kp_t):
    from ..robot.replay import ReplayConfig

    cont = not args.no_continuous
    extra = _config_extra(args)
    try:
        cfg = ReplayConfig(
            continuous=cont,
            speed_factor=args.speed,
            push_policy=args.push_policy,
            advance=args.advance,
            control_period_s=args.control_period_ms / 1000.0,
            **extra,
        )
    except ValueError as e:
        msg = str(e)
        for field, option in CONFIG_OPTIONS.items():
            msg = msg.replace(field, option)
        raise InputError(msg) from e
    return cfg.plan(kp_c, kp_t), cfg


def _make_backend(args):
    from ..robot.backends import make_backend

    if args.backend == "dynamixel":
        opts = {k: getattr(args, k) for k in ("port", "baud", "protocol") if getattr(args, k, None) is not None}
        if args.config:
            opts["config_path"] = args.config
        return make_backend("dynamixel", **opts)
    if args.backend == "sim":
        return make_backend("sim")
    return make_backend("mock")


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """Within: SIGTERM raises KeyboardInterrupt like Ctrl-C (main thread only), so both stop a replay the same way."""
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


def _hold_where_it_is(backend, safety) -> None:
    """Command the measured position as a ``hold`` (never raises: the interrupt is what matters)."""
    if not backend.connected:
        return
    try:
        safety.hold_here()
    except Exception as e:  # the backend may be what failed; say so, keep stopping
        print(f"keyclone: warning: could not hold position on stop: {e}", file=sys.stderr)


def _render_progress(duration_s: float):
    """A progress line on stderr every few seconds of a render (frames so far, simulated time)."""

    def report(n_frames: int, sim_s: float) -> None:
        print(
            f"render: {n_frames} frames, {sim_s:.1f} s of about {duration_s:.1f} s simulated",
            file=sys.stderr,
            flush=True,
        )

    return report


def _run(args, backend, video=None, frames=None, fps=30.0, size=(640, 480), camera="oblique"):
    from ..robot.replay import run_replay
    from ..robot.safety import CommandLog, SafetyLayer

    kp_c, kp_t, ref_c, ref_t, label = _what_to_replay(args)
    plan, cfg = _plan_and_config(args, kp_c, kp_t)
    log = CommandLog(args.log_commands) if args.log_commands else None
    pos_f = open(args.log_positions, "w", encoding="utf-8") if args.log_positions else None
    backend.connect()
    try:
        if video or frames:
            from ..robot.render import attach_recorder

            attach_recorder(
                backend,
                video=video,
                frames_dir=frames,
                fps=fps,
                width=size[0],
                height=size[1],
                camera=camera,
                progress=_render_progress(plan.duration_s),
            )
        safety = SafetyLayer(backend, log=log)
        with _sigterm_as_interrupt():
            try:
                rep = run_replay(
                    backend, safety, plan, cfg, reference_counts=ref_c, reference_t_s=ref_t, log_positions=pos_f
                )
            except KeyboardInterrupt:  # Ctrl-C / SIGTERM: stop where the arms are, not at the last goal
                _hold_where_it_is(backend, safety)
                raise
        if backend.connected:
            safety.hold()
    finally:
        try:
            backend.disconnect(torque_off=bool(getattr(args, "torque_off", False)))
        finally:
            if pos_f:
                pos_f.close()
            if log:
                log.close()
    return rep, label


def backend_stats(backend) -> dict:
    """What a backend counted that the report must show: ``raw_clipped_values`` (goals a servo config's
    direction/offset put outside the servo's 0..4095, sent as the nearest end) when non-zero, with a
    warning on stderr. A config that loads cannot do that (robot.dynamixel.config refuses it): this is
    the last line of defence reporting itself."""
    n = int(backend.raw_clipped_values)  # MotorBackend: 0 unless the backend maps to a device range
    if not n:
        return {}
    print(
        f"keyclone: warning: {n} goal value(s) fell outside the servo's 0..4095 after the servo config's "
        "direction/offset_counts and were sent as the nearest end (the arm did not reach them); check "
        "offset_counts in the servo config (docs/hardware.md, section 3)",
        file=sys.stderr,
        flush=True,
    )
    return {"raw_clipped_values": n}


def _print_report(rep, label, args, video=None, extra: dict | None = None) -> None:
    d = rep.to_dict()
    d["action"] = label
    if video:
        d["video"] = str(video)
    d.update(extra or {})
    if args.json:
        print(json.dumps(d, indent=2))
        return
    cb = "on" if rep.continuous else "off"
    print(f"replayed {label} on {rep.backend}: continuous bit {cb}, advance {rep.advance}, speed x{rep.speed_factor:g}")
    print(f"  standstills        {rep.standstills} ({rep.standstill_s:.2f} s)")
    print(
        f"  tracking RMS       {rep.tracking_rms_deg:.2f} deg (max {rep.tracking_max_deg:.2f}) vs {rep.tracking_reference}"
    )
    print(f"  duration           {rep.duration_s:.2f} s (scheduled {rep.scheduled_s:.2f} s)")
    print(f"  commands           {rep.commands}; key poses {rep.key_poses}; late {rep.late_key_poses}")
    if d.get("raw_clipped_values"):
        print(f"  raw clipped        {d['raw_clipped_values']} goal values (outside the servo's 0..4095)")
    if video:
        print(f"  video              {video}")


def _check_video(path: str | None, option: str = "--video") -> None:
    if path and not path.lower().endswith(".mp4"):
        raise InputError("the video file must end in .mp4", path=path)
    check_parent(path, option)


def _check_outputs(args) -> None:
    """Numbers worded as the options typed, and the folders of the files to write."""
    check_options(args, REPLAY_CHECKS)
    for attr, option in (("log_positions", "--log-positions"), ("log_commands", "--log-commands")):
        check_parent(getattr(args, attr, None), option)


def cmd_replay(args) -> int:
    _check_outputs(args)
    _check_video(args.video)
    if args.video and args.backend != "sim":
        raise InputError("--video needs --backend sim (the real robot is filmed with a camera)")
    if args.backend != "dynamixel" and (args.config or args.port):
        raise InputError("--config/--port are for --backend dynamixel")
    backend = _make_backend(args)
    try:
        rep, label = _run(args, backend, video=args.video)
    finally:
        stats = backend_stats(backend)
    _print_report(rep, label, args, video=args.video, extra=stats)
    return 0


def cmd_render(args) -> int:
    if not args.out and not args.frames:
        raise InputError("give --out FILE.mp4 and/or --frames DIR")
    _check_outputs(args)
    _check_video(args.out, "--out")
    try:
        w, h = (int(x) for x in args.size.lower().split("x"))
    except ValueError as e:
        raise InputError(f"--size must look like 640x480, got {args.size!r}") from e
    if not (16 <= w <= 1280 and 16 <= h <= 720):
        raise InputError("--size must be within 16x16 .. 1280x720")
    args.backend, args.torque_off = "sim", False
    from ..robot.backends import make_backend

    rep, label = _run(
        args, make_backend("sim"), video=args.out, frames=args.frames, fps=args.fps, size=(w, h), camera=args.camera
    )
    _print_report(rep, label, args, video=args.out)
    return 0


def _parse_ids(text: str) -> list[int]:
    """``--ids`` (``1-20``, ``1,2,3``, ``1-6,10``) -> the IDs in the order given, each once; an InputError
    says what is wrong (empty, not a number, a reversed range, an ID outside 0..252)."""
    if not text.strip():
        raise InputError("--ids is empty: give IDs within 0..252 such as 1-20, 1,2,3 or 1-6,10")
    ids: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            raise InputError(f"--ids {text!r}: an empty item between commas; write e.g. 1,2,3")
        a, dash, b = part.partition("-")
        try:
            lo, hi = (int(a), int(b)) if dash else (int(part), int(part))
        except ValueError:
            raise InputError(f"--ids {text!r}: {part!r} is not an ID or a range; write e.g. 1-20 or 1,2,3") from None
        if dash and lo > hi:
            raise InputError(f"--ids {text!r}: the range {part} is reversed; write {hi}-{lo}")
        for v in (lo, hi):
            if not 0 <= v <= 252:
                raise InputError(
                    f"--ids {text!r}: ID {v} is outside 0..252 (Dynamixel IDs; 253 and up are "
                    "reserved, 254 is broadcast)"
                )
        ids.extend(i for i in range(lo, hi + 1) if i not in ids)
    return ids


def _scan_progress(port: str):
    """Progress on stderr during a scan: each servo that answers, and every SCAN_PROGRESS_EVERY IDs."""
    shown = [0]  # how many of ``found`` were announced

    def report(done: int, total: int, found) -> None:
        for r in found[shown[0] :]:
            print(f"servos scan: ID {r.servo_id} answered ({r.model_name})", file=sys.stderr, flush=True)
        shown[0] = len(found)
        if done % SCAN_PROGRESS_EVERY == 0 or done == total:
            print(
                f"servos scan: {port}: {done} of {total} IDs pinged, {len(found)} answered", file=sys.stderr, flush=True
            )

    return report


def cmd_servos_scan(args) -> int:
    if args.baud not in SCAN_BAUD_RATES:
        raise InputError(
            f"--baud {args.baud} is not a rate the MX-28 runs at; use one of {', '.join(map(str, SCAN_BAUD_RATES))}"
        )
    check_options(args, SERVO_CHECKS)
    ids = _parse_ids(args.ids)
    from ..robot.dynamixel import scan

    found = scan(
        args.port,
        args.baud,
        args.protocol,
        ids=ids,
        latency_timer_ms=args.latency_ms,
        progress=_scan_progress(args.port),
    )
    if args.json:
        print(json.dumps([r.__dict__ for r in found], indent=2))
        return 0
    print(f"{args.port} at {args.baud} bps, protocol {args.protocol}.0: {len(found)} of {len(ids)} IDs answered")
    for r in found:
        fw = "?" if r.firmware is None else r.firmware
        err = f"  error 0x{r.error:02x}" if r.error else ""
        print(f"  ID {r.servo_id:3d}  model {r.model_number:5d} {r.model_name:12s} firmware {fw}{err}")
    return 0


def cmd_servos_read(args) -> int:
    import dataclasses

    from ..robot.dynamixel import DynamixelConfig, load_config
    from ..robot.dynamixel.backend import read_present

    check_options(args, SERVO_CHECKS)
    cfg = load_config(args.config) if args.config else DynamixelConfig()
    over = {k: getattr(args, k) for k in ("port", "baud", "protocol") if getattr(args, k) is not None}
    if args.latency_ms is not None:
        over["latency_timer_ms"] = args.latency_ms
    try:
        cfg = dataclasses.replace(cfg, **over)
    except ValueError as e:
        raise InputError(str(e)) from e
    rows = read_present(cfg)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"{cfg.port}, protocol {cfg.protocol}.0 (torque untouched)")
    print("  joint              ID    raw  keyclone counts  offset if this is the rest pose")
    for r in rows:
        print(
            f"  {r['joint']:17s} {r['servo_id']:3d}  {r['raw']:5d}  {r['counts']:15d}  {r['offset_if_reference_pose']:+d}"
        )
    return 0


# the bench lives in its own module (imported last: it uses the loaders above)
from .replay_bench import bench_one, cmd_bench_replay, decomposition, markdown_table  # noqa: E402,F401
