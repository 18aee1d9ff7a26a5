"""Soak: 10 minutes of a genuine stream (the demonstrator's actions, sent fast) into a robot that memorizes
into a fresh library, with garbage datagrams beside it, its logs on a disk that fills up halfway (and gets
space back near the end), and its memorization process killed twice. Prints its figures (pytest -s)."""

from __future__ import annotations

import errno
import json
import os
import random
import re
import signal
import socket
import threading
import time

import pytest

from keyclone.kinematics import solve
from keyclone.kinematics.joints import within_limits
from keyclone.library import Library
from keyclone.link.sender import PacketSender
from keyclone.link.stream import ActionPipeline, StreamConfig, make_detector, stream_actions
from keyclone.robot import safety
from keyclone.robot.mock import MockBackend
from keyclone.robot.server import MEMORIZED, RobotConfig, RobotServer
from keyclone.source.demonstrator import demo_action

pytestmark = pytest.mark.slow
SOURCE_S = 600.0  # source time streamed
RATE_HZ = 300  # datagrams a second (--pace fast --fast-rate-hz)


class Disk:
    """The filesystem the robot's logs share: a write past ``capacity`` bytes is cut short, then ENOSPC."""

    def __init__(self, capacity: int) -> None:
        self.capacity, self.used, self.full_at = capacity, 0, None
        self.lock = threading.Lock()

    def open(self, path, mode="r", buffering=-1, **kw):
        return DiskFile(self, open(path, mode, buffering, **kw))

    def free(self) -> None:  # someone deletes a big file
        with self.lock:
            self.capacity = 1 << 40


class DiskFile:
    def __init__(self, disk: Disk, f) -> None:
        self.disk, self.f = disk, f

    def write(self, data) -> int:
        with self.disk.lock:
            room = self.disk.capacity - self.disk.used
            if room <= 0:
                if self.disk.full_at is None:
                    self.disk.full_at = self.disk.used
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            n = self.f.write(data[:room])
            self.disk.used += n
            return n

    def truncate(self, size: int) -> None:
        with self.disk.lock:
            self.disk.used -= self.f.seek(0, 2) - size
            self.f.truncate(size)

    def seek(self, *a):
        return self.f.seek(*a)

    def close(self) -> None:
        self.f.close()


