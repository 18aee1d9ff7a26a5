"""``keyclone demo``: the paper's experiment in one command (``make demo``); the work is in ``orchestrate.demo``."""

from __future__ import annotations

import argparse

HELP = """\
The paper's experiment, no hardware needed: the built-in demonstrator performs Actions
I-IV; the robot side (simulated humanoid, a fresh library in OUT) and the PC side run as
two processes over authenticated UDP on 127.0.0.1; the robot memorizes the new actions,
recognises the repeat, then replays Action I with and without the continuous bit.
Writes OUT/summary.json, OUT/report.html and OUT/replay.mp4. --pace fast (default): the
frames as fast as the link allows; realtime: at the recording's rate (about 15 s an action).
"""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "demo",
        help="the whole system in one command (make demo)",
        description=HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", default="demo-out", metavar="DIR", help="output folder (default: demo-out)")
    inputs = "real recordings (e.g. MSR *_skeleton3D.txt) instead of the demonstrator"
    p.add_argument("--input", nargs="+", metavar="FILE", help=inputs)
    pace = "frame pacing of the PC side (default: fast)"
    p.add_argument("--pace", choices=("realtime", "fast"), default="fast", help=pace)
    p.add_argument("--seed", type=int, default=0, help="demonstrator seed (default 0)")
    actions = "demonstrator actions in order, comma-separated (default I,II,III,IV)"
    p.add_argument("--actions", default="I,II,III,IV", metavar="LIST", help=actions)
    p.add_argument("--no-video", action="store_true", help="skip replay.mp4")
    p.add_argument("--json", action="store_true", help="print summary.json instead of the table")
    p.set_defaults(func=run)


def run(args) -> int:
    import json
    import sys
    from pathlib import Path

    from rich.console import Console

    from ..orchestrate.demo import DemoConfig, Progress, run_demo

    # progress on stderr with --json, so stdout is exactly the summary
    console = Console(width=max(Console().width, 120), stderr=bool(args.json))
    cfg = DemoConfig(
        out_dir=Path(args.out),
        inputs=tuple(Path(p) for p in (args.input or ())),
        names=tuple(n.strip() for n in args.actions.split(",") if n.strip()),
        pace=args.pace,
        seed=args.seed,
        video=not args.no_video,
    )

    class RichProgress(Progress):
        def step(self, text: str) -> None:
            status.update(f"[bold]{text}[/bold]")
            console.log(text)

        def done(self, text: str) -> None:
            console.log(f"[green]{text}[/green]")

    with console.status("starting ...") as status:
        summary = run_demo(cfg, RichProgress())
    acts = summary.get("actions") or []
    nothing = not any(a.get("decision") == "stored" for a in acts)
    if nothing:  # e.g. every input rejected (too short, all-zero): the report has nothing to replay
        why = "; ".join(f"{a.get('name')}: {a.get('decision')} {a.get('reason', '')}".strip() for a in acts)
        print(
            f"keyclone: error: the robot stored no action ({why or 'no action reached it'}); "
            f"see {Path(args.out) / 'summary.json'}",
            file=sys.stderr,
        )
    if args.json:
        print(json.dumps(summary, indent=2))
        return 2 if nothing else 0
    from rich.table import Table

    from ..report.html import demo_tables, fmt

    for title, heads, rows in demo_tables(summary).values():  # the tables of report.html
        t = Table(*heads, title=title)
        for r in rows:
            t.add_row(*(fmt(c) for c in r))
        console.print(t)
    if summary.get("outcome_as_paper") is False:
        for n in summary.get("outcome_notes", []):
            console.print(f"[red]{n}[/red]")
    elif summary.get("outcome_as_paper"):
        console.print("[green]Same outcome as the paper: I, II and IV stored, III recognised as I.[/green]")
    for f in summary.get("degraded", []):
        console.print(f"[yellow]reduced here: {f}[/yellow]")
    out = Path(args.out)
    console.print(
        f"done in {summary.get('elapsed_s')} s: {out / 'summary.json'}, {out / 'report.html'}"
        + (f", {out / 'replay.mp4'}" if (out / "replay.mp4").is_file() else "")
    )
    return 2 if nothing else 0
