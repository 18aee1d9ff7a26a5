"""README's command-line tour, run as written.

Every ``keyclone ...`` line of the tour is parsed by the real argument parser (a renamed
flag fails here), and each one that needs no camera, servo bus or minutes of benchmark
runs for real, in order, in one folder: the library the tour fills is the one it replays.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from keyclone.cli.main import build_parser

REPO = Path(__file__).resolve().parents[1]
MSR = REPO.parent / "shared" / "data" / "msr-action3d"
ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}

# Lines that only parse here, each with its reason.
PARSE_ONLY = {
    "bench": "benchmarks take minutes; docs/benchmarks.md has their figures",
    "servos": "needs a servo bus (tests/test_dynamixel.py runs it against the fake bus)",
    "record": "needs a camera (the camera tests run it on a video)",
    "demo": "tests/test_demo.py runs the demo",
}


def tour_commands() -> list[list[str]]:
    """The tour's commands as argument lists, ``a | b | c`` alternatives expanded."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    block = re.search(r"## Command-line tour.*?```sh\n(.*?)```", text, re.S)
    assert block, "README.md has no command-line tour"
    out = []
    for line in block.group(1).splitlines():
        line = line.split("#", 1)[0].strip()
        if not line.startswith("keyclone "):
            continue
        line = re.sub(r"\[[^\]]*\]", "", line)  # optional parts
        first, *alternatives = (s.strip() for s in line.split("|"))
        words = shlex.split(first)[1:]
        out.append(words)
        for alt in alternatives:  # "list | show 1": the last word of the first one is the alternative
            out.append(words[:-1] + shlex.split(alt))
    return out


def _placeholders(words: list[str], files: list[str]) -> list[str]:
    out = []
    for w in words:
        if w == "FILES":
            out += files
        elif w == "FILE":
            out.append(files[0])
        elif w.startswith("../shared/data/msr-action3d/"):
            out += files
        else:
            out.append(w.replace("ROBOT", "127.0.0.1"))
    return out


def test_the_tour_has_the_commands_it_promises():
    firsts = {c[0] for c in tour_commands()}
    assert {"keyposes", "evaluate", "library", "keygen", "robot", "stream", "replay", "demo", "bench"} <= firsts


def test_every_tour_command_parses():
    parser = build_parser()
    for words in tour_commands():
        args = parser.parse_args(_placeholders(words, ["a01_s01_e01_skeleton3D.txt"]))
        assert callable(args.func), words


def _run(words: list[str], cwd: Path, timeout_s: float = 180) -> subprocess.CompletedProcess:
    r = subprocess.run(
        [sys.executable, "-m", "keyclone", *words],
        cwd=cwd,
        capture_output=True,
        text=True,
        env=ENV,
        timeout=timeout_s,
    )
    assert r.returncode == 0, (words, r.stderr[-2000:])
    return r


@pytest.mark.slow
def test_the_tour_runs(tmp_path):
    files = sorted(str(p) for p in MSR.glob("a0[12]_s01_e01_skeleton3D.txt")) if MSR.is_dir() else []
    ran = []
    robot = None
    try:
        for words in tour_commands():
            if words[0] in PARSE_ONLY or "camera:0" in words:
                continue
            if not files and any(w in ("FILES", "FILE") or w.startswith("../shared") for w in words):
                continue  # no recordings here (../shared is absent): the demo lines still run
            words = _placeholders(words, files)
            if words[0] == "robot":
                words = [("127.0.0.1:0" if w == "127.0.0.1:9750" else w) for w in words] + ["--exit-after-idle", "60"]
                robot = subprocess.Popen(
                    [sys.executable, "-m", "keyclone", *words],
                    cwd=tmp_path,
                    stdout=subprocess.PIPE,
                    stderr=subprocess.PIPE,
                    text=True,
                    env=ENV,
                )
                ready = json.loads(robot.stdout.readline() or "{}")
                assert ready.get("event") == "ready", robot.stderr.read()
                address = ready["listen"]
                ran.append(words[0])
                continue
            if words[0] == "stream":
                assert robot is not None, "the tour starts the robot before it streams"
                words = [(address if w == "127.0.0.1:9750" else w) for w in words]
                words = [("fast" if w == "realtime" else w) for w in words]
            r = _run(words, tmp_path)
            ran.append(" ".join(words[:2]))
            if "--json" in words:  # one JSON document, or one a line
                try:
                    json.loads(r.stdout)
                except json.JSONDecodeError:
                    [json.loads(x) for x in r.stdout.splitlines() if x.strip()]
    finally:
        if robot is not None:
            robot.terminate()
            robot.wait(20)
    assert (tmp_path / "fig.png").stat().st_size > 0
    assert (tmp_path / "a1.png").stat().st_size > 0
    assert (tmp_path / "replay.mp4").stat().st_size > 0
    assert (tmp_path / "link.key").stat().st_mode & 0o777 == 0o600
    assert "robot" in ran and any(r.startswith("stream") for r in ran)
    events = [json.loads(x) for x in (tmp_path / "cmds.jsonl").read_text().splitlines()]
    assert events, "the robot commanded nothing while the demonstrator streamed"
