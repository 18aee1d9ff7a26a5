"""Compact binary encoding of one stored action (every byte in docs/library-format.md).

Two representations share one blob layout (first byte = kind):

- ``KIND_TRACKS`` (0x01, default): per joint, a piecewise-linear track on the action's
  frame grid. Each joint keeps only its own breakpoints; values are on a grid of
  ``quantum`` counts; intervals and value steps are Exp-Golomb codes in one bit stream.
  The key poses a replay commands are the union of the joints' breakpoints, each joint
  linearly interpolated there, so the replayed motion is exactly the tracks.
- ``KIND_GROUPS`` (0x02, the paper's form): the group-ID series and the intervals in ms;
  the decoded key poses are the groups' centroids.
- ``KIND_TRACKS_RC2`` (0x05), ``KIND_TRACKS_RC`` (0x04) and ``KIND_TRACKS_RC1``
  (0x03): the same tracks, header and breakpoints range-coded with context models
  (``entropy.py``); 0x03 and 0x04 differ only in the frozen table of initial
  probabilities (``PRIORS_V1``, ``PRIORS_V2``), 0x05 codes each step frame by frame
  with the other joints' breakpoints as context (``PRIORS_V3``) and drops its kind byte
  when the body's first byte is >= ``IMPLICIT_MIN`` (0x06). About 22-30 % fewer
  bytes than 0x01 on people the priors were not trained on (0x05 another 2 %).
- ``KIND_TRACKS_RC3`` (0x06): model 3 (model 2 behind a selector bin, 5-degree grid as
  the cheap quantum) with ``PRIORS_V4``, trained on the rate-aware chooser's tracks
  (``TrackConfig(chooser="rate")``, the default). Its record starts with the byte
  ``EXTENDED`` (0x00) -- every first byte from 0x06 up already means an implicit 0x05
  body -- and the selector bin keeps 0x00 open for later kinds.
- ``KIND_SHORTEST`` (the default): whichever of 0x05 and 0x06 is shorter (0x06 for the
  default tracks of people, 0x05 for 4-degree or exact-count tracks).

Rows of every kind stay readable.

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
from . import entropy
from .entropy import decode_body, encode_body

KIND_TRACKS = 0x01
KIND_GROUPS = 0x02
KIND_TRACKS_RC1 = 0x03
KIND_TRACKS_RC = 0x04
KIND_TRACKS_RC2 = 0x05
KIND_TRACKS_RC3 = 0x06  # written behind the first byte EXTENDED (0x00), never as a byte 0x06
KIND_SHORTEST = -1  # encode_tracks: the shorter of 0x05 and 0x06 (0x05 on a tie)
KIND_DEFAULT = KIND_SHORTEST  # what encode_tracks writes unless told
# a record whose first byte is >= IMPLICIT_MIN is a kind-0x05 body without its kind byte (the writer
# drops the byte whenever the body starts at or above it: every MSR record)
IMPLICIT_MIN = 0x06
# a record whose first byte is EXTENDED is a model-3 body: its first bin selects the kind (0 = 0x06; others refused)
EXTENDED = 0x00
TRACK_KINDS = (
    KIND_TRACKS,
    KIND_TRACKS_RC1,
    KIND_TRACKS_RC,
    KIND_TRACKS_RC2,
    KIND_TRACKS_RC3,
)  # record kinds that decode to Tracks
KINDS = (KIND_TRACKS, KIND_GROUPS, KIND_TRACKS_RC1, KIND_TRACKS_RC, KIND_TRACKS_RC2, KIND_TRACKS_RC3)
_RC_PRIORS = {
    KIND_TRACKS_RC1: entropy.PRIORS_V1,
    KIND_TRACKS_RC: entropy.PRIORS_V2,
    KIND_TRACKS_RC2: entropy.PRIORS_V3,
    KIND_TRACKS_RC3: entropy.PRIORS_V4,
}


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
    return 2 * d if d >= 0 else -2 * d - 1


def unzigzag(z: int) -> int:
    return z >> 1 if not z & 1 else -((z + 1) >> 1)


class BitWriter:
    """MSB-first bit stream; the last byte is padded with zero bits."""

    def __init__(self):
        self.bits: list[int] = []

    def put(self, value: int, width: int) -> None:
        for i in range(width - 1, -1, -1):
            self.bits.append((value >> i) & 1)

    def exp_golomb(self, v: int, k: int = 0) -> None:
        """Exp-Golomb code of order k for v >= 0: (bitlen-1-k) zeros then v + 2^k in binary."""
        x = v + (1 << k)
        nb = x.bit_length()
        self.put(0, nb - 1 - k)
        self.put(x, nb)

    def to_bytes(self) -> bytes:
        b = self.bits + [0] * (-len(self.bits) % 8)
        return bytes(int("".join(map(str, b[i : i + 8])), 2) for i in range(0, len(b), 8))


class BitReader:
    def __init__(self, data: bytes, where: str):
        self.data = data
        self.pos = 0
        self.where = where
        self.nbits = len(data) * 8

    def get(self, width: int) -> int:
        if self.pos + width > self.nbits:
            raise InputError("action record is truncated (bit stream ends early)", path=self.where)
        v = 0
        for _ in range(width):
            byte = self.data[self.pos >> 3]
            v = (v << 1) | ((byte >> (7 - (self.pos & 7))) & 1)
            self.pos += 1
        return v

    def exp_golomb(self, k: int = 0) -> int:
        zeros = 0
        while self.get(1) == 0:
            zeros += 1
            if zeros > 40:
                raise InputError("action record is corrupt (Exp-Golomb prefix too long)", path=self.where)
        x = (1 << (zeros + k)) | self.get(zeros + k)
        return x - (1 << k)

    def check_end(self) -> None:
        if self.nbits - self.pos >= 8 or (self.pos < self.nbits and self.get(self.nbits - self.pos) != 0):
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


def _grid_bits(quantum: int) -> int:
    return int(MAX_COUNT // quantum).bit_length()


# frame periods common enough to get a one-byte code (index into this table, 1-based)
PERIODS_US = (66667, 33333, 50000, 40000, 16667, 100000, 1000, 33367, 66733, 10000)


def _track_bits(tr: Tracks, k_iv: int, k_dv: int) -> BitWriter:
    bw = BitWriter()
    gb = _grid_bits(tr.quantum)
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


def encode_tracks(tr: Tracks, kind: int = KIND_DEFAULT) -> bytes:
    """The record of ``tr`` as ``kind`` (``KIND_SHORTEST``, default: the shorter of 0x05 and 0x06; 0x05 / 0x06
    range-coded, second / third model; 0x04 / 0x03 the first model; 0x01 Exp-Golomb).

    0x01 blob: kind u8, period code u8 (+ varint period_us when 0), varint last_frame,
    u8 quantum, bit stream; the bit stream opens with the two Exp-Golomb orders (2 bits
    each: intervals, value steps) that make this action's stream shortest, then the six
    joints' tracks. 0x03 / 0x04 / 0x05 blob: kind u8, then ``entropy.encode_body`` with that kind's priors
    (0x05 without its kind byte when the body starts at ``IMPLICIT_MIN`` or above). 0x06 blob: ``EXTENDED``,
    then ``entropy.encode_body`` with ``PRIORS_V4`` (its first bin the selector, 0).
    """
    if kind == KIND_SHORTEST:
        a, b = encode_tracks(tr, KIND_TRACKS_RC2), encode_tracks(tr, KIND_TRACKS_RC3)
        return b if len(b) < len(a) else a
    if kind not in TRACK_KINDS:
        raise ValueError(f"not a track record kind: {kind!r}")
    if not 1 <= tr.quantum <= 255:
        raise ValueError("quantum must be 1..255 counts")
    gb = _grid_bits(tr.quantum)
    for j in range(N_JOINTS):
        f = np.asarray(tr.frames[j], dtype=np.int64)
        v = np.asarray(tr.values[j], dtype=np.int64)
        if f[0] != 0 or f[-1] != tr.last_frame or np.any(np.diff(f) <= 0) or len(f) != len(v):
            raise ValueError(f"joint {j}: breakpoints must start at 0, end at last_frame and increase")
        if v[0] < 0 or v[0] >= (1 << gb):
            raise ValueError(f"joint {j}: first value {v[0]} is off the grid")
    if kind in _RC_PRIORS:
        body = encode_body(tr.period_us, tr.last_frame, tr.quantum, tr.frames, tr.values, _RC_PRIORS[kind])
        if kind == KIND_TRACKS_RC2 and body and body[0] >= IMPLICIT_MIN:
            return body  # the kind is implicit
        return bytes([EXTENDED if kind == KIND_TRACKS_RC3 else kind]) + body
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
    best = min((len(_track_bits(tr, a, b).bits), a, b) for a in range(4) for b in range(4))
    return bytes(out) + _track_bits(tr, best[1], best[2]).to_bytes()


def decode_tracks(blob: bytes, where: str = "action", reference: bool = False) -> Tracks:
    """Tracks of a kind 0x01, 0x03, 0x04, 0x05 or 0x06 record; anything that does not parse exactly raises InputError.

    ``reference``: range-coded kinds through the plain Python coder (``entropy.decode_body_reference``,
    the definition the compiled one is tested against; for benchmarks and tests)."""
    # first byte: 0x06..0xFF an implicit 0x05 body (so also 0x06), EXTENDED a 0x06 record, else the kind itself
    if not blob or not (blob[0] >= IMPLICIT_MIN or blob[0] == EXTENDED or blob[0] in TRACK_KINDS):
        raise InputError("action record is not a track record", path=where)
    if blob[0] >= IMPLICIT_MIN or blob[0] in _RC_PRIORS or blob[0] == EXTENDED:
        if blob[0] >= IMPLICIT_MIN:
            body, pri = bytes(blob), entropy.PRIORS_V3
        elif blob[0] == EXTENDED:
            body, pri = bytes(blob[1:]), entropy.PRIORS_V4
        else:
            body, pri = bytes(blob[1:]), _RC_PRIORS[blob[0]]
        try:
            period_us, last, quantum, frames, values = (entropy.decode_body_reference if reference else decode_body)(
                body, where, pri
            )
        except OverflowError:  # values summing past int64: only a crafted or corrupt body gets there
            raise InputError("action record is corrupt (a value far outside the motor range)", path=where) from None
        return _checked(Tracks(period_us, last, quantum, tuple(frames), tuple(values)), where)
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
    if quantum == 0 or period_us == 0 or last > 10_000_000:
        raise InputError(
            f"action record is corrupt (quantum {quantum}, period {period_us} us, last frame {last})", path=where
        )
    br = BitReader(blob[pos:], where)
    gb = _grid_bits(quantum)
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
            v.append(v[-1] + unzigzag(br.exp_golomb(k_dv)))
        frames.append(np.array(f, dtype=np.int64))
        values.append(np.array(v, dtype=np.int64))
    br.check_end()
    return _checked(Tracks(period_us, last, quantum, tuple(frames), tuple(values)), where)


def _checked(tr: Tracks, where: str) -> Tracks:
    """``tr`` unless a value lies far outside the motor range or a first value is off the grid.

    A value v (grid index) is far outside when v * quantum < min(MIN_COUNTS) - 2 quantum or >
    max(MAX_COUNTS) + 2 quantum; compared as grid indices (the same test for integers, and no
    int64 overflow for a corrupt value near 2**63), all joints at once."""
    q = int(tr.quantum)
    lo = -(-(int(MIN_COUNTS.min()) - 2 * q) // q)  # ceil: v * q >= lo_counts  <=>  v >= lo
    hi = (int(MAX_COUNTS.max()) + 2 * q) // q  # floor: v * q <= hi_counts  <=>  v <= hi
    top = 1 << _grid_bits(q)
    vals = tr.values
    allv = np.concatenate(vals) if len(vals) else np.zeros(0, np.int64)
    if (len(allv) and (allv.min() < lo or allv.max() > hi)) or any(not 0 <= v[0] < top for v in vals):
        raise InputError("action record is corrupt (a value far outside the motor range)", path=where)
    return tr


def _checked_reference(tr: Tracks, where: str) -> Tracks:
    """The plain definition of :func:`_checked`, joint by joint in counts (Python ints: no overflow)."""
    q = int(tr.quantum)
    lo, hi = int(MIN_COUNTS.min()) - 2 * q, int(MAX_COUNTS.max()) + 2 * q
    for v in tr.values:
        if any(not lo <= int(x) * q <= hi for x in v) or not 0 <= v[0] < (1 << _grid_bits(q)):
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
    if blob[0] >= IMPLICIT_MIN:
        return KIND_TRACKS_RC2
    if blob[0] == EXTENDED:
        return KIND_TRACKS_RC3
    if blob[0] not in KINDS:
        raise InputError(f"action record has unknown kind 0x{blob[0]:02x} (newer keyclone?)", path=where)
    return blob[0]


def representation_counts(kinds: dict) -> dict:
    """{first byte of a record: rows} -> {"tracks": rows, "groups": rows} (0x01, 0x03-0x06 are all tracks)."""
    out: dict = {}
    for k, v in kinds.items():
        b = bytes(k)[:1]
        r = "tracks" if b and (b[0] in TRACK_KINDS or b[0] >= IMPLICIT_MIN or b[0] == EXTENDED) else "groups"
        out[r] = out.get(r, 0) + v
    return out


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


# -- codebook references (the `actions.opened` column) ----------------------------------
MAX_REFERENCES = 65535  # a codebook never holds more groups


def pack_references(indices) -> bytes:
    """The groups an action opened, as indices into its decoded points (docs/library-format.md).

    Empty for none; otherwise an MSB-first bit stream: Elias gamma of the count n >= 1,
    then for each reference the gap ``index_k - index_{k-1}`` (``index_{-1} = -1``) as
    Elias gamma, padded with zero bits to a whole byte. Indices strictly increase.
    """
    idx = [int(x) for x in indices]
    if not idx:
        return b""
    if len(idx) > MAX_REFERENCES or idx[0] < 0 or any(b <= a for a, b in zip(idx, idx[1:])):
        raise ValueError("reference indices must be 0 <= i_0 < i_1 < ... (at most 65,535)")
    bw = BitWriter()
    bw.exp_golomb(len(idx) - 1, 0)  # Elias gamma of x >= 1 is Exp-Golomb order 0 of x - 1
    prev = -1
    for i in idx:
        bw.exp_golomb(i - prev - 1, 0)
        prev = i
    return bw.to_bytes()


def unpack_references(blob: bytes, where: str = "action") -> np.ndarray:
    """Inverse of :func:`pack_references`; anything that is not exactly its output raises InputError."""
    if not isinstance(blob, (bytes, bytearray)):
        raise InputError("codebook references are not a blob: corrupt", path=where)
    if not blob:
        return np.zeros(0, dtype=np.int64)
    br = BitReader(bytes(blob), where)
    try:
        n = br.exp_golomb(0) + 1
        if n > MAX_REFERENCES or n > 8 * len(blob):
            raise InputError(f"codebook references are corrupt (claims {n} groups in {len(blob)} bytes)", path=where)
        out = np.empty(n, dtype=np.int64)
        prev = -1
        for k in range(n):
            prev += br.exp_golomb(0) + 1
            out[k] = prev
        br.check_end()
    except InputError as e:
        raise InputError(f"codebook references are corrupt ({e.message})", path=where) from e
    return out
