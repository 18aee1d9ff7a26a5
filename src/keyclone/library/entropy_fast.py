"""Compiled (numba) twin of the range coder in ``entropy.py``: the same bytes, the same decodes, the same errors.

What it is for: ``entropy.encode_body`` / ``entropy.decode_body`` run through here, because the plain Python
coder costs about half a millisecond a record and every reindex and duplicate decision decodes records.
``entropy.encode_body_reference`` / ``entropy.decode_body_reference`` stay the definition; this module
transliterates ``entropy._Encoder`` / ``_Decoder`` / ``_number`` / ``_raw`` / ``_tracks`` / ``_record`` (all three
models, both directions in one routine as there) and ``tests/test_entropy_fast.py`` holds the two byte-for-byte
equal. About 17 times faster a decode (28 us against 490 us for an MSR record, decode and canonical re-encode).

How it differs inside (not in what it returns):

- every bin is coded at one place, the loop of ``_unit``, which codes a whole number, raw field, single bin or
  model 2's run of "breaks here?" bins per call (see the note above ``_unit`` for why);
- the encoder's ``low`` is the 32-bit window plus the bytes shifted out so far (a byte buffer); a carry out
  of the window is propagated into that buffer, and ``finish`` reads the shortest byte string whose
  zero-padded value lies in [low, low + rng) off those bytes, as the reference does with one big integer;
- the decoder returns an error code that the wrapper turns into the reference's exception and message;
- model 2's "which earlier joints break on this frame" map is a byte array over the frames.

Inputs the compiled path is not built for (non-integer arrays, values beyond +-2**60, a priors table with
probabilities outside 1..4095, missing joints, fewer values than frames) go to the reference, so the outcome is
the reference's whatever the input.

It must never do I/O, never write bytes the reference would not, and never be edited without the reference
(change the format there first -- as a new record kind -- then here, then the tests prove them equal).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..errors import InputError
from ..kinematics.joints import N_JOINTS
from . import entropy as E
from .coder_classes import _dv_class, _iv_class, _left_class, _prev_class, _t_class

# the layout, as literals: numba freezes globals into its on-disk cache, which is keyed by this file alone
# (a change in entropy.py would not recompile); the check below refuses to run on a mismatch
_CAP, _ESC = 16, 6
_SET = _CAP + _ESC
_B_V0, _B_V0S, _B_FIN, _B_STEP, _B_DV, _B_SIGN, _B_HDR, _B_HAZ, _B_SEL = 0, 132, 138, 144, 254, 694, 700, 766, 878
_PERIODS = (66667, 33333, 50000, 40000, 16667, 100000, 1000, 33367, 66733, 10000)
_DQ, _DQ3 = 46, 57
_MAX_LAST = 10_000_000
_TOP = 1 << 24
_MASK32 = 0xFFFFFFFF
_MASK48 = 0xFFFFFFFFFFFF
_INT64_MAX = (1 << 63) - 1
_INT64_MIN = -(1 << 63)
_LIM = 1 << 60  # the compiled encoder takes frames and values within +-_LIM (no int64 overflow on the way)
if (
    E.PROB_BITS,
    E.ADAPT_SHIFT,
    E.TOP,
    E.CAP,
    E.ESC,
    E.PERIODS_US,
    E.DEFAULT_QUANTUM,
    E.DEFAULT_QUANTUM_3,
    E.MAX_LAST_FRAME,
    N_JOINTS,
) != (12, 5, _TOP, _CAP, _ESC, _PERIODS, _DQ, _DQ3, _MAX_LAST, 6) or (
    E.B_V0,
    E.B_V0S,
    E.B_FIN,
    E.B_STEP,
    E.B_DV,
    E.B_SIGN,
    E.B_HDR,
    E.B_HAZ,
    E.B_SEL,
) != (_B_V0, _B_V0S, _B_FIN, _B_STEP, _B_DV, _B_SIGN, _B_HDR, _B_HAZ, _B_SEL):
    raise ImportError("entropy_fast's constants differ from entropy.py's: update entropy_fast (and its tests)")

# error codes (the wrapper raises the reference's exception for each)
ERR_ESCAPE, ERR_LIMIT, ERR_PERIOD, ERR_LAST, ERR_QUANTUM, ERR_NEWER, ERR_END, ERR_PAST, ERR_OVERFLOW, ERR_CANON = range(
    1, 11
)

# rest grid index of every joint for every quantum 1..255 (row 0 unused), as entropy._rest computes it
_REST = np.zeros((256, N_JOINTS), dtype=np.int64)
for _q in range(1, 256):
    _REST[_q] = E._rest(_q)


@njit(cache=True)
def _increment(buf, last):
    """Add one to the big-endian number buf[0..last], carrying through 0xff bytes (a carry out of buf[0] is dropped)."""
    q = last
    while q >= 0 and buf[q] == 255:
        buf[q] = 0
        q -= 1
    if q >= 0:
        buf[q] += 1


# The coder's state travels as scalars -- (low, rng, pos): encoder low = the 32-bit window, pos = bytes shifted
# out so far into io; decoder low = code, pos = read position in io -- passed in and returned. Every bin is coded
# at the one bin site of _unit, written out inline: a numba call with array arguments costs atomic reference
# counts (measured ~40 ns a bin against ~3 inline), so calls are per unit (a number, a run of bins), not per bin.
_U_NUMBER, _U_RAW, _U_BIN, _U_RUN = 0, 1, 2, 3


# one explicit signature: without it numba compiles a specialisation per combination of literal arguments at the
# call sites (17 of them, ~25 s on a fresh install); with it, one
@njit(
    "UniTuple(int64, 5)(int64, int64[::1], uint8[::1], uint8[::1], int64, int64, int64, int64, int64, int64, int64, "
    "int64, int64, int64, int64)",
    cache=True,
)
def _unit(dec, p, io, seen, low, rng, pos, kind, base, x, limit, cur, r, j, pc):
    """Encode x or decode one unit; returns (value, error code, low, rng, pos). kind _U_NUMBER: ``entropy._number``
    on contexts base.. (limit < 0: none); _U_RAW: ``entropy._raw``, ``limit`` bits; _U_BIN: one bin on context
    base; _U_RUN: model 2's "does joint j break at cur + s?" bins for s = 1.. (r frames left, previous step
    class pc, x the true step), value the step."""
    phase = 0  # 0 unary, 1 escape prefix, 2 escape mantissa / raw bits, 3 one bin, 4 run
    top = 0
    i = 0
    nb = 0
    nbits = 0
    y = x
    v = 1
    k = 0
    s = 1
    if kind == _U_NUMBER:
        top = _CAP if limit < 0 else min(_CAP, limit)
        y = x - _CAP + 1
        if top == 0:
            return limit, 0, low, rng, pos
    elif kind == _U_RAW:
        phase = 2
        v = 0
        k = limit - 1
    elif kind == _U_BIN:
        phase = 3
    else:
        phase = 4
        if r <= 1:
            return 1, 0, low, rng, pos
    while True:
        # this bin's context and (encoder) value
        if phase == 0:
            ctx = base + i
            b = 1 if x > i else 0
        elif phase == 1:
            ctx = base + _CAP + nb if nb < _ESC else -1
            b = 1 if nb == nbits else 0
        elif phase == 2:
            ctx = -1
            b = (y >> k) & 1
        elif phase == 3:
            ctx = base
            b = 1 if x else 0
        else:
            e = seen[cur + s]
            kc = 0 if e == 0 else 3 if (e & 3) >= 2 else 1 + ((e >> (2 + j // 3)) & 1)
            ctx = _B_HAZ + (_t_class(s) * 4 + kc) * 4 + pc
            b = 1 if x == s else 0
        # the bin (_Encoder.bit / _Decoder.bit)
        p0 = p[ctx] if ctx >= 0 else 2048
        bound = (rng >> 12) * p0
        if dec:
            b = 1 if low >= bound else 0
            if b:
                low -= bound
        elif b:
            low += bound
            if low > _MASK32:  # carry out of the window into the bytes already shifted out
                low -= _MASK32 + 1
                if pos <= len(io):  # (an undersized pass only counts bytes; it is rerun)
                    _increment(io, pos - 1)
        if b:
            rng -= bound
            if ctx >= 0:
                p[ctx] = p0 - (p0 >> 5)
        else:
            rng = bound
            if ctx >= 0:
                p[ctx] = p0 + ((4096 - p0) >> 5)
        while rng < _TOP:
            rng <<= 8
            if dec:  # past the end the bytes are zeros: the encoder drops trailing zero bytes
                low = ((low << 8) | (np.int64(io[pos]) if pos < len(io) else np.int64(0))) & _MASK48
            else:
                if pos < len(io):
                    io[pos] = low >> 24
                low = (low << 8) & _MASK32
            pos += 1
        # what the bin means
        if phase == 0:
            if not b:
                return i, 0, low, rng, pos
            i += 1
            if i == top:
                if limit >= 0 and limit <= _CAP:
                    return limit, 0, low, rng, pos
                phase = 1  # escape: y = x - CAP + 1 >= 1 as Elias gamma
                t = y >> 1
                while not dec and t:  # nbits = y.bit_length() - 1
                    nbits += 1
                    t >>= 1
        elif phase == 1:
            if b:
                phase = 2
                k = nb - 1
            else:
                nb += 1
                if dec and nb > 40:
                    return 0, ERR_ESCAPE, low, rng, pos
        elif phase == 2:
            v = (v << 1) | b
            k -= 1
        elif phase == 3:
            return b, 0, low, rng, pos
        else:
            if b:
                return s, 0, low, rng, pos
            s += 1
            if s >= r:
                return s, 0, low, rng, pos
        if phase == 2 and k < 0:  # the last mantissa bit (or none: nb == 0)
            if kind == _U_RAW:
                return v, 0, low, rng, pos
            out = v + _CAP - 1
            if limit >= 0 and out > limit:
                return 0, ERR_LIMIT, low, rng, pos
            return out, 0, low, rng, pos


@njit(cache=True)
def _grown(ff, vv, n):
    f2 = np.empty(2 * len(ff) + 64, dtype=np.int64)
    v2 = np.empty(2 * len(ff) + 64, dtype=np.int64)
    f2[:n] = ff[:n]
    v2[:n] = vv[:n]
    return f2, v2


@njit(cache=True)
def _tracks(dec, p, io, seen, low, rng, pos, last, rest, fin, vin, offs, model, ff, vv, cnt):
    """``entropy._tracks`` on flat arrays (encoder: joint j's input is fin/vin[offs[j]:offs[j+1]]).

    Returns (error code, error value, low, rng, pos, ff, vv): ff / vv the breakpoints coded, joint after joint
    (cnt[j] of joint j), grown as needed."""
    n = 0
    for j in range(6):
        lo = offs[j]
        nf = offs[j + 1] - lo
        d0 = 0 if dec else vin[lo] - rest[j]
        m0, err, low, rng, pos = _unit(
            dec, p, io, seen, low, rng, pos, _U_NUMBER, _B_V0 + j * _SET, abs(d0), -1, 0, 0, 0, 0
        )
        if err:
            return err, 0, low, rng, pos, ff, vv
        if m0:
            neg, _, low, rng, pos = _unit(dec, p, io, seen, low, rng, pos, _U_BIN, _B_V0S + j, d0 < 0, 0, 0, 0, 0, 0)
            if neg:
                m0 = -m0
        if n + 1 >= len(ff):
            ff, vv = _grown(ff, vv, n)
        start = n
        ff[n] = 0
        vv[n] = rest[j] + m0
        n += 1
        prev_s = 0
        prev_m = 0
        prev_sign = 0  # 0 none, 1 up, 2 down
        k = 1
        overflow = False
        while last and ff[n - 1] < last:
            cur = ff[n - 1]
            r = last - cur
            s_true = 0
            if not dec:
                if k >= nf:
                    return ERR_END, j, low, rng, pos, ff, vv
                s_true = fin[lo + k] - fin[lo + k - 1]
            if model >= 2:  # frame by frame: does the joint break at cur + s? (s = r: it must)
                s, _, low, rng, pos = _unit(
                    dec, p, io, seen, low, rng, pos, _U_RUN, 0, s_true, 0, cur, r, j, _prev_class(prev_s)
                )
            elif r == 1:
                s = 1
            else:
                b, _, low, rng, pos = _unit(
                    dec, p, io, seen, low, rng, pos, _U_BIN, _B_FIN + _left_class(r), s_true == r, 0, 0, 0, 0, 0
                )
                if b:
                    s = r
                else:
                    ctx = _B_STEP + (0 if prev_s == 0 else 1 + min(_iv_class(prev_s), 3)) * _SET
                    s, err, low, rng, pos = _unit(
                        dec, p, io, seen, low, rng, pos, _U_NUMBER, ctx, s_true - 1, r - 2, 0, 0, 0, 0
                    )
                    if err:
                        return err, 0, low, rng, pos, ff, vv
                    s += 1
            ic = _iv_class(s)
            dv = 0 if dec else vin[lo + k] - vin[lo + k - 1]
            m, err, low, rng, pos = _unit(
                dec,
                p,
                io,
                seen,
                low,
                rng,
                pos,
                _U_NUMBER,
                _B_DV + (ic * 4 + _dv_class(prev_m)) * _SET,
                abs(dv),
                -1,
                0,
                0,
                0,
                0,
            )
            if err:
                return err, 0, low, rng, pos, ff, vv
            sign = 0
            if m:
                neg, _, low, rng, pos = _unit(
                    dec,
                    p,
                    io,
                    seen,
                    low,
                    rng,
                    pos,
                    _U_BIN,
                    _B_SIGN + prev_sign * 2 + (1 if ic >= 2 else 0),
                    dv < 0,
                    0,
                    0,
                    0,
                    0,
                    0,
                )
                sign = 2 if neg else 1
                if neg:
                    m = -m
            if n + 1 >= len(ff):
                ff, vv = _grown(ff, vv, n)
            ff[n] = cur + s
            before = vv[n - 1]
            if (m > 0 and before > _INT64_MAX - m) or (m < 0 and before < _INT64_MIN - m):
                overflow = True  # the reference's Python int leaves int64: its np.array raises OverflowError
            vv[n] = before + m
            n += 1
            prev_s = s
            prev_m = abs(m)
            if sign:
                prev_sign = sign
            k += 1
        if not dec and n - start != nf:
            return ERR_PAST, j, low, rng, pos, ff, vv
        if model >= 2:  # seen[x]: bits 0-1 earlier joints breaking at x (2: two or more), bit 2 left arm, bit 3 right
            for q in range(start + 1, n - 1):
                e = seen[ff[q]]
                c = e & 3
                seen[ff[q]] = (e & 12) | (c + 1 if c < 2 else 2) | (4 << (j // 3))
        if overflow:
            return ERR_OVERFLOW, 0, low, rng, pos, ff, vv
        cnt[j] = n - start
    return 0, 0, low, rng, pos, ff, vv


@njit(cache=True)
def _record(dec, p, io, low, rng, pos, period, last, quantum, fin, vin, offs, model, rest_tab, cap):
    """``entropy._record``; returns (error code, error value, low, rng, pos, period_us, last, quantum,
    per-joint counts, flat frames, flat values)."""
    cnt = np.zeros(6, dtype=np.int64)
    ff = np.empty(cap, dtype=np.int64)
    vv = np.empty(cap, dtype=np.int64)
    seen = np.zeros(1, dtype=np.uint8)
    if model == 3:
        b, _, low, rng, pos = _unit(dec, p, io, seen, low, rng, pos, _U_BIN, _B_SEL, 0, 0, 0, 0, 0, 0)
        if b:
            return ERR_NEWER, 0, low, rng, pos, period, last, quantum, cnt, ff, vv
    dq = _DQ3 if model == 3 else _DQ
    code = 0
    if not dec:
        for i in range(len(_PERIODS)):
            if _PERIODS[i] == period:
                code = i + 1
                break
    code, _, low, rng, pos = _unit(dec, p, io, seen, low, rng, pos, _U_NUMBER, _B_HDR, code, len(_PERIODS), 0, 0, 0, 0)
    if code == 0:
        period, _, low, rng, pos = _unit(dec, p, io, seen, low, rng, pos, _U_RAW, 0, period, 32, 0, 0, 0, 0)
        listed = False
        for i in range(len(_PERIODS)):
            listed = listed or _PERIODS[i] == period
        if period == 0 or (listed and dec):
            return ERR_PERIOD, period, low, rng, pos, period, last, quantum, cnt, ff, vv
    else:
        period = _PERIODS[code - 1]
    last, err, low, rng, pos = _unit(dec, p, io, seen, low, rng, pos, _U_NUMBER, _B_HDR + _SET, last, -1, 0, 0, 0, 0)
    if err:
        return err, 0, low, rng, pos, period, last, quantum, cnt, ff, vv
    if last > _MAX_LAST:
        return ERR_LAST, last, low, rng, pos, period, last, quantum, cnt, ff, vv
    b, _, low, rng, pos = _unit(
        dec, p, io, seen, low, rng, pos, _U_BIN, _B_HDR + 2 * _SET, quantum != dq, 0, 0, 0, 0, 0
    )
    if not b:
        quantum = dq
    else:
        quantum, _, low, rng, pos = _unit(dec, p, io, seen, low, rng, pos, _U_RAW, 0, quantum, 8, 0, 0, 0, 0)
        if quantum == 0 or quantum == dq:
            return ERR_QUANTUM, quantum, low, rng, pos, period, last, quantum, cnt, ff, vv
    if model >= 2:
        seen = np.zeros(last + 1, dtype=np.uint8)
    err, errv, low, rng, pos, ff, vv = _tracks(
        dec, p, io, seen, low, rng, pos, last, rest_tab[quantum], fin, vin, offs, model, ff, vv, cnt
    )
    return err, errv, low, rng, pos, period, last, quantum, cnt, ff, vv


@njit(cache=True)
def _finish(buf, nshift, low, rng):
    """``_Encoder.finish``: the shortest bytes whose zero-padded value lies in [L, L + rng), L = buf[:nshift] . low."""
    n = nshift + 4
    big = np.empty(n, dtype=np.uint8)
    big[:nshift] = buf[:nshift]
    for i in range(4):
        big[nshift + i] = (low >> (24 - 8 * i)) & 255
    zeros = 0  # trailing zero bytes: dropping up to that many rounds nothing
    while zeros < n and big[n - 1 - zeros] == 0:
        zeros += 1
    ones = 0  # 0xff bytes just before the window: rounding up across all of them costs 2**32 - low
    while ones < n - 4 and big[n - 5 - ones] == 255:
        ones += 1
    drop = n
    while drop > 0:  # the largest drop whose rounded-up value stays below L + rng (drop 0 always does)
        if drop <= zeros:
            break
        if drop <= 4:
            m = np.int64(1) << (8 * drop)
            if m - (low & (m - 1)) < rng:
                break
        elif drop - 4 <= ones and (_MASK32 + 1) - low < rng:
            break
        drop -= 1
    keep = n - drop
    out = big[:keep].copy()
    if drop > zeros:  # round up (never carries out: the value stays below L + rng < 256**n)
        _increment(out, keep - 1)
    return out


@njit(cache=True)
def _encode_nb(period, last, quantum, fin, vin, offs, pri, model, rest_tab):
    """(error code, error value, body bytes); error code -1: a number beyond +-2**60, for the reference."""
    none = np.zeros(0, dtype=np.uint8)
    for i in range(offs[6]):  # (fin / vin may be longer: the decoder's buffers)
        if abs(fin[i]) >= _LIM or abs(vin[i]) >= _LIM:
            return -1, 0, none
    size = 64 + 2 * len(fin) + (6 * last) // 16
    while True:
        buf = np.empty(size, dtype=np.uint8)
        err, errv, low, rng, pos, _, _, _, _, _, _ = _record(
            0, pri.copy(), buf, 0, _MASK32, 0, period, last, quantum, fin, vin, offs, model, rest_tab, len(fin) + 8
        )
        if err:
            return err, errv, none
        if pos <= size:
            return 0, 0, _finish(buf, pos, low, rng)
        size = pos + 8  # that pass counted the bytes; this one holds them


@njit(cache=True)
def _decode_nb(data, pri, model, rest_tab):
    """(error code, error value, period_us, last, quantum, per-joint counts, flat frames, flat values); the
    body re-encoded must be exactly ``data`` (else ERR_CANON)."""
    code = np.int64(0)
    for i in range(4):
        code = (code << 8) | (np.int64(data[i]) if i < len(data) else np.int64(0))
    none = np.zeros(0, dtype=np.int64)
    err, errv, _, _, _, period, last, quantum, cnt, ff, vv = _record(
        1,
        pri.copy(),
        data.copy(),
        code,
        _MASK32,
        4,
        0,
        0,
        0,
        none,
        none,
        np.zeros(7, dtype=np.int64),
        model,
        rest_tab,
        64,
    )
    if err:
        return err, errv, period, last, quantum, cnt, ff, vv
    offs = np.zeros(7, dtype=np.int64)
    for j in range(6):
        offs[j + 1] = offs[j] + cnt[j]
    err, _, body = _encode_nb(period, last, quantum, ff, vv, offs, pri, model, rest_tab)
    same = err == 0 and len(body) == len(data)
    i = 0
    while same and i < len(body):
        same = body[i] == data[i]
        i += 1
    return (0 if same else ERR_CANON), 0, period, last, quantum, cnt, ff, vv


# -- the Python side: conversions, the reference for what the compiled path is not built for, the errors ----
_PRIORS_CACHE: dict = {}  # id(table) -> (table, int64 array), tuples only (immutable)


def _priors_array(pri):
    hit = _PRIORS_CACHE.get(id(pri))
    if hit is not None and hit[0] is pri:
        return hit[1]
    try:
        a = np.asarray(pri)
    except Exception:  # noqa: BLE001 - whatever it is, the reference decides what it does
        return None
    if a.ndim != 1 or a.dtype.kind not in "iu" or (a.dtype.kind == "u" and a.dtype.itemsize >= 8) or not len(a):
        return None
    a = a.astype(np.int64)
    if np.any((a <= 0) | (a >= E.PROB_ONE)):
        return None
    if isinstance(pri, tuple) and len(_PRIORS_CACHE) < 16:
        _PRIORS_CACHE[id(pri)] = (pri, a)
    return a


def _ints(x):
    """x as a 1-D int64 array when that is exactly its values, else None."""
    if type(x) is np.ndarray and x.dtype == np.int64 and x.ndim == 1:
        return x
    a = np.asarray(x)
    if a.ndim != 1 or a.dtype.kind not in "iu" or (a.dtype.kind == "u" and a.dtype.itemsize >= 8):
        return None
    return a.astype(np.int64)


def _flat(frames, values):
    """(flat frames, flat values, offsets) for the compiled encoder, or None: use the reference."""
    try:
        if len(frames) < N_JOINTS or len(values) < N_JOINTS:
            return None
        fs, vs, offs = [], [], [0]
        for j in range(N_JOINTS):
            f, v = _ints(frames[j]), _ints(values[j])
            if f is None or v is None or not 1 <= len(f) <= len(v):
                return None
            fs.append(f)
            vs.append(v if len(v) == len(f) else v[: len(f)])  # the reference reads no further
            offs.append(offs[-1] + len(f))
    except Exception:  # noqa: BLE001 - the reference raises what it raises
        return None
    return np.concatenate(fs), np.concatenate(vs), np.array(offs, dtype=np.int64)


def encode_body(period_us: int, last: int, quantum: int, frames, values, priors=None) -> bytes:
    """``entropy.encode_body_reference``'s bytes (and exceptions), compiled."""
    if not (1 <= period_us < 1 << 32 and 0 <= last <= E.MAX_LAST_FRAME and 1 <= quantum <= 255):
        raise ValueError(f"period {period_us} us, last frame {last} or quantum {quantum} out of range")
    pri = E.PRIORS_V1 if priors is None else priors
    p = _priors_array(pri)
    ints = all(isinstance(x, (int, np.integer)) for x in (period_us, last, quantum))
    flat = _flat(frames, values) if p is not None and ints else None
    if flat is None:
        return E.encode_body_reference(period_us, last, quantum, frames, values, priors)
    model = E.model_of(pri)
    err, errv, body = _encode_nb(int(period_us), int(last), int(quantum), *flat, p, model, _REST)
    if err < 0:
        return E.encode_body_reference(period_us, last, quantum, frames, values, priors)
    if err:
        _raise(int(err), int(errv), "action", int(period_us), int(last), int(quantum))
    return body.tobytes()


def decode_body(data: bytes, where: str = "action", priors=None):
    """``entropy.decode_body_reference``'s (period_us, last, quantum, frames, values) (and exceptions), compiled.

    frames / values: lists of six int64 arrays (views into one buffer)."""
    pri = E.PRIORS_V1 if priors is None else priors
    p = _priors_array(pri)
    if p is None or not isinstance(data, (bytes, bytearray, memoryview)):
        return E.decode_body_reference(data, where, priors)
    model = E.model_of(pri)
    err, errv, period, last, quantum, cnt, ff, vv = _decode_nb(
        np.frombuffer(bytes(data), dtype=np.uint8), p, model, _REST
    )
    if err:
        _raise(int(err), int(errv), where, int(period), int(last), int(quantum))
    frames, values, o = [], [], 0
    for c in cnt.tolist():
        frames.append(ff[o : o + c])
        values.append(vv[o : o + c])
        o += c
    return int(period), int(last), int(quantum), frames, values


def _raise(err: int, errv: int, where: str, period: int, last: int, quantum: int):
    """The reference's exception for an error code."""
    if err in (ERR_END, ERR_PAST):
        raise ValueError(f"joint {errv}: breakpoints {'end before' if err == ERR_END else 'go past'} last_frame")
    if err == ERR_OVERFLOW:
        raise OverflowError("Python int too large to convert to C long")
    msg = {
        ERR_ESCAPE: "action record is corrupt (escape code too long)",
        ERR_LIMIT: "action record is corrupt (a number beyond its limit)",
        ERR_PERIOD: f"action record is corrupt (period {errv} us)",
        ERR_LAST: f"action record is corrupt (last frame {errv})",
        ERR_QUANTUM: f"action record is corrupt (quantum {errv})",
        ERR_NEWER: "action record is of a newer kind (model selector 1): upgrade keyclone",
        ERR_CANON: "action record is corrupt (range-coded body is not what it decodes to)",
    }[err]
    raise InputError(msg, path=where)
