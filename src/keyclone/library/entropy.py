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
once on MSR subjects s01-s03 by :func:`train_priors`; changing the model or a table is a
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


PRIORS_V1: tuple[int, ...] = (
    657, 1777, 1622, 1513, 1340, 1766, 1408, 186, 652, 735, 241, 241, 241, 843, 282, 282,
    3814, 282, 2048, 2048, 2048, 2048, 1760, 1315, 3029, 2623, 843, 1695, 1509, 585, 585, 2048,
    910, 910, 3186, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2264, 1941, 1245, 768,
    585, 670, 92, 1012, 2493, 989, 341, 1195, 431, 431, 431, 431, 3665, 3665, 1509, 910,
    2048, 2048, 1185, 2098, 1534, 1344, 540, 1329, 1400, 1669, 843, 989, 341, 341, 1195, 431,
    431, 431, 3665, 2587, 585, 2048, 2048, 2048, 585, 2885, 3123, 1669, 843, 282, 989, 341,
    1195, 431, 431, 431, 431, 431, 431, 431, 3665, 3665, 3665, 3665, 431, 2048, 3103, 1117,
    851, 1222, 1012, 712, 833, 1003, 1785, 1195, 431, 431, 431, 431, 431, 431, 3665, 2587,
    3511, 3511, 585, 2048, 1891, 3284, 4032, 1527, 2355, 64, 828, 1398, 2577, 3591, 3982, 3931,
    218, 252, 269, 277, 314, 418, 412, 465, 591, 543, 569, 660, 599, 627, 717, 867,
    3459, 2687, 2429, 1215, 128, 2048, 1416, 1334, 1340, 1133, 1223, 1308, 1281, 1281, 855, 1212,
    1313, 626, 1057, 92, 322, 829, 3087, 1669, 2901, 1509, 910, 2048, 1179, 1318, 1139, 1329,
    1250, 1232, 1009, 1095, 1039, 643, 1127, 1204, 676, 674, 1385, 741, 2955, 2916, 1583, 2587,
    2048, 910, 932, 1052, 1256, 1155, 1268, 1234, 1127, 1188, 948, 843, 1260, 725, 1106, 1175,
    1177, 712, 2569, 2311, 341, 2048, 2048, 2048, 880, 830, 1142, 1196, 1260, 1087, 1050, 1059,
    719, 963, 944, 981, 1070, 1017, 1329, 1400, 3565, 2257, 1695, 585, 2048, 2048, 64, 466,
    509, 580, 502, 303, 379, 474, 436, 450, 423, 244, 306, 329, 78, 248, 3715, 4032,
    3679, 3779, 64, 2048, 64, 64, 402, 508, 484, 600, 545, 626, 694, 527, 428, 282,
    781, 705, 141, 350, 3718, 3320, 3595, 3369, 79, 2048, 64, 147, 284, 383, 509, 461,
    496, 564, 826, 632, 573, 712, 500, 431, 478, 369, 3785, 3861, 3437, 3078, 64, 2048,
    285, 384, 462, 359, 405, 515, 648, 520, 636, 656, 565, 588, 569, 569, 426, 272,
    3744, 3208, 3010, 2684, 64, 2048, 302, 718, 480, 755, 744, 883, 598, 662, 573, 564,
    650, 431, 703, 662, 148, 260, 3249, 2475, 1243, 989, 910, 2048, 64, 211, 330, 492,
    558, 667, 533, 850, 768, 756, 473, 1100, 377, 599, 368, 753, 3186, 2767, 881, 431,
    2048, 2048, 176, 299, 425, 562, 562, 617, 625, 478, 751, 788, 733, 502, 843, 644,
    1161, 712, 2979, 2587, 1771, 843, 910, 2048, 416, 599, 686, 566, 724, 734, 788, 673,
    703, 657, 668, 758, 669, 966, 821, 566, 3338, 2465, 1626, 104, 2048, 2048, 724, 931,
    810, 582, 578, 671, 561, 213, 597, 647, 479, 732, 652, 768, 712, 585, 3118, 2639,
    1900, 843, 910, 2048, 100, 196, 246, 492, 534, 339, 458, 147, 634, 463, 566, 548,
    568, 655, 855, 762, 3172, 2286, 1218, 341, 2048, 2048, 411, 539, 634, 846, 576, 363,
    500, 539, 451, 542, 449, 502, 624, 668, 640, 751, 3836, 3364, 1704, 448, 910, 2048,
    639, 853, 738, 785, 777, 669, 664, 720, 548, 756, 559, 856, 503, 571, 544, 954,
    3548, 2587, 1437, 1421, 431, 2048, 1582, 2174, 1166, 875, 835, 537, 230, 643, 400, 824,
    699, 639, 1612, 1874, 843, 282, 3107, 2901, 1509, 910, 2048, 2048, 578, 669, 724, 705,
    944, 696, 520, 757, 910, 1141, 833, 1003, 735, 241, 1446, 1195, 3665, 2587, 3511, 2048,
    910, 2048, 990, 855, 1234, 1803, 1139, 1019, 626, 1222, 782, 664, 448, 1874, 843, 989,
    341, 341, 2048, 2048, 3186, 910, 2048, 2048, 861, 925, 995, 827, 1081, 1149, 847, 898,
    794, 1491, 585, 672, 970, 92, 552, 1141, 2916, 1583, 431, 2048, 2048, 2048, 2118, 2110,
    1879, 1893, 1621, 1243, 768, 910, 1583, 282, 1695, 431, 431, 431, 2587, 3186, 2048, 2048,
    2048, 2048, 2048, 2048, 760, 1674, 1299, 1509, 1218, 2048, 989, 341, 341, 341, 341, 2048,
    585, 2048, 910, 3186, 2048, 2048, 2048, 2048, 2048, 2048, 1011, 1050, 1705, 2241, 2048, 1785,
    1195, 1509, 585, 585, 585, 585, 585, 585, 585, 2048, 910, 2048, 2048, 2048, 2048, 2048,
    1620, 1136, 1107, 1272, 1491, 1101, 1473, 1180, 1583, 989, 341, 341, 2048, 3511, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 1908, 1870, 1630, 1221, 2532, 2906, 64, 4032, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64,
    64, 64, 4032, 4032, 4032, 3647, 886, 175, 4032, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
)


