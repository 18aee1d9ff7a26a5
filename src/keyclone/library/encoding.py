"""Compact binary encoding of one stored action (every byte in docs/library-format.md).

Two record kinds (first byte):

- ``KIND_TRACKS`` (0x01, the default): per joint, a piecewise-linear track on the action's
  frame grid. Each joint keeps only its own breakpoints; values are on a grid of
  ``quantum`` counts; intervals and value steps are Exp-Golomb codes in one bit stream.
  The key poses a replay commands are the union of the joints' breakpoints, each joint
  linearly interpolated there, so the replayed motion is exactly the tracks.
- ``KIND_GROUPS`` (0x02, the paper's form): the group-ID series and the intervals in ms;
  the decoded key poses are the groups' centroids.

Decoding always ends in ``clamp_counts``: whatever a row holds, decoded counts are inside
Table 6. A blob that does not parse exactly (truncated, trailing bytes, an impossible
value) raises :class:`InputError` -- never a silently wrong action.

Pure functions: no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..kinematics.joints import MAX_COUNT, MAX_COUNTS, MIN_COUNTS, N_JOINTS, clamp_counts

KIND_TRACKS = 0x01
KIND_GROUPS = 0x02
MAX_LAST_FRAME = 10_000_000  # last frame index a track record may have


# -- varints and bit streams --------------------------------------------------------
def put_varint(out: bytearray, v: int) -> None:
    """LEB128 unsigned varint: 7 bits a byte, low first, high bit = more follows."""
    if v < 0:
        raise ValueError("varint must be >= 0")
    while True:
        b = v & 0x7F
        v >>= 7
        if v:
            out.append(b | 0x80)
        else:
            out.append(b)
            return


def get_varint(buf: bytes, pos: int, where: str) -> tuple[int, int]:
    v = 0
    shift = 0
    while True:
        if pos >= len(buf):
            raise InputError("action record is truncated (varint runs past the end)", path=where)
        b = buf[pos]
        pos += 1
        v |= (b & 0x7F) << shift
        if not b & 0x80:
            return v, pos
        shift += 7
        if shift > 63:
            raise InputError("action record is corrupt (varint longer than 9 bytes)", path=where)


def zigzag(d: int) -> int:
    """Signed steps as codes: 0, -1, 1, -2, 2, ... -> 0, 1, 2, 3, 4, ..."""
    return 2 * d if d >= 0 else -2 * d - 1


class BitWriter:
    """MSB-first bit stream; the last byte is padded with zero bits (whole bytes go out as they fill)."""

    def __init__(self):
        self.out, self.acc, self.n = bytearray(), 0, 0

    def put(self, value: int, width: int) -> None:
        self.acc = (self.acc << width) | (value & ((1 << width) - 1))
        self.n += width
        if self.n >= 64:
            k = self.n // 8
            self.n -= 8 * k
            self.out += (self.acc >> self.n).to_bytes(k, "big")
            self.acc &= (1 << self.n) - 1

    def exp_golomb(self, v: int, k: int = 0) -> None:
        """Exp-Golomb code of order k for v >= 0: (bitlen-1-k) zeros then v + 2^k in binary."""
        x = v + (1 << k)
        self.put(x, 2 * x.bit_length() - 1 - k)

    def to_bytes(self) -> bytes:
        pad = -self.n % 8
        return bytes(self.out) + (self.acc << pad).to_bytes((self.n + pad) // 8, "big")


class BitReader:
    def __init__(self, data: bytes, where: str):
        self.bits = "".join(format(b, "08b") for b in data)
        self.nbits = len(self.bits)
        self.pos = 0
        self.where = where

    def get(self, width: int) -> int:
        if self.pos + width > self.nbits:
            raise InputError("action record is truncated (bit stream ends early)", path=self.where)
        v = int(self.bits[self.pos : self.pos + width], 2) if width else 0
        self.pos += width
        return v

    def exp_golomb(self, k: int = 0) -> int:
        one = self.bits.find("1", self.pos, self.pos + 42)
        if one < 0:
            if self.nbits - self.pos > 41:
                raise InputError("action record is corrupt (Exp-Golomb prefix too long)", path=self.where)
            raise InputError("action record is truncated (bit stream ends early)", path=self.where)
        zeros = one - self.pos
        self.pos = one + 1
        x = (1 << (zeros + k)) | self.get(zeros + k)
        return x - (1 << k)

    def check_end(self) -> None:
        if self.nbits - self.pos >= 8 or "1" in self.bits[self.pos :]:
            raise InputError("action record is corrupt (unexpected bytes after the last track)", path=self.where)


# -- decoded form ---------------------------------------------------------------------
@dataclass(frozen=True)
class Tracks:
    """Per-joint breakpoints on a frame grid (the KIND_TRACKS content)."""

    period_us: int  # frame period of the grid in microseconds
    last_frame: int  # index of the last frame (first is 0)
    quantum: int  # value grid in counts (1 = lossless counts)
    frames: tuple  # per joint: int64 array of breakpoint frame indices (0 ... last_frame)
    values: tuple  # per joint: int64 array of grid indices (value = index * quantum)

    def keyposes(self) -> tuple[np.ndarray, np.ndarray]:
        """Union key poses (K, 6) int64 counts inside Table 6 and their times in seconds."""
        union = np.unique(np.concatenate([np.asarray(f) for f in self.frames]))
        cols = [
            np.interp(union, self.frames[j], np.asarray(self.values[j], dtype=np.float64) * self.quantum)
            for j in range(N_JOINTS)
        ]
        counts = clamp_counts(np.stack(cols, axis=1))[0]
        return counts, union * (self.period_us * 1e-6)


def grid_bits(quantum: int) -> int:
    """Bits of a track's first value: enough for every grid index up to MAX_COUNT."""
    return int(MAX_COUNT // quantum).bit_length()


# frame periods common enough to get a one-byte code (index into this table, 1-based)
PERIODS_US = (66667, 33333, 50000, 40000, 16667, 100000, 1000, 33367, 66733, 10000)


def _track_bits(tr: Tracks, k_iv: int, k_dv: int) -> BitWriter:
    bw = BitWriter()
    gb = grid_bits(tr.quantum)
    if tr.last_frame:
        bw.put(k_iv, 2)
        bw.put(k_dv, 2)
    for j in range(N_JOINTS):
        f = np.asarray(tr.frames[j], dtype=np.int64)
        v = np.asarray(tr.values[j], dtype=np.int64)
        bw.put(int(v[0]), gb)
        if tr.last_frame == 0:
            continue
        bw.exp_golomb(len(f) - 2, 0)
        steps = np.diff(f)
        for k in range(1, len(f)):
            if k < len(f) - 1:
                bw.exp_golomb(int(steps[k - 1]) - 1, k_iv)
            bw.exp_golomb(zigzag(int(v[k] - v[k - 1])), k_dv)
    return bw


def _eg_bits(x: np.ndarray, k: int) -> int:
    """Total length of the order-k Exp-Golomb codes of the values x >= 0."""
    if not len(x):
        return 0
    nb = np.frexp((x + (1 << k)).astype(np.float64))[1].astype(np.int64)  # bit length of x + 2^k
    return int((2 * nb - 1 - k).sum())


def encode_tracks(tr: Tracks) -> bytes:
    """The kind 0x01 record of ``tr``.

    Blob: kind u8, period code u8 (+ varint period_us when 0), varint last_frame, u8 quantum,
    bit stream; the bit stream opens with the two Exp-Golomb orders (2 bits each: intervals,
    value steps) that make this action's stream shortest, then the six joints' tracks.
    """
    if not 1 <= tr.quantum <= 255:
        raise ValueError("quantum must be 1..255 counts")
    if not 0 <= tr.last_frame <= MAX_LAST_FRAME:
        raise ValueError(f"last frame {tr.last_frame} is beyond the record format's {MAX_LAST_FRAME:,}")
    gb = grid_bits(tr.quantum)
    ivs, dvs = [], []
    for j in range(N_JOINTS):
        f = np.asarray(tr.frames[j], dtype=np.int64)
        v = np.asarray(tr.values[j], dtype=np.int64)
        if f[0] != 0 or f[-1] != tr.last_frame or np.any(np.diff(f) <= 0) or len(f) != len(v):
            raise ValueError(f"joint {j}: breakpoints must start at 0, end at last_frame and increase")
        if v[0] < 0 or v[0] >= (1 << gb):
            raise ValueError(f"joint {j}: first value {v[0]} is off the grid")
        ivs.append(np.diff(f)[:-1] - 1)
        d = np.diff(v)
        dvs.append(np.where(d >= 0, 2 * d, -2 * d - 1))
    out = bytearray([KIND_TRACKS])
    if tr.period_us in PERIODS_US:
        out.append(PERIODS_US.index(tr.period_us) + 1)
    else:
        out.append(0)
        put_varint(out, tr.period_us)
    put_varint(out, tr.last_frame)
    out.append(tr.quantum)
    if tr.last_frame == 0:
        return bytes(out) + _track_bits(tr, 0, 0).to_bytes()
    iv, dv = np.concatenate(ivs), np.concatenate(dvs)
    k_iv = min(range(4), key=lambda k: _eg_bits(iv, k))  # the orders making the stream shortest (lowest on a tie)
    k_dv = min(range(4), key=lambda k: _eg_bits(dv, k))
    return bytes(out) + _track_bits(tr, k_iv, k_dv).to_bytes()


def decode_tracks(blob: bytes, where: str = "action") -> Tracks:
    """Tracks of a kind 0x01 record; anything that does not parse exactly raises InputError."""
    if not blob or blob[0] != KIND_TRACKS:
        raise InputError("action record is not a track record", path=where)
    if len(blob) < 2:
        raise InputError("action record is truncated (no period byte)", path=where)
    code = blob[1]
    pos = 2
    if code == 0:
        period_us, pos = get_varint(blob, pos, where)
    elif code <= len(PERIODS_US):
        period_us = PERIODS_US[code - 1]
    else:
        raise InputError(f"action record is corrupt (period code {code})", path=where)
    last, pos = get_varint(blob, pos, where)
    if pos >= len(blob):
        raise InputError("action record is truncated (no quantum byte)", path=where)
    quantum = blob[pos]
    pos += 1
    if quantum == 0 or period_us == 0 or last > MAX_LAST_FRAME:
        raise InputError(
            f"action record is corrupt (quantum {quantum}, period {period_us} us, last frame {last})", path=where
        )
    br = BitReader(blob[pos:], where)
    gb = grid_bits(quantum)
    k_iv = k_dv = 0
    if last:
        k_iv = br.get(2)
        k_dv = br.get(2)
    frames, values = [], []
    for _ in range(N_JOINTS):
        v0 = br.get(gb)
        if last == 0:
            frames.append(np.zeros(1, dtype=np.int64))
            values.append(np.array([v0], dtype=np.int64))
            continue
        nb = br.exp_golomb(0) + 2
        if nb > last + 1:
            raise InputError(f"action record is corrupt ({nb} breakpoints in {last + 1} frames)", path=where)
        f = [0]
        v = [v0]
        for k in range(1, nb):
            if k < nb - 1:
                f.append(f[-1] + br.exp_golomb(k_iv) + 1)
                if f[-1] >= last:
                    raise InputError("action record is corrupt (breakpoint beyond the last frame)", path=where)
            else:
                f.append(last)
            z = br.exp_golomb(k_dv)
            v.append(v[-1] + (-((z + 1) >> 1) if z & 1 else z >> 1))
        frames.append(np.array(f, dtype=np.int64))
        try:
            values.append(np.array(v, dtype=np.int64))
        except OverflowError:  # values summing past int64: only a crafted or corrupt record gets there
            raise InputError("action record is corrupt (a value far outside the motor range)", path=where) from None
    br.check_end()
    return _checked(Tracks(period_us, last, quantum, tuple(frames), tuple(values)), where)


def _checked(tr: Tracks, where: str) -> Tracks:
    """``tr`` unless a value lies far outside the motor range (more than two grid steps beyond Table 6)."""
    q = int(tr.quantum)
    lo = -(-(int(MIN_COUNTS.min()) - 2 * q) // q)  # ceil: v * q >= lo_counts  <=>  v >= lo
    hi = (int(MAX_COUNTS.max()) + 2 * q) // q  # floor: v * q <= hi_counts  <=>  v <= hi
    allv = np.concatenate(tr.values)
    if allv.min() < lo or allv.max() > hi:
        raise InputError("action record is corrupt (a value far outside the motor range)", path=where)
    return tr


def encode_groups(group_ids: np.ndarray, intervals_ms: np.ndarray) -> bytes:
    """Blob: kind u8, varint K, K varint group IDs, K-1 varint intervals in ms."""
    g = np.asarray(group_ids, dtype=np.int64)
    iv = np.asarray(intervals_ms, dtype=np.int64)
    if len(iv) != max(0, len(g) - 1) or np.any(iv < 0) or np.any(g < 0):
        raise ValueError("need K >= 0 group IDs and K-1 non-negative intervals")
    out = bytearray([KIND_GROUPS])
    put_varint(out, len(g))
    for x in g:
        put_varint(out, int(x))
    for x in iv:
        put_varint(out, int(x))
    return bytes(out)


def decode_groups(blob: bytes, where: str = "action") -> tuple[np.ndarray, np.ndarray]:
    if not blob or blob[0] != KIND_GROUPS:
        raise InputError("action record is not a group-ID record", path=where)
    k, pos = get_varint(blob, 1, where)
    if k > len(blob):
        raise InputError(f"action record is corrupt (claims {k} key poses in {len(blob)} bytes)", path=where)
    vals = []
    for _ in range(2 * k - 1 if k else 0):
        x, pos = get_varint(blob, pos, where)
        vals.append(x)
    if pos != len(blob):
        raise InputError("action record is corrupt (unexpected bytes after the intervals)", path=where)
    return np.array(vals[:k], dtype=np.int64), np.array(vals[k:], dtype=np.int64)


def blob_kind(blob: bytes, where: str = "action") -> int:
    if not blob:
        raise InputError("action record is empty", path=where)
    if blob[0] not in (KIND_TRACKS, KIND_GROUPS):
        raise InputError(f"action record has unknown kind 0x{blob[0]:02x}", path=where)
    return blob[0]


def pack_series(series: np.ndarray) -> bytes:
    """A group-ID series as uint16 little-endian (the match index and the groups column)."""
    s = np.asarray(series, dtype=np.int64)
    if len(s) and (s.min() < 0 or s.max() > 65535):
        raise ValueError("group IDs must be 0..65535")
    return s.astype("<u2").tobytes()


def unpack_series(blob: bytes, where: str = "action") -> np.ndarray:
    if len(blob) % 2:
        raise InputError("group-ID series is truncated (odd byte count)", path=where)
    return np.frombuffer(blob, dtype="<u2").astype(np.int64)


def centroid_blob(c: np.ndarray) -> bytes:
    """12 bytes (six uint16 counts), or 6 bytes (counts / 16 as uint8) when all are multiples of 16."""
    c = np.asarray(c, dtype=np.int64)
    if np.all(c % 16 == 0):
        return (c // 16).astype(np.uint8).tobytes()
    return c.astype("<u2").tobytes()


def centroid_from_blob(b: bytes, where: str) -> np.ndarray:
    if not isinstance(b, bytes):
        raise InputError("codebook is corrupt (a centroid that is not a blob)", path=where)
    if len(b) == 2 * N_JOINTS:
        c = np.frombuffer(b, dtype="<u2").astype(np.int64)
    elif len(b) == N_JOINTS:
        c = np.frombuffer(b, dtype=np.uint8).astype(np.int64) * 16
    else:
        raise InputError(f"codebook is corrupt (a centroid of {len(b)} bytes)", path=where)
    if not np.array_equal(clamp_counts(c)[0], c):
        raise InputError("codebook is corrupt (a centroid outside the Table 6 limits)", path=where)
    return c