def _actions():
    """Demonstrator actions I..IV, a new take (seed) each time, until SOURCE_S of source time."""
    out, total, k = [], 0.0, 0
    while total < SOURCE_S:
        traj = solve(demo_action("I II III IV".split()[k % 4], seed=k // 4))
        out.append((traj.counts, traj.times_s))
        total += float(traj.times_s[-1] - traj.times_s[0]) + 1.0 / 15
        k += 1
    return out, total


def _flood(address, stop: threading.Event, sent: list[int]) -> None:
    rng = random.Random(18)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    with sock:
        while not stop.is_set():
            for _ in range(25):
                n = rng.choice((64, 64, rng.randrange(1, 300)))
                body = (b"KC" if rng.random() < 0.5 else b"") + rng.randbytes(n)
                sock.sendto(body[:n], address)
                sent[0] += 1
            time.sleep(0.025)  # ~1,000 a second


def _kill_when_busy(srv, pid: int) -> None:
    """SIGKILL the memorization process, mid-action when one is in flight within 5 s."""
    t_end = time.monotonic() + 5
    while not srv.memorizer.busy and time.monotonic() < t_end:
        time.sleep(0.0005)
    os.kill(pid, signal.SIGKILL)


def test_soak_ten_minutes_full_disk_two_kills(tmp_path, monkeypatch):
    t_start = time.monotonic()
    actions, source_s = _actions()
    n_frames = sum(len(c) for c, _ in actions)
    disk = Disk(capacity=n_frames * 55)  # a command line is ~110 bytes: full about halfway
    monkeypatch.setattr(safety, "open", disk.open, raising=False)
    db = str(tmp_path / "lib.db")
    events_path = tmp_path / "events.jsonl"
    cfg = RobotConfig(
        listen=("127.0.0.1", 0),
        key=(key := os.urandom(32)),
        db_path=db,
        log_commands=str(tmp_path / "cmd.jsonl"),
        events_path=str(events_path),
    )
    mock = MockBackend(max_records=None)
    warnings: list[str] = []
    srv = RobotServer(cfg, backend=mock, warn=warnings.append)
    th = srv.serve_in_thread()
    said: list[str] = []  # every event line the robot wrote or tried to
    write_line = srv.events.write_line
    srv.events.write_line = lambda line: (said.append(line), write_line(line))
    first_pid = json.loads(events_path.read_text().splitlines()[0])["memorize_pid"]

    stop_flood, garbage = threading.Event(), [0]
    flood = threading.Thread(target=_flood, args=(srv.address, stop_flood, garbage), daemon=True)
    flood.start()
    scfg = StreamConfig(pace="fast", fast_rate_hz=RATE_HZ)
    result = {}
    with PacketSender(key, srv.address) as tx:
        sender = threading.Thread(
            target=lambda: result.update(
                res=stream_actions(actions, tx, lambda: ActionPipeline(make_detector(), scfg), scfg)
            )
        )
        sender.start()
        accepted = lambda: srv.receiver.stats.accepted  # noqa: E731
        for frac, pid in ((1 / 3, first_pid), (2 / 3, None)):
            while accepted() < frac * n_frames and sender.is_alive():
                time.sleep(0.05)
            _kill_when_busy(srv, pid or srv.memorizer.pid)
        while accepted() < 0.85 * n_frames and sender.is_alive():
            time.sleep(0.05)
        disk.free()
        sender.join(120)
    stop_flood.set()
    flood.join(5)
    assert wait_for_idle(srv)
    srv.stop()
    th.join(60)
    assert not th.is_alive()
    s = srv.summary
    elapsed = time.monotonic() - t_start

    # it kept emulating: every genuine packet that arrived moved the arm, inside Table 6
    packets = result["res"].packets
    assert s["link"]["accepted"] >= 0.97 * packets and s["emulation"]["applied"] >= 0.9 * n_frames
    assert mock.violations == 0 and len(mock.commands) == mock.n_commands == s["safety"]["commands"]
    out_of_limits = sum(not within_limits(c.counts) for c in mock.commands)
    assert out_of_limits == 0
    # it restarted the memorization process twice, said so, and lost no action it said it memorized
    died = [w for w in warnings if "died (killed by SIGKILL)" in w]
    in_flight = [int(re.search(r"with the (\d+) action", w).group(1)) for w in died]
    assert s["memorize_restarts"] == 2 and len(died) == 2 and max(in_flight) >= 1  # a kill mid-action
    ev = [json.loads(x) for x in said]
    acts = [e for e in ev if e["event"] == "action"]
    assert len(acts) == s["emulation"]["actions_closed"] == len(actions)
    memorized = [a for a in acts if a["decision"] in MEMORIZED]
    assert len(memorized) == s["memorized"] == len(acts)  # each in flight at a kill was retried
    with Library.open(db, create=False, read_only=True) as lib:
        ids = {r["id"] for r in lib.list()}
    assert all((a["action_id"] if a["decision"] == "stored" else a["matched_id"]) in ids for a in memorized)
    # the disk filled about halfway: lines lost, counted, said once; whole lines; writing resumed
    logs = s["logs"]
    cmd_lines = (tmp_path / "cmd.jsonl").read_text().splitlines()
    assert [json.loads(x)["source"] for x in cmd_lines[-1:]] == ["hold"]  # after the space came back
    assert len(cmd_lines) == logs["commands"]["lines"] and logs["commands"]["lost"] > 0.1 * s["safety"]["commands"]
    assert 0.3 < disk.full_at / (logs["commands"]["bytes"] + logs["events"]["bytes"] + 1) < 1.0
    on_disk = [json.loads(x) for x in events_path.read_text().splitlines()]
    assert on_disk[0]["event"] == "ready" and on_disk[-1]["event"] == "stats" and logs["events"]["lost"] > 0
    for log in ("--log-commands", "--events"):
        mine = [w for w in warnings if w.startswith(log)]
        assert len(mine) == 2 and "cannot write" in mine[0] and "writing again" in mine[1], warnings
    assert elapsed < 90
    print(
        f"\nsoak: {source_s:.0f} s of source ({len(actions)} actions, {packets} packets, {garbage[0]} garbage "
        f"datagrams) in {elapsed:.0f} s; accepted {s['link']['accepted']}, applied {s['emulation']['applied']}, "
        f"commands {s['safety']['commands']} ({out_of_limits} out of limits); memorized {s['memorized']} "
        f"({len(ids)} stored), restarts {s['memorize_restarts']} (actions in flight {in_flight}); {disk.full_at} log bytes written before the "
        f"disk filled, command lines lost {logs['commands']['lost']}, events lost {logs['events']['lost']}"
    )


def wait_for_idle(srv, timeout_s: float = 60.0) -> bool:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if not srv.memorizer.busy and srv.emulator.open_actions == 0:
            return True
        time.sleep(0.05)
    return False