# trained by train_priors on s01-s03's tracks at TrackConfig() with value_choice=1 (kind 0x04)
PRIORS_V2: tuple[int, ...] = (
    633, 1595, 1771, 1725, 1292, 2048, 910, 186, 652, 735, 241, 241, 241, 843, 282, 282,
    3814, 282, 2048, 2048, 2048, 2048, 1496, 1784, 2744, 2836, 843, 1695, 431, 1509, 585, 2048,
    910, 910, 3186, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 561, 2921, 1187, 984,
    413, 827, 322, 1073, 2368, 989, 341, 1195, 431, 431, 431, 431, 3665, 3665, 1509, 3186,
    910, 2048, 1137, 2098, 1711, 1190, 381, 1274, 1073, 1728, 1260, 989, 341, 341, 1195, 431,
    431, 431, 3665, 3665, 431, 2048, 2048, 2048, 729, 2601, 3195, 2222, 282, 282, 989, 1195,
    431, 431, 431, 431, 431, 431, 431, 431, 3665, 3665, 3665, 3665, 431, 2048, 3223, 1046,
    648, 1101, 1012, 712, 833, 585, 2048, 1195, 431, 431, 431, 431, 431, 431, 3665, 2587,
    3511, 3511, 585, 2048, 1963, 3253, 2062, 1701, 2310, 64, 987, 1286, 2385, 3453, 3919, 3874,
    95, 151, 185, 224, 221, 393, 410, 441, 585, 418, 533, 646, 673, 628, 703, 802,
    3439, 2748, 1949, 864, 652, 910, 1324, 1179, 1174, 976, 1105, 1278, 1334, 945, 1072, 1172,
    1160, 953, 727, 1117, 111, 664, 2688, 1583, 1509, 910, 2048, 2048, 1160, 1057, 1070, 1253,
    1158, 1210, 1137, 1159, 1231, 832, 1105, 1042, 1018, 699, 1202, 1141, 3957, 2569, 1260, 585,
    2048, 2048, 918, 918, 1127, 1075, 1427, 1173, 1174, 1339, 732, 508, 822, 944, 1215, 1155,
    827, 1473, 2569, 2311, 1195, 910, 2048, 2048, 937, 914, 1135, 1182, 1352, 1268, 1089, 1055,
    1065, 962, 1020, 1646, 562, 1202, 1659, 1003, 3361, 2650, 341, 2048, 2048, 2048, 64, 64,
    191, 306, 467, 294, 288, 428, 543, 395, 519, 258, 426, 135, 197, 326, 3874, 3795,
    3773, 3748, 64, 2048, 64, 64, 208, 530, 696, 478, 418, 643, 705, 784, 341, 201,
    560, 743, 170, 300, 3511, 3576, 3339, 3600, 92, 2048, 64, 64, 103, 286, 573, 439,
    376, 287, 793, 680, 335, 536, 811, 576, 454, 190, 3816, 3886, 3419, 2861, 64, 2048,
    260, 215, 298, 339, 414, 418, 568, 401, 546, 535, 587, 653, 438, 552, 492, 175,
    3657, 3161, 3136, 2848, 64, 2048, 233, 383, 305, 329, 668, 565, 466, 404, 547, 476,
    449, 696, 717, 724, 369, 311, 3469, 2563, 431, 2048, 910, 2048, 64, 64, 268, 286,
    536, 457, 602, 496, 641, 849, 660, 712, 526, 318, 442, 64, 3272, 2529, 1177, 282,
    2048, 2048, 64, 130, 263, 434, 599, 677, 490, 525, 772, 609, 861, 398, 918, 560,
    944, 824, 3239, 3033, 881, 431, 2048, 2048, 406, 398, 553, 529, 591, 619, 789, 621,
    610, 716, 695, 609, 692, 699, 712, 821, 3409, 2647, 1523, 92, 2048, 2048, 597, 814,
    493, 579, 649, 517, 301, 428, 399, 525, 261, 585, 321, 282, 301, 837, 3328, 2382,
    1766, 1003, 585, 2048, 64, 64, 154, 335, 282, 332, 391, 292, 276, 295, 573, 317,
    395, 786, 606, 453, 3310, 3021, 2048, 712, 585, 2048, 241, 202, 380, 685, 575, 325,
    598, 374, 292, 609, 366, 292, 717, 585, 435, 662, 3104, 3354, 1883, 1180, 431, 2048,
    559, 741, 611, 549, 728, 600, 636, 634, 579, 583, 657, 582, 560, 514, 471, 658,
    3315, 2951, 1834, 1390, 210, 2048, 1596, 1836, 1348, 910, 847, 901, 241, 359, 389, 549,
    626, 727, 1063, 622, 416, 448, 3263, 2257, 2401, 431, 2048, 2048, 120, 123, 64, 572,
    556, 400, 309, 330, 943, 1202, 881, 768, 910, 652, 1260, 282, 3814, 1695, 3511, 3511,
    585, 2048, 573, 794, 1263, 1354, 463, 1091, 438, 626, 562, 827, 1012, 712, 1527, 735,
    241, 843, 2401, 3665, 3665, 431, 2048, 2048, 817, 1019, 752, 832, 968, 926, 914, 733,
    744, 1432, 394, 1117, 1117, 431, 473, 87, 2484, 1527, 1195, 910, 2048, 2048, 1670, 1932,
    2116, 1879, 2202, 1177, 1603, 652, 735, 843, 282, 282, 989, 1195, 1509, 2048, 3186, 910,
    2048, 2048, 2048, 2048, 66, 1553, 1141, 833, 585, 1117, 843, 282, 989, 2048, 585, 585,
    585, 585, 2048, 3186, 2048, 2048, 2048, 2048, 2048, 2048, 806, 1045, 1394, 1908, 2306, 1289,
    735, 241, 843, 282, 1695, 1509, 585, 585, 585, 585, 2048, 910, 2048, 2048, 2048, 2048,
    1159, 948, 963, 945, 1072, 1442, 1276, 943, 1390, 941, 486, 910, 652, 735, 843, 989,
    3755, 2901, 431, 2048, 2048, 2048, 1752, 1827, 1508, 1176, 2668, 2969, 64, 4032, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64,
    64, 64, 4032, 4032, 4032, 3647, 886, 175, 4032, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
)


