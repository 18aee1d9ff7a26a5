"""SafetyLayer: no command outside Table 6, whatever the input (packets, library rows, NaN)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from keyclone.kinematics.joints import MAX_COUNTS, MIN_COUNTS, N_JOINTS, within_limits
from keyclone.link.packet import PACKET_BYTES, Packet
from keyclone.link.receiver import PacketReceiver
from keyclone.link.sender import PacketSender
from keyclone.robot.emulation import Emulator
from keyclone.robot.mock import MockBackend
from keyclone.robot.safety import CommandLog, SafetyConfig, SafetyLayer, sanitize_fast

KEY = b"k" * 32
anything = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(2**63), 2**63 - 1).map(float),
    st.sampled_from([np.nan, np.inf, -np.inf, -1.0, 4096.0, 1e300, -1e300, 0.5, 2047.5, 2048.5]),
)
goals = st.lists(anything, min_size=6, max_size=6)


def sanitize_reference(counts, ref, max_step_counts: int) -> tuple[np.ndarray, int, int, int]:
    """Plain numpy statement of the rule (the oracle for ``sanitize_fast``).

    ``ref`` = last safe command (6 ints within limits). Returns
    ``(int64 counts, n_nonfinite, n_clamped, n_step_limited)``.
    """
    c = np.asarray(counts, dtype=np.float64).reshape(-1)
    ref = np.asarray(ref, dtype=np.float64)
    bad = ~np.isfinite(c)
    c = np.where(bad, ref, c)
    r = np.rint(c)
    out = np.clip(r, MIN_COUNTS, MAX_COUNTS)
    clamped = out != r
    limited = np.zeros(N_JOINTS, dtype=bool)
    if max_step_counts > 0:
        lo, hi = ref - max_step_counts, ref + max_step_counts
        limited = (out < lo) | (out > hi)
        out = np.clip(np.clip(out, lo, hi), MIN_COUNTS, MAX_COUNTS)
    return out.astype(np.int64), int(bad.sum()), int(clamped.sum()), int(limited.sum())


def layer(step=400, initial=None):
    b = MockBackend(initial)
    b.connect()
    return b, SafetyLayer(b, SafetyConfig(max_step_counts=step))


def assert_all_within(backend: MockBackend):
    assert backend.violations == 0
    for cmd in backend.commands:
        assert within_limits(cmd.counts) and cmd.counts.dtype == np.int64
        if cmd.speeds_counts_per_s is not None:
            assert np.all(np.isfinite(cmd.speeds_counts_per_s)) and np.all(cmd.speeds_counts_per_s > 0)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(goals, min_size=1, max_size=20),
    st.integers(0, 800),
    st.lists(st.one_of(st.none(), goals), min_size=20, max_size=20),
)
def test_no_command_outside_limits_and_steps_bounded(seq, step, speeds):
    b, s = layer(step)
    prev = None
    for g, sp in zip(seq, speeds):
        out = s.command(g, sp, source="emulate")
        assert within_limits(out)
        if step and prev is not None:
            assert np.max(np.abs(out - prev)) <= step
        prev = out
    assert_all_within(b)
    assert s.stats.commands == len(seq)


@settings(max_examples=500, deadline=None)
@given(goals, st.lists(st.integers(0, 4095), min_size=6, max_size=6), st.integers(0, 800))
def test_fast_sanitize_matches_numpy_reference(g, ref, step):
    ref = np.clip(ref, MIN_COUNTS, MAX_COUNTS).tolist()
    fast = sanitize_fast([float(v) for v in g], ref, step)
    ref_out = sanitize_reference(g, ref, step)
    assert fast[0] == ref_out[0].tolist() and fast[1:] == ref_out[1:]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.lists(st.integers(-(2**40), 2**40), min_size=6, max_size=6), min_size=1, max_size=30))
def test_corrupt_library_rows_replayed_never_leave_limits(rows):
    """Whatever a (corrupt) library row decodes to, a replay through the layer stays inside Table 6."""
    b, s = layer()
    for r in rows:
        s.command_arriving_in(np.array(r, dtype=np.int64), 0.1, source="replay")
        s.command(np.array(r, dtype=np.float64) * 0.5, None, source="replay")
    assert_all_within(b)


@settings(max_examples=100, deadline=None)
@given(
    st.lists(
        st.one_of(
            st.binary(min_size=0, max_size=100),
            st.lists(st.integers(0, 4095), min_size=6, max_size=6),
        ),
        min_size=1,
        max_size=60,
    ),
    st.integers(0, 2**32 - 1),
)
def test_arbitrary_packets_through_receiver_and_emulator(items, session):
    """Random datagrams and validly signed packets with any counts: only limits-respecting commands."""
    b, s = layer()
    rx, em, tx = PacketReceiver(KEY), Emulator(s), PacketSender(KEY, ("127.0.0.1", 9), session_id=session)
    assert tx.on_reply(rx.answer(tx.hello()))  # the handshake, without the network
    codec = tx.codec
    tx.close()
    seq, t = 1, 0.0
    for it in items:
        if isinstance(it, bytes):
            data = it
        else:
            data = codec.encode(
                Packet(session_id=session, seq=seq, send_time_us=0, action=1, frame_time_ms=seq * 66, counts=tuple(it))
            )
            seq += 1
        p = rx.accept(data)
        t += 0.03
        if p is not None:
            em.on_packet(p, t)
        em.on_tick(t)
        b.update(0.03)
    assert_all_within(b)
    assert em.stats.applied == seq - 1 == rx.stats.accepted


def test_nonfinite_replaced_by_last_safe_goal_and_counted():
    b, s = layer(step=0)
    s.command([2000, 1500, 2500, 1800, 2000, 1000], source="emulate")
    out = s.command([np.nan, np.inf, -np.inf, 1e12, -5, 2100], source="emulate")
    assert out[:3].tolist() == [2000, 1500, 2500]
    assert out[3] == MAX_COUNTS[3] and out[4] == MIN_COUNTS[4] and out[5] == min(2100, MAX_COUNTS[5])
    assert s.stats.nonfinite_values == 3 and s.stats.clamped_values >= 3


def test_first_command_steps_from_the_measured_position():
    b, s = layer(step=100, initial=[2000, 1500, 2500, 1800, 2000, 1000])
    out = s.command([3000, 512, 4095, 1024, 3584, 0], source="emulate")
    assert out.tolist() == [2100, 1400, 2600, 1700, 2100, 900]
    assert s.stats.step_limited_values == 6


def test_speed_arrives_in_duration_and_caps():
    b, s = layer(step=0)
    s.command([2000, 1500, 2500, 1800, 2000, 1000], source="emulate")
    b.update(10.0)  # every joint on its goal
    s.command_arriving_in([2100, 1500, 2800, 1800, 2000, 1000], 0.1, source="emulate")
    sp = b.commands[-1].speeds_counts_per_s
    assert (
        sp[0] == pytest.approx(1000.0) and sp[2] == pytest.approx(3000.0) and sp[1] == s.config.min_speed_counts_per_s
    )
    b.update(0.1)
    assert b.read_positions().tolist() == [2100, 1500, 2800, 1800, 2000, 1000]
    s.command([2000, 1500, 2500, 1800, 2000, 1000], [np.nan, -50.0, 1e9, 0, 1, 2], source="emulate")
    sp = b.commands[-1].speeds_counts_per_s
    assert sp[0] == s.config.max_speed_counts_per_s and sp[1] == 50.0 and sp[2] == s.config.max_speed_counts_per_s
    with pytest.raises(ValueError):
        s.command_arriving_in([2000] * 6, 0.0, source="emulate")


def test_bad_source_and_shape_rejected():
    b, s = layer()
    with pytest.raises(ValueError):
        s.command([2000] * 6, source="hack")
    with pytest.raises(ValueError):
        s.command([2000] * 5, source="emulate")
    assert b.n_commands == 0


def test_hold_repeats_last_or_measured(tmp_path):
    b, s = layer(step=0)
    log = CommandLog(tmp_path / "c.jsonl")
    s.log = log
    assert s.hold().tolist() == b.read_positions().tolist()
    s.command([2100, 1500, 2500, 1800, 2000, 1000], source="emulate", extra={"seq": 9, "source": "x"})
    assert s.hold(extra={"reason": "watchdog"}).tolist() == [2100, 1500, 2500, 1800, 2000, 1000]
    log.close()
    lines = [json.loads(x) for x in (tmp_path / "c.jsonl").read_text().splitlines()]
    assert [x["source"] for x in lines] == ["hold", "emulate", "hold"]
    assert lines[1]["seq"] == 9 and lines[2]["reason"] == "watchdog" and len(lines[1]["counts"]) == 6
    assert all(isinstance(x["t"], float) for x in lines)


def test_mock_counts_violations_when_bypassed():
    b = MockBackend()
    b.connect()
    b.write_goals(np.array([0, 0, 0, 0, 0, 0]))  # l_elbow 0 < 1300: outside Table 6
    b.write_goals(np.array([2000.5] * 6))
    assert b.violations == 2 and b.n_commands == 0
    assert PACKET_BYTES == 64


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.integers(0, 4095), min_size=6, max_size=6),
    st.sampled_from(["emulate", "hold", "replay"]),
    st.dictionaries(
        st.text(max_size=8),
        st.one_of(st.integers(-(2**40), 2**40), st.text(max_size=10), st.booleans(), st.floats(allow_nan=False)),
        max_size=4,
    ),
    st.floats(0, 1e6),
)
def test_command_log_lines_are_json(tmp_path_factory, counts, source, extra, t):
    path = tmp_path_factory.mktemp("log") / "c.jsonl"
    log = CommandLog(path)
    log.write(counts, source, t=t, extra=extra)
    log.close()
    rec = json.loads(path.read_text())
    assert rec["counts"] == counts and rec["source"] == source and rec["t"] == round(t, 6)
    for k, v in extra.items():
        if k not in ("t", "counts", "source"):
            assert rec[k] == v


def test_log_says_when_the_layer_changed_a_goal(tmp_path):
    b, s = layer(step=100, initial=[2000, 1500, 2500, 1800, 2000, 1000])
    s.log = CommandLog(tmp_path / "c.jsonl")
    s.command([2050, 1500, 2500, 1800, 2000, 1000], source="emulate")
    s.command([2500, 1500, 2500, 1800, 2000, 1000], source="emulate")  # step-limited
    s.command([2150, 1500, 2500, 1800, 2000, np.nan], source="emulate")  # NaN held
    s.log.close()
    lines = [json.loads(x) for x in (tmp_path / "c.jsonl").read_text().splitlines()]
    assert "adjusted" not in lines[0]
    assert lines[1]["adjusted"] == {"nonfinite": 0, "clamped": 0, "step_limited": 1} and lines[1]["counts"][0] == 2150
    assert lines[2]["adjusted"]["nonfinite"] == 1 and lines[2]["counts"][5] == 1000
