"""The keyclone link packet: the paper's Figure 2 fields in 64 bytes with a session HMAC tag, and the
HELLO/reply handshake (docs/packet-format.md). Decoding never raises on wire data: a ``Packet`` or a
rejection reason (``REJECT_REASONS``)."""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
import struct
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError
from ..kinematics.joints import MAX_COUNT, N_JOINTS

MAGIC = b"KC"
HELLO_MAGIC, REPLY_MAGIC, SESSION_LABEL = b"KH", b"KR", b"KS"
PACKET_VERSION = 2
NONCE_BYTES = 16
TAG_BYTES = 16  # truncated HMAC-SHA256 (RFC 2104 advises >= half the hash: 16 bytes)
KEY_BYTES = 32  # keygen writes 32 random bytes (256 bits)
MIN_KEY_BYTES = 16
MIN_KEY_VALUES = 8  # distinct byte values in a key file (16 random bytes have fewer with p ~ 1e-12)
NO_GROUP = 0xFFFFFFFF

FLAG_KP = 0x01  # key pose bit (Figure 2 KP_bit)
FLAG_CB = 0x02  # continuous bit (Figure 2 CB_bit): some joint still moving
FLAG_START = 0x04  # first frame of an action
FLAG_END = 0x08  # last frame of an action (repeated by the sender against loss)
FLAGS_KNOWN = FLAG_KP | FLAG_CB | FLAG_START | FLAG_END
_FLAG_BITS = {"kp": FLAG_KP, "cb": FLAG_CB, "start": FLAG_START, "end": FLAG_END}
_HEAD = ("session_id", "seq", "send_time_us", "action", "frame_time_ms")  # the body's fields before the counts

_BODY = struct.Struct("!2sBBIIQII6HII")
BODY_BYTES = _BODY.size  # 48
PACKET_BYTES = BODY_BYTES + TAG_BYTES  # 64
assert BODY_BYTES == 48
_HELLO = struct.Struct("!2sBxI16s")  # magic, version, 0, session_id, sender nonce; then the tag
_REPLY = struct.Struct("!2sBxI16s16s")  # magic, version, 0, session_id, sender nonce, robot nonce; tag
HELLO_BYTES = _HELLO.size + TAG_BYTES  # 40
REPLY_BYTES = _REPLY.size + TAG_BYTES  # 56

REJECT_REASONS = (
    "length",  # datagram is not PACKET_BYTES long
    "magic",  # does not start with b"KC"
    "version",  # unknown version byte
    "tag",  # HMAC does not verify: unauthenticated or forged or corrupted
    "session",  # no handshake opened this session in this robot run (captured earlier, or the robot restarted)
    "flags",  # reserved flag bits set, or Time != 0 with KP = 0
    "counts",  # a count outside 0..4095
    "replay",  # this (session, seq) was already accepted
    "stale",  # seq older than the replay window of its session, or its session was evicted
    "clock",  # send_time_us too far from the receiver's clock (when checked)
)


@dataclass(frozen=True)
class Packet:
    session_id: int  # u32 random per sender session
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
        for name in _HEAD + ("group_id", "interval_ms"):
            v, hi = getattr(self, name), 2**64 - 1 if name == "send_time_us" else 0xFFFFFFFF
            if not (0 <= int(v) <= hi):
                raise ValueError(f"{name} must be in 0..{hi}, got {v}")
        if not self.kp and self.interval_ms != 0:
            raise ValueError("interval_ms must be 0 when kp is False (Figure 2)")

    @property
    def flags(self) -> int:
        return sum(bit for name, bit in _FLAG_BITS.items() if getattr(self, name))


def check_key(key: bytes) -> bytes:
    key = bytes(key)
    if len(key) < MIN_KEY_BYTES:
        raise ValueError(f"the link key must have at least {MIN_KEY_BYTES} bytes, got {len(key)}")
    return key


