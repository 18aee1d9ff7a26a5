"""Track records: kind 0x01 round-trips exactly, corrupt bytes are errors, the format is frozen."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from keyclone.errors import InputError
from keyclone.kinematics.joints import MAX_COUNTS, MIN_COUNTS, N_JOINTS, within_limits
from keyclone.library import encoding as enc
from keyclone.library.tracks import TrackConfig, choose_tracks, replay_error_deg
from test_library_store import demo_motion

DEFAULT = TrackConfig()  # 4-deg grid, 1.97 deg


@st.composite
def track_sets(draw):
    quantum = draw(st.sampled_from([1, 7, 23, 46, 46, 46, 100, 255]))
    period = draw(st.one_of(st.sampled_from(enc.PERIODS_US), st.integers(1, 2**32 - 1)))
    last = draw(st.one_of(st.integers(0, 60), st.integers(61, 3000)))
    bottom = -(-int(MIN_COUNTS.min()) // quantum)  # values a decoder accepts: inside the motor range
    top = min((1 << enc.grid_bits(quantum)) - 1, int(MAX_COUNTS.max()) // quantum)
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
@given(track_sets())
def test_round_trip_is_exact(tr):
    blob = enc.encode_tracks(tr)
    assert enc.blob_kind(blob) == enc.KIND_TRACKS
    assert same(enc.decode_tracks(blob), tr)


@settings(max_examples=80, deadline=None)
@given(track_sets())
def test_extra_or_missing_bytes_never_give_the_same_action(tr):
    blob = enc.encode_tracks(tr)
    for bad in (blob + b"\x00", blob + b"\x5a\x00", blob + b"\x01"):
        with pytest.raises(InputError):
            enc.decode_tracks(bad)
    for cut in sorted(set(np.linspace(1, len(blob) - 1, 12).astype(int))) if len(blob) > 1 else ():
        try:
            got = enc.decode_tracks(blob[:cut])
        except InputError:
            continue
        assert not same(got, tr)


def test_wrong_kinds_are_refused_and_group_records_round_trip():
    tr, _ = choose_tracks(*demo_motion(2), DEFAULT)
    blob = enc.encode_tracks(tr)
    with pytest.raises(InputError, match="corrupt"):
        enc.decode_tracks(blob + b"\x00")
    with pytest.raises(InputError, match="not a track record"):
        enc.decode_tracks(b"\x02" + blob[1:])
    for first in (0x00, 0x03, 0x05, 0x06, 0xF4):  # kinds this format does not have
        with pytest.raises(InputError, match=f"unknown kind 0x{first:02x}"):
            enc.blob_kind(bytes([first]) + blob[1:])
    g = enc.encode_groups(np.array([3, 0, 300]), np.array([133, 2000]))
    assert enc.blob_kind(g) == enc.KIND_GROUPS and g.hex() == "0203" + "0300ac02" + "8501d00f"
    gids, iv = enc.decode_groups(g)
    assert gids.tolist() == [3, 0, 300] and iv.tolist() == [133, 2000]
    with pytest.raises(InputError, match="corrupt"):
        enc.decode_groups(g + b"\x00")


def test_random_corruption_never_leaves_table6_or_raises_otherwise():
    rng = np.random.default_rng(1)
    tr, _ = choose_tracks(*demo_motion(1), DEFAULT)
    blob = enc.encode_tracks(tr)
    decoded = 0
    for _ in range(300):
        b = bytearray(blob)
        for _ in range(rng.integers(1, 4)):
            b[rng.integers(1, len(b))] = rng.integers(256)
        try:
            kp, _ = enc.decode_tracks(bytes(b)).keyposes()
        except InputError:
            continue
        decoded += 1
        assert within_limits(kp)
    assert decoded < 300


# frozen bytes: these must keep decoding to the same tracks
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
GOLDEN_01 = "0101142e258c882bf2c9f5af3b294291d662d215ddad"


def test_golden_record_is_written_and_read_byte_for_byte():
    assert enc.encode_tracks(GOLDEN_TRACKS).hex() == GOLDEN_01
    assert same(enc.decode_tracks(bytes.fromhex(GOLDEN_01)), GOLDEN_TRACKS)


@pytest.mark.parametrize("big", [4096 + 10, 2**40, 2**62])
def test_values_beyond_the_motor_range_are_refused(big):
    frames = tuple(np.array([0, 5]) for _ in range(N_JOINTS))
    values = tuple(np.array(v) for v in [(2048, big)] + [(2048, 2048)] * 5)
    blob = enc.encode_tracks(enc.Tracks(66667, 5, 1, frames, values))
    with pytest.raises(InputError, match="action record is corrupt"):
        enc.decode_tracks(blob, "x")
    ok = tuple(np.array(v) for v in [(2048, 3000)] + [(2048, 2048)] * 5)  # the same record in range decodes
    assert enc.decode_tracks(enc.encode_tracks(enc.Tracks(66667, 5, 1, frames, ok))).values[0].tolist() == [2048, 3000]


@pytest.mark.parametrize("quantum", [1, 46, 255])
def test_the_value_check_stops_two_grid_steps_past_table6(quantum):
    hi = (int(MAX_COUNTS.max()) + 2 * quantum) // quantum
    lo = -(-(int(MIN_COUNTS.min()) - 2 * quantum) // quantum)
    frames = tuple(np.array([0, 5]) for _ in range(N_JOINTS))
    for v, fine in ((hi, True), (hi + 1, False), (lo, True), (lo - 1, False)):
        vals = tuple(np.array([0, v]) for _ in range(N_JOINTS))
        blob = enc.encode_tracks(enc.Tracks(66667, 5, quantum, frames, vals))
        if fine:
            assert enc.decode_tracks(blob).values[0][-1] == v
        else:
            with pytest.raises(InputError, match="far outside"):
                enc.decode_tracks(blob)


def test_default_is_4_deg_at_1_97_deg():
    assert (DEFAULT.quantum_deg, DEFAULT.max_error_deg, DEFAULT.max_segment_frames) == (4.0, 1.97, 48)


@pytest.mark.shared_data
def test_default_tracks_on_real_people(msr_dir):
    """Every MSR action's replay under 2.0 deg (the bound, 1.97, is on the per-joint tracks; rounding adds up to
    ~0.01) and the records under 1.5 B a demonstration frame (measured 1.32)."""
    from keyclone.bench.dedupe import load_msr

    items = load_msr(msr_dir, log=lambda *a: None)
    nbytes = frames = 0
    for it in items:
        tr, _ = choose_tracks(it.counts, it.times_s, DEFAULT)
        assert replay_error_deg(*tr.keyposes(), it.counts, it.times_s) < 2.0
        blob = enc.encode_tracks(tr)
        assert same(enc.decode_tracks(blob), tr)
        nbytes += len(blob)
        frames += len(it.counts)
    assert len(items) >= 250 and nbytes / frames < 1.5
