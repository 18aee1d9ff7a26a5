"""Track records: both kinds round-trip exactly, corrupt bytes are errors, the format is frozen."""

import hashlib
import sqlite3

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from keyclone.errors import InputError
from keyclone.kinematics.joints import MAX_COUNTS, MIN_COUNTS, N_JOINTS, within_limits
from keyclone.library import Library, entropy
from keyclone.library import encoding as enc
from keyclone.library.store import _crc
from keyclone.library.tracks import TrackConfig, choose_tracks
from test_library_store import demo_motion

RATE = TrackConfig(1.97, 5.0, chooser="rate", rate_kind=0x06)  # the 5-deg option with its own record kind
DEFAULT = TrackConfig()  # chooser "count", 4-deg grid, 1.97 deg


@st.composite
def track_sets(draw):
    quantum = draw(st.sampled_from([1, 7, 23, 46, 46, 46, 100, 255]))
    period = draw(st.one_of(st.sampled_from(enc.PERIODS_US), st.integers(1, 2**32 - 1)))
    last = draw(st.one_of(st.integers(0, 60), st.integers(61, 3000)))
    bottom = -(-int(MIN_COUNTS.min()) // quantum)  # values a decoder accepts: inside the motor range
    top = min((1 << enc._grid_bits(quantum)) - 1, int(MAX_COUNTS.max()) // quantum)
    frames, values = [], []
    for _ in range(N_JOINTS):
        if last == 0:
            f = [0]
        else:
            inner = (
                draw(st.lists(st.integers(1, last - 1), max_size=min(40, last - 1), unique=True)) if last > 1 else []
            )
            f = [0] + sorted(inner) + [last]
        v = draw(st.lists(st.integers(bottom, top), min_size=len(f), max_size=len(f)))
        frames.append(np.array(f, dtype=np.int64))
        values.append(np.array(v, dtype=np.int64))
    return enc.Tracks(period, last, quantum, tuple(frames), tuple(values))


def same(a: enc.Tracks, b: enc.Tracks) -> bool:
    return (
        (a.period_us, a.last_frame, a.quantum) == (b.period_us, b.last_frame, b.quantum)
        and all(np.array_equal(x, y) for x, y in zip(a.frames, b.frames))
        and all(np.array_equal(x, y) for x, y in zip(a.values, b.values))
    )


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(track_sets(), st.sampled_from(enc.TRACK_KINDS))
def test_round_trip_is_exact(tr, kind):
    blob = enc.encode_tracks(tr, kind)
    assert enc.blob_kind(blob) == kind
    assert same(enc.decode_tracks(blob), tr)
    if kind == enc.KIND_TRACKS_RC2:  # the kind byte is dropped exactly when the body allows it
        assert (blob[0] >= enc.IMPLICIT_MIN) != (blob[0] == kind and (len(blob) == 1 or blob[1] < enc.IMPLICIT_MIN))
        if blob[0] >= enc.IMPLICIT_MIN:
            assert same(enc.decode_tracks(bytes([kind]) + blob), tr)  # the explicit form reads the same
    if kind == enc.KIND_TRACKS_RC3:  # behind the EXTENDED byte, never a byte 0x06
        assert blob[0] == enc.EXTENDED
        shortest = enc.encode_tracks(tr, enc.KIND_SHORTEST)
        assert len(shortest) == min(len(blob), len(enc.encode_tracks(tr, enc.KIND_TRACKS_RC2)))
        assert same(enc.decode_tracks(shortest), tr)


@settings(max_examples=80, deadline=None)
@given(
    track_sets(), st.sampled_from([enc.KIND_TRACKS_RC3, enc.KIND_TRACKS_RC2, enc.KIND_TRACKS_RC, enc.KIND_TRACKS_RC1])
)
def test_corrupt_range_coded_record_is_an_error(tr, kind):
    blob = enc.encode_tracks(tr, kind)
    for bad in (blob + b"\x00", blob + b"\x5a\x00", blob + b"\x01"):
        try:
            got = enc.decode_tracks(bad)
        except InputError:
            continue
        assert not same(got, tr)  # never the same action from other bytes
    for cut in sorted(set(np.linspace(1, len(blob) - 1, 12).astype(int))) if len(blob) > 1 else ():
        try:
            got = enc.decode_tracks(blob[:cut])
        except InputError:
            continue
        assert not same(got, tr) and enc.encode_tracks(got, kind) == blob[:cut]


def test_trailing_zero_bytes_and_wrong_kind_are_rejected():
    tr, _ = choose_tracks(*demo_motion(2), RATE)
    assert enc.KIND_DEFAULT == enc.KIND_SHORTEST and enc.blob_kind(enc.encode_tracks(tr)) == enc.KIND_TRACKS_RC3
    old, _ = choose_tracks(*demo_motion(2), TrackConfig(1.9, 4.0, chooser="count"))
    assert enc.encode_tracks(old) == enc.encode_tracks(old, enc.KIND_TRACKS_RC2)  # 4-deg tracks: 0x05 is shorter
    blob = enc.encode_tracks(tr, enc.KIND_TRACKS_RC2)
    assert enc.blob_kind(blob) == enc.KIND_TRACKS_RC2  # its kind implicit
    assert blob[0] >= enc.IMPLICIT_MIN
    with pytest.raises(InputError, match="corrupt"):
        enc.decode_tracks(blob + b"\x00")
    with pytest.raises(InputError, match="not a track record"):
        enc.decode_tracks(b"\x02" + blob[1:])
    assert enc.blob_kind(b"\x00" + blob) == enc.KIND_TRACKS_RC3  # 0x00 opens a model-3 record
    for prefix in (b"\x00", bytes([enc.KIND_TRACKS_RC1]), bytes([enc.KIND_TRACKS_RC])):  # other priors / model
        try:
            assert not same(enc.decode_tracks(prefix + blob), tr)  # an error or another action
        except InputError:
            pass
    with pytest.raises(ValueError):
        enc.encode_tracks(tr, enc.KIND_GROUPS)


@pytest.mark.parametrize("reference", [False, True])
def test_a_body_whose_values_leave_int64_is_a_corrupt_record(monkeypatch, reference):
    """Both coders raise OverflowError when a body's value steps sum past int64 (the reference's np.array does;
    the compiled one says the same). Reaching it for real takes ~4 million 40-bit steps (a ~90 MB record), so
    the coders' own raise is stood in for; what is checked is that decode_tracks turns it into InputError."""
    tr, _ = choose_tracks(*demo_motion(2), TrackConfig())
    blob = enc.encode_tracks(tr)

    def overflow(*_a, **_k):
        raise OverflowError("Python int too large to convert to C long")

    monkeypatch.setattr(
        entropy if reference else enc, "decode_body_reference" if reference else "decode_body", overflow
    )
    with pytest.raises(InputError, match="corrupt .a value far outside the motor range"):
        enc.decode_tracks(blob, "lib.db action 7", reference=reference)


@pytest.mark.parametrize("kind", [enc.KIND_TRACKS_RC2, enc.KIND_TRACKS_RC3])
def test_random_corruption_never_leaves_table6_or_raises_otherwise(kind):
    rng = np.random.default_rng(1)
    tr, _ = choose_tracks(*demo_motion(1), TrackConfig())
    blob = enc.encode_tracks(tr, kind)
    for _ in range(300):
        b = bytearray(blob)
        for _ in range(rng.integers(1, 4)):
            b[rng.integers(1, len(b))] = rng.integers(256)
        try:
            kp, _ = enc.decode_tracks(bytes(b)).keyposes()
        except InputError:
            continue
        assert within_limits(kp)


# frozen bytes: these must keep decoding to the same tracks in every later version
GOLDEN_TRACKS = enc.Tracks(
    66667,
    20,
    46,
    tuple(np.array(f) for f in ([0, 4, 9, 20], [0, 20], [0, 1, 2, 20], [0, 10, 20], [0, 20], [0, 5, 6, 7, 20])),
    tuple(
        np.array(v)
        for v in ([44, 46, 40, 41], [44, 30], [45, 45, 46, 47], [41, 43, 41], [44, 44], [45, 50, 51, 50, 45])
    ),
)
GOLDEN_01 = "0101142e258c882bf2c9f5af3b294291d662d215ddad"  # written by the schema-1 encoder
GOLDEN_03 = "03f48bf30da63a7ac3a6f33eb9d00a17725e"  # written at commit 05aa69f
GOLDEN_04 = "04f48d5043ed98e4ca1816f623848a10d9cca3"
GOLDEN_05 = "f48f6cc9cc89292a398f01836b60672f13"  # kind 0x05 with its kind byte implicit
GOLDEN_06 = "00f0cadf3286701e80f462e4b0c6fcd63572975808"  # kind 0x06 (quantum 46 is not its default: 8 raw bits)
GOLDEN_TRACKS_57 = enc.Tracks(
    66667,
    20,
    57,
    GOLDEN_TRACKS.frames,
    tuple(
        np.array(v)
        for v in ([35, 37, 32, 33], [35, 24], [36, 36, 37, 37], [33, 34, 33], [35, 35], [36, 40, 41, 40, 36])
    ),
)
GOLDEN_06_57 = "00f0c20c15d2f948e352b0f4b32c12ff739768"  # kind 0x06 on its own 5-degree grid
PRIORS_SHA256 = {
    "PRIORS_V1": "baab5c120c7c387d21edf96f33474a43ff94d30b348093e79a446e4b00af96aa",
    "PRIORS_V2": "ead7deeec3e6f23370cb8e3dfed42882780fd5ef8cc0bc7c472b6c60731f9eb7",
    "PRIORS_V3": "84a1819a0197eebaa1ab648b326759d9e826bf9618e2834935aaf5f99dbe5c61",
    "PRIORS_V4": "c06d6019aa6ea703874d5146401ae07a8d81204a8913ab7bb63ea59349e9fb75",
}


def test_golden_records_still_decode():
    tr = GOLDEN_TRACKS
    assert enc.encode_tracks(tr, enc.KIND_TRACKS).hex() == GOLDEN_01
    assert same(enc.decode_tracks(bytes.fromhex(GOLDEN_01)), tr)
    for kind, golden in (
        (enc.KIND_TRACKS_RC1, GOLDEN_03),
        (enc.KIND_TRACKS_RC, GOLDEN_04),
        (enc.KIND_TRACKS_RC2, GOLDEN_05),
    ):
        rc = enc.encode_tracks(tr, kind)
        assert rc.hex() == golden
        assert same(enc.decode_tracks(bytes.fromhex(golden)), tr)
        assert len(rc) < len(bytes.fromhex(GOLDEN_01))
    assert same(enc.decode_tracks(bytes.fromhex("05" + GOLDEN_05)), tr)  # explicit 0x05 reads the same
    for t, golden in ((tr, GOLDEN_06), (GOLDEN_TRACKS_57, GOLDEN_06_57)):
        assert enc.encode_tracks(t, enc.KIND_TRACKS_RC3).hex() == golden
        assert same(enc.decode_tracks(bytes.fromhex(golden)), t)


def test_a_newer_model_selector_is_refused_not_guessed():
    """Kind 0x06's first bin is the selector; 1 (the body's first byte >= 0xfc) is left for later kinds."""
    for body in (b"\xff\xff\xff\xff", b"\xfd\x12\x34"):
        with pytest.raises(InputError, match="newer kind"):
            enc.decode_tracks(b"\x00" + body)


def test_priors_and_context_layout_are_frozen():
    for name, want in PRIORS_SHA256.items():
        table = getattr(entropy, name)
        assert len(table) == {"PRIORS_V3": entropy.N_CONTEXTS_2, "PRIORS_V4": entropy.N_CONTEXTS_3}.get(
            name, entropy.N_CONTEXTS
        )
        assert all(0 < p < entropy.PROB_ONE for p in table)
        digest = hashlib.sha256(",".join(map(str, table)).encode()).hexdigest()
        assert digest == want, f"{name} changed: that is a new record kind, not an edit"
    assert (entropy.ADAPT_SHIFT, entropy.CAP, entropy.ESC, entropy.REST_COUNTS) == (
        5,
        16,
        6,
        (2254, 2024, 2070, 1886, 2024, 2070),
    )
    assert (entropy.N_CONTEXTS, entropy.N_CONTEXTS_2, entropy.B_HAZ) == (766, 878, 766)
    assert (entropy.B_SEL, entropy.N_CONTEXTS_3, entropy.DEFAULT_QUANTUM, entropy.DEFAULT_QUANTUM_3) == (
        878,
        879,
        46,
        57,
    )
    assert entropy.model_of(entropy.PRIORS_V2) == 1 and entropy.model_of(entropy.PRIORS_V3) == 2
    assert entropy.model_of(entropy.PRIORS_V4) == 3


@pytest.mark.shared_data
def test_range_coded_records_are_shorter_on_people_the_priors_never_saw(msr_dir):
    """Priors come from s01-s03; on s04 and s05 the 0x04 records must beat 0x01 clearly (measured ~30 %),
    and 0x05 (cross-joint contexts) must beat 0x04 (measured 2.0 % over all of s04-s05)."""
    from keyclone.library.evaluate import load_msr

    items = [it for it in load_msr(msr_dir, log=lambda *a: None) if it.subject in (4, 5)][::3]
    assert len(items) >= 25
    old = new = new5 = 0
    for it in items:
        tr, _ = choose_tracks(it.counts, it.times_s, TrackConfig(1.9, 4.0, chooser="count"))  # the tracks of that time
        rc = enc.encode_tracks(tr, enc.KIND_TRACKS_RC)
        rc5 = enc.encode_tracks(tr, enc.KIND_TRACKS_RC2)
        assert same(enc.decode_tracks(rc), tr) and same(enc.decode_tracks(rc5), tr)
        old += len(enc.encode_tracks(tr, enc.KIND_TRACKS))
        new += len(rc)
        new5 += len(rc5)
    assert new < 0.8 * old
    assert new5 < new


def test_unusual_motion_costs_little_more_than_exp_golomb():
    """Synthetic sines with white noise are unlike people (priors mismatch): within 10 % of 0x01."""
    old = new = 0
    for kind in range(6):
        for seed in range(3):
            tr, _ = choose_tracks(*demo_motion(kind, n=60, seed=seed, noise=10.0), TrackConfig())
            old += len(enc.encode_tracks(tr, enc.KIND_TRACKS))
            new += len(enc.encode_tracks(tr))
    assert new < 1.1 * old


@pytest.mark.parametrize("old_kind", [enc.KIND_TRACKS, enc.KIND_TRACKS_RC1, enc.KIND_TRACKS_RC, enc.KIND_TRACKS_RC2])
def test_library_reads_old_kind_rows_and_counts_all_as_tracks(tmp_path, old_kind):
    p = tmp_path / "mix.db"
    lib = Library.open(p)
    r1 = lib.memorize(*demo_motion(0), force=True)
    r2 = lib.memorize(*demo_motion(1), force=True)
    a_before = lib.get(r1.action_id)
    lib.close()
    con = sqlite3.connect(p)
    data, groups, match, opened = con.execute(
        "SELECT data, groups, match, opened FROM actions WHERE id=?", (r1.action_id,)
    ).fetchone()
    assert enc.blob_kind(data) in (enc.KIND_TRACKS_RC2, enc.KIND_TRACKS_RC3)  # the shorter of 0x05 / 0x06
    old = enc.encode_tracks(enc.decode_tracks(data), old_kind)  # the same action as an older row
    con.execute("UPDATE actions SET data=?, crc=? WHERE id=?", (old, _crc(old, groups, match, opened), r1.action_id))
    con.commit()
    con.close()
    lib = Library.open(p)
    a = lib.get(r1.action_id)
    assert np.array_equal(a.keyposes_counts, a_before.keyposes_counts)
    assert np.allclose(a.keyposes_t_s, a_before.keyposes_t_s)
    assert lib.get(r2.action_id).keyposes_counts.shape[1] == N_JOINTS
    assert lib.stats()["representations"] == {"tracks": 2}
    lib.close()


def test_representation_counts():
    assert enc.representation_counts({b"\x01": 2, b"\x03": 3, b"\x04": 4, b"\x05": 5, b"\x02": 1}) == {
        "tracks": 14,
        "groups": 1,
    }
    assert enc.representation_counts({b"\x00": 2, b"\xf4": 3}) == {"tracks": 5}


# -- choosing the tracks ---------------------------------------------------------------
def _replayed_grid_error_deg(tr, counts, times_s):
    from keyclone.kinematics.joints import DEG_PER_COUNT
    from keyclone.library.tracks import uniform_grid

    x, _ = uniform_grid(counts, times_s)
    kp, kt = tr.keyposes()
    fr = np.rint(kt / (tr.period_us * 1e-6))
    rec = np.stack([np.interp(np.arange(len(x)), fr, kp[:, j]) for j in range(N_JOINTS)], axis=1)
    return float(np.abs(rec - x).mean() * DEG_PER_COUNT)


@pytest.mark.parametrize("value_choice", [1, 2])
def test_value_choice_keeps_the_bound_on_the_replay_itself(value_choice):
    """Every action: the replayed key poses (rounded, clamped, union of joints) stay within max_error_deg."""
    for kind in range(6):
        for seed in range(2):
            c, t = demo_motion(kind, n=50, seed=seed, noise=12.0)
            c[:, 0] = np.minimum(c[:, 0] + 900, int(MAX_COUNTS[0]))  # a joint pressed against its limit
            cfg = TrackConfig(max_error_deg=1.5, quantum_deg=4.0, value_choice=value_choice, chooser="count")
            tr, err = choose_tracks(c, t, cfg)
            grid_err = _replayed_grid_error_deg(tr, c, t)
            assert grid_err == pytest.approx(err, abs=1e-9)
            assert grid_err <= 1.5 + 1e-9
            assert same(enc.decode_tracks(enc.encode_tracks(tr)), tr)


def test_value_choice_zero_is_the_nearest_value_programme():
    c, t = demo_motion(2, n=50, seed=3, noise=8.0)
    tr0, _ = choose_tracks(c, t, TrackConfig(1.9, 4.0, value_choice=0, chooser="count"))
    from keyclone.library.tracks import uniform_grid

    x, _ = uniform_grid(c, t)
    g = np.rint(x / tr0.quantum).astype(np.int64)
    for j in range(N_JOINTS):  # every breakpoint holds the nearest grid value of its frame
        assert np.array_equal(tr0.values[j], g[tr0.frames[j], j])
    tr1, _ = choose_tracks(c, t, TrackConfig(1.9, 4.0, value_choice=1, chooser="count"))
    assert any(not np.array_equal(tr1.values[j], g[tr1.frames[j], j]) for j in range(N_JOINTS))
    with pytest.raises(ValueError):
        TrackConfig(value_choice=3, chooser="count")


@pytest.mark.shared_data
def test_value_choice_needs_fewer_breakpoints_on_real_people(msr_dir):
    from keyclone.library.evaluate import load_msr

    items = [it for it in load_msr(msr_dir, log=lambda *a: None) if it.subject == 5][::4]
    n0 = n1 = 0
    for it in items:
        for vc in (0, 1):
            tr, err = choose_tracks(it.counts, it.times_s, TrackConfig(1.9, 4.0, value_choice=vc, chooser="count"))
            nb = sum(len(f) for f in tr.frames)
            n0, n1 = (n0 + nb, n1) if vc == 0 else (n0, n1 + nb)
            if vc:
                assert _replayed_grid_error_deg(tr, it.counts, it.times_s) <= 1.9 + 1e-9
    assert n1 < 0.97 * n0


# -- the rate-aware chooser (TrackConfig(chooser="rate")) ------------------------------------


def _resting_on_a_limit(kind, seed, n=40, noise=8.0):
    """demo_motion with l_shoulder_pitch pressed on its lower limit for the first half (arms down, as people rest)."""
    c, t = demo_motion(kind, n=n, seed=seed, noise=noise)
    c[: n // 2, 2] = MIN_COUNTS[2]
    return c, t


class _StaticMeter:
    """Counts the bits each joint's bins would cost under frozen (non-adapting) priors, through the coder's own binarisation."""

    where = "meter"

    def __init__(self, priors):
        self.p = np.asarray(priors, dtype=np.float64) / entropy.PROB_ONE
        self.joint = -1
        self.bits = np.zeros(N_JOINTS)

    def bit(self, ctx, b):
        if entropy.B_V0 <= ctx < entropy.B_V0 + N_JOINTS * entropy.SET:
            self.joint = (ctx - entropy.B_V0) // entropy.SET
        elif self.joint >= 0 and not entropy.B_V0S <= ctx < entropy.B_V0S + N_JOINTS:  # the first value is no step
            p0 = self.p[ctx] if ctx >= 0 else 0.5
            self.bits[self.joint] += -np.log2(1.0 - p0 if b else p0)
        return 1 if b else 0


def test_rate_programme_numba_and_plain_agree():
    from keyclone.library import tracks as T

    rng = np.random.default_rng(5)
    for _ in range(10):
        n = int(rng.integers(2, 16))
        q = int(rng.choice([23, 46, 68]))
        x = np.clip(2300 + np.cumsum(rng.normal(0, 60, (n, N_JOINTS)), axis=0), MIN_COUNTS, MAX_COUNTS)
        g, u, _ = T._clamped_grid(x, q)
        lmax = int(rng.integers(1, n)) if n > 2 else 1
        cost = T._clamped_segment_costs(x, u, lmax)
        ep = np.abs(np.clip(u, MIN_COUNTS, MAX_COUNTS) - x)
        tabs = T.rate_tables(int(rng.choice([0x05, 0x06])), 1 << 12)
        kc = rng.integers(0, 4, n).astype(np.int64)
        lam = float(rng.choice([0.0, 0.4, 3.0, 40.0, 900.0]))
        for j in range(N_JOINTS):
            args = (
                np.ascontiguousarray(cost[:, :, j]),
                np.ascontiguousarray(ep[:, j]),
                np.ascontiguousarray(g[:, j]),
                kc,
                lam,
                *tabs,
                lmax,
            )
            (fa, ca), (fb, cb) = T._rate_dp_nb(*args), T._rate_dp_ref(*args)
            assert np.array_equal(fa, fb) and ca == pytest.approx(cb, rel=1e-12)
    c, t = _resting_on_a_limit(1, 0, n=13)
    x, period = T.uniform_grid(c, t)
    assert same(T._choose_rate(x, period, RATE), T._choose_rate(x, period, RATE, dp=T._rate_dp_ref))


def test_rate_programme_minimises_error_plus_the_coders_own_bits():
    """Per joint: the programme's optimum equals error + lam * bits of its breakpoints with the bits counted by the
    real binarisation under the frozen priors (its code lengths are the coder's), and no other breakpoint set (one
    removed, one added, one moved) does better."""
    from keyclone.library import tracks as T

    c, t = _resting_on_a_limit(2, 1, n=30, noise=12.0)
    x, period = T.uniform_grid(c, t)
    n, q = len(x), RATE.quantum
    g, u, v = T._clamped_grid(x, q)
    cost = T._clamped_segment_costs(x, u, n - 1)
    ep = np.abs(v - x)
    tabs = T.rate_tables(RATE.rate_kind, 1 << 8)
    rng = np.random.default_rng(0)
    for lam in (2.0, 25.0):
        frames, optima, n_brk, arms = [], [], np.zeros(n, np.int64), np.zeros(n, np.int64)
        for j in range(N_JOINTS):  # the chooser's own loop, one lam
            kc = np.where(n_brk == 0, 0, np.where(n_brk >= 2, 3, 1 + ((arms >> (j // 3)) & 1))).astype(np.int64)
            fr, opt = T._rate_dp_nb(
                np.ascontiguousarray(cost[:, :, j]),
                np.ascontiguousarray(ep[:, j]),
                np.ascontiguousarray(g[:, j]),
                kc,
                lam,
                *tabs,
                n - 1,
            )
            frames.append(fr)
            optima.append(opt)
            n_brk[frames[-1][1:-1]] += 1
            arms[frames[-1][1:-1]] |= 1 << (j // 3)

        def objective(fr, j):
            fs = list(frames)
            fs[j] = fr
            m = _StaticMeter(getattr(entropy, T.RATE_PRIORS[RATE.rate_kind]))
            entropy._tracks(m, n - 1, entropy._rest(q), fs, [g[f, jj] for jj, f in enumerate(fs)], 3)
            return cost[fr[1:], np.diff(fr), j].sum() + ep[fr, j].sum() + lam * m.bits[j]

        for j in range(N_JOINTS):
            best = objective(frames[j], j)
            assert best == pytest.approx(optima[j], rel=1e-9)
            inner = list(frames[j][1:-1])
            others = [k for k in range(1, n - 1) if k not in inner]
            trials = [inner[:i] + inner[i + 1 :] for i in range(len(inner))]
            trials += [sorted(inner + [int(k)]) for k in rng.choice(others, min(6, len(others)), replace=False)]
            trials += [
                sorted(set(inner[:i] + [inner[i] + d] + inner[i + 1 :]))
                for i in range(len(inner))
                for d in (-1, 1)
                if 0 < inner[i] + d < n - 1
            ]
            for tr_ in trials:
                assert objective(np.array([0] + tr_ + [n - 1]), j) >= best - 1e-6


@pytest.mark.parametrize("rate_kind, quantum_deg", [(0x05, 4.0), (0x06, 5.0), (0x06, 6.0)])
def test_rate_chooser_keeps_the_bound_on_the_replay_and_the_nearest_decoded_value(rate_kind, quantum_deg):
    from keyclone.library.tracks import uniform_grid

    for kind in range(6):
        for seed in range(2):
            c, t = _resting_on_a_limit(kind, seed, n=45, noise=10.0)
            cfg = TrackConfig(max_error_deg=1.97, quantum_deg=quantum_deg, chooser="rate", rate_kind=rate_kind)
            tr, err = choose_tracks(c, t, cfg)
            assert _replayed_grid_error_deg(tr, c, t) == pytest.approx(err, abs=1e-9)
            assert err <= 1.97 + 1e-9
            x, _ = uniform_grid(c, t)
            q = tr.quantum
            for j in range(N_JOINTS):  # each breakpoint decodes to the grid value nearest the original, limits included
                f, gi = tr.frames[j], np.asarray(tr.values[j])
                dec = lambda k: np.abs(np.clip(k * q, MIN_COUNTS[j], MAX_COUNTS[j]) - x[f, j])  # noqa: E731
                assert np.all(dec(gi) <= dec(gi - 1)) and np.all(dec(gi) <= dec(gi + 1))
            assert np.all(tr.values[2][tr.frames[2] < 20] * q <= MIN_COUNTS[2])  # resting on the limit: exact there
            for k in (enc.KIND_TRACKS_RC3, enc.KIND_SHORTEST):
                assert same(enc.decode_tracks(enc.encode_tracks(tr, k)), tr)
    c, t = _resting_on_a_limit(
        0, 0
    )  # "rate" keeps the nearest decoded value: value_choice (an old library's) is ignored
    rate = TrackConfig(chooser="rate")
    assert same(choose_tracks(c, t, TrackConfig(value_choice=1, chooser="rate"))[0], choose_tracks(c, t, rate)[0])
    with pytest.raises(ValueError):
        TrackConfig(chooser="bits")
    with pytest.raises(ValueError):
        TrackConfig(chooser="rate", rate_kind=0x04)


def test_default_is_the_count_chooser_at_1_97_deg():
    assert (DEFAULT.chooser, DEFAULT.quantum_deg, DEFAULT.max_error_deg) == ("count", 4.0, 1.97)


@pytest.mark.shared_data
def test_default_tracks_on_people_the_priors_never_saw(msr_dir):
    """s04-s05: the default's replay under 2.0 deg for every action (its bound, 1.97, is on the per-joint tracks;
    rounding adds up to ~0.01), records smaller than at the previous 1.9-deg bound (measured 0.983 against 1.004
    B/frame) and under 1.0 B/frame, as stored."""
    from keyclone.library.evaluate import load_msr
    from keyclone.library.tracks import replay_error_deg

    items = [it for it in load_msr(msr_dir, log=lambda *a: None) if it.subject in (4, 5)]
    old = new = frames = 0
    for it in items:
        tr, err = choose_tracks(it.counts, it.times_s, DEFAULT)
        assert replay_error_deg(*tr.keyposes(), it.counts, it.times_s) < 2.0
        new += len(enc.encode_tracks(tr))
        old += len(enc.encode_tracks(choose_tracks(it.counts, it.times_s, TrackConfig(1.9, 4.0, chooser="count"))[0]))
        frames += len(it.counts)
    assert new < 0.99 * old and new / frames < 1.0


@pytest.mark.shared_data
def test_rate_chooser_on_people_the_priors_never_saw(msr_dir):
    """s04-s05, every action: the replay within 1.97 deg (so under 2.0 whatever the rounding), and kind 0x06 records
    at least 5 % smaller than the previous default's (count chooser at 1.9 deg / 4 deg, kind 0x05; measured 7.6 %:
    0.928 against 1.004 B/frame)."""
    from keyclone.library.evaluate import load_msr
    from keyclone.library.tracks import replay_error_deg

    items = [it for it in load_msr(msr_dir, log=lambda *a: None) if it.subject in (4, 5)]
    assert len(items) >= 80
    old = new = 0
    for it in items:
        tr, err = choose_tracks(it.counts, it.times_s, RATE)
        assert err <= 1.97 + 1e-9
        assert replay_error_deg(*tr.keyposes(), it.counts, it.times_s) < 2.0
        blob = enc.encode_tracks(tr, enc.KIND_TRACKS_RC3)
        assert same(enc.decode_tracks(blob), tr)
        new += len(blob)
        before = choose_tracks(it.counts, it.times_s, TrackConfig(1.9, 4.0, chooser="count"))[0]
        old += len(enc.encode_tracks(before, enc.KIND_TRACKS_RC2))
    assert new < 0.95 * old


@settings(max_examples=300, deadline=None)
@given(st.sampled_from([1, 7, 23, 46, 57, 100, 255]), st.data())
def test_value_range_check_is_its_reference_at_the_edges(quantum, data):
    """The vectorised check accepts and refuses exactly what the plain one does: values at, one inside and one
    past the range edges, first values at the grid's ends, and corrupt values near +-2**62 (no int64 wrap)."""
    lo = -(-(int(MIN_COUNTS.min()) - 2 * quantum) // quantum)
    hi = (int(MAX_COUNTS.max()) + 2 * quantum) // quantum
    top = 1 << enc._grid_bits(quantum)
    edge = st.sampled_from(
        [lo - 1, lo, lo + 1, hi - 1, hi, hi + 1, 0, -1, top - 1, top, 2**62, -(2**62), 2**62 // quantum + 1]
    )
    vals = tuple(
        np.array(data.draw(st.lists(st.one_of(edge, st.integers(lo, hi)), min_size=1, max_size=5)), dtype=np.int64)
        for _ in range(N_JOINTS)
    )
    tr = enc.Tracks(66667, 10, quantum, tuple(np.zeros(len(v), np.int64) for v in vals), vals)

    def outcome(f):
        try:
            f(tr, "x")
            return "ok"
        except InputError as e:
            return str(e)

    assert outcome(enc._checked) == outcome(enc._checked_reference)
