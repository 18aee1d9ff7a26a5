"""Packet codec, strict decoding, replay window and key files."""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
import struct
import warnings

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from keyclone.errors import InputError
from keyclone.kinematics.joints import MAX_COUNT, N_JOINTS
from keyclone.link.packet import (
    BODY_BYTES,
    MAGIC,
    NO_GROUP,
    PACKET_BYTES,
    PACKET_VERSION,
    REJECT_REASONS,
    TAG_BYTES,
    Packet,
    PacketCodec,
    ReplayWindow,
    read_key,
    write_key,
)
from keyclone.link.receiver import PacketReceiver
from keyclone.link.sender import PacketSender

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))


def decode_reference(key: bytes, data: bytes) -> Packet | str:
    """Plain byte-by-byte reference decoder (no struct), the oracle of ``PacketCodec``."""
    if len(data) != PACKET_BYTES:
        return "length"
    if data[0:2] != MAGIC:
        return "magic"
    if data[2] != PACKET_VERSION:
        return "version"
    mac = hmac.new(key, data[:BODY_BYTES], hashlib.sha256).digest()[:TAG_BYTES]
    if not hmac.compare_digest(mac, data[BODY_BYTES:]):
        return "tag"

    def u(off: int, n: int) -> int:
        return int.from_bytes(data[off : off + n], "big")

    flags = data[3]
    interval = u(44, 4)
    if flags & 0xF0 or (not flags & 1 and interval != 0):
        return "flags"
    counts = tuple(u(28 + 2 * k, 2) for k in range(N_JOINTS))
    if any(c > MAX_COUNT for c in counts):
        return "counts"
    return Packet(
        session_id=u(4, 4),
        seq=u(8, 4),
        send_time_us=u(12, 8),
        action=u(20, 4),
        frame_time_ms=u(24, 4),
        counts=counts,
        kp=bool(flags & 1),
        cb=bool(flags & 2),
        start=bool(flags & 4),
        end=bool(flags & 8),
        group_id=u(40, 4),
        interval_ms=interval,
        version=data[2],
    )


packets = st.builds(
    lambda sess, seq, ts, action, ft, counts, kp, cb, start, end, gid, interval: Packet(
        session_id=sess,
        seq=seq,
        send_time_us=ts,
        action=action,
        frame_time_ms=ft,
        counts=tuple(counts),
        kp=kp,
        cb=cb,
        start=start,
        end=end,
        group_id=gid,
        interval_ms=interval if kp else 0,
    ),
    st.integers(0, 2**32 - 1),
    st.integers(0, 2**32 - 1),
    st.integers(0, 2**64 - 1),
    st.integers(0, 2**32 - 1),
    st.integers(0, 2**32 - 1),
    st.lists(st.integers(0, 4095), min_size=6, max_size=6),
    st.booleans(),
    st.booleans(),
    st.booleans(),
    st.booleans(),
    st.integers(0, 2**32 - 1),
    st.integers(0, 2**32 - 1),
)


def pkt(seq=1, session=7, counts=(2000, 1500, 2500, 1800, 2000, 1000), **kw) -> Packet:
    return Packet(session_id=session, seq=seq, send_time_us=1, action=1, frame_time_ms=0, counts=counts, **kw)


def signed(body: bytes, key: bytes = KEY) -> bytes:
    return body + PacketCodec(key).tag(body)


def test_layout_is_64_bytes_and_fields_sit_where_documented():
    p = Packet(
        session_id=0x01020304,
        seq=0x0A0B0C0D,
        send_time_us=0x1122334455667788,
        action=3,
        frame_time_ms=1234,
        counts=(1, 2, 3, 4, 5, 4095),
        kp=True,
        cb=True,
        end=True,
        group_id=17,
        interval_ms=250,
    )
    d = PacketCodec(KEY).encode(p)
    assert len(d) == PACKET_BYTES == 64 and BODY_BYTES == 48
    assert d[0:2] == b"KC" and d[2] == PACKET_VERSION == 2 and d[3] == 0x01 | 0x02 | 0x08
    assert d[4:8] == bytes.fromhex("01020304") and d[8:12] == bytes.fromhex("0a0b0c0d")
    assert d[12:20] == bytes.fromhex("1122334455667788")
    assert struct.unpack("!I", d[20:24])[0] == 3 and struct.unpack("!I", d[24:28])[0] == 1234
    assert struct.unpack("!6H", d[28:40]) == (1, 2, 3, 4, 5, 4095)
    assert struct.unpack("!II", d[40:48]) == (17, 250)


