"""Robot side of the link: read datagrams, keep only authentic, fresh, well-formed packets.

``PacketReceiver.accept(data)`` is the pure gate (decode, replay window, optional clock check):
every rejection is counted by reason, and nothing a datagram contains can raise out of it.
"""

from __future__ import annotations

import select
import socket
import time
from collections import Counter
from dataclasses import dataclass, field

from .packet import Packet, PacketCodec, ReplayWindow


@dataclass
class ReceiverStats:
    datagrams: int = 0
    accepted: int = 0
    rejected: Counter = field(default_factory=Counter)  # reason -> count (packet.REJECT_REASONS + "socket")

    def as_dict(self) -> dict:
        return {"datagrams": self.datagrams, "accepted": self.accepted, "rejected": dict(self.rejected)}


class PacketReceiver:
    """Strict packet gate; with ``bind`` it also owns a non-blocking UDP socket."""

    def __init__(
        self,
        key: bytes,
        bind: tuple[str, int] | None = None,
        *,
        window: int = 1024,
        max_sessions: int = 256,
        max_clock_skew_s: float = 0.0,
        rcvbuf_bytes: int = 1 << 21,
    ) -> None:
        self.codec = PacketCodec(key)
        self.window = ReplayWindow(window, max_sessions)
        self.max_clock_skew_s = max_clock_skew_s  # 0 = do not compare send_time_us with our clock
        self.stats = ReceiverStats()
        self.sock: socket.socket | None = None
        if bind is not None:
            fam = socket.AF_INET6 if ":" in bind[0] else socket.AF_INET
            self.sock = socket.socket(fam, socket.SOCK_DGRAM)
            try:
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf_bytes)
            except OSError:
                pass
            self.sock.bind(bind)
            self.sock.setblocking(False)

    @property
    def address(self) -> tuple[str, int]:
        assert self.sock is not None
        return self.sock.getsockname()[:2]

    def accept(self, data: bytes, now_wall_s: float | None = None) -> Packet | None:
        """The packet if it passes every check (and mark it seen), else None (reason counted)."""
        self.stats.datagrams += 1
        try:
            p = self.codec.decode(data)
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
                data = self.sock.recv(2048)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.stats.rejected["socket"] += 1
                break
            t = time.monotonic()
            p = self.accept(data)
            if p is not None:
                out.append((p, t))
        return out

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None
