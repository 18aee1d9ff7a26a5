"""``keyclone record``: parse, then ``keyclone.source.record.run_record``."""

from __future__ import annotations

from pathlib import Path


def cmd_record(args) -> int:
    from ..source.record import RecordConfig, run_record

    return run_record(RecordConfig(args.source, Path(args.out), args.seconds, args.preview, args.max_frames))


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "record",
        help="record a live source (camera, video, RealSense) to a skeleton CSV",
        description="Record a live skeleton source into the generic CSV format. Sources: camera:INDEX, "
        "video:PATH, realsense[:SERIAL] (need the camera extra: make camera), file:PATH, demo:NAME.",
    )
    spec = "camera:INDEX | video:PATH | realsense[:SERIAL] | file:PATH | demo:NAME"
    p.add_argument("--source", required=True, metavar="SPEC", help=spec)
    p.add_argument("--out", required=True, metavar="FILE.csv", help="CSV file to write")
    seconds = "stop after S seconds of capture time (default: until the source ends or Ctrl-C)"
    p.add_argument("--seconds", type=float, default=0.0, metavar="S", help=seconds)
    p.add_argument("--max-frames", type=int, default=0, metavar="N", help="stop after N recorded frames")
    p.add_argument("--preview", action="store_true", help="show a preview window (skipped without a display)")
    p.set_defaults(func=cmd_record)
