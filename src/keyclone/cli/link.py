"""``keyclone keygen | stream | robot``: thin wrappers over link/ and robot/."""

from __future__ import annotations

import json
import math
import signal
import sys
import threading

from ..errors import InputError
from ..robot.emulation import WATCHDOG_MS
from .common import check_options, check_parent

DEMO_ACTIONS = ("I", "II", "III", "IV")
EXIT_NO_ROBOT = 3  # `keyclone stream`: no robot answered the handshake (documented in its --help)

# option checks worded as typed: (attribute, option, lo, hi, lo exclusive, unit)
STREAM_CHECKS = (
    ("fast_rate_hz", "--fast-rate-hz", 0.0, None, True, "Hz"),
    ("rest_s", "--rest-s", 0.0, None, False, "s"),
    ("end_repeats", "--end-repeats", 0, None, False, ""),
)
ROBOT_CHECKS = (
    ("watchdog_ms", "--watchdog-ms", *WATCHDOG_MS, False, "ms"),
    ("max_step_counts", "--max-step-counts", 0, None, False, "counts"),
    ("max_clock_skew_s", "--max-clock-skew-s", 0.0, None, False, "s"),
    ("realtime_priority", "--realtime-priority", 0, 99, False, ""),
    ("exit_after_idle", "--exit-after-idle", 0.0, None, True, "s"),
    ("max_actions", "--max-actions", 1, None, False, ""),
)


def register(sub) -> None:
    p = sub.add_parser("keygen", help="write a new random link key (mode 0600) for stream and robot")
    p.add_argument("file", metavar="FILE")
    p.add_argument("--force", action="store_true", help="replace an existing key file")
    p.set_defaults(func=cmd_keygen)

    p = sub.add_parser(
        "stream",
        help="PC side: send a recording, the demonstrator or a live source to the robot",
        epilog=f"exit status: 0 streamed; 2 bad input (an unresolvable --to host, a missing file, "
        f"...); {EXIT_NO_ROBOT} no robot answered the handshake within 2 s (none listening at --to, "
        "another key, no route): nothing was streamed",
    )
    p.add_argument("inputs", nargs="*", metavar="INPUT", help="skeleton files; each one is one action")
    p.add_argument("--demo", metavar="NAME", help=f"a demonstrator action ({', '.join(DEMO_ACTIONS)}) or 'all'")
    p.add_argument("--source", metavar="SPEC", help="live source: camera:INDEX, video:PATH, realsense[:SERIAL]")
    p.add_argument("--to", required=True, metavar="HOST:PORT", help="the robot's --listen address")
    p.add_argument("--key", required=True, metavar="FILE", help="link key (keyclone keygen FILE)")
    pace = "realtime: at the source's own frame times; fast: --fast-rate-hz datagrams a second"
    p.add_argument("--pace", choices=("realtime", "fast"), default="realtime", help=pace)
    rate = "--pace fast: datagrams a second, > 0 (default %(default)g; the robot's socket buffer is finite)"
    p.add_argument("--fast-rate-hz", type=float, default=1000.0, metavar="HZ", help=rate)
    algorithm = "streaming key-pose detector (keyclone.keypose); 'fallback' = built-in stand-in"
    p.add_argument("--algorithm", metavar="NAME", help=algorithm)
    p.add_argument(
        "--filter", choices=("one-euro", "none"), default="one-euro", help="jitter filter (default %(default)s)"
    )
    p.add_argument("--db", metavar="PATH", help="action library whose codebook gives group IDs")
    rest = "--pace realtime: seconds of pause between two actions, >= 0 (default %(default)g)"
    p.add_argument("--rest-s", type=float, default=1.0, metavar="S", help=rest)
    repeats = "extra copies of each action's END packet, >= 0 (default %(default)s)"
    p.add_argument("--end-repeats", type=int, default=4, metavar="N", help=repeats)
    p.set_defaults(func=cmd_stream)

    p = sub.add_parser("robot", help="robot side: emulate, memorize, hold on silence; only authentic packets move it")
    p.add_argument("--listen", default="127.0.0.1:9870", metavar="HOST:PORT", help="UDP address (port 0 = any)")
    p.add_argument("--key", required=True, metavar="FILE", help="link key (keyclone keygen FILE)")
    p.add_argument("--backend", default="mock", help="mock | sim | dynamixel (default %(default)s)")
    p.add_argument(
        "--backend-config",
        "--config",
        dest="backend_config",
        metavar="PATH",
        help="--backend dynamixel: servo config file (.json/.toml: bus and servos, docs/hardware.md); "
        "--config is the same option, as in replay and servos read",
    )
    option = "extra backend constructor option (repeatable; numbers and true/false parsed)"
    p.add_argument("--backend-option", action="append", default=[], metavar="KEY=VALUE", help=option)
    p.add_argument("--db", metavar="PATH", help="action library for memorization (omit: emulate only)")
    p.add_argument("--log-commands", metavar="FILE", help="JSON line per motor command: t, counts, source")
    log_time = (
        '"t" in --log-commands: seconds since the robot started (relative) or the raw monotonic clock, '
        "to line up with other logs (default %(default)s)"
    )
    p.add_argument("--log-time", choices=("relative", "monotonic"), default="relative", help=log_time)
    p.add_argument("--events", metavar="FILE", help="JSON-lines events (default: stdout)")
    on_stop = "at Ctrl-C / SIGTERM / exit: hold the last position, or relax the motors (default %(default)s)"
    p.add_argument("--on-stop", choices=("hold", "torque-off"), default="hold", help=on_stop)
    p.add_argument("--max-actions", type=int, metavar="N", help="exit after N actions")
    p.add_argument("--exit-after-idle", type=float, metavar="S", help="exit after S seconds without a valid packet")
    watchdog = (
        f"hold after this long without a valid packet, {WATCHDOG_MS[0]:g}..{WATCHDOG_MS[1]:g} (default %(default)g)"
    )
    p.add_argument("--watchdog-ms", type=float, default=500.0, help=watchdog)
    step = "largest goal change per command, >= 0 (0 = off; default %(default)s)"
    p.add_argument("--max-step-counts", type=int, default=400, help=step)
    skew = "reject packets whose send time is this far from the robot's clock (0 = off, the default)"
    p.add_argument("--max-clock-skew-s", type=float, default=0.0, help=skew)
    rt = "run the control loop SCHED_FIFO at priority N (Linux, needs CAP_SYS_NICE; 0 = off)"
    p.add_argument("--realtime-priority", type=int, default=0, metavar="N", help=rt)
    p.set_defaults(func=cmd_robot)


