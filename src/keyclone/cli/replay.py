"""``keyclone replay | render | servos scan | servos read``: parse, call ``robot.session`` /
``robot.dynamixel``, print."""

from __future__ import annotations

import json
import sys

from ..errors import InputError
from .common import check_options, check_parent

BACKENDS = ("sim", "mock", "dynamixel")
ADVANCES = ("auto", "taken", "joint", "track")
FPS_RANGE = (1.0, 120.0)  # render --fps (simulated-time frames a second)
# option checks worded as typed: (attribute, option, lo, hi, lo exclusive, unit); ReplayConfig checks again
REPLAY_CHECKS = (
    ("speed", "--speed", 0.05, 20.0, False, ""),
    ("push_counts", "--push-counts", 0, None, False, "counts"),
    ("control_period_ms", "--control-period-ms", 1.0, 1000.0, False, "ms"),
    ("track_lead_ms", "--track-lead-ms", 0.0, 1000.0, True, "ms"),
    ("fps", "--fps", *FPS_RANGE, False, "frames/s"),
)
# servos scan: the rates robot.dynamixel accepts (a copy, so --help needs no SDK import; a test keeps them equal)
SCAN_BAUD_RATES = (9600, 57600, 115200, 1000000, 2000000, 3000000, 4000000)
SERVO_CHECKS = (("latency_ms", "--latency-ms", 0.0, 100.0, True, "ms"),)  # as the servo config's latency_timer_ms
SCAN_PROGRESS_EVERY = 32  # IDs between two progress lines (about 1 s at --latency-ms 16)


def add_track_args(p) -> None:
    lead = "--advance track: how far ahead of now the goal is taken (servo lag), > 0 and <= 1000 (default 50)"
    p.add_argument("--track-lead-ms", type=float, metavar="MS", help=lead)


def replay_config(args, **fields):
    """The ReplayConfig of the replay options given (and ``fields``); a bad value is an InputError."""
    from ..robot.replay import ReplayConfig

    extra = {"push_counts": args.push_counts} if args.push_counts is not None else {}
    if args.track_lead_ms is not None:
        extra["track_lead_s"] = args.track_lead_ms / 1000.0
    try:
        return ReplayConfig(
            speed_factor=args.speed, push_policy=args.push_policy, advance=args.advance, **extra, **fields
        )
    except ValueError as e:
        raise InputError(str(e)) from e


def _add_replay_args(p, *, backend: bool = True) -> None:
    p.add_argument("action_id", nargs="?", type=int, metavar="ACTION_ID", help="stored action (with --db)")
    p.add_argument("--db", metavar="PATH", help="action library (keyclone library)")
    p.add_argument("--input", metavar="FILE", help="a recording (or demo:NAME) to replay / to compare against")
    p.add_argument("--keyposes", metavar="ALG", help="key-pose detector for --input (default keyclone.keypose's)")
    if backend:
        p.add_argument("--backend", choices=BACKENDS, default="sim", help="default %(default)s")
        p.add_argument("--config", metavar="FILE", help="dynamixel: servo config (.json/.toml, docs/hardware.md)")
        p.add_argument("--port", help="dynamixel: serial port (overrides the config)")
        p.add_argument("--baud", type=int, help="dynamixel: baud rate (overrides the config)")
        p.add_argument("--protocol", type=int, choices=(1, 2), help="dynamixel: protocol (overrides the config)")
    p.add_argument("--no-continuous", action="store_true", help="replay without the continuous bit")
    speed = "speed factor, 0.05..20 (2 = twice as fast; default %(default)g)"
    p.add_argument("--speed", type=float, default=1.0, metavar="F", help=speed)
    push = "continuous-bit constant: how far beyond a key pose the goal is pushed, counts >= 0 (default 120)"
    p.add_argument("--push-counts", type=int, metavar="N", help=push)
    policy = "push only joints that keep their direction, or every moving joint (default %(default)s)"
    p.add_argument("--push-policy", choices=("same_direction", "always"), default="same_direction", help=policy)
    p.add_argument(
        "--advance",
        choices=ADVANCES,
        default="auto",
        help="joint: each joint goes on once it took its key pose; taken: the whole pose first; "
        "track: time-aligned goals (the 55 rpm-feasible trajectory --track-lead-ms ahead, "
        "every step); auto (default): track with the continuous bit, "
        "taken without (the paper's robot without it)",
    )
    add_track_args(p)
    period = "one control step (read the servos, decide, command), 1..1000 ms (default %(default)g)"
    p.add_argument("--control-period-ms", type=float, default=20.0, metavar="MS", help=period)
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--log-positions", metavar="FILE", help="JSON line per control step: t, measured counts")
    p.add_argument("--log-commands", metavar="FILE", help="JSON line per motor command: t, counts, source")