@settings(max_examples=300, deadline=None)
@given(packets)
def test_roundtrip_and_reference_decoder_agree(p):
    c = PacketCodec(KEY)
    d = c.encode(p)
    assert c.decode(d) == p
    assert decode_reference(KEY, d) == p


@settings(max_examples=500, deadline=None)
@given(packets, st.integers(0, PACKET_BYTES * 8 - 1))
def test_any_single_bit_flip_is_rejected(p, bit):
    c = PacketCodec(KEY)
    d = bytearray(c.encode(p))
    d[bit // 8] ^= 1 << (bit % 8)
    r = c.decode(bytes(d))
    assert isinstance(r, str) and r in REJECT_REASONS
    assert decode_reference(KEY, bytes(d)) == r


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=0, max_size=200))
def test_random_bytes_never_decode_and_never_raise(data):
    c = PacketCodec(KEY)
    r = c.decode(data)
    assert isinstance(r, str) and r in REJECT_REASONS
    assert decode_reference(KEY, data) == r


def test_each_rejection_reason():
    c = PacketCodec(KEY)
    good = c.encode(pkt())
    assert c.decode(good[:-1]) == "length" and c.decode(good + b"\0") == "length" and c.decode(b"") == "length"
    assert c.decode(b"XC" + good[2:]) == "magic"
    assert c.decode(good[:2] + b"\x01" + good[3:]) == "version"  # a version 1 packet
    assert PacketCodec(OTHER_KEY).decode(good) == "tag"  # unauthenticated / wrong key
    assert c.decode(good[:-1] + bytes([good[-1] ^ 1])) == "tag"
    assert c.decode(good[:30] + bytes([good[30] ^ 0x40]) + good[31:]) == "tag"  # body changed, old tag
    body = bytearray(good[:BODY_BYTES])
    body[3] = 0x10  # reserved flag bit, correctly signed
    assert c.decode(signed(bytes(body))) == "flags"
    body = bytearray(good[:BODY_BYTES])
    body[44:48] = struct.pack("!I", 5)  # Time != 0 with KP = 0 (Figure 2 forbids it)
    assert c.decode(signed(bytes(body))) == "flags"
    body = bytearray(good[:BODY_BYTES])
    body[28:30] = struct.pack("!H", 4096)  # a count beyond the motor's range, correctly signed
    assert c.decode(signed(bytes(body))) == "counts"
    assert decode_reference(KEY, signed(bytes(body))) == "counts"


def test_packet_constructor_validates():
    with pytest.raises(ValueError):
        pkt(counts=(1, 2, 3))
    with pytest.raises(ValueError):
        pkt(counts=(0, 0, 0, 0, 0, 4096))
    with pytest.raises(ValueError):
        pkt(interval_ms=5)  # kp False
    with pytest.raises(ValueError):
        pkt(seq=2**32)
    with pytest.raises(ValueError):
        PacketCodec(b"short")
    assert pkt(kp=True, interval_ms=5).group_id == NO_GROUP


def test_replay_window_accepts_each_seq_once_and_tolerates_reordering():
    w = ReplayWindow(window=64)
    for s in (5, 3, 4, 10, 6):
        assert w.check(1, s) is None
        w.accept(1, s)
    for s in (3, 4, 5, 6, 10):
        assert w.check(1, s) == "replay"
    assert w.check(1, 7) is None  # a late one inside the window
    w.accept(1, 200)
    assert w.check(1, 7) == "stale"  # now far behind
    assert w.check(1, 200 - 63) is None and w.check(1, 200 - 64) == "stale"
    assert w.check(2, 3) is None  # sessions are independent


