"""RobotServer over real UDP sockets on 127.0.0.1: only genuine packets move the motors."""

from __future__ import annotations

import json
import os
import random
import socket
import time
from dataclasses import dataclass

import numpy as np
import pytest

from keyclone.bench import link as bench_link  # the bench's lossy sender and fuzzer: test and figure use one
from keyclone.kinematics.joints import within_limits
from keyclone.link.packet import PacketCodec
from keyclone.link.sender import PacketSender
from keyclone.link.stream import ActionPipeline, FallbackDetector, StreamConfig, stream_actions
from keyclone.robot.emulation import EmulationConfig
from keyclone.robot.mock import MockBackend
from keyclone.robot.safety import SafetyConfig
from keyclone.robot.server import RobotConfig, RobotServer

KEY = os.urandom(32)
BASE = np.array(bench_link.BASE)
LossySender, send_fuzz_batch = bench_link.LossySender, bench_link.send_fuzz_batch


@pytest.fixture(autouse=True)
def _close_senders(close_senders):
    """Every PacketSender a test makes is closed after it (conftest.close_senders)."""


def wait_for(cond, timeout_s=10.0, step_s=0.01):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(step_s)
    return cond()


def start(tmp_path, **kw):
    cfg = dict(
        listen=("127.0.0.1", 0),
        key=KEY,
        log_commands=str(tmp_path / "cmd.jsonl"),
        events_path=str(tmp_path / "events.jsonl"),
    )
    opener = kw.pop("library_opener", None)
    cfg.update(kw)
    mock = MockBackend(BASE)
    srv = RobotServer(RobotConfig(**cfg), backend=mock, library_opener=opener)
    th = srv.serve_in_thread()
    return srv, th, mock


def finish(srv, th):
    srv.stop()
    th.join(10)
    assert not th.is_alive()
    return srv.summary


def read_jsonl(path):
    return [json.loads(x) for x in open(path, encoding="utf-8").read().splitlines()]


def motion(n=60, amp=300.0):
    t = np.arange(n) / 15.0
    c = BASE + amp * np.sin(2 * np.pi * 0.5 * t)[:, None] * np.array([1, 0.5, 1, -1, 0.7, -0.6])
    return np.rint(c).astype(np.int64), t


def test_genuine_moves_forged_unauthenticated_replayed_do_not(tmp_path):
    srv, th, mock = start(tmp_path, safety=SafetyConfig(max_step_counts=0))
    tx = PacketSender(KEY, srv.address)
    forger = PacketSender(os.urandom(32), srv.address, session_id=tx.session_id)
    forger.codec = PacketCodec(os.urandom(32))  # no handshake: tx's session, a key of its own
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        _genuine_vs_attacks(srv, th, mock, tmp_path, tx, forger, raw)
    finally:
        raw.close()


def _genuine_vs_attacks(srv, th, mock, tmp_path, tx, forger, raw):
    genuine = []
    for i in range(20):
        p, d = tx.send(BASE + 10 * i, action=1, frame_time_ms=i * 66)
        genuine.append((p.seq, p.counts))
        forger.send(BASE - 200, action=1, frame_time_ms=i * 66)  # forged: right layout, wrong key
        body = bytearray(d)
        body[30] ^= 0x01  # a genuine packet with one bit flipped
        raw.sendto(bytes(body), srv.address)
        raw.sendto(d, srv.address)  # replay of the genuine datagram
        time.sleep(0.002)
    assert wait_for(lambda: srv.receiver.stats.datagrams >= 81)  # and tx's HELLO
    time.sleep(0.05)
    summary = finish(srv, th)
    rej = summary["link"]["rejected"]
    assert summary["link"]["accepted"] == 20 and rej["tag"] == 40 and rej["replay"] == 20
    log = read_jsonl(tmp_path / "cmd.jsonl")
    emul = [x for x in log if x["source"] == "emulate"]
    assert [(x["seq"], tuple(x["counts"])) for x in emul] == genuine
    assert all(x["session"] == tx.session_id for x in emul)
    assert all(tuple(x["counts"]) in {c for _, c in genuine} for x in log)  # holds repeat a genuine goal
    assert mock.violations == 0


def test_fuzz_20000_random_and_mutated_datagrams(tmp_path):
    srv, th, mock = start(tmp_path, log_commands=None)
    rng = random.Random(7)
    tx = PacketSender(KEY, srv.address)
    good: list[bytes] = []
    n_genuine = 0
    sent = 0
    N = 20_000
    while sent < N:
        n_genuine = send_fuzz_batch(tx, rng, good, 200, 0.02, n_genuine)
        sent += 200
        assert wait_for(lambda: srv.receiver.stats.datagrams >= sent - 50, 20)
        assert th.is_alive()
    assert wait_for(lambda: srv.receiver.stats.datagrams - srv.receiver.stats.handshakes >= sent, 20)
    summary = finish(srv, th)
    assert summary["link"]["accepted"] == n_genuine  # only valid packets accepted
    assert summary["emulation"]["applied"] + summary["emulation"]["late"] == n_genuine
    assert mock.violations == 0
    assert all(within_limits(c.counts) for c in mock.commands)
    link = summary["link"]
    assert (
        sum(link["rejected"].values()) == link["datagrams"] - n_genuine - link["handshakes"] and link["handshakes"] == 1
    )

    def flush(self):
        for h in self.held:
            super().send_raw(h[0])
        self.held = []