def _tag(key: bytes, body: bytes) -> bytes:
    return hmac.digest(key, body, hashlib.sha256)[:TAG_BYTES]


def _header_reason(data: bytes, size: int, magic: bytes) -> str | None:
    if len(data) != size:
        return "length"
    if data[:2] != magic:
        return "magic"
    return "version" if data[2] != PACKET_VERSION else None


def frame_session(data: bytes) -> int | str:
    """The session id of a datagram framed as a packet (length, magic, version), else the reason."""
    return _header_reason(data, PACKET_BYTES, MAGIC) or int.from_bytes(data[4:8], "big")


def hello(key: bytes, session_id: int, nonce: bytes) -> bytes:
    """The sender's HELLO opening ``session_id`` with its fresh ``nonce``, tagged with the pre-shared key."""
    body = _HELLO.pack(HELLO_MAGIC, PACKET_VERSION, session_id, nonce)
    return body + _tag(key, body)


def read_hello(key: bytes, data: bytes) -> tuple[int, bytes] | str:
    """(session_id, sender nonce) of an authentic HELLO, else the rejection reason."""
    reason = _header_reason(data, HELLO_BYTES, HELLO_MAGIC)
    if reason is None and not hmac.compare_digest(_tag(key, data[: _HELLO.size]), data[_HELLO.size :]):
        reason = "tag"
    return reason or _HELLO.unpack(data[: _HELLO.size])[2:]


def reply(key: bytes, session_id: int, nonce: bytes, robot_nonce: bytes) -> bytes:
    """The robot's answer to a HELLO: its own fresh nonce, tagged with the pre-shared key."""
    body = _REPLY.pack(REPLY_MAGIC, PACKET_VERSION, session_id, nonce, robot_nonce)
    return body + _tag(key, body)


def read_reply(key: bytes, data: bytes, session_id: int, nonce: bytes) -> bytes | None:
    """The robot's nonce from an authentic reply to our HELLO (``session_id``, ``nonce``), else None."""
    if _header_reason(data, REPLY_BYTES, REPLY_MAGIC) or not hmac.compare_digest(
        _tag(key, data[: _REPLY.size]), data[_REPLY.size :]
    ):
        return None
    _, _, sid, echoed, robot_nonce = _REPLY.unpack(data[: _REPLY.size])
    return robot_nonce if sid == session_id and echoed == nonce else None


def session_key(key: bytes, session_id: int, nonce: bytes, robot_nonce: bytes) -> bytes:
    """The key of one session's packets: HMAC-SHA256 of the pre-shared key over the session and both nonces."""
    return hmac.digest(key, SESSION_LABEL + session_id.to_bytes(4, "big") + nonce + robot_nonce, hashlib.sha256)


class PacketCodec:
    """Encode and strictly decode packets under one key (a session's: ``session_key``), no replay state."""

    def __init__(self, key: bytes) -> None:
        self._key = check_key(key)

    def tag(self, body: bytes) -> bytes:
        return _tag(self._key, body)

    def encode(self, p: Packet) -> bytes:
        head = (getattr(p, name) for name in _HEAD)
        body = _BODY.pack(MAGIC, p.version, p.flags, *head, *p.counts, p.group_id, p.interval_ms)
        return body + self.tag(body)

    def decode(self, data: bytes) -> Packet | str:
        """A :class:`Packet`, or the rejection reason (a string in ``REJECT_REASONS``)."""
        reason = _header_reason(data, PACKET_BYTES, MAGIC)
        if reason is not None:
            return reason
        body = data[:BODY_BYTES]
        if not hmac.compare_digest(self.tag(body), data[BODY_BYTES:]):
            return "tag"
        _, version, flags, *head, gid, interval = _BODY.unpack(body)
        if flags & ~FLAGS_KNOWN or (not flags & FLAG_KP and interval != 0):
            return "flags"
        counts = tuple(head[5:])
        if max(counts) > MAX_COUNT:
            return "counts"
        # every field was range-checked above (struct widths, counts, flags): skip __post_init__
        p = object.__new__(Packet)
        p.__dict__.update(zip(_HEAD, head[:5]), counts=counts, group_id=gid, interval_ms=interval, version=version)
        p.__dict__.update({name: bool(flags & bit) for name, bit in _FLAG_BITS.items()})
        return p