# trained by train_priors(model=2) on s01-s03's tracks at the default TrackConfig() (value_choice=0; kind 0x05)
PRIORS_V3: tuple[int, ...] = (
    657, 1777, 1622, 1513, 1340, 1766, 1408, 186, 652, 735, 241, 241, 241, 843, 282, 282,
    3814, 282, 2048, 2048, 2048, 2048, 1760, 1315, 3029, 2623, 843, 1695, 1509, 585, 585, 2048,
    910, 910, 3186, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2264, 1941, 1245, 768,
    585, 670, 92, 1012, 2493, 989, 341, 1195, 431, 431, 431, 431, 3665, 3665, 1509, 910,
    2048, 2048, 1185, 2098, 1534, 1344, 540, 1329, 1400, 1669, 843, 989, 341, 341, 1195, 431,
    431, 431, 3665, 2587, 585, 2048, 2048, 2048, 585, 2885, 3123, 1669, 843, 282, 989, 341,
    1195, 431, 431, 431, 431, 431, 431, 431, 3665, 3665, 3665, 3665, 431, 2048, 3103, 1117,
    851, 1222, 1012, 712, 833, 1003, 1785, 1195, 431, 431, 431, 431, 431, 431, 3665, 2587,
    3511, 3511, 585, 2048, 1891, 3284, 4032, 1527, 2355, 64, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 64, 466,
    509, 580, 502, 303, 379, 474, 436, 450, 423, 244, 306, 329, 78, 248, 3715, 4032,
    3679, 3779, 64, 2048, 64, 64, 402, 508, 484, 600, 545, 626, 694, 527, 428, 282,
    781, 705, 141, 350, 3718, 3320, 3595, 3369, 79, 2048, 64, 147, 284, 383, 509, 461,
    496, 564, 826, 632, 573, 712, 500, 431, 478, 369, 3785, 3861, 3437, 3078, 64, 2048,
    285, 384, 462, 359, 405, 515, 648, 520, 636, 656, 565, 588, 569, 569, 426, 272,
    3744, 3208, 3010, 2684, 64, 2048, 302, 718, 480, 755, 744, 883, 598, 662, 573, 564,
    650, 431, 703, 662, 148, 260, 3249, 2475, 1243, 989, 910, 2048, 64, 211, 330, 492,
    558, 667, 533, 850, 768, 756, 473, 1100, 377, 599, 368, 753, 3186, 2767, 881, 431,
    2048, 2048, 176, 299, 425, 562, 562, 617, 625, 478, 751, 788, 733, 502, 843, 644,
    1161, 712, 2979, 2587, 1771, 843, 910, 2048, 416, 599, 686, 566, 724, 734, 788, 673,
    703, 657, 668, 758, 669, 966, 821, 566, 3338, 2465, 1626, 104, 2048, 2048, 724, 931,
    810, 582, 578, 671, 561, 213, 597, 647, 479, 732, 652, 768, 712, 585, 3118, 2639,
    1900, 843, 910, 2048, 100, 196, 246, 492, 534, 339, 458, 147, 634, 463, 566, 548,
    568, 655, 855, 762, 3172, 2286, 1218, 341, 2048, 2048, 411, 539, 634, 846, 576, 363,
    500, 539, 451, 542, 449, 502, 624, 668, 640, 751, 3836, 3364, 1704, 448, 910, 2048,
    639, 853, 738, 785, 777, 669, 664, 720, 548, 756, 559, 856, 503, 571, 544, 954,
    3548, 2587, 1437, 1421, 431, 2048, 1582, 2174, 1166, 875, 835, 537, 230, 643, 400, 824,
    699, 639, 1612, 1874, 843, 282, 3107, 2901, 1509, 910, 2048, 2048, 578, 669, 724, 705,
    944, 696, 520, 757, 910, 1141, 833, 1003, 735, 241, 1446, 1195, 3665, 2587, 3511, 2048,
    910, 2048, 990, 855, 1234, 1803, 1139, 1019, 626, 1222, 782, 664, 448, 1874, 843, 989,
    341, 341, 2048, 2048, 3186, 910, 2048, 2048, 861, 925, 995, 827, 1081, 1149, 847, 898,
    794, 1491, 585, 672, 970, 92, 552, 1141, 2916, 1583, 431, 2048, 2048, 2048, 2118, 2110,
    1879, 1893, 1621, 1243, 768, 910, 1583, 282, 1695, 431, 431, 431, 2587, 3186, 2048, 2048,
    2048, 2048, 2048, 2048, 760, 1674, 1299, 1509, 1218, 2048, 989, 341, 341, 341, 341, 2048,
    585, 2048, 910, 3186, 2048, 2048, 2048, 2048, 2048, 2048, 1011, 1050, 1705, 2241, 2048, 1785,
    1195, 1509, 585, 585, 585, 585, 585, 585, 585, 2048, 910, 2048, 2048, 2048, 2048, 2048,
    1620, 1136, 1107, 1272, 1491, 1101, 1473, 1180, 1583, 989, 341, 341, 2048, 3511, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 1908, 1870, 1630, 1221, 2532, 2906, 64, 4032, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64,
    64, 64, 4032, 4032, 4032, 3647, 886, 175, 4032, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 3936, 3306,
    3542, 3554, 3795, 3046, 3280, 3438, 3632, 2734, 2941, 2571, 2484, 2091, 2583, 2447, 3940, 3164,
    3401, 3530, 3380, 2854, 3079, 3458, 3129, 2778, 3034, 3022, 3378, 2369, 2838, 2705, 3908, 3284,
    3185, 3285, 3437, 2999, 2865, 3208, 3475, 2782, 2942, 2979, 2779, 2330, 2768, 2129, 3895, 3286,
    3278, 3217, 3143, 3035, 3285, 3420, 3548, 2657, 3017, 2792, 3393, 2564, 2463, 2787, 3822, 3325,
    3376, 3239, 3298, 2925, 2675, 3223, 3578, 2916, 2739, 2723, 3359, 2505, 2504, 3098, 3744, 3519,
    3459, 3591, 3266, 3143, 3205, 3052, 3287, 3073, 3001, 3163, 3332, 2758, 2881, 3384, 3805, 3742,
    3681, 3733, 3620, 3750, 3395, 3328, 3546, 3445, 3486, 3473, 3026, 3186, 2812, 2901,
)