def test_30_percent_loss_with_reordering_emulation_goes_on_and_ends_on_the_last_goal(tmp_path):
    srv, th, mock = start(tmp_path, emulation=EmulationConfig(watchdog_ms=200))
    tx = LossySender(KEY, srv.address, seed=3)
    counts, times = motion(120)
    cfg = StreamConfig(pace="fast", fast_rate_hz=400)
    res = stream_actions([(counts, times)], tx, lambda: ActionPipeline(FallbackDetector(), cfg), cfg)
    tx.flush()
    assert res.packets == 120 + cfg.end_repeats and tx.dropped > 0.2 * res.packets
    goal = np.array(tx.last_counts)
    assert wait_for(lambda: np.abs(mock.read_positions() - goal).max() <= 1, 15)
    time.sleep(0.3)  # and it stays there
    final = mock.read_positions()
    summary = finish(srv, th)
    em = summary["emulation"]
    assert em["applied"] > 0.5 * 120 and em["late"] > 0  # emulation went on through loss and reordering
    assert np.abs(final - goal).max() <= 1
    assert mock.violations == 0


@dataclass
class FakeResult:
    decision: str
    action_id: int | None
    matched_id: int | None
    similarity: float
    keyposes: int
    bytes: int
    reason: str


class FakeLibrary:
    """Stands in for keyclone.library.Library: stores the first action, calls the second a duplicate."""

    def __init__(self, path):
        self.calls = []

    def memorize(self, counts, times_s, name="", source=""):
        self.calls.append((counts.copy(), times_s.copy(), name, source))
        if len(self.calls) == 1:
            return FakeResult("stored", 1, None, 0.0, 5, 40, "new action")
        return FakeResult("duplicate", None, 1, 0.9, 5, 0, "matches action 1")


def test_memorization_events_and_max_actions(tmp_path):
    libs = []

    def opener(p):
        libs.append(FakeLibrary(p))
        return libs[-1]

    srv, th, mock = start(tmp_path, db_path=str(tmp_path / "lib.db"), library_opener=opener, max_actions=2)
    tx = PacketSender(KEY, srv.address)
    counts, times = motion(30)
    cfg = StreamConfig(pace="fast", fast_rate_hz=500)
    stream_actions([(counts, times), (counts, times)], tx, lambda: ActionPipeline(FallbackDetector(), cfg), cfg)
    th.join(10)
    assert not th.is_alive() and srv.summary["stopped_by"] == "max_actions=2"
    ev = read_jsonl(tmp_path / "events.jsonl")
    acts = [e for e in ev if e["event"] == "action"]
    assert [a["decision"] for a in acts] == ["stored", "duplicate"] and acts[1]["matched_id"] == 1
    assert acts[0]["frames"] == 30 and acts[0]["closed_by"] in ("end", "next_action")
    c0, t0, name, source = libs[-1].calls[0]  # libs[0]: the check before ready
    assert c0.shape == (30, 6) and np.allclose(t0, np.round(times, 3)) and source == "stream"
    assert ev[0]["event"] == "ready" and ev[-1]["event"] == "stats"


def test_memorization_in_a_process_with_the_real_library(tmp_path):
    pytest.importorskip("keyclone.library")
    srv, th, mock = start(tmp_path, db_path=str(tmp_path / "lib.db"), max_actions=2)
    assert srv.memorizer.mode == "process"
    tx = PacketSender(KEY, srv.address)
    counts, times = motion(60)
    cfg = StreamConfig(pace="fast", fast_rate_hz=500, rest_s=0)
    stream_actions([(counts, times), (counts, times)], tx, lambda: ActionPipeline(FallbackDetector(), cfg), cfg)
    th.join(60)
    assert not th.is_alive()
    acts = [e for e in read_jsonl(tmp_path / "events.jsonl") if e["event"] == "action"]
    assert [a["decision"] for a in acts] == ["stored", "duplicate"]
    assert acts[1]["matched_id"] == acts[0]["action_id"] and acts[1]["similarity"] >= 0.9
    assert srv.summary["memorized"] == 2


def test_stop_torque_off_and_idle_exit(tmp_path):
    srv, th, mock = start(tmp_path, on_stop="torque-off", exit_after_idle_s=0.3)
    tx = PacketSender(KEY, srv.address)
    tx.send(BASE + 5, action=0, frame_time_ms=0)
    th.join(10)
    assert not th.is_alive() and srv.summary["stopped_by"].startswith("idle")
    assert mock.disconnects == [True] and not mock.torque_on
    log = read_jsonl(tmp_path / "cmd.jsonl")
    assert [x["source"] for x in log] == ["emulate"]  # torque-off: no final hold command


def test_a_library_that_fails_while_running_is_logged_not_fatal(tmp_path):
    libs = []

    def opener(p):
        libs.append(FakeLibrary(p))
        if len(libs) > 1:  # the worker's, after the check before ready
            libs[-1].memorize = lambda *a, **kw: (_ for _ in ()).throw(OSError("disk on fire"))
        return libs[-1]

    srv, th, mock = start(tmp_path, db_path="x.db", library_opener=opener, max_actions=1)
    tx = PacketSender(KEY, srv.address)
    counts, times = motion(10)
    cfg = StreamConfig(pace="fast")
    stream_actions([(counts, times)], tx, lambda: ActionPipeline(FallbackDetector(), cfg), cfg)
    th.join(10)
    acts = [e for e in read_jsonl(tmp_path / "events.jsonl") if e["event"] == "action"]
    assert acts[0]["decision"] == "error" and "disk on fire" in acts[0]["reason"]
    assert srv.summary["memorized"] == 0


def test_config_validation():
    with pytest.raises(ValueError):
        RobotConfig(key=b"short")
    with pytest.raises(ValueError):
        RobotConfig(key=KEY, on_stop="explode")
    PacketCodec(KEY)
