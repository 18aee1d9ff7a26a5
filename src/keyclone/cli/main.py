"""``keyclone`` command line: one module per command group, composed here.

Each module in ``COMMAND_MODULES`` has ``register(subparsers)``, which adds its
commands and sets ``func(args) -> int`` on each; ``keyclone bench ...`` comes from
``keyclone.bench.cli``. Heavy imports (mujoco, matplotlib) happen inside the
handlers so ``keyclone --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ..errors import InputError, KeycloneError

COMMAND_MODULES = (
    "keyclone.cli.keyposes",  # keyposes, evaluate, plot
    "keyclone.cli.library",  # library ...
    "keyclone.cli.link",  # keygen, stream, robot
    "keyclone.cli.replay",  # replay, servos, render
    "keyclone.cli.demo",  # demo
    "keyclone.cli.record",  # record (live sources)
    "keyclone.cli.ik",  # ik-report
)

DESCRIPTION = """\
keyclone teaches a humanoid robot by demonstration.

A person moves in front of a depth camera (or a recording, or the built-in
demonstrator); keyclone turns the skeleton into six upper-body joint angles and
MX-28 motor counts, keeps only the key poses, stores each new action compactly in
an SQLite library (recognising actions it already knows), streams the motion to
the robot over authenticated UDP, and replays what it learned.

Start with:  keyclone demo --out demo-out/
"""


class SubcommandParser(argparse.ArgumentParser):
    """A command's parser: an unknown option is reported with *this* command's usage
    (``keyclone library list: error: unrecognized arguments: --bogus``), not the top-level one.
    Nested command groups (``add_subparsers`` on a command) inherit the class."""

    def parse_known_args(self, args=None, namespace=None):
        ns, extras = super().parse_known_args(args, namespace)
        if extras:
            self.error("unrecognized arguments: " + " ".join(extras))
        return ns, extras


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="keyclone", description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"keyclone {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=SubcommandParser)
    bench = sub.add_parser("bench", help="measure speed and memory (results go in docs/benchmarks.md)")
    bench_sub = bench.add_subparsers(dest="bench_command", metavar="WHAT")
    bench.set_defaults(func=lambda a: (bench.print_help(), 2)[1])
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    from ..bench.cli import register as register_bench

    register_bench(bench_sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        rc = func(args)
        sys.stdout.flush()  # a full disk under stdout is reported here, not at exit
    except InputError as e:
        print(f"keyclone: error: {e.one_line()}", file=sys.stderr)
        return 2
    except KeycloneError as e:
        print(f"keyclone: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("keyclone: interrupted", file=sys.stderr)  # a library keeps every action finished before it
        return 130
    except BrokenPipeError:  # e.g. `keyclone keyposes --json ... | head`
        _silence_stdout()
        return 0
    except OSError as e:
        if e.filename is not None:  # a path the user gave that cannot be opened (missing folder, a directory, ...)
            print(f"keyclone: error: {e.filename}: cannot open ({e.strerror or e})", file=sys.stderr)
        else:  # a write that failed: stdout or a log on a full disk, a device error
            _silence_stdout()
            print(
                f"keyclone: error: cannot write ({e.strerror or e}): free space or choose another output",
                file=sys.stderr,
            )
        return 2
    return int(rc or 0)


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so Python's flush at exit raises no second error."""
    import os

    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError):  # stdout closed or not a file: nothing to flush into
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
