"""The robot warns the operator (stderr + event), rate-limited, for every kind of rejected packet."""

from __future__ import annotations

import dataclasses
import json
import re
import socket
import time

import pytest

from keyclone.link.packet import REJECT_REASONS
from keyclone.link.sender import PacketSender
from keyclone.robot.mock import MockBackend
from keyclone.robot.server import REJECT_HINTS, RejectWarner, RobotConfig, RobotServer

KEY = b"k" * 32
BASE = [2048] * 6


def test_every_packet_rejection_has_a_hint_and_its_own_rate_limit():
    assert set(REJECT_HINTS) == set(REJECT_REASONS)  # a new reason needs a hint
    w = RejectWarner("clock", interval_s=5.0)
    first = w.check(2, 0.0)
    assert first.startswith("2 packets rejected (sent at a time too far") and "--max-clock-skew-s" in first
    assert w.check(9, 1.0) is None
    assert "7 more" in w.check(9, 5.0)
    with pytest.raises(ValueError, match="reason must be one of"):
        RejectWarner("socket")


def _serve(tmp_path, **cfg):
    events = tmp_path / "ev.jsonl"
    warned: list[str] = []
    srv = RobotServer(
        RobotConfig(listen=("127.0.0.1", 0), key=KEY, events_path=str(events), **cfg),
        backend=MockBackend(BASE),
        warn=warned.append,
    )
    return srv, srv.serve_in_thread(), events, warned


def _wait(cond, timeout_s=10.0):
    t_end = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < t_end:
        time.sleep(0.01)


def test_clock_skew_and_foreign_datagrams_are_warned_about_by_kind(tmp_path):
    srv, th, events, warned = _serve(tmp_path, max_clock_skew_s=2.0)
    try:
        snd = PacketSender(KEY, srv.address).open()
        codec = snd.codec
        for i in range(5):  # a PC whose clock is an hour ahead
            p = snd.build(BASE, action=1, frame_time_ms=100 * i, start=i == 0)
            snd.send_raw(codec.encode(dataclasses.replace(p, send_time_us=p.send_time_us + 3_600_000_000)))
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for _ in range(3):  # another program on the port
            raw.sendto(b"hello robot", srv.address)
        _wait(
            lambda: (
                srv.receiver.stats.rejected.get("clock", 0) >= 5 and srv.receiver.stats.rejected.get("length", 0) >= 3
            )
        )
        snd.send(BASE, action=1, frame_time_ms=0, start=True)  # a good packet still gets through
        _wait(lambda: srv.receiver.stats.accepted >= 1)
        raw.close()
        snd.close()
    finally:
        srv.stop()
        th.join(10)
    assert srv.summary["link"]["rejected"]["clock"] == 5 and srv.summary["link"]["accepted"] == 1
    # one line per kind (the first of a kind is said at once, however many of it the loop has read)
    assert len(warned) == 2, warned
    assert (
        sum(bool(re.match(r"\d+ packets? rejected \(sent at a time too far", w)) and "synchronise" in w for w in warned)
        == 1
    )
    assert sum("rejected (not keyclone packets" in w and "another program" in w for w in warned) == 1
    ev = [json.loads(x) for x in events.read_text().splitlines()]
    assert sorted(e["reason"] for e in ev if e["event"] == "warning") == ["clock", "length"]
