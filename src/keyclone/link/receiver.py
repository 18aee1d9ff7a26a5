"""Robot side of the link: answer handshakes, keep only authentic, fresh, well-formed packets; nothing
a datagram contains can raise out of ``PacketReceiver.accept``."""

from __future__ import annotations

import contextlib
import os
import select
import socket
import time
from collections import Counter
from dataclasses import dataclass, field

from .packet import (
    HELLO_MAGIC,
    NONCE_BYTES,
    Packet,
    PacketCodec,
    ReplayWindow,
    check_key,
    frame_session,
    read_hello,
    reply,
    session_key,
)


@dataclass
class ReceiverStats:
    datagrams: int = 0
    accepted: int = 0
    handshakes: int = 0  # HELLOs answered (datagrams = accepted + handshakes + every rejected)
    rejected: Counter = field(default_factory=Counter)  # reason -> count (packet.REJECT_REASONS + "socket")

    def as_dict(self) -> dict:
        return {**self.__dict__, "rejected": dict(self.rejected)}


class PacketReceiver:
    """Strict packet gate; with ``bind`` it also owns a non-blocking UDP socket (and replies on it)."""

    def __init__(
        self,
        key: bytes,
        bind: tuple[str, int] | None = None,
        *,
        window: int = 1024,
        max_sessions: int = 256,
        max_clock_skew_s: float = 0.0,
    ) -> None:
        self.key = check_key(key)
        self.window = ReplayWindow(window)
        self.max_sessions = max_sessions
        self.sessions: dict[int, tuple[bytes, bytes, PacketCodec]] = {}  # id -> (its HELLO, our reply, codec)
        self.max_clock_skew_s = max_clock_skew_s  # 0 = do not compare send_time_us with our clock
        self.stats = ReceiverStats()
        self.sock: socket.socket | None = None
        if bind is not None:
            fam = socket.AF_INET6 if ":" in bind[0] else socket.AF_INET
            self.sock = socket.socket(fam, socket.SOCK_DGRAM)
            with contextlib.suppress(OSError):
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
            self.sock.bind(bind)
            self.sock.setblocking(False)

    @property
    def address(self) -> tuple[str, int]:
        assert self.sock is not None
        return self.sock.getsockname()[:2]

    def answer(self, data: bytes) -> bytes | None:
        """The reply to a HELLO (the same one to a retried HELLO), opening its session; else None, reason counted."""
        got = read_hello(self.key, data)
        if isinstance(got, str):
            self.stats.rejected[got] += 1
            return None
        sid, nonce = got
        known = self.sessions.get(sid)
        if known is not None and known[0] == data:
            self.stats.handshakes += 1
            return known[1]
        if known is not None or sid in self.window.evicted:
            self.stats.rejected["replay" if known else "stale"] += 1
            return None
        if len(self.sessions) >= self.max_sessions:
            old = next(iter(self.sessions))
            del self.sessions[old]
            self.window.evict(old)
        robot_nonce = os.urandom(NONCE_BYTES)
        out = reply(self.key, sid, nonce, robot_nonce)
        self.sessions[sid] = (bytes(data), out, PacketCodec(session_key(self.key, sid, nonce, robot_nonce)))
        self.stats.handshakes += 1
        return out

    def decode(self, data: bytes) -> Packet | str:
        """The packet under its session's key, or the rejection reason (no replay or clock check)."""
        sid = frame_session(data)
        if isinstance(sid, str):
            return sid
        if sid not in self.sessions:
            return "stale" if sid in self.window.evicted else "session"
        return self.sessions[sid][2].decode(data)

    def accept(self, data: bytes, addr=None, now_wall_s: float | None = None) -> Packet | None:
        """The packet if it passes every check (marked seen), else None (reason counted); a HELLO is answered."""
        self.stats.datagrams += 1
        try:
            if data[:2] == HELLO_MAGIC:
                out = self.answer(data)
                if out is not None and addr is not None and self.sock is not None:
                    self.sock.sendto(out, addr)
                return None
            p = self.decode(data)
        except OSError:
            self.stats.rejected["socket"] += 1
            return None
        except Exception:  # noqa: BLE001 - defensive: the codec is not supposed to raise
            self.stats.rejected["decoder"] += 1
            return None
        if isinstance(p, str):
            self.stats.rejected[p] += 1
            return None
        reason = self.window.check(p.session_id, p.seq)
        if reason is None and self.max_clock_skew_s > 0:
            now = time.time() if now_wall_s is None else now_wall_s
            if abs(p.send_time_us / 1e6 - now) > self.max_clock_skew_s:
                reason = "clock"
        if reason is not None:
            self.stats.rejected[reason] += 1
            return None
        self.window.accept(p.session_id, p.seq)
        self.stats.accepted += 1
        return p

    def wait(self, timeout_s: float) -> bool:
        """Block up to ``timeout_s`` for a datagram; True when one is readable."""
        assert self.sock is not None
        try:
            r, _, _ = select.select([self.sock], [], [], max(0.0, timeout_s))
        except (InterruptedError, ValueError, OSError):
            return False
        return bool(r)

    def poll(self, max_datagrams: int = 256) -> list[tuple[Packet, float]]:
        """Drain up to ``max_datagrams`` waiting datagrams; returns accepted (packet, t_recv monotonic)."""
        assert self.sock is not None
        out = []
        for _ in range(max_datagrams):
            try:
                data, addr = self.sock.recvfrom(2048)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.stats.rejected["socket"] += 1
                break
            t = time.monotonic()
            p = self.accept(data, addr)
            if p is not None:
                out.append((p, t))
        return out

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None
