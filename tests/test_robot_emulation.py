"""Emulator (no sockets): goals, reordering, watchdog, session takeover, action buffering."""

from __future__ import annotations

import numpy as np
import pytest

from keyclone.errors import InputError
from keyclone.link.packet import Packet
from keyclone.robot.backends import BACKENDS, make_backend
from keyclone.robot.emulation import EmulationConfig, Emulator
from keyclone.robot.mock import MockBackend
from keyclone.robot.safety import SafetyConfig, SafetyLayer

BASE = np.array([2000, 1500, 2500, 1800, 2000, 1000])


def make(step=0, **cfg):
    b = MockBackend(BASE)
    b.connect()
    s = SafetyLayer(b, SafetyConfig(max_step_counts=step))
    return b, s, Emulator(s, EmulationConfig(**cfg))


def pk(seq, counts=None, session=1, action=1, ft=None, **kw):
    c = BASE + seq if counts is None else counts
    return Packet(
        session_id=session,
        seq=seq,
        send_time_us=0,
        action=action,
        frame_time_ms=seq * 50 if ft is None else ft,
        counts=tuple(int(v) for v in c),
        **kw,
    )


def test_each_newer_packet_becomes_a_goal_reached_by_the_next_frame():
    b, s, em = make()
    em.on_packet(pk(1), 0.0)
    b.update(10.0)  # every joint on its goal
    for seq in range(2, 8):
        c = BASE + np.array([30, -20, 40, 10, -10, 25]) * seq
        out, _ = em.on_packet(pk(seq, c), seq * 0.05)
        assert out.tolist() == c.tolist()
        b.update(em.frame_interval_s)  # one frame later the servos are there
        assert np.abs(b.read_positions() - c).max() <= 1
    assert em.frame_interval_s == pytest.approx(0.05, rel=0.05)


def test_reordered_older_packet_is_buffered_but_never_moves_the_arm():
    b, s, em = make()
    em.on_packet(pk(1), 0.0)
    em.on_packet(pk(3), 0.1)
    out, _ = em.on_packet(pk(2), 0.11)
    assert out is None and em.stats.late == 1 and em.stats.applied == 2
    assert b.goals.tolist() == (BASE + 3).tolist()
    em.on_packet(pk(4, end=True), 0.12)
    closed = em.on_tick(1.0)
    assert len(closed) == 1 and closed[0].counts.tolist() == [(BASE + k).tolist() for k in (1, 2, 3, 4)]
    assert closed[0].reason == "end"


def test_watchdog_holds_once_after_500_ms_of_silence_and_resumes():
    b, s, em = make()
    em.on_packet(pk(1), 0.0)
    em.on_tick(0.49)
    assert em.stats.holds == 0
    em.on_tick(0.51)
    em.on_tick(0.9)
    assert em.stats.holds == 1 and s.stats.by_source["hold"] == 1
    assert b.goals.tolist() == (BASE + 1).tolist()
    em.on_packet(pk(2), 1.0)
    em.on_tick(1.6)
    assert em.stats.holds == 2


def test_no_hold_before_any_packet():
    b, s, em = make()
    em.on_tick(10.0)
    assert em.stats.holds == 0 and b.n_commands == 0


def test_other_session_cannot_take_over_while_the_first_is_alive():
    b, s, em = make(session_takeover_s=1.0)
    em.on_packet(pk(1, session=1), 0.0)
    out, _ = em.on_packet(pk(1, BASE + 50, session=2), 0.5)
    assert out is None and em.stats.other_session == 1
    out, _ = em.on_packet(pk(5, BASE + 60, session=2), 2.0)  # session 1 silent for 2 s
    assert out is not None and em.session == 2


def test_actions_close_on_end_next_action_timeout_and_end_repeats_dedupe():
    b, s, em = make(action_timeout_s=2.0, end_grace_s=0.1)
    for seq in range(1, 5):
        em.on_packet(pk(seq, action=1, kp=seq in (1, 4), end=seq == 4), seq * 0.05)
    em.on_packet(pk(5, BASE + 4, action=1, ft=4 * 50, kp=True, end=True), 0.26)  # END repeat, same frame time
    assert em.on_tick(0.22) == []  # grace for reordered frames
    (a1,) = em.on_tick(0.4)
    assert a1.reason == "end" and a1.n_frames == 4 and a1.kp.tolist() == [True, False, False, True]
    assert a1.times_s.tolist() == [0.05, 0.1, 0.15, 0.2]
    em.on_packet(pk(6, action=2), 1.0)
    _, closed = em.on_packet(pk(7, action=3), 1.05)  # action 2's END was lost
    assert closed == []  # closing is left to the next tick, off the packet's path
    closed = em.on_tick(1.05)
    assert [c.action for c in closed] == [2] and closed[0].reason == "next_action"
    (a3,) = em.on_tick(3.1)
    assert a3.action == 3 and a3.reason == "timeout"
    _, closed = em.on_packet(pk(8, action=1), 3.2)  # a straggler of a closed action does not reopen it
    assert closed == [] and em.open_actions == 0


def test_action_zero_is_not_buffered_and_close_all():
    b, s, em = make()
    em.on_packet(pk(1, action=0), 0.0)
    em.on_packet(pk(2, action=5), 0.1)
    (a,) = em.close_all()
    assert a.action == 5 and a.reason == "stop"


def test_emulation_config_validation():
    with pytest.raises(ValueError):
        EmulationConfig(watchdog_ms=0)
    with pytest.raises(ValueError):
        EmulationConfig(min_frame_interval_ms=100, default_frame_interval_ms=50)


def test_make_backend():
    assert "mock" in BACKENDS
    b = make_backend("mock", max_speed_counts_per_s=1000.0)
    assert isinstance(b, MockBackend) and b.max_speed_counts_per_s == 1000.0
    with pytest.raises(InputError, match="mock, sim, dynamixel"):
        make_backend("nope")
    with pytest.raises(InputError, match="bad options"):
        make_backend("mock", wheels=3)


def test_mock_moves_at_commanded_speed_and_torque_off():
    b = MockBackend(BASE)
    b.connect()
    b.write_goals(BASE + 100, np.full(6, 500.0))
    b.update(0.1)
    assert (b.read_positions() - BASE).tolist() == [50] * 6
    b.update(1.0)
    assert (b.read_positions() - BASE).tolist() == [100] * 6
    b.disconnect(torque_off=True)
    assert not b.torque_on and b.disconnects == [True]
