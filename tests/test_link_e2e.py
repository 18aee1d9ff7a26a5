"""End to end, two processes: `keyclone stream` -> hostile relay -> `keyclone robot --backend mock`.

The relay forwards the genuine stream and adds its own datagrams: replays, bit flips,
truncations, garbage and packets forged with another key. Afterwards the robot's
--log-commands must show that only the genuine stream moved the motors.
"""

from __future__ import annotations

import json
import os
import random
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from keyclone.link.packet import HELLO_MAGIC, Packet, PacketCodec, read_hello, read_key, session_key, write_key

PY = [sys.executable, "-m", "keyclone.cli.main"]
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


def write_msr(path: Path, n_frames: int = 90) -> Path:
    """A synthetic MSR Action3D skeleton: standing person raising and lowering the right arm."""
    rows = []
    for i in range(n_frames):
        a = np.radians(10 + 70 * (1 - np.cos(2 * np.pi * i / 45)) / 2)  # shoulder abduction 10..80 deg
        e = np.radians(20 + 40 * (1 - np.cos(2 * np.pi * i / 30)) / 2)  # elbow bend
        z = 2.6
        sl, sr, sc = np.array([-0.18, 0.40, z]), np.array([0.18, 0.40, z]), np.array([0.0, 0.42, z])
        spine, hc = np.array([0.0, 0.10, z]), np.array([0.0, -0.05, z])
        hl, hr = np.array([-0.1, -0.08, z]), np.array([0.1, -0.08, z])
        er = sr + 0.28 * np.array([np.sin(a), -np.cos(a), 0.0])
        wr = er + 0.25 * np.array([np.sin(a + e), -np.cos(a + e), 0.0])
        el = sl + np.array([-0.03, -0.28, 0.02])
        wl = el + np.array([0.0, -0.25, -0.05])
        joints = [
            sl,
            sr,
            sc,
            spine,
            hl,
            hr,
            hc,
            el,
            er,
            wl,
            wr,
            wl + [0, -0.05, 0],
            wr + [0.03, -0.04, 0],
            hl + [0, -0.45, 0],
            hr + [0, -0.45, 0],
            hl + [0, -0.85, 0],
            hr + [0, -0.85, 0],
            hl + [0, -0.9, -0.1],
            hr + [0, -0.9, -0.1],
            sc + [0, 0.2, 0],
        ]
        rows += [f"{p[0]:.6f} {p[1]:.6f} {p[2]:.6f} 1.000000" for p in joints]
    path.write_text("\n".join(rows) + "\n")
    return path


