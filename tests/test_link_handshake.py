"""The session handshake: HELLO and reply layout, and no captured datagram moves the arm, robot
restarted or not. Network: real UDP on 127.0.0.1, a robot server in a thread."""

from __future__ import annotations

import hashlib
import hmac
import os
import socket
import struct
import threading
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from keyclone.cli.main import main
from keyclone.link.packet import (
    HELLO_BYTES,
    PACKET_VERSION,
    REJECT_REASONS,
    REPLY_BYTES,
    TAG_BYTES,
    read_hello,
    write_key,
)
from keyclone.link.receiver import PacketReceiver
from keyclone.link.sender import NoAnswerError, PacketSender
from keyclone.robot.mock import MockBackend
from keyclone.robot.server import RobotConfig, RobotServer

KEY = os.urandom(32)
BASE = [2000, 1500, 2500, 1800, 2000, 1000]


@pytest.fixture(autouse=True)
def _close_senders(close_senders):
    """Every PacketSender a test makes is closed after it (conftest.close_senders)."""


def mac(body: bytes, key: bytes = KEY) -> bytes:
    return hmac.new(key, body, hashlib.sha256).digest()[:TAG_BYTES]


def test_hello_reply_and_session_key_sit_where_documented():
    tx = PacketSender(KEY, ("127.0.0.1", 9), session_id=0x01020304)
    rx = PacketReceiver(KEY)
    h = tx.hello()
    assert len(h) == HELLO_BYTES == 40 and h[:2] == b"KH" and h[2] == PACKET_VERSION == 2 and h[3] == 0
    assert h[4:8] == bytes.fromhex("01020304") and h[8:24] == tx.nonce and h[24:] == mac(h[:24])
    r = rx.answer(h)
    assert len(r) == REPLY_BYTES == 56 and r[:2] == b"KR" and r[2] == 2 and r[3] == 0
    assert r[4:8] == h[4:8] and r[8:24] == tx.nonce and r[40:] == mac(r[:40])
    assert tx.on_reply(r)
    robot_nonce = r[24:40]
    assert robot_nonce != tx.nonce and rx.answer(PacketSender(KEY, ("127.0.0.1", 9)).hello())[24:40] != robot_nonce
    skey = hmac.new(KEY, b"KS" + struct.pack("!I", 0x01020304) + tx.nonce + robot_nonce, hashlib.sha256).digest()
    d = tx.codec.encode(tx.build(BASE, action=1, frame_time_ms=0))
    assert d[48:] == mac(d[:48], skey) and rx.accept(d) is not None
    tx.close()


@settings(max_examples=300, deadline=None)
@given(st.integers(0, HELLO_BYTES * 8 - 1), st.integers(0, REPLY_BYTES * 8 - 1))
def test_any_bit_flip_in_hello_or_reply_is_refused(bit, rbit):
    tx, rx = PacketSender(KEY, ("127.0.0.1", 9)), PacketReceiver(KEY)
    h = bytearray(tx.hello())
    h[bit // 8] ^= 1 << (bit % 8)
    assert rx.answer(bytes(h)) is None and rx.stats.handshakes == 0
    r = bytearray(rx.answer(tx.hello()))
    r[rbit // 8] ^= 1 << (rbit % 8)
    assert not tx.on_reply(bytes(r)) and tx.codec is None
    tx.close()


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=0, max_size=80))
def test_random_bytes_are_no_hello_and_never_raise(data):
    r = read_hello(KEY, b"KH" + data)
    assert isinstance(r, str) and r in REJECT_REASONS


def test_receiver_answers_a_retried_hello_alike_and_refuses_a_second_one():
    rx = PacketReceiver(KEY, max_sessions=2)
    a = PacketSender(KEY, ("127.0.0.1", 9), session_id=1)
    first = rx.answer(a.hello())
    assert rx.answer(a.hello()) == first and rx.stats.handshakes == 2  # a lost reply: the HELLO again
    assert rx.answer(PacketSender(KEY, ("127.0.0.1", 9), session_id=1).hello()) is None  # same id, other nonce
    assert rx.answer(PacketSender(os.urandom(32), ("127.0.0.1", 9)).hello()) is None  # another key
    assert a.on_reply(first)
    frame = a.codec.encode(a.build(BASE, action=1, frame_time_ms=0))
    for sid in (2, 3):  # two more sessions: the first one is evicted, for good
        assert rx.answer(PacketSender(KEY, ("127.0.0.1", 9), session_id=sid).hello()) is not None
    assert rx.accept(frame) is None and rx.answer(a.hello()) is None
    assert rx.stats.rejected == {"replay": 1, "tag": 1, "stale": 2} and rx.stats.handshakes == 4


