"""Context-modelled binary range coder for track records (record kinds 0x03, 0x04, 0x05, 0x06).

What it is for: the body of a ``KIND_TRACKS_RC`` record -- the same per-joint
breakpoints as kind 0x01, coded with an adaptive binary range coder (the LZMA
arithmetic: 32-bit range, 12-bit probabilities, shift-``ADAPT_SHIFT`` adaptation)
instead of Exp-Golomb codes. Every number is binarised (truncated unary with one
adaptive context per bin, an Exp-Golomb escape in equiprobable bits) and each bin's
context is chosen from what the decoder already knows: the joint, the previous
interval and value step, the frames left. The initial probability of every context
comes from a frozen table -- :data:`PRIORS_V1` (record kind 0x03), :data:`PRIORS_V2`
(kind 0x04), :data:`PRIORS_V3` (kind 0x05) or :data:`PRIORS_V4` (kind 0x06), all trained
once on MSR subjects s01-s03 by :func:`train_priors` (the data: ``priors_tables.py``); changing the model or a table is a
new record kind, never an edit of an existing one -- a test pins their checksums.

Three models (the table's length says which): model 1 (0x03, 0x04) codes a step as
"final segment?" then a number; model 2 (0x05) codes it frame by frame ("does the
joint break here?", one bin a frame), each bin's context saying whether joints coded
earlier in the record break on that frame -- joints tend to break together; model 3
(0x06) is model 2 behind one selector bin (0 = this model; 1 is kept for later kinds
and is refused) with the 5-degree grid (``DEFAULT_QUANTUM_3``) as the cheap quantum.

Exactness: ``decode_body(encode_body(t)) == t`` for every valid track set; a body
that is not exactly what the encoder would write for what it decodes to (truncated,
trailing or altered bytes, an impossible value) raises :class:`InputError`.

It must never do I/O, and never change a ``PRIORS_V*`` table or the context layout in
place (old rows would decode to a different action).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..kinematics.joints import N_JOINTS
from .priors_tables import PRIORS_V1, PRIORS_V2, PRIORS_V3, PRIORS_V4  # noqa: F401 - re-exported, part of the API

PROB_BITS = 12  # probabilities are of a 0 bit, in 1/4096
PROB_ONE = 1 << PROB_BITS
ADAPT_SHIFT = 5  # p += (target - p) >> ADAPT_SHIFT after every coded bin
TOP = 1 << 24  # renormalise when the range drops below this
CAP = 16  # truncated-unary bins with their own context; larger numbers escape
ESC = 6  # escape-prefix bins with their own context (beyond them the prefix is equiprobable)
SET = CAP + ESC  # contexts of one number's set
# per-joint start value the first grid index is coded against (counts, JOINT_NAMES order)
REST_COUNTS = (2254, 2024, 2070, 1886, 2024, 2070)  # medians of s01-s03's first poses

# context layout (index = base + bin): one block of CAP bins per set
_N_V0 = N_JOINTS  # first value |v0 - rest| by joint
_N_V0S = N_JOINTS  # its sign, by joint (single bins)
_N_FIN = 6  # "final segment?" by frames-left class
_N_STEP = 5  # interval - 1 by previous interval class
_N_DV = 5 * 4  # |value step| by (this interval class, previous |step| class)
_N_SIGN = 3 * 2  # sign of the value step by (previous sign, interval class short/long)
_N_HDR = 3  # header numbers: period code, last frame, quantum (one set each)

B_V0 = 0
B_V0S = B_V0 + _N_V0 * SET
B_FIN = B_V0S + _N_V0S
B_STEP = B_FIN + _N_FIN
B_DV = B_STEP + _N_STEP * SET
B_SIGN = B_DV + _N_DV * SET
B_HDR = B_SIGN + _N_SIGN
N_CONTEXTS = B_HDR + _N_HDR * SET
# model 2 (kind 0x05) appends: "breakpoint on this frame?" by (frames since the last one: 1 | 2 | 3 | 4 |
# 5-6 | 7-9 | 10+) x (earlier joints breaking there: none | one, other arm | one, same arm | two or more)
# x (the joint's previous step: none | 1-3 | 4-7 | 8+); model 2 leaves the B_FIN and B_STEP contexts unused
_N_HAZ = 7 * 4 * 4
B_HAZ = N_CONTEXTS
N_CONTEXTS_2 = B_HAZ + _N_HAZ
# model 3 (kind 0x06) = model 2 plus one context: the selector bin that opens the body
B_SEL = N_CONTEXTS_2
N_CONTEXTS_3 = B_SEL + 1
_N_CONTEXTS_OF = {1: N_CONTEXTS, 2: N_CONTEXTS_2, 3: N_CONTEXTS_3}

# frame periods common enough to be a small number (1-based; 0 = 32 raw bits follow)
PERIODS_US = (66667, 33333, 50000, 40000, 16667, 100000, 1000, 33367, 66733, 10000)
DEFAULT_QUANTUM = 46  # counts: round(4.0 deg / 0.0879); coded as one cheap bin (models 1, 2)
DEFAULT_QUANTUM_3 = 57  # model 3's: round(5.0 deg / 0.0879)
MAX_LAST_FRAME = 10_000_000


def _iv_class(s: int) -> int:
    """Interval (frames >= 1) class 0..4: 1, 2-3, 4-6, 7-11, 12+."""
    return 0 if s <= 1 else 1 if s <= 3 else 2 if s <= 6 else 3 if s <= 11 else 4


def _dv_class(m: int) -> int:
    """Previous |value step| class 0..3 (0 also for 'no previous step')."""
    return 0 if m <= 0 else 1 if m == 1 else 2 if m <= 3 else 3


def _t_class(t: int) -> int:
    """Frames since the joint's last breakpoint (>= 1), class 0..6: 1, 2, 3, 4, 5-6, 7-9, 10+."""
    return t - 1 if t <= 4 else 4 if t <= 6 else 5 if t <= 9 else 6