def cmd_keygen(args) -> int:
    from ..link.packet import write_key

    p = write_key(args.file, overwrite=args.force)
    print(f"wrote a 256-bit link key to {p} (mode 0600); give the same file to `stream --key` and `robot --key`")
    return 0


def _read_key(path: str) -> bytes:
    import warnings

    from ..link.packet import read_key

    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        key = read_key(path)
    for x in w:
        print(f"keyclone: warning: {x.message}", file=sys.stderr)
    return key


def _group_lookup(db_path: str):
    """counts -> the library codebook's group ID (None beyond its tolerance), or None without a codebook."""
    from ..library import Library

    lib = Library.open(db_path, create=False)
    try:
        cb = getattr(lib, "codebook", None)  # a library without group IDs has none
        cb = None if cb is None or len(cb) == 0 else cb.copy()
    finally:
        lib.close()
    if cb is None:
        return None

    def group_of(counts):
        gid, dist = cb.nearest(counts)
        return int(gid) if dist <= getattr(cb, "tolerance_deg", float("inf")) else None

    return group_of


def _file_actions(paths):
    from ..kinematics import solve
    from ..source import load
    from ..source.skeleton import inferred_warning

    for path in paths:
        sk = load(path)
        if (
            msg := inferred_warning(sk.inferred_fraction())
        ) is not None:  # the robot would imitate and memorize a guess
            print(f"{path}: warning: {msg}", file=sys.stderr, flush=True)
        traj = solve(sk)
        yield traj.counts, traj.times_s


def _demo_actions(names):
    from ..kinematics import solve
    from ..source.demonstrator import demo_action

    for n in names:
        traj = solve(demo_action(n))
        yield traj.counts, traj.times_s


def _live_action(spec: str, stop: threading.Event, fast: bool = False):
    from ..kinematics import FrameSolver, angles_to_counts_float, clamp_counts
    from ..source.live import open_live_source, parse_spec
    from ..source.skeleton import InferredMonitor

    # a recording replayed as a live source (file:, demo:) may go faster than real time
    opts = {"realtime": False} if fast and parse_spec(spec).kind in ("file", "demo") else {}
    src = open_live_source(spec, **opts)
    solver = FrameSolver()
    last_t, dropped = None, 0
    with src:
        monitor = InferredMonitor(src.joint_names)
        for fr in src.frames():
            if stop.is_set():
                break
            t = float(fr.t_s)
            if not math.isfinite(t) or (last_t is not None and not t > last_t):  # a clock that repeats, steps back
                dropped += 1
                if dropped == 1:
                    why = "not a finite time" if not math.isfinite(t) else f"not after the previous one ({last_t:g} s)"
                    print(
                        f"{spec}: warning: a frame's time {t:g} s is {why}; such frames are dropped",
                        file=sys.stderr,
                        flush=True,
                    )
                continue
            last_t = t
            if (msg := monitor.update(fr.t_s, fr.confidence)) is not None:
                print(f"{spec}: warning (last {monitor.window_s:g} s): {msg}", file=sys.stderr, flush=True)
            counts, _ = clamp_counts(angles_to_counts_float(solver.step(fr.positions_m, src.joint_names)))
            yield counts, t