def test_replay_window_evicted_session_is_stale():
    w = ReplayWindow(window=8)
    for sess in (1, 2):
        w.accept(sess, 1)
    w.evict(1)
    assert w.check(1, 2) == "stale" and w.check(2, 2) is None


def opened(rx: PacketReceiver, session: int = 7) -> PacketCodec:
    """Open a session on ``rx`` as a sender does, without the network; its codec."""
    tx = PacketSender(KEY, ("127.0.0.1", 9), session_id=session)
    assert tx.on_reply(rx.answer(tx.hello()))
    tx.close()
    return tx.codec


def test_receiver_counts_every_reason_and_accepts_only_once():
    rx = PacketReceiver(KEY)
    c = opened(rx)
    good = c.encode(pkt(seq=1))
    assert rx.accept(good) is not None
    assert rx.accept(good) is None  # replayed
    assert rx.accept(PacketCodec(OTHER_KEY).encode(pkt(seq=2))) is None  # forged with another key
    assert rx.accept(PacketCodec(KEY).encode(pkt(seq=3))) is None  # the pre-shared key is not the session's
    assert rx.accept(c.encode(pkt(seq=4, session=8))) is None  # a session never opened
    assert rx.accept(good[:20]) is None
    assert rx.accept(os.urandom(64)) is None
    assert rx.stats.accepted == 1 and rx.stats.datagrams == 7
    r = rx.stats.rejected
    assert r["replay"] == 1 and r["length"] == 1 and r["tag"] >= 2 and r["session"] == 1 and sum(r.values()) == 6


def test_receiver_clock_check():
    rx = PacketReceiver(KEY, max_clock_skew_s=5.0)
    c = opened(rx, session=1)
    p = Packet(session_id=1, seq=1, send_time_us=10**15, action=0, frame_time_ms=0, counts=(2000,) * 6)
    assert rx.accept(c.encode(p), now_wall_s=10**9 + 3) is not None
    p2 = Packet(session_id=1, seq=2, send_time_us=10**15, action=0, frame_time_ms=0, counts=(2000,) * 6)
    assert rx.accept(c.encode(p2), now_wall_s=10**9 + 60) is None and rx.stats.rejected["clock"] == 1


def test_keygen_mode_and_read_back(tmp_path):
    p = write_key(tmp_path / "k.key")
    assert stat.S_IMODE(p.stat().st_mode) == 0o600
    k = read_key(p)
    assert len(k) == 32
    assert read_key(write_key(tmp_path / "k2.key")) != k
    with pytest.raises(InputError, match="exists"):
        write_key(p)
    write_key(p, overwrite=True)
    assert read_key(p) != k


def test_read_key_warns_when_others_can_read(tmp_path):
    p = write_key(tmp_path / "k.key")
    os.chmod(p, 0o644)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        read_key(p)
    assert any("chmod 600" in str(x.message) for x in w)


@pytest.mark.parametrize("content, match", [("zz\n", "not hex"), ("abcd\n", "at least")])
def test_read_key_rejects_bad_files(tmp_path, content, match):
    p = tmp_path / "bad.key"
    p.write_text(content)
    os.chmod(p, 0o600)
    with pytest.raises(InputError, match=match):
        read_key(p)
    with pytest.raises(InputError, match="keygen"):
        read_key(tmp_path / "missing.key")


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 2), st.integers(0, 300)), min_size=1, max_size=300), st.integers(1, 70))
def test_replay_window_matches_a_plain_set_model(ops, window):
    """The bitmask window against the rule written with a set: once each, never older than the window."""
    w = ReplayWindow(window=window)
    seen: dict[int, set] = {}
    for sess, seq in ops:
        s = seen.get(sess)
        if s is None:
            expect = None
        elif seq > max(s):
            expect = None
        elif max(s) - seq >= window:
            expect = "stale"
        elif seq in s:
            expect = "replay"
        else:
            expect = None
        assert w.check(sess, seq) == expect
        if expect is None:
            w.accept(sess, seq)
            seen.setdefault(sess, set()).add(seq)