def register(sub) -> None:
    p = sub.add_parser("replay", help="replay a stored action (or a recording) on sim, mock or the real servos")
    _add_replay_args(p)
    p.add_argument("--video", metavar="FILE.mp4", help="sim only: write an MP4 of the replay")
    p.add_argument("--torque-off", action="store_true", help="relax the motors at the end (default: hold)")
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser("render", help="replay on the simulated robot and write an MP4 (and/or PNG frames)")
    _add_replay_args(p, backend=False)
    p.add_argument("--out", metavar="FILE.mp4", help="the video file")
    p.add_argument("--frames", metavar="DIR", help="also write one PNG per frame here")
    fps = f"frames per second of simulated time, {FPS_RANGE[0]:g}..{FPS_RANGE[1]:g} (default %(default)g)"
    p.add_argument("--fps", type=float, default=30.0, help=fps)
    size = "frame size in pixels, 16x16 .. 1280x720 (default %(default)s)"
    p.add_argument("--size", default="640x480", metavar="WxH", help=size)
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
    baud = f"bus speed in bps, one of {', '.join(map(str, SCAN_BAUD_RATES))} (default %(default)s)"
    s.add_argument("--baud", type=int, default=1000000, help=baud)
    protocol = "1 = MX-28 firmware (Protocol 1.0), 2 = MX-28 (2.0) firmware (default %(default)s)"
    s.add_argument("--protocol", type=int, choices=(1, 2), default=1, help=protocol)
    ids = "IDs to ping, within 0..252: a range 1-20, a list 1,2,3 or both 1-6,10 (default %(default)s)"
    s.add_argument("--ids", default="0-252", help=ids)
    latency = "USB latency timer used for status timeouts, > 0 and <= 100 ms (default %(default)g)"
    s.add_argument("--latency-ms", type=float, default=16.0, help=latency)
    s.add_argument("--json", action="store_true", help="print what answered as JSON")
    s.set_defaults(func=cmd_servos_scan)
    r = ss.add_parser("read", help="read each joint's present position (torque untouched): for calibration")
    r.add_argument("--config", metavar="FILE", help="servo config (.json/.toml); default: OP2 IDs")
    r.add_argument("--port", help="serial port (overrides the config)")
    r.add_argument("--baud", type=int)
    r.add_argument("--protocol", type=int, choices=(1, 2))
    r.add_argument(
        "--latency-ms", type=float, help="USB latency timer for timeouts, > 0 and <= 100 ms (default: config's)"
    )
    r.add_argument("--json", action="store_true")
    r.set_defaults(func=cmd_servos_read)