# trained by train_priors(model=3) on s01-s03's tracks at TrackConfig(1.97, 5.0, chooser="rate", rate_kind=0x05)
# (the rate chooser with PRIORS_V3's code lengths); kind 0x06, and the code lengths TrackConfig(chooser="rate", rate_kind=0x06) minimises
PRIORS_V4: tuple[int, ...] = (
    681, 1876, 2022, 2099, 2151, 585, 652, 735, 241, 241, 843, 282, 282, 282, 3814, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 1496, 3027, 3328, 989, 341, 2048, 585, 585, 2048, 3186,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 393, 3027, 1546, 699,
    639, 305, 1243, 2368, 989, 1195, 431, 431, 431, 431, 431, 431, 3665, 1509, 3186, 910,
    2048, 2048, 1305, 2399, 1796, 796, 1689, 1603, 1583, 989, 341, 1195, 431, 431, 431, 431,
    431, 1509, 585, 2048, 2048, 2048, 2048, 2048, 1904, 2160, 3591, 282, 989, 341, 1195, 431,
    431, 431, 431, 431, 431, 431, 431, 431, 3665, 3665, 3665, 431, 2048, 2048, 3295, 1139,
    1057, 1394, 768, 531, 2257, 1195, 431, 431, 431, 431, 431, 1509, 585, 585, 3511, 3511,
    3511, 585, 2048, 2048, 1474, 2274, 2233, 1592, 1044, 64, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 64, 318,
    445, 744, 516, 326, 467, 622, 580, 498, 416, 296, 317, 278, 94, 64, 4000, 3859,
    3846, 729, 167, 2048, 64, 64, 473, 510, 452, 623, 1005, 920, 370, 341, 712, 444,
    494, 453, 618, 452, 3890, 3576, 3339, 1117, 282, 2048, 64, 84, 294, 503, 516, 736,
    895, 840, 865, 733, 551, 466, 336, 296, 462, 274, 3976, 3623, 3861, 556, 282, 2048,
    307, 443, 549, 394, 496, 702, 628, 753, 682, 798, 700, 600, 420, 396, 476, 622,
    3518, 3720, 3236, 1725, 75, 2048, 208, 475, 560, 983, 1063, 958, 907, 805, 704, 669,
    724, 453, 786, 1075, 520, 585, 3230, 829, 431, 2048, 2048, 2048, 64, 132, 442, 771,
    648, 768, 826, 995, 1022, 1226, 304, 1282, 880, 585, 1260, 1494, 2257, 2401, 431, 2048,
    2048, 2048, 154, 279, 476, 649, 822, 698, 899, 668, 1038, 1062, 1102, 543, 1544, 851,
    1387, 585, 2602, 2257, 1695, 585, 2048, 2048, 543, 746, 818, 734, 961, 999, 761, 877,
    969, 839, 844, 1059, 971, 939, 957, 1127, 3153, 1578, 186, 2048, 2048, 2048, 672, 792,
    880, 827, 624, 627, 707, 281, 585, 680, 754, 986, 662, 992, 880, 413, 2518, 2196,
    1785, 431, 2048, 2048, 64, 64, 310, 643, 510, 426, 618, 420, 617, 415, 459, 898,
    655, 691, 1509, 978, 2836, 941, 1509, 910, 2048, 2048, 524, 752, 791, 838, 807, 451,
    475, 883, 547, 527, 660, 644, 1080, 694, 567, 796, 3665, 2639, 416, 910, 2048, 2048,
    859, 1025, 950, 907, 795, 850, 986, 1127, 399, 863, 608, 647, 690, 473, 725, 871,
    3300, 2048, 1874, 282, 2048, 2048, 2011, 2345, 1785, 1460, 1211, 970, 782, 1494, 2257, 1195,
    431, 1509, 2048, 910, 3186, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 498, 1009, 483, 470,
    938, 676, 799, 1589, 829, 1900, 1785, 2901, 910, 910, 910, 3186, 2048, 2048, 2048, 2048,
    2048, 2048, 1176, 991, 1535, 2232, 1533, 2048, 1180, 1583, 1695, 431, 1509, 2048, 910, 3186,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 1207, 1299, 1368, 1083, 1418, 1020, 1160, 1211,
    1509, 1771, 652, 210, 2311, 431, 1509, 2048, 3186, 910, 2048, 2048, 2048, 2048, 2067, 2514,
    2724, 2858, 652, 1785, 341, 341, 2048, 2048, 910, 910, 910, 910, 3186, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 529, 2273, 2332, 1088, 1003, 1260, 282, 989, 341, 341, 2048, 2048,
    3186, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 1049, 1165, 2147, 2254, 2493, 3107,
    910, 910, 3186, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2006, 1336, 1242, 1648, 1766, 1728, 2311, 1509, 2048, 910, 910, 910, 3186, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 1784, 1849, 1677, 1229, 2531, 3017, 64, 4032, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64,
    64, 64, 4032, 4032, 4032, 3647, 886, 175, 4032, 2048, 2048, 2048, 2048, 2048, 2048, 2048,
    2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048, 4032, 3406,
    3654, 3723, 3384, 3126, 3365, 3417, 2048, 2426, 2928, 2387, 2493, 1950, 2565, 2313, 4007, 3146,
    3490, 3599, 3204, 2752, 3114, 3340, 2836, 2578, 2849, 2808, 2779, 2158, 2772, 2620, 3993, 3297,
    3223, 3295, 3576, 2981, 2803, 3076, 3442, 2728, 2719, 2895, 1900, 2048, 2762, 2192, 3925, 3321,
    3266, 3224, 3107, 2708, 2901, 3814, 3328, 2550, 2579, 2571, 2901, 2343, 2001, 2370, 3911, 3332,
    3447, 3079, 3261, 2898, 2369, 2719, 3485, 2536, 2507, 2048, 2644, 2207, 1888, 2665, 3734, 3600,
    3561, 3744, 3015, 2992, 3005, 2475, 3124, 2726, 3023, 2783, 3181, 2366, 2486, 3118, 3844, 3833,
    3755, 3949, 3527, 3444, 2901, 2650, 3508, 3197, 3375, 3526, 2943, 3328, 2378, 1874, 4032,
)
