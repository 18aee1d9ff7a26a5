"""PC side of the link: open a session with the robot (handshake), then number, tag and send datagrams."""

from __future__ import annotations

import os
import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass

from ..errors import InputError, KeycloneError
from .packet import NO_GROUP, NONCE_BYTES, Packet, PacketCodec, check_key, hello, read_reply, session_key

HELLO_TIMEOUT_S = 2.0  # the sender gives up on a robot that has not answered its HELLO within this
HELLO_RETRY_S = 0.25  # and sends the HELLO again this often until then


class NoAnswerError(KeycloneError):
    """No authentic reply to the HELLO: no robot listening, another key, or no route."""


def parse_hostport(spec: str, *, what: str = "--to") -> tuple[str, int]:
    """'HOST:PORT' -> (host, port); raises InputError naming the option on a bad value."""
    host, sep, port = str(spec).rpartition(":")
    if not sep or not host:
        raise InputError(f"{what} expects HOST:PORT (e.g. 127.0.0.1:9870), got {spec!r}")
    try:
        p = int(port)
    except ValueError:
        raise InputError(f"{what}: port must be an integer, got {port!r}") from None
    if not 0 <= p <= 65535:
        raise InputError(f"{what}: port must be in 0..65535, got {p}")
    return host.strip("[]"), p


def resolve_destination(host: str, port: int, *, what: str = "--to") -> tuple[str, int]:
    """(host, port) -> (numeric address, port), resolved once before streaming; InputError naming the
    host when it cannot be resolved (otherwise every sendto would fail and resolve again)."""
    if port == 0:
        raise InputError(f"{what}: port 0 is not a destination; give the port the robot listens on")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as e:
        msg = e.strerror if isinstance(e, socket.gaierror) and e.strerror else str(e)
        raise InputError(
            f"{what}: cannot resolve host {host!r} ({msg}); check the name or give the robot's IP address"
        ) from None
    ipv4 = [i for i in infos if i[0] == socket.AF_INET]
    fam, *_, addr = (ipv4 or infos)[0]
    return str(addr[0]), int(port)


@dataclass
class SenderStats:
    sent: int = 0
    send_errors: int = 0  # OSError from sendto (e.g. no route); the stream goes on


class PacketSender:
    """One session: ``open()`` (or the first ``send``) makes the handshake; ``send(...)`` builds, tags
    and sends the next datagram."""

    def __init__(
        self,
        key: bytes,
        to: tuple[str, int],
        *,
        session_id: int | None = None,
        on_first_error: Callable[[OSError], None] | None = None,
    ) -> None:
        """``on_first_error(e)``: called the first time a packet cannot be sent (the stream goes on)."""
        self.key = check_key(key)
        self.to = to
        self.session_id = int.from_bytes(os.urandom(4), "big") if session_id is None else session_id
        self.nonce = os.urandom(NONCE_BYTES)
        self.codec: PacketCodec | None = None  # the session's, once the robot answered
        self.seq = 1
        self.sock = socket.socket(socket.AF_INET6 if ":" in to[0] else socket.AF_INET, socket.SOCK_DGRAM)
        self.stats = SenderStats()
        self.first_error: OSError | None = None
        self._on_first_error = on_first_error

    def hello(self) -> bytes:
        return hello(self.key, self.session_id, self.nonce)

    def on_reply(self, data: bytes) -> bool:
        """Take a datagram from the robot: True (the session key set) when it answers our HELLO."""
        robot_nonce = read_reply(self.key, data, self.session_id, self.nonce)
        if robot_nonce is not None:
            self.codec = PacketCodec(session_key(self.key, self.session_id, self.nonce, robot_nonce))
        return robot_nonce is not None

    def open(self, timeout_s: float = HELLO_TIMEOUT_S) -> PacketSender:
        """Send the HELLO every ``HELLO_RETRY_S`` until the robot's authentic reply; NoAnswerError after ``timeout_s``."""
        t_end, error = time.monotonic() + timeout_s, None
        while self.codec is None and time.monotonic() < t_end:
            try:
                self.sock.sendto(self.hello(), self.to)
            except OSError as e:
                error = e
            t_retry = min(t_end, time.monotonic() + HELLO_RETRY_S)
            while (
                self.codec is None
                and (left := t_retry - time.monotonic()) > 0
                and select.select([self.sock], [], [], left)[0]
            ):
                try:
                    self.on_reply(self.sock.recv(2048))
                except OSError:
                    pass
        if self.codec is None:
            why = f" (cannot send: {error.strerror or error})" if error else ""
            raise NoAnswerError(
                f"the robot at {self.to[0]}:{self.to[1]} does not answer{why}: "
                "is `keyclone robot` running with the same key?"
            )
        return self

    def build(self, counts, *, action: int, frame_time_ms: int, kp=False, group_id=NO_GROUP, interval_ms=0, **flags):
        """The next packet; ``flags``: ``cb``, ``start``, ``end``."""
        t_us, counts, interval_ms = time.time_ns() // 1000, tuple(int(c) for c in counts), int(interval_ms) if kp else 0
        head = (self.session_id, self.seq, t_us, action, int(frame_time_ms), counts, kp)
        p = Packet(*head, group_id=int(group_id), interval_ms=interval_ms, **flags)
        self.seq = (self.seq + 1) & 0xFFFFFFFF
        return p

    def send(self, counts, **fields) -> tuple[Packet, bytes]:
        if self.codec is None:
            self.open()
        p = self.build(counts, **fields)
        data = self.codec.encode(p)
        self.send_raw(data)
        return p, data

    def send_raw(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.to)
            self.stats.sent += 1
        except OSError as e:
            self.stats.send_errors += 1
            if self.first_error is None:
                self.first_error = e
                if self._on_first_error is not None:
                    self._on_first_error(e)

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> PacketSender:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