def _print_report(res, args, video=None) -> None:
    rep = res.report
    d = {**rep.to_dict(), "action": res.label}
    if video:
        d["video"] = str(video)
    if res.raw_clipped_values:
        d["raw_clipped_values"] = res.raw_clipped_values
    if args.json:
        print(json.dumps(d, indent=2))
        return
    cb = "on" if rep.continuous else "off"
    print(
        f"replayed {res.label} on {rep.backend}: continuous bit {cb}, advance {rep.advance}, speed x{rep.speed_factor:g}"
    )
    print(f"  standstills        {rep.standstills} ({rep.standstill_s:.2f} s)")
    print(
        f"  tracking RMS       {rep.tracking_rms_deg:.2f} deg (max {rep.tracking_max_deg:.2f}) vs {rep.tracking_reference}"
    )
    print(f"  duration           {rep.duration_s:.2f} s (scheduled {rep.scheduled_s:.2f} s)")
    print(f"  commands           {rep.commands}; key poses {rep.key_poses}; late {rep.late_key_poses}")
    if res.raw_clipped_values:
        print(f"  raw clipped        {res.raw_clipped_values} goal values (outside the servo's 0..4095)")
    if video:
        print(f"  video              {video}")


def _warn(msg: str) -> None:
    print(f"keyclone: warning: {msg}", file=sys.stderr, flush=True)


def _session(args, backend: str, video=None, video_option="--video", frames=None, **opts):
    """Check the options, load what to replay, run the session (``opts``: SessionConfig / Video fields)."""
    from ..robot.session import SessionConfig, Video, replay_source, run_session

    check_options(args, REPLAY_CHECKS)
    if video and not video.lower().endswith(".mp4"):
        raise InputError("the video file must end in .mp4", path=video)
    for path, option in (
        (video, video_option),
        (args.log_positions, "--log-positions"),
        (args.log_commands, "--log-commands"),
    ):
        check_parent(path, option)
    cfg = replay_config(args, continuous=not args.no_continuous, control_period_s=args.control_period_ms / 1000.0)
    src = replay_source(args.action_id, args.db, args.input, args.keyposes)
    for w in src.warnings:
        _warn(w)
    film = None
    if video or frames:
        duration_s = cfg.plan(src.kp_counts, src.kp_t_s).duration_s

        def progress(n_frames: int, sim_s: float) -> None:
            print(
                f"render: {n_frames} frames, {sim_s:.1f} s of about {duration_s:.1f} s simulated",
                file=sys.stderr,
                flush=True,
            )

        film = Video(
            video, frames, progress=progress, **{k: opts.pop(k) for k in ("fps", "size", "camera") if k in opts}
        )
    s = SessionConfig(
        src, cfg, backend, video=film, log_positions=args.log_positions, log_commands=args.log_commands, **opts
    )
    return run_session(s, warn=_warn)


def cmd_replay(args) -> int:
    if args.video and args.backend != "sim":
        raise InputError("--video needs --backend sim (the real robot is filmed with a camera)")
    if args.backend != "dynamixel" and (args.config or args.port):
        raise InputError("--config/--port are for --backend dynamixel")
    opts = {}
    if args.backend == "dynamixel":
        opts = {k: getattr(args, k) for k in ("port", "baud", "protocol") if getattr(args, k) is not None}
        if args.config:
            opts["config_path"] = args.config
    res = _session(args, args.backend, args.video, backend_options=opts, torque_off=args.torque_off)
    _print_report(res, args, video=args.video)
    return 0


def cmd_render(args) -> int:
    if not args.out and not args.frames:
        raise InputError("give --out FILE.mp4 and/or --frames DIR")
    try:
        w, h = (int(x) for x in args.size.lower().split("x"))
    except ValueError as e:
        raise InputError(f"--size must look like 640x480, got {args.size!r}") from e
    if not (16 <= w <= 1280 and 16 <= h <= 720):
        raise InputError("--size must be within 16x16 .. 1280x720")
    res = _session(args, "sim", args.out, "--out", args.frames, fps=args.fps, size=(w, h), camera=args.camera)
    _print_report(res, args, video=args.out)
    return 0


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
    from ..robot.dynamixel import scan
    from ..robot.dynamixel.config import parse_ids

    ids = parse_ids(args.ids)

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
