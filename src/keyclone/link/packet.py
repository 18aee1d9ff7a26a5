"""The keyclone link packet: the paper's Figure 2 fields, made safe to act on.

One UDP datagram per processed frame, PC -> robot: a fixed 64-byte layout in network byte order
(``_BODY``, documented byte by byte in ``docs/packet-format.md``), 48 bytes of fields and a 16-byte
truncated HMAC-SHA256 tag. ``interval_ms`` on a key pose is the time from the previous key pose
(the receiver shifts the series by one: ``intervals_to_next``). Decoding is strict and never raises
on wire data: :class:`PacketCodec` returns a :class:`Packet` or a rejection reason
(``REJECT_REASONS``); counts outside 0..4095 are rejected here, Table 6 again by ``robot.safety``.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
import struct
import warnings
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError
from ..kinematics.joints import MAX_COUNT, N_JOINTS

MAGIC = b"KC"
PACKET_VERSION = 1
TAG_BYTES = 16  # truncated HMAC-SHA256 (RFC 2104 advises >= half the hash: 16 bytes)
KEY_BYTES = 32  # keygen writes 32 random bytes (256 bits)
MIN_KEY_BYTES = 16
NO_GROUP = 0xFFFFFFFF

FLAG_KP = 0x01  # key pose bit (Figure 2 KP_bit)
FLAG_CB = 0x02  # continuous bit (Figure 2 CB_bit): some joint still moving
FLAG_START = 0x04  # first frame of an action
FLAG_END = 0x08  # last frame of an action (repeated by the sender against loss)
FLAGS_KNOWN = FLAG_KP | FLAG_CB | FLAG_START | FLAG_END

_BODY = struct.Struct("!2sBBIIQII6HII")
BODY_BYTES = _BODY.size  # 48
PACKET_BYTES = BODY_BYTES + TAG_BYTES  # 64
assert BODY_BYTES == 48

REJECT_REASONS = (
    "length",  # datagram is not PACKET_BYTES long
    "magic",  # does not start with b"KC"
    "version",  # unknown version byte
    "tag",  # HMAC does not verify: unauthenticated or forged or corrupted
    "flags",  # reserved flag bits set, or Time != 0 with KP = 0
    "counts",  # a count outside 0..4095
    "replay",  # this (session, seq) was already accepted
    "stale",  # seq older than the replay window of its session
    "clock",  # send_time_us too far from the receiver's clock (when checked)
)


@dataclass(frozen=True)
class Packet:
    session_id: int  # u32 random per sender run
    seq: int  # u32 datagram number in the session
    send_time_us: int  # u64 sender wall clock at send, unix microseconds
    action: int  # u32 action number in the session (0 = between actions)
    frame_time_ms: int  # u32 source time of this frame since the action's first frame
    counts: tuple[int, ...]  # six motor counts, JOINT_NAMES order, each 0..4095
    kp: bool = False  # key pose bit
    cb: bool = False  # continuous bit
    start: bool = False  # first frame of an action
    end: bool = False  # last frame of an action
    group_id: int = NO_GROUP  # codebook group of the key pose, NO_GROUP if unknown
    interval_ms: int = 0  # ms from the previous key pose to this one; 0 when kp is False
    version: int = PACKET_VERSION

    def __post_init__(self) -> None:
        if len(self.counts) != N_JOINTS:
            raise ValueError(f"a packet has {N_JOINTS} counts, got {len(self.counts)}")
        if any((not isinstance(c, int)) or c < 0 or c > MAX_COUNT for c in self.counts):
            raise ValueError(f"counts must be ints in 0..{MAX_COUNT}, got {self.counts}")
        for name, v, hi in (
            ("session_id", self.session_id, 0xFFFFFFFF),
            ("seq", self.seq, 0xFFFFFFFF),
            ("send_time_us", self.send_time_us, 0xFFFFFFFFFFFFFFFF),
            ("action", self.action, 0xFFFFFFFF),
            ("frame_time_ms", self.frame_time_ms, 0xFFFFFFFF),
            ("group_id", self.group_id, 0xFFFFFFFF),
            ("interval_ms", self.interval_ms, 0xFFFFFFFF),
        ):
            if not (0 <= int(v) <= hi):
                raise ValueError(f"{name} must be in 0..{hi}, got {v}")
        if not self.kp and self.interval_ms != 0:
            raise ValueError("interval_ms must be 0 when kp is False (Figure 2)")

    @property
    def flags(self) -> int:
        return (
            (FLAG_KP if self.kp else 0)
            | (FLAG_CB if self.cb else 0)
            | (FLAG_START if self.start else 0)
            | (FLAG_END if self.end else 0)
        )


def _check_key(key: bytes) -> bytes:
    key = bytes(key)
    if len(key) < MIN_KEY_BYTES:
        raise ValueError(f"the link key must have at least {MIN_KEY_BYTES} bytes, got {len(key)}")
    return key


class PacketCodec:
    """Encode and strictly decode packets under one pre-shared key (no replay state)."""

    def __init__(self, key: bytes) -> None:
        self._key = _check_key(key)

    def tag(self, body: bytes) -> bytes:
        return hmac.digest(self._key, body, hashlib.sha256)[:TAG_BYTES]

    def encode(self, p: Packet) -> bytes:
        body = _BODY.pack(
            MAGIC,
            p.version,
            p.flags,
            p.session_id,
            p.seq,
            p.send_time_us,
            p.action,
            p.frame_time_ms,
            *p.counts,
            p.group_id,
            p.interval_ms,
        )
        return body + self.tag(body)

    def decode(self, data: bytes) -> Packet | str:
        """A :class:`Packet`, or the rejection reason (a string in ``REJECT_REASONS``)."""
        if len(data) != PACKET_BYTES:
            return "length"
        body = data[:BODY_BYTES]
        if body[:2] != MAGIC:
            return "magic"
        if body[2] != PACKET_VERSION:
            return "version"
        if not hmac.compare_digest(self.tag(body), data[BODY_BYTES:]):
            return "tag"
        (_, version, flags, session, seq, send_us, action, ftime, c0, c1, c2, c3, c4, c5, gid, interval) = _BODY.unpack(
            body
        )
        if flags & ~FLAGS_KNOWN or (not flags & FLAG_KP and interval != 0):
            return "flags"
        counts = (c0, c1, c2, c3, c4, c5)
        if max(counts) > MAX_COUNT:
            return "counts"
        # every field was range-checked above (struct widths, counts, flags): skip __post_init__
        p = object.__new__(Packet)
        p.__dict__.update(
            session_id=session,
            seq=seq,
            send_time_us=send_us,
            action=action,
            frame_time_ms=ftime,
            counts=counts,
            kp=bool(flags & FLAG_KP),
            cb=bool(flags & FLAG_CB),
            start=bool(flags & FLAG_START),
            end=bool(flags & FLAG_END),
            group_id=gid,
            interval_ms=interval,
            version=version,
        )
        return p


class ReplayWindow:
    """Per-session sliding window of accepted sequence numbers (like IPsec's, RFC 4303).

    A seq is accepted once: newer than the highest seen, or inside the window and not
    yet seen. Sessions are kept in insertion order up to ``max_sessions``; an evicted
    session's packets are then rejected as stale (its floor is remembered).
    """

    def __init__(self, window: int = 1024, max_sessions: int = 256) -> None:
        if window < 1 or max_sessions < 1:
            raise ValueError("window and max_sessions must be >= 1")
        self.window = window
        self.max_sessions = max_sessions
        self._sessions: dict[int, list[int]] = {}  # session -> [highest seq, bitmask of seen below highest]
        self._evicted: set[int] = set()

    def check(self, session: int, seq: int) -> str | None:
        """None when (session, seq) would be accepted, else "replay" or "stale". No state change."""
        if session in self._evicted:
            return "stale"
        st = self._sessions.get(session)
        if st is None:
            return None
        hi, mask = st
        if seq > hi:
            return None
        d = hi - seq
        if d >= self.window:
            return "stale"
        if d == 0 or (mask >> d) & 1:
            return "replay"
        return None

    def accept(self, session: int, seq: int) -> None:
        """Record (session, seq) as accepted (call only after ``check`` returned None)."""
        st = self._sessions.get(session)
        if st is None:
            if len(self._sessions) >= self.max_sessions:
                old = next(iter(self._sessions))
                del self._sessions[old]
                self._evicted.add(old)
            self._sessions[session] = [seq, 1]
            return
        hi, mask = st
        if seq > hi:
            shift = seq - hi
            mask = ((mask << shift) | 1) & ((1 << self.window) - 1) if shift < self.window else 1
            st[0], st[1] = seq, mask
        else:
            st[1] = mask | (1 << (hi - seq))

    def highest(self, session: int) -> int | None:
        st = self._sessions.get(session)
        return None if st is None else st[0]


def intervals_to_next(times_ms: list[int]) -> list[int]:
    """Key-pose times (ms) -> the paper's Time field: ms from each key pose to the next (last: 0)."""
    return [b - a for a, b in zip(times_ms, times_ms[1:])] + ([0] if times_ms else [])


# --- keys -------------------------------------------------------------------------------


def write_key(path: str | Path, *, overwrite: bool = False) -> Path:
    """Write a new random key (hex, one line) readable by its owner only (mode 0600)."""
    p = Path(path)
    if p.is_dir():
        raise InputError(f"is a directory; give a file path for the key, e.g. {p / 'link.key'}", path=str(p))
    if not p.parent.is_dir():
        raise InputError(f"folder {p.parent} does not exist: create it first", path=str(p))
    if p.exists() and not overwrite:
        raise InputError("key file exists; pass --force to replace it (both sides need the new key)", path=str(p))
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC
    fd = os.open(p, flags, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, (os.urandom(KEY_BYTES).hex() + "\n").encode("ascii"))
    finally:
        os.close(fd)
    return p


def read_key(path: str | Path, *, strict_mode: bool = False) -> bytes:
    """Read a key written by ``write_key`` (hex). Warns (or, strict, refuses) if others can read it."""
    p = Path(path)
    try:
        st = p.stat()
        text = p.read_text(encoding="ascii").strip()
    except FileNotFoundError:
        raise InputError("key file not found; create one with `keyclone keygen FILE`", path=str(p)) from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read the key file ({e}); recreate it with `keyclone keygen FILE`", path=str(p)) from e
    if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        msg = f"{p}: key file is accessible by group/others (mode {stat.S_IMODE(st.st_mode):o}); run `chmod 600 {p}`"
        if strict_mode:
            raise InputError(msg.split(": ", 1)[1], path=str(p))
        warnings.warn(msg, stacklevel=2)
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise InputError("key file is not hex; recreate it with `keyclone keygen FILE`", path=str(p), line=1) from None
    if len(key) < MIN_KEY_BYTES:
        raise InputError(
            f"key has {len(key)} bytes, need at least {MIN_KEY_BYTES}; recreate it with `keyclone keygen FILE`",
            path=str(p),
            line=1,
        )
    return key
