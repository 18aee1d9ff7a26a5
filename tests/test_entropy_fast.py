"""The compiled range coder (entropy_fast) against the plain Python reference: the same bytes, the same decodes,
the same exceptions with the same messages, for every model and table."""

from contextlib import contextmanager

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from keyclone.errors import InputError
from keyclone.kinematics.joints import N_JOINTS
from keyclone.library import encoding as enc
from keyclone.library import entropy as E
from keyclone.library import entropy_fast as F

TABLES = {"V1": E.PRIORS_V1, "V2": E.PRIORS_V2, "V3": E.PRIORS_V3, "V4": E.PRIORS_V4}  # models 1, 1, 2, 3
SLOW_LAST = 2500  # the reference decodes model 2 / 3 frame by frame: compare only records it decodes quickly


@contextmanager
def compiled_only():
    """Inside: the compiled path may not hand over to the reference (so the comparisons compare two coders)."""
    saved = E.encode_body_reference, E.decode_body_reference

    def refuse(*_a, **_k):
        raise AssertionError("entropy_fast fell back to the reference")

    E.encode_body_reference = E.decode_body_reference = refuse
    try:
        yield
    finally:
        E.encode_body_reference, E.decode_body_reference = saved


def outcome(fn, *args, **kw):
    """What a call does: ("ok", its result made comparable) or (exception type, message)."""
    try:
        r = fn(*args, **kw)
    except Exception as e:  # noqa: BLE001 - whatever the reference raises (IndexError on too few values too)
        return type(e).__name__, str(e)
    if isinstance(r, bytes):
        return "ok", r
    period, last, quantum, frames, values = r
    assert all(type(x) is int for x in (period, last, quantum))
    assert len(frames) == len(values) == N_JOINTS
    assert all(a.dtype == np.int64 and a.ndim == 1 for a in list(frames) + list(values))
    return "ok", (
        period,
        last,
        quantum,
        tuple(tuple(f.tolist()) for f in frames),
        tuple(tuple(v.tolist()) for v in values),
    )


@st.composite
def bodies(draw):
    """Header and tracks of every shape the coder meets: 1 frame, long intervals, escapes, raw periods, odd quanta."""
    period = draw(st.one_of(st.sampled_from(E.PERIODS_US), st.integers(1, 2**32 - 1), st.just(2**32 - 1)))
    quantum = draw(st.one_of(st.sampled_from([E.DEFAULT_QUANTUM, E.DEFAULT_QUANTUM_3]), st.integers(1, 255)))
    last = draw(st.one_of(st.just(0), st.just(1), st.integers(2, 40), st.integers(41, 400), st.integers(401, 1500)))
    step = st.one_of(
        st.integers(-3, 3), st.integers(-60, 60), st.integers(-(2**20), 2**20), st.integers(-(2**44), 2**44)
    )
    frames, values = [], []
    for _ in range(N_JOINTS):
        inner = []
        if last > 1:
            inner = sorted(draw(st.sets(st.integers(1, last - 1), max_size=min(25, last - 1))))
        f = [0] + inner + ([last] if last else [])
        v0 = draw(st.one_of(st.integers(0, 100), st.integers(-(2**30), 2**30)))
        v = np.cumsum([v0] + [draw(step) for _ in f[1:]])
        frames.append(np.array(f, dtype=np.int64))
        values.append(np.asarray(v, dtype=np.int64))
    return period, last, quantum, frames, values


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(bodies())
def test_same_bytes_and_same_decode_for_every_table(body):
    for name, pri in TABLES.items():
        ref = E.encode_body_reference(*body, pri)
        with compiled_only():
            fast = F.encode_body(*body, pri)
        assert fast == ref, name
        got = outcome(E.decode_body_reference, ref, "r", pri)
        with compiled_only():
            assert outcome(F.decode_body, ref, "r", pri) == got, name
        if got[0] == "ok":  # exact round trip
            assert got[1] == outcome(lambda: (*body[:3], body[3], body[4]))[1]
        else:  # only a step beyond 2**41 (an escape the decoder calls too long) does not come back
            assert got == ("InputError", "r: action record is corrupt (escape code too long)")
            assert max(np.abs(np.diff(v)).max(initial=0) for v in body[4]) >= 2**40