def _prev_class(s: int) -> int:
    """The joint's previous step, class 0..3: none (first step), 1-3, 4-7, 8+."""
    return 0 if s == 0 else 1 if s <= 3 else 2 if s <= 7 else 3


def _left_class(r: int) -> int:
    """Frames left (>= 2) class 0..5: 2, 3-4, 5-8, 9-16, 17-32, 33+."""
    return 0 if r <= 2 else 1 if r <= 4 else 2 if r <= 8 else 3 if r <= 16 else 4 if r <= 32 else 5


# -- the arithmetic ----------------------------------------------------------------
class _Encoder:
    where = "action"

    def __init__(self, priors):
        self.p = list(priors)
        self.low = 0  # arbitrary precision: carries need no special case
        self.rng = 0xFFFFFFFF
        self.shifted = 0  # bytes shifted out of the 32-bit window so far

    def bit(self, ctx: int, b) -> int:
        p0 = self.p[ctx] if ctx >= 0 else PROB_ONE >> 1
        bound = (self.rng >> PROB_BITS) * p0
        if b:
            self.low += bound
            self.rng -= bound
            if ctx >= 0:
                self.p[ctx] = p0 - (p0 >> ADAPT_SHIFT)
        else:
            self.rng = bound
            if ctx >= 0:
                self.p[ctx] = p0 + ((PROB_ONE - p0) >> ADAPT_SHIFT)
        while self.rng < TOP:
            self.rng <<= 8
            self.low <<= 8
            self.shifted += 1
        return 1 if b else 0

    def finish(self) -> bytes:
        """Shortest byte string whose value (zero-padded) lies in [low, low + rng)."""
        n = self.shifted + 4
        for drop in range(n, -1, -1):
            m = 1 << (8 * drop)
            v = -(-self.low // m) * m
            if v < self.low + self.rng:
                return (v >> (8 * drop)).to_bytes(n - drop, "big") if n > drop else b""
        raise AssertionError("unreachable")


class _Decoder:
    def __init__(self, data: bytes, priors, where: str):
        self.p = list(priors)
        self.data = data
        self.where = where
        self.rng = 0xFFFFFFFF
        self.pos = 0
        self.code = 0
        for _ in range(4):
            self.code = (self.code << 8) | self._byte()

    def _byte(self) -> int:
        pos = self.pos
        self.pos += 1
        return self.data[pos] if pos < len(self.data) else 0  # the encoder drops trailing zero bytes

    def bit(self, ctx: int, _b=None) -> int:
        p0 = self.p[ctx] if ctx >= 0 else PROB_ONE >> 1
        bound = (self.rng >> PROB_BITS) * p0
        if self.code >= bound:
            self.code -= bound
            self.rng -= bound
            if ctx >= 0:
                self.p[ctx] = p0 - (p0 >> ADAPT_SHIFT)
            b = 1
        else:
            self.rng = bound
            if ctx >= 0:
                self.p[ctx] = p0 + ((PROB_ONE - p0) >> ADAPT_SHIFT)
            b = 0
        while self.rng < TOP:
            self.rng <<= 8
            self.code = ((self.code << 8) | self._byte()) & 0xFFFFFFFFFFFF
        return b


# -- binarisation (one routine for both directions: x is None when decoding) ----------
def _number(c, base: int, x, limit=None) -> int:
    """x >= 0 (<= limit if given): truncated unary on contexts base.., escape Exp-Golomb-0 in bypass bits."""
    top = CAP if limit is None else min(CAP, limit)
    i = 0
    while i < top:
        if not c.bit(base + i, None if x is None else x > i):
            return i
        i += 1
    if limit is not None and limit <= CAP:
        return limit
    # escape: y = x - CAP + 1 >= 1 as Elias-gamma in equiprobable bits
    y = None if x is None else x - CAP + 1
    nb = 0
    if y is not None:
        nb = y.bit_length() - 1
        for i in range(nb):
            c.bit(base + CAP + i if i < ESC else -1, 0)
        c.bit(base + CAP + nb if nb < ESC else -1, 1)
    else:
        while not c.bit(base + CAP + nb if nb < ESC else -1):
            nb += 1
            if nb > 40:
                raise InputError("action record is corrupt (escape code too long)", path=c.where)
    v = 1
    for k in range(nb - 1, -1, -1):
        v = (v << 1) | c.bit(-1, None if y is None else (y >> k) & 1)
    out = v + CAP - 1
    if limit is not None and out > limit:
        raise InputError("action record is corrupt (a number beyond its limit)", path=c.where)
    return out


def _tracks(c, last: int, rest: list[int], frames=None, values=None, model: int = 1):
    """Code (encoder: frames/values given) or decode (None) the six joints' breakpoints."""
    out_f, out_v = [], []
    seen: dict[int, list[int]] = {}  # model 2: frame -> [earlier joints breaking there, arm mask (1 left, 2 right)]
    for j in range(N_JOINTS):
        f = None if frames is None else [int(x) for x in frames[j]]
        v = None if values is None else [int(x) for x in values[j]]
        d0 = None if v is None else v[0] - rest[j]
        m0 = _number(c, B_V0 + j * SET, None if d0 is None else abs(d0))
        if m0 and c.bit(B_V0S + j, None if d0 is None else d0 < 0):
            m0 = -m0
        ff, vv = [0], [rest[j] + m0]
        prev_s = 0
        prev_m = 0
        prev_sign = 0  # 0 none, 1 up, 2 down
        k = 1
        while last and ff[-1] < last:
            r = last - ff[-1]
            if f is not None:
                if k >= len(f):
                    raise ValueError(f"joint {j}: breakpoints end before last_frame")
                s_true = f[k] - f[k - 1]
            if model >= 2:  # frame by frame: does the joint break at ff[-1] + t? (t = r: it must)
                pc = _prev_class(prev_s)
                s = 1
                while s < r:
                    e = seen.get(ff[-1] + s)
                    kc = 0 if e is None else 3 if e[0] >= 2 else 1 + ((e[1] >> (j // 3)) & 1)
                    if c.bit(B_HAZ + (_t_class(s) * 4 + kc) * 4 + pc, None if f is None else s_true == s):
                        break
                    s += 1
            elif r == 1:
                s = 1
            elif c.bit(B_FIN + _left_class(r), None if f is None else s_true == r):
                s = r
            else:
                ctx = B_STEP + (0 if prev_s == 0 else 1 + min(_iv_class(prev_s), 3)) * SET
                s = _number(c, ctx, None if f is None else s_true - 1, r - 2) + 1
            ic = _iv_class(s)
            dv = None if v is None else v[k] - v[k - 1]
            m = _number(c, B_DV + (ic * 4 + _dv_class(prev_m)) * SET, None if dv is None else abs(dv))
            sign = 0
            if m:
                neg = c.bit(B_SIGN + prev_sign * 2 + (ic >= 2), None if dv is None else dv < 0)
                sign = 2 if neg else 1
                m = -m if neg else m
            ff.append(ff[-1] + s)
            vv.append(vv[-1] + m)
            prev_s, prev_m = s, abs(m)
            prev_sign = sign if sign else prev_sign
            k += 1
        if f is not None and len(ff) != len(f):
            raise ValueError(f"joint {j}: breakpoints go past last_frame")
        for x in ff[1:-1] if model >= 2 else ():
            e = seen.setdefault(x, [0, 0])
            e[0] += 1
            e[1] |= 1 << (j // 3)
        out_f.append(np.array(ff, dtype=np.int64))
        out_v.append(np.array(vv, dtype=np.int64))
    return out_f, out_v


def _rest(quantum: int) -> list[int]:
    return [int(round(r / quantum)) for r in REST_COUNTS]


def _raw(c, x, width: int) -> int:
    """``width`` equiprobable bits, most significant first."""
    v = 0
    for k in range(width - 1, -1, -1):
        v = (v << 1) | c.bit(-1, None if x is None else (x >> k) & 1)
    return v


def _record(c, period_us=None, last=None, quantum=None, frames=None, values=None, model: int = 1):
    """(Model 3: the selector bin, then) header numbers then the tracks; returns (period_us, last, quantum, frames, values)."""
    enc = period_us is not None
    if model == 3 and c.bit(B_SEL, 0 if enc else None):
        raise InputError("action record is of a newer kind (model selector 1): upgrade keyclone", path=c.where)
    dq = DEFAULT_QUANTUM_3 if model == 3 else DEFAULT_QUANTUM
    code = (PERIODS_US.index(period_us) + 1 if period_us in PERIODS_US else 0) if enc else None
    code = _number(c, B_HDR, code, len(PERIODS_US))
    if code == 0:
        period_us = _raw(c, period_us, 32)
        if period_us == 0 or (period_us in PERIODS_US and not enc):
            raise InputError(f"action record is corrupt (period {period_us} us)", path=c.where)
    else:
        period_us = PERIODS_US[code - 1]
    last = _number(c, B_HDR + SET, last)
    if last > MAX_LAST_FRAME:
        raise InputError(f"action record is corrupt (last frame {last})", path=c.where)
    if not c.bit(B_HDR + 2 * SET, None if quantum is None else quantum != dq):
        quantum = dq
    else:
        quantum = _raw(c, quantum, 8)
        if quantum in (0, dq):
            raise InputError(f"action record is corrupt (quantum {quantum})", path=c.where)
    f, v = _tracks(c, last, _rest(quantum), frames, values, model)
    return period_us, last, quantum, f, v


def model_of(priors) -> int:
    """The context layout a priors table belongs to: 1 (``N_CONTEXTS`` entries), 2 (``N_CONTEXTS_2``) or 3 (``N_CONTEXTS_3``)."""
    n = len(priors)
    for model, size in _N_CONTEXTS_OF.items():
        if n == size:
            return model
    raise ValueError(f"a priors table of {n} contexts fits no model")


def encode_body(period_us: int, last: int, quantum: int, frames, values, priors=None) -> bytes:
    """Range-coded bytes of the header numbers and the six joints' breakpoints (priors: a table; None = V1).

    The table selects the model (:func:`model_of`). Compiled (``entropy_fast``): exactly :func:`encode_body_reference`.
    """
    from . import entropy_fast

    return entropy_fast.encode_body(period_us, last, quantum, frames, values, priors)


def decode_body(data: bytes, where: str = "action", priors=None):
    """(period_us, last, quantum, frames, values) from :func:`encode_body` bytes; exact or InputError.

    Compiled (``entropy_fast``): exactly :func:`decode_body_reference` (frames / values: views into one buffer).
    """
    from . import entropy_fast

    return entropy_fast.decode_body(data, where, priors)


def _valid_priors(priors):
    """``priors`` (None = V1) when every entry is an integer probability 1..PROB_ONE-1, else ValueError.

    A 0 would make the coder's range 0 and its renormalisation loop forever; PROB_ONE or more, negative."""
    pri = PRIORS_V1 if priors is None else priors
    if _VALID_PRIORS.get(id(pri)) is pri:
        return pri
    for i, x in enumerate(pri):
        if not isinstance(x, (int, np.integer)) or not 1 <= x < PROB_ONE:
            raise ValueError(f"priors table entry {i} is {x!r}: every entry must be an integer in 1..{PROB_ONE - 1}")
    if isinstance(pri, tuple) and len(_VALID_PRIORS) < 16:  # immutable: checked once
        _VALID_PRIORS[id(pri)] = pri
    return pri


_VALID_PRIORS: dict = {}


def encode_body_reference(period_us: int, last: int, quantum: int, frames, values, priors=None) -> bytes:
    """The plain Python :func:`encode_body` (the definition the compiled one is tested against)."""
    if not (1 <= period_us < 1 << 32 and 0 <= last <= MAX_LAST_FRAME and 1 <= quantum <= 255):
        raise ValueError(f"period {period_us} us, last frame {last} or quantum {quantum} out of range")
    pri = _valid_priors(priors)
    c = _Encoder(pri)
    _record(c, period_us, last, quantum, frames, values, model_of(pri))
    return c.finish()


def decode_body_reference(data: bytes, where: str = "action", priors=None):
    """The plain Python :func:`decode_body` (the definition the compiled one is tested against)."""
    pri = _valid_priors(priors)
    c = _Decoder(data, pri, where)
    out = _record(c, model=model_of(pri))
    if encode_body_reference(*out, priors=priors) != bytes(data):
        raise InputError("action record is corrupt (range-coded body is not what it decodes to)", path=where)
    return out


# -- training the frozen priors (run once; the result is pasted below) ----------------
class _Counter:
    """A coder that only counts the bins each context sees (for :func:`train_priors`)."""

    where = "training"

    def __init__(self, n_contexts: int = N_CONTEXTS):
        self.n = np.zeros((n_contexts, 2), dtype=np.int64)

    def bit(self, ctx: int, b) -> int:
        if ctx >= 0:
            self.n[ctx, int(bool(b))] += 1
        return 1 if b else 0


def train_priors(track_sets, model: int = 1) -> tuple[int, ...]:
    """Initial probability of each context (of ``model``'s layout) from the bin frequencies of ``Tracks``."""
    cnt = _Counter(_N_CONTEXTS_OF[model])
    for tr in track_sets:
        _record(cnt, tr.period_us, tr.last_frame, tr.quantum, tr.frames, tr.values, model)
    n0, n1 = cnt.n[:, 0].astype(float), cnt.n[:, 1].astype(float)
    p = np.rint(PROB_ONE * (n0 + 0.4) / (n0 + n1 + 0.8)).astype(int)
    return tuple(int(x) for x in np.clip(p, 64, PROB_ONE - 64))
