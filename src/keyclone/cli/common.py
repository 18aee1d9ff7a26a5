"""Helpers of several command modules: inputs given as folders, option checks worded as typed. No heavy import."""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError

# What a directory given as INPUT expands to.
RECORDING_PATTERNS = ("*_skeleton3D.txt", "joints_*.txt", "*.csv")
# the MSR folder beside the checkout (keyclone bench dedupe's default --data, and the replay benches')
DEFAULT_MSR_DATA = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "msr-action3d"


def int_in(low: int, high: int | None = None):
    """An argparse ``type``: an integer of at least ``low`` (and at most ``high``), else a usage error."""
    import argparse

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < low or (high is not None and v > high):
            rng = f"at least {low}" if high is None else f"{low}..{high}"
            raise argparse.ArgumentTypeError(f"must be {rng}, got {v}")
        return v

    return parse


def expand_inputs(inputs: list[str]) -> list[str]:
    """Directories -> the recordings inside (sorted); other inputs (files, demo:NAME) as given."""
    out: list[str] = []
    for inp in inputs:
        p = Path(inp)
        if not str(inp).startswith("demo:") and p.is_dir():
            found = sorted({str(f) for pat in RECORDING_PATTERNS for f in p.glob(pat)})
            if not found:
                raise InputError(f"no recordings ({', '.join(RECORDING_PATTERNS)}) in this directory", path=str(p))
            out.extend(found)
        else:
            out.append(str(inp))
    return out


def check_option(
    value, option: str, *, lo: float | None = None, hi: float | None = None, lo_open: bool = False, unit: str = ""
) -> None:
    """InputError naming the option as typed (``--track-lead-ms must be > 0 and <= 1000 ms, got -1000``) unless
    ``value`` is None or finite and within ``lo``..``hi`` (``lo_open``: ``> lo``)."""
    if value is None:
        return
    import math

    v = float(value)
    ok = math.isfinite(v) and (lo is None or (v > lo if lo_open else v >= lo)) and (hi is None or v <= hi)
    if ok:
        return
    u = f" {unit}" if unit else ""
    if lo is not None and hi is not None:
        rng = f"> {lo:g} and <= {hi:g}{u}" if lo_open else f"within {lo:g}..{hi:g}{u}"
    elif lo is not None:
        rng = f"{'>' if lo_open else '>='} {lo:g}{u}"
    else:
        rng = f"<= {hi:g}{u}"
    raise InputError(
        f"{option} must be {rng}, got " + (f"{value:g}" if isinstance(value, (int, float)) else repr(value))
    )


def check_options(args, specs) -> None:
    """``check_option`` for each ``(attr, option, lo, hi, lo_open, unit)`` whose attribute ``args`` has."""
    for attr, option, lo, hi, lo_open, unit in specs:
        check_option(getattr(args, attr, None), option, lo=lo, hi=hi, lo_open=lo_open, unit=unit)


def check_parent(path: str | None, option: str) -> None:
    """InputError unless the folder a file is to be written in exists."""
    if not path:
        return
    parent = Path(path).expanduser().parent
    if not parent.is_dir():
        raise InputError(f"{option} {path}: folder {parent} does not exist: create it first")