def _compare_decoders(data, pri, where="w"):
    """Same outcome from both decoders; False when the reference would be too slow to ask (a long action)."""
    err, _, _, last, *_ = F._decode_nb(
        np.frombuffer(data, dtype=np.uint8), F._priors_array(pri), E.model_of(pri), F._REST
    )
    if last > SLOW_LAST and err != F.ERR_LAST:
        return False
    with compiled_only():
        fast = outcome(F.decode_body, data, where, pri)
    assert fast == outcome(E.decode_body_reference, data, where, pri), data.hex()
    return True


def _real_bodies(pri, n=6, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        last = int(rng.integers(1, 40))
        frames = [
            np.array(
                [0]
                + sorted(rng.choice(np.arange(1, last), min(last - 1, int(rng.integers(0, 5))), replace=False).tolist())
                + [last]
            )
            for _ in range(N_JOINTS)
        ]
        values = [np.cumsum(rng.integers(-25, 26, len(f))) + 45 for f in frames]
        out.append(
            E.encode_body_reference(
                int(rng.choice(E.PERIODS_US)), last, int(rng.choice([46, 57, 23])), frames, values, pri
            )
        )
    return out


@pytest.mark.parametrize("name", TABLES)
def test_truncated_flipped_and_extended_bodies_give_the_same_outcome(name):
    pri = TABLES[name]
    rng = np.random.default_rng(7)
    compared = 0
    for body in _real_bodies(pri):
        variants = [body[:cut] for cut in range(len(body))] + [body + b"\x00", body + b"\x01", body + b"\xff\x00"]
        for i in range(len(body)):
            for x in (0x01, 0x80, int(rng.integers(1, 256))):
                variants.append(body[:i] + bytes([body[i] ^ x]) + body[i + 1 :])
        compared += sum(_compare_decoders(v, pri) for v in variants)
    assert compared > 200


@pytest.mark.parametrize("name", TABLES)
def test_random_bytes_give_the_same_outcome(name):
    pri = TABLES[name]
    rng = np.random.default_rng(11)
    compared = 0
    for _ in range(250):
        data = rng.integers(0, 256, int(rng.integers(0, 48)), dtype=np.uint8).tobytes()
        if rng.random() < 0.3:  # low first bytes: a short last frame, a track decode that runs long
            data = bytes([int(rng.integers(0, 0x40))]) + data
        compared += _compare_decoders(data, pri)
    assert compared > 150
    for data in (b"", b"\x00", b"\xff" * 6, bytes(64), b"\xfc" + bytes(20)):
        assert _compare_decoders(data, pri)


def _crafted(pri, *steps):
    """A body written bin by bin with the reference encoder (steps: functions of it), as no valid action is."""
    c = E._Encoder(pri)
    for step in steps:
        step(c)
    return c.finish()


def _header(code=1, last=5, quantum_bin=0):
    return [
        lambda c: E._number(c, E.B_HDR, code, len(E.PERIODS_US)),
        lambda c: E._number(c, E.B_HDR + E.SET, last),
        lambda c: c.bit(E.B_HDR + 2 * E.SET, quantum_bin),
    ]


def test_decoder_errors_are_the_references():
    """Each corrupt-input check of the reference, hit by a crafted body: the same exception, the same message."""
    sel0 = [lambda c: c.bit(E.B_SEL, 0)]
    v0_escape = lambda c: E._number(c, E.B_V0, 2**45)  # noqa: E731 - an escape prefix of 45 bins
    cases = [
        (E.PRIORS_V4, [lambda c: c.bit(E.B_SEL, 1)], "of a newer kind (model selector 1)"),
        (E.PRIORS_V3, [lambda c: E._number(c, E.B_HDR, 0, 10), lambda c: E._raw(c, 66667, 32)], "(period 66667 us)"),
        (E.PRIORS_V1, [lambda c: E._number(c, E.B_HDR, 0, 10), lambda c: E._raw(c, 0, 32)], "(period 0 us)"),
        (E.PRIORS_V3, _header(last=E.MAX_LAST_FRAME + 1), "(last frame 10000001)"),
        (E.PRIORS_V3, _header(quantum_bin=1) + [lambda c: E._raw(c, 46, 8)], "(quantum 46)"),
        (E.PRIORS_V4, sel0 + _header(quantum_bin=1) + [lambda c: E._raw(c, 57, 8)], "(quantum 57)"),
        (E.PRIORS_V2, _header(quantum_bin=1) + [lambda c: E._raw(c, 0, 8)], "(quantum 0)"),
        (E.PRIORS_V3, _header() + [v0_escape], "(escape code too long)"),
        (E.PRIORS_V4, sel0 + _header(last=0) + [v0_escape], "(escape code too long)"),
        (
            E.PRIORS_V1,
            _header(last=30)
            + [
                lambda c: E._number(c, E.B_V0, 0),
                lambda c: c.bit(E.B_FIN + E._left_class(30), 0),
                lambda c: E._number(c, E.B_STEP, 100),
            ],
            "(a number beyond its limit)",
        ),
        (
            E.PRIORS_V3,
            _header(last=0)
            + [lambda c, j=j: E._number(c, E.B_V0 + j * E.SET, 0) for j in range(6)]
            + [lambda c: E._raw(c, 0x5A5, 12)],
            "(range-coded body is not what it decodes to)",
        ),
    ]
    for pri, steps, message in cases:
        data = _crafted(pri, *steps)
        got = outcome(E.decode_body_reference, data, "x", pri)
        assert got[0] == "InputError" and message in got[1], (message, got)
        assert _compare_decoders(data, pri, "x")


def test_encoder_errors_and_odd_inputs_are_the_references():
    f_ok = [np.array([0, 3, 7])] * N_JOINTS
    v_ok = [np.array([40, 41, 39])] * N_JOINTS
    cases = [
        (66667, 7, 46, f_ok, v_ok),
        (66667, 9, 46, f_ok, v_ok),  # breakpoints end before last_frame
        (66667, 5, 46, f_ok, v_ok),  # breakpoints go past last_frame
        (66667, 0, 46, f_ok, v_ok),  # one frame, but three breakpoints
        (66667, 7, 46, [np.array([0, 9, 7])] * N_JOINTS, v_ok),  # model 1: a step beyond the frames left
        (66667, 7, 46, [np.array([0, 5, 3, 7])] * N_JOINTS, [np.array([1, 2, 3, 4])] * N_JOINTS),  # not increasing
        (66667, 7, 46, [[0, 3, 7]] * N_JOINTS, [[40, 41, 39]] * N_JOINTS),  # lists
        (66667, 7, 46, f_ok, [np.array([40.0, 41.0, 39.0])] * N_JOINTS),  # floats: the reference's int()
        (66667, 7, 46, f_ok, [np.array([40, 41, 39, 1, 2])] * N_JOINTS),  # more values than frames (ignored)
        (66667, 7, 46, f_ok, [np.array([40, 41])] * N_JOINTS),  # fewer values
        (66667, 7, 46, f_ok[:5], v_ok[:5]),  # five joints
        (66667, 7, 46, [np.array([], dtype=np.int64)] * N_JOINTS, v_ok),
        (66667, 7, 46, f_ok, [np.array([2**61, 0, 1])] * N_JOINTS),  # beyond int64-safe: the reference's big ints
        (0, 7, 46, f_ok, v_ok),
        (2**32, 7, 46, f_ok, v_ok),
        (66667, 7, 0, f_ok, v_ok),
        (66667, 7, 256, f_ok, v_ok),
        (66667, E.MAX_LAST_FRAME + 1, 46, f_ok, v_ok),
        (np.int64(12345), np.int32(7), np.uint8(57), f_ok, v_ok),
    ]
    for pri in list(TABLES.values()) + [list(E.PRIORS_V4), None]:
        for args in cases:
            assert outcome(F.encode_body, *args, pri) == outcome(E.encode_body_reference, *args, pri), args[:3]
    # a table of no model; one the compiled path leaves to the reference (floats: its TypeError)
    for bad in (E.PRIORS_V4[:-1], tuple(float(x) for x in E.PRIORS_V3)):
        assert outcome(F.encode_body, *cases[0], bad) == outcome(E.encode_body_reference, *cases[0], bad)


@pytest.mark.parametrize("entry", [0, E.PROB_ONE, E.PROB_ONE + 7, -1, 2.5])
def test_a_priors_table_outside_1_to_4095_is_refused_not_looped_on(entry):
    """A probability of 0 makes the range 0 and the renormalisation loop forever; 4096 or more, negative.
    Both coders, both directions, refuse such a table by name (an alarm turns a hang into a failure)."""
    import signal

    def hang(*_):
        raise AssertionError("the coder hung on an invalid priors table")

    body = E.encode_body(66667, 7, 46, [np.array([0, 3, 7])] * N_JOINTS, [np.array([40, 41, 39])] * N_JOINTS)
    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(20)
    try:
        for name, pri in TABLES.items():
            bad = list(pri)
            bad[5] = entry  # context 5: the first joint's start-value bins, used by every record
            bad = tuple(bad)
            for encode in (F.encode_body, E.encode_body_reference):
                with pytest.raises(ValueError, match="priors table entry 5"):
                    encode(66667, 7, 46, [np.array([0, 3, 7])] * N_JOINTS, [np.array([40, 41, 39])] * N_JOINTS, bad)
            for dec in (F.decode_body, E.decode_body_reference):
                with pytest.raises(ValueError, match="every entry must be an integer in 1..4095"):
                    dec(body, name, bad)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def test_long_bodies_outgrow_the_first_buffers():
    """A body longer than the encoder's first buffer (the pass is rerun at the counted size) and more breakpoints
    than the decoder's first buffers hold."""
    rng = np.random.default_rng(2)
    last = 30
    frames = [np.arange(last + 1)] * N_JOINTS
    values = [np.cumsum(rng.integers(-(2**39), 2**39, last + 1)) for _ in range(N_JOINTS)]  # long escapes, none refused
    fin, _, _ = F._flat(frames, values)
    for name, pri in TABLES.items():
        body = E.encode_body_reference(66667, last, 46, frames, values, pri)
        assert len(body) > 64 + 2 * len(fin) + 6 * last // 16
        with compiled_only():
            assert F.encode_body(66667, last, 46, frames, values, pri) == body, name
            got = outcome(F.decode_body, body, "l", pri)
        assert got == outcome(E.decode_body_reference, body, "l", pri)
        assert got[0] == "ok" and got[1][3] == tuple(tuple(f.tolist()) for f in frames)


def test_context_classes_are_the_references():
    for x in range(-2, 300):
        assert F._iv_class(x) == E._iv_class(x) and F._dv_class(x) == E._dv_class(x)
        if x >= 0:
            assert F._prev_class(x) == E._prev_class(x)
        if x >= 1:
            assert F._t_class(x) == E._t_class(x)
        if x >= 2:
            assert F._left_class(x) == E._left_class(x)
    assert all(F._REST[q].tolist() == E._rest(q) for q in range(1, 256))


def test_wired_in_and_equal_on_the_golden_records():
    from test_encoding import GOLDEN_06, GOLDEN_TRACKS

    tr = GOLDEN_TRACKS
    args = (tr.period_us, tr.last_frame, tr.quantum, tr.frames, tr.values, E.PRIORS_V4)
    with compiled_only():  # encode_body / decode_body are the compiled coder
        assert E.encode_body(*args).hex() == GOLDEN_06[2:]
        assert outcome(E.decode_body, bytes.fromhex(GOLDEN_06[2:]), "g", E.PRIORS_V4)[0] == "ok"
    assert E.encode_body_reference(*args).hex() == GOLDEN_06[2:]


# -- the arithmetic alone: carries through 0xff bytes and the shortest final bytes ------------------------------
def _bins_through_units(ctxs, bits, pri):
    """The same bins coded by the compiled coder, one _U_BIN unit each (context -1: equiprobable)."""
    p = np.asarray(pri, dtype=np.int64).copy()
    io = np.zeros(2 * len(ctxs) + 16, dtype=np.uint8)  # at most 12 bits a bin
    seen = np.zeros(1, dtype=np.uint8)
    low, rng, pos = 0, 0xFFFFFFFF, 0
    for c, b in zip(ctxs, bits):
        if c >= 0:
            _, _, low, rng, pos = F._unit(0, p, io, seen, low, rng, pos, F._U_BIN, int(c), int(b), 0, 0, 0, 0, 0)
        else:
            _, _, low, rng, pos = F._unit(0, p, io, seen, low, rng, pos, F._U_RAW, 0, int(b), 1, 0, 0, 0, 0)
    assert pos <= len(io)
    return F._finish(io, pos, low, rng).tobytes()


def test_long_bin_sequences_carry_exactly():
    rng = np.random.default_rng(5)
    ripples = 0
    for trial in range(40):
        n = int(rng.integers(1, 5000))
        pri = rng.integers(1, 4096, 8).tolist()
        ctxs = rng.integers(-1, 8, n)
        bits = (rng.random(n) < (rng.random() if trial % 4 else 0.02)).astype(int)  # some nearly all-zero runs
        ref = E._Encoder(pri)
        for c, b in zip(ctxs.tolist(), bits.tolist()):
            if b:  # a carry out of the window that meets a 0xff byte already shifted out ripples on
                hi = ref.low >> 32
                bound = (ref.rng >> E.PROB_BITS) * (ref.p[c] if c >= 0 else E.PROB_ONE >> 1)
                ripples += ref.shifted > 0 and (ref.low + bound) >> 32 != hi and hi & 0xFF == 0xFF
            ref.bit(c, b)
        assert _bins_through_units(ctxs, bits, pri) == ref.finish(), trial
    assert ripples >= 1


def test_finish_matches_the_reference_on_crafted_states():
    rng = np.random.default_rng(9)
    for _ in range(3000):
        nshift = int(rng.integers(0, 9))
        pick = rng.random()
        buf = rng.choice([0, 0xFF, int(rng.integers(0, 256))], nshift).astype(np.uint8)
        low = int(rng.choice([0, 0xFFFFFFFF, int(rng.integers(0, 2**32)), (2**32 - int(rng.integers(1, 2**24)))]))
        if pick < 0.2:
            low &= 0xFF000000
        rng_ = int(rng.integers(1 << 24, 1 << 32))
        big = int.from_bytes(buf.tobytes() + low.to_bytes(4, "big"), "big")
        if big + rng_ > (2**32 - 1) * 256**nshift:  # not a state an encoder reaches
            continue
        ref = E._Encoder(E.PRIORS_V1)
        ref.low, ref.rng, ref.shifted = big, rng_, nshift
        assert F._finish(buf, nshift, low, rng_).tobytes() == ref.finish(), (buf.tobytes().hex(), low, rng_)


# -- real recordings ----------------------------------------------------------------------------------------------
@pytest.mark.shared_data
def test_msr_records_round_trip_and_match_the_reference(msr_files):
    from keyclone.errors import InputError as _IE
    from keyclone.kinematics import solve
    from keyclone.library.tracks import TrackConfig, choose_tracks
    from keyclone.source import load

    kinds = {
        enc.KIND_TRACKS_RC1: E.PRIORS_V1,
        enc.KIND_TRACKS_RC: E.PRIORS_V2,
        enc.KIND_TRACKS_RC2: E.PRIORS_V3,
        enc.KIND_TRACKS_RC3: E.PRIORS_V4,
    }
    done = 0
    for path in msr_files[::6]:
        try:
            traj = solve(load(path))
        except _IE:
            continue  # the loader refuses a few recordings (as load_msr skips them)
        for cfg in (TrackConfig(), TrackConfig(chooser="rate")):
            tr, _ = choose_tracks(traj.counts, traj.times_s - traj.times_s[0], cfg)
            for kind, pri in kinds.items():
                args = (tr.period_us, tr.last_frame, tr.quantum, tr.frames, tr.values, pri)
                body = E.encode_body_reference(*args)
                want = outcome(E.decode_body_reference, body, "m", pri)
                with compiled_only():
                    assert E.encode_body(*args) == body
                    blob = enc.encode_tracks(tr, kind)
                    back = enc.decode_tracks(blob, str(path))
                    assert outcome(E.decode_body, body, "m", pri) == want
                assert (back.period_us, back.last_frame, back.quantum) == (tr.period_us, tr.last_frame, tr.quantum)
                assert all(np.array_equal(a, b) for a, b in zip(back.frames + back.values, tr.frames + tr.values))
        done += 1
    assert done >= 40


def _outcome(blob, reference):
    try:
        t = enc.decode_tracks(blob, reference=reference)
    except InputError as e:
        return "error", str(e)
    return (t.period_us, t.last_frame, t.quantum), [x.tolist() for x in t.frames + t.values]


def test_decode_tracks_reference_flag_reads_the_same_tracks():
    from keyclone.library.tracks import TrackConfig, choose_tracks

    rng = np.random.default_rng(5)
    for n in (1, 2, 37, 200):
        x = np.cumsum(rng.normal(0, 30, (n, 6)), axis=0) + 2048
        tr, _ = choose_tracks(x, np.arange(n) / 30.0, TrackConfig())
        blob = enc.encode_tracks(tr)
        got = _outcome(blob, False)
        assert got == _outcome(blob, True)
        assert got == (
            (tr.period_us, tr.last_frame, tr.quantum),
            [np.asarray(v).tolist() for v in tr.frames + tr.values],
        )
    errors = 0
    for k in range(len(blob)):  # every single-bit flip of the last record: the same tracks or the same error
        bad = blob[:k] + bytes([blob[k] ^ (1 << (k % 8))]) + blob[k + 1 :]
        out = _outcome(bad, False)
        assert out == _outcome(bad, True)
        errors += out[0] == "error"
    assert errors > len(blob) // 2