class ReplayWindow:
    """Per-session sliding window of accepted sequence numbers (like IPsec's, RFC 4303): a seq is accepted once;
    an evicted session's packets are stale for ever after."""

    def __init__(self, window: int = 1024) -> None:
        if window < 1:
            raise ValueError("window must be >= 1")
        self.window = window
        self._sessions: dict[int, list[int]] = {}  # session -> [highest seq, bitmask of seen below highest]
        self.evicted: set[int] = set()

    def check(self, session: int, seq: int) -> str | None:
        """None when (session, seq) would be accepted, else "replay" or "stale". No state change."""
        if session in self.evicted:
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
            self._sessions[session] = [seq, 1]
            return
        hi, mask = st
        if seq > hi:
            shift = seq - hi
            mask = ((mask << shift) | 1) & ((1 << self.window) - 1) if shift < self.window else 1
            st[0], st[1] = seq, mask
        else:
            st[1] = mask | (1 << (hi - seq))

    def evict(self, session: int) -> None:
        self._sessions.pop(session, None)
        self.evicted.add(session)


# --- keys -------------------------------------------------------------------------------


def write_key(path: str | Path, *, overwrite: bool = False) -> Path:
    """Write a new random key (hex) with mode 0600, atomically (a synced temporary file renamed over ``path``)."""
    p = Path(path)
    if not p.parent.is_dir():
        raise InputError(f"folder {p.parent} does not exist: create it first", path=str(p))
    mode = p.lstat().st_mode if os.path.lexists(p) else None
    if mode is not None and stat.S_ISDIR(mode):
        raise InputError(f"is a directory; give a file path for the key, e.g. {p / 'link.key'}", path=str(p))
    if mode is not None and not stat.S_ISREG(mode):
        raise InputError("is not a regular file (a symlink, FIFO or device): give a plain file path", path=str(p))
    if mode is not None and not overwrite:
        raise InputError("key file exists; pass --force to replace it (both sides need the new key)", path=str(p))
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")  # mode 0600
        with os.fdopen(fd, "w", encoding="ascii") as f:
            f.write(os.urandom(KEY_BYTES).hex() + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except OSError as e:
        if tmp is not None and os.path.lexists(tmp):
            os.unlink(tmp)
        raise InputError(f"cannot write the key file ({e.strerror or e}); nothing was changed", path=str(p)) from None
    return p


def read_key(path: str | Path) -> bytes:
    """Read a key written by ``write_key`` (hex). Warns if others can read it."""
    p = Path(path)
    try:
        st = p.stat()
        text = p.read_text(encoding="ascii").strip()
    except FileNotFoundError:
        raise InputError("key file not found; create one with `keyclone keygen FILE`", path=str(p)) from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read the key file ({e}); recreate it with `keyclone keygen FILE`", path=str(p)) from e
    if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        mode = stat.S_IMODE(st.st_mode)
        warnings.warn(f"{p}: key file is accessible by group/others (mode {mode:o}); run `chmod 600 {p}`", stacklevel=2)
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise InputError("key file is not hex; recreate it with `keyclone keygen FILE`", path=str(p), line=1) from None
    if len(key) < MIN_KEY_BYTES or len(set(key)) < MIN_KEY_VALUES:
        why = (
            f"{len(key)} bytes, need at least {MIN_KEY_BYTES}"
            if len(key) < MIN_KEY_BYTES
            else f"only {len(set(key))} distinct byte values (all zeros or a pattern, not a random key)"
        )
        raise InputError(f"key has {why}; recreate it with `keyclone keygen FILE`", path=str(p), line=1)
    return key