class HostileRelay:
    """Forwards the genuine datagrams to the robot (and its handshake reply back) and mixes in its own attacks."""

    def __init__(self, robot_addr, key: bytes, seed: int = 11):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.robot = robot_addr
        self.key, self.hello, self.client = key, b"", None
        self.codec: PacketCodec | None = None  # the session's, learnt from the handshake (the test knows the key)
        self.forger = PacketCodec(os.urandom(32))
        self.rng = random.Random(seed)
        self.genuine: dict[tuple[int, int], tuple[int, ...]] = {}  # (session, seq) -> counts
        self.seen: list[bytes] = []
        self.injected = 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    @property
    def address(self):
        return self.sock.getsockname()

    def _inject(self, data: bytes) -> None:
        self.sock.sendto(data, self.robot)
        self.injected += 1

    def attacks(self, d: bytes) -> None:
        rng = self.rng
        p = self.codec.decode(d)
        self._inject(rng.choice(self.seen))  # replay of an earlier genuine datagram
        flipped = bytearray(d)
        b = rng.randrange(len(d) * 8)
        flipped[b // 8] ^= 1 << (b % 8)
        self._inject(bytes(flipped))  # bit flip
        self._inject(d[: rng.randrange(len(d))])  # truncation
        self._inject(os.urandom(rng.randrange(1, 120)))  # garbage
        forged = Packet(
            session_id=p.session_id,
            seq=p.seq + 1 + rng.randrange(5000),
            send_time_us=p.send_time_us,
            action=p.action,
            frame_time_ms=p.frame_time_ms,
            counts=(4095, 0, 4095, 0, 4095, 0),
        )
        self._inject(self.forger.encode(forged))  # right layout, same session, wrong key

    def _run(self) -> None:
        while not self.stop.is_set():
            try:
                d, addr = self.sock.recvfrom(2048)
            except TimeoutError:
                continue
            if addr == self.robot:  # the reply to the HELLO
                self.sock.sendto(d, self.client)
                sid, nonce = read_hello(self.key, self.hello)
                self.codec = PacketCodec(session_key(self.key, sid, nonce, d[24:40]))
                continue
            self.client = addr
            if d[:2] == HELLO_MAGIC:
                self.hello = d
                self.sock.sendto(d, self.robot)
                continue
            p = self.codec.decode(d)
            assert not isinstance(p, str), p
            self.genuine[(p.session_id, p.seq)] = p.counts
            self.sock.sendto(d, self.robot)
            self.seen.append(d)
            self.attacks(d)

    def start(self):
        self.thread.start()
        return self

    def close(self):
        self.stop.set()
        self.thread.join(5)
        self.sock.close()


def read_ready(proc) -> dict:
    line = proc.stdout.readline()
    assert line, proc.stderr.read()
    ev = json.loads(line)
    assert ev["event"] == "ready"
    return ev


@pytest.mark.slow
def test_only_the_genuine_stream_moves_the_motors(tmp_path):
    key_path = write_key(tmp_path / "link.key")
    key = read_key(key_path)
    log = tmp_path / "commands.jsonl"
    robot = subprocess.Popen(
        PY
        + [
            "robot",
            "--listen",
            "127.0.0.1:0",
            "--key",
            str(key_path),
            "--backend",
            "mock",
            "--log-commands",
            str(log),
            "--exit-after-idle",
            "60",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
    )
    relay = None
    try:
        host, port = read_ready(robot)["listen"].rsplit(":", 1)
        relay = HostileRelay((host, int(port)), key).start()
        src = write_msr(tmp_path / "a99_s99_e01_skeleton3D.txt")
        rh, rp = relay.address
        out = subprocess.run(
            PY
            + [
                "stream",
                str(src),
                "--to",
                f"{rh}:{rp}",
                "--key",
                str(key_path),
                "--pace",
                "fast",
                "--fast-rate-hz",
                "300",
            ],
            capture_output=True,
            text=True,
            env=ENV,
            timeout=120,
        )
        assert out.returncode == 0, out.stderr
        streamed = json.loads(out.stdout.strip().splitlines()[-1])
        assert streamed["packets"] == 90 + 4
        time.sleep(0.5)
        # after the stream: replay its whole capture again, then stop the robot with SIGTERM
        for d in list(relay.seen):
            relay._inject(d)
        time.sleep(0.5)
        robot.send_signal(signal.SIGTERM)
        stdout, stderr = robot.communicate(timeout=30)
    finally:
        if relay is not None:
            relay.close()
        if robot.poll() is None:
            robot.kill()
    assert robot.returncode == 0, stderr
    events = [json.loads(x) for x in stdout.splitlines() if x.strip()]
    stats = events[-1]
    assert stats["event"] == "stats" and stats["stopped_by"] == "SIGTERM"
    assert stats["link"]["accepted"] == len(relay.genuine) == 94
    assert stats["link"]["rejected"]["replay"] >= 94 and stats["link"]["rejected"]["tag"] >= 94
    lines = [json.loads(x) for x in log.read_text().splitlines()]
    emulate = [x for x in lines if x["source"] == "emulate"]
    assert len(emulate) >= 90
    commanded = set()
    for x in lines:
        assert x["source"] in ("emulate", "hold")
        assert len(x["counts"]) == 6 and isinstance(x["t"], float)
        if x["source"] == "emulate":
            # caused by a genuine packet, and it is that packet's goal (or the safety layer's
            # step towards it, which the log then says)
            goal = relay.genuine[(x["session"], x["seq"])]
            assert tuple(x["counts"]) == goal or x["adjusted"]["step_limited"] > 0
            commanded.add(tuple(x["counts"]))
        else:
            assert tuple(x["counts"]) in commanded  # a hold repeats a goal already commanded
    forged = (4095, 0, 4095, 0, 4095, 0)
    assert forged not in commanded
    assert lines[-1]["source"] == "hold" and lines[-1]["counts"] == emulate[-1]["counts"]
    assert sum(1 for x in emulate if "adjusted" not in x) >= 0.9 * len(emulate)