def cmd_stream(args) -> int:
    from ..link.sender import NoAnswerError, PacketSender, parse_hostport, resolve_destination
    from ..link.stream import ActionPipeline, StreamConfig, make_detector, stream_actions

    chosen = [bool(args.inputs), args.demo is not None, args.source is not None]
    if sum(chosen) != 1:
        raise InputError("give exactly one of: INPUT files, --demo NAME, --source SPEC")
    check_options(args, STREAM_CHECKS)
    host, port = parse_hostport(args.to, what="--to")
    to = resolve_destination(host, port, what="--to")
    key = _read_key(args.key)
    try:
        cfg = StreamConfig(
            filter=args.filter,
            pace=args.pace,
            fast_rate_hz=args.fast_rate_hz,
            rest_s=args.rest_s,
            end_repeats=args.end_repeats,
        )
    except ValueError as e:
        raise InputError(str(e)) from None
    try:
        make_detector(args.algorithm)
    except (ValueError, KeyError) as e:
        raise InputError(f"--algorithm: {e}") from None
    group_of = _group_lookup(args.db) if args.db else None
    stop = threading.Event()
    live = args.source is not None
    if args.inputs:
        actions = _file_actions(args.inputs)
    elif args.demo is not None:
        names = DEMO_ACTIONS if args.demo == "all" else (args.demo,)
        actions = _demo_actions(names)
    else:
        actions = [_live_action(args.source, stop, fast=args.pace == "fast")]
    old = signal.signal(signal.SIGINT, lambda n, f: stop.set())
    old_term = signal.signal(signal.SIGTERM, lambda n, f: stop.set())
    try:

        def first_error(e: OSError) -> None:  # once, as soon as it happens: the stream goes on
            print(
                f"keyclone: warning: cannot send to {args.to} ({e.strerror or e}); the robot gets nothing "
                "while this lasts",
                file=sys.stderr,
                flush=True,
            )

        with PacketSender(key, to, on_first_error=first_error) as sender:  # the first send makes the handshake
            res = stream_actions(
                actions,
                sender,
                lambda: ActionPipeline(make_detector(args.algorithm), cfg, group_of),
                cfg,
                live=live,
                should_stop=(lambda: stop.is_set() and not live),
            )
            res_d = {**res.as_dict(), "send_errors": sender.stats.send_errors}
    except NoAnswerError as e:
        print(f"keyclone: error: {e}", file=sys.stderr)
        return EXIT_NO_ROBOT
    finally:
        signal.signal(signal.SIGINT, old)
        signal.signal(signal.SIGTERM, old_term)
    print(json.dumps({"event": "streamed", "to": args.to, **res_d}))
    errors, sent = res_d["send_errors"], sender.stats.sent
    if errors:
        print(
            f"keyclone: warning: {errors} of {errors + sent} datagrams could not be sent to {args.to}", file=sys.stderr
        )
    return 0


def _parse_option(text: str) -> tuple[str, object]:
    k, sep, v = text.partition("=")
    if not sep or not k:
        raise InputError(f"--backend-option expects KEY=VALUE, got {text!r}")
    low = v.lower()
    if low in ("true", "false"):
        return k, low == "true"
    for conv in (int, float):
        try:
            return k, conv(v)
        except ValueError:
            pass
    return k, v


def cmd_robot(args) -> int:
    from ..link.sender import parse_hostport
    from ..robot.emulation import EmulationConfig
    from ..robot.safety import SafetyConfig
    from ..robot.server import RobotConfig, RobotServer

    check_options(args, ROBOT_CHECKS)
    check_parent(args.log_commands, "--log-commands")
    listen = parse_hostport(args.listen, what="--listen")
    key = _read_key(args.key)
    opts = dict(_parse_option(o) for o in args.backend_option)
    if args.backend_config:
        if args.backend != "dynamixel":
            raise InputError(
                f"--backend-config/--config applies to --backend dynamixel (the servo config), "
                f"not --backend {args.backend}",
                path=args.backend_config,
            )
        opts["config_path"] = args.backend_config
    try:
        cfg = RobotConfig(
            listen=listen,
            key=key,
            backend=args.backend,
            backend_options=opts,
            db_path=args.db,
            log_commands=args.log_commands,
            log_time=args.log_time,
            events_path=args.events,
            on_stop=args.on_stop,
            max_actions=args.max_actions,
            exit_after_idle_s=args.exit_after_idle,
            max_clock_skew_s=args.max_clock_skew_s,
            realtime_priority=args.realtime_priority,
            emulation=EmulationConfig(watchdog_ms=args.watchdog_ms),
            safety=SafetyConfig(max_step_counts=args.max_step_counts),
        )
    except ValueError as e:
        raise InputError(str(e)) from None
    server = RobotServer(cfg)
    try:
        server.run()
    finally:
        from ..robot.session import raw_clipped_warning

        if server.backend is not None and (msg := raw_clipped_warning(int(server.backend.raw_clipped_values))):
            print(f"keyclone: warning: {msg}", file=sys.stderr, flush=True)
    return 0