def serve():
    srv = RobotServer(
        RobotConfig(listen=("127.0.0.1", 0), key=KEY, events_path=os.devnull),
        backend=MockBackend(BASE),
        warn=lambda msg: None,
    )
    return srv, srv.serve_in_thread()


def finish(srv, th) -> dict:
    srv.stop()
    th.join(10)
    return srv.summary


def wait_for(cond, timeout_s: float = 10.0) -> bool:
    t_end = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < t_end:
        time.sleep(0.01)
    return cond()


class CaptureRelay:
    """Between a sender and the robot: forwards both ways and keeps every datagram the sender sent."""

    def __init__(self, robot) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.address, self.robot, self.client = self.sock.getsockname(), robot, None
        self.captured: list[bytes] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            try:
                d, addr = self.sock.recvfrom(2048)
            except TimeoutError:
                continue
            if addr == self.robot:
                if self.client is not None:
                    self.sock.sendto(d, self.client)
            else:
                self.client = addr
                self.captured.append(d)
                self.sock.sendto(d, self.robot)

    def replay(self) -> None:
        for d in self.captured:
            self.sock.sendto(d, self.robot)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)
        self.sock.close()


def send_action(tx, n: int, shift: int) -> None:
    for i in range(n):
        tx.send([c + shift + 5 * i for c in BASE], action=1, frame_time_ms=66 * i, start=i == 0, end=i == n - 1)
        time.sleep(0.002)


def test_a_capture_never_moves_the_arm_after_a_restart_or_from_another_session():
    srv, th = serve()
    relay = CaptureRelay(srv.address)
    tx = PacketSender(KEY, relay.address)
    send_action(tx, 30, 0)
    assert wait_for(lambda: srv.receiver.stats.accepted == 30)
    n = len(relay.captured)  # the HELLO and 30 packets
    relay.replay()  # the same robot run: every one already seen
    assert wait_for(lambda: srv.receiver.stats.datagrams >= 2 * n)
    first = finish(srv, th)
    assert first["link"]["accepted"] == 30 and first["link"]["rejected"] == {"replay": 30}
    srv, th = serve()  # the robot restarts, same key: the whole capture, HELLO first, replayed into it
    relay.robot = srv.address
    relay.replay()
    assert wait_for(lambda: srv.receiver.stats.datagrams >= n)
    genuine = PacketSender(KEY, srv.address)  # a new session works beside it
    send_action(genuine, 10, 300)
    assert wait_for(lambda: srv.receiver.stats.accepted >= 10)
    base = srv.receiver.stats.datagrams
    relay.replay()  # again, into the same robot run, while another session streams
    assert wait_for(lambda: srv.receiver.stats.datagrams >= base + n)
    second = finish(srv, th)
    relay.close()
    tx.close()
    genuine.close()
    assert second["link"]["accepted"] == 10 and second["link"]["rejected"] == {"tag": 60}
    assert second["emulation"]["applied"] + second["emulation"]["late"] == 10
    assert srv.backend.commands and all(c.counts[0] >= BASE[0] + 300 for c in srv.backend.commands)


def test_no_answer_ends_the_sender_with_one_line_and_exit_3(tmp_path, capsys):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nobody listens there
    kp = write_key(tmp_path / "k.key")
    capsys.readouterr()
    assert main(["stream", "--demo", "I", "--to", f"127.0.0.1:{port}", "--key", str(kp), "--pace", "fast"]) == 3
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1
    assert f"the robot at 127.0.0.1:{port} does not answer: is `keyclone robot` running with the same key?" in err
    srv, th = serve()
    with pytest.raises(NoAnswerError, match="same key"):
        PacketSender(os.urandom(32), srv.address).open(timeout_s=0.6)  # another key: its HELLOs fail the tag
    assert finish(srv, th)["link"]["rejected"]["tag"] >= 2
