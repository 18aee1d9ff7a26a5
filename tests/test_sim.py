"""The MuJoCo backend: model matches the joint table, servos move at the commanded speed."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from keyclone.kinematics import joints as J  # noqa: E402
from keyclone.robot.backend import NotConnectedError  # noqa: E402
from keyclone.robot.safety import SafetyLayer  # noqa: E402
from keyclone.robot.sim import (  # noqa: E402
    MX28_MAX_SPEED_COUNTS_PER_S,
    SimBackend,
    counts_to_radians,
    radians_to_counts_float,
)


@pytest.fixture()
def sim():
    b = SimBackend()
    b.connect()
    yield b
    b.disconnect()


def test_joint_ranges_are_table6_through_the_joint_table(sim):
    for j in J.JOINTS:
        i = J.joint_index(j.name)
        ends = counts_to_radians(np.array([[j.min_count] * 6, [j.max_count] * 6]))[:, i]
        lo, hi = sim.model.joint(j.name).range
        assert lo == pytest.approx(min(ends), abs=2e-6), j.name
        assert hi == pytest.approx(max(ends), abs=2e-6), j.name


def test_counts_radians_round_trip_uses_signs():
    c = np.array([1300, 512, 4095, 2700, 3584, 0])
    rad = counts_to_radians(c)
    # l_shoulder_roll has sign -1: fewer counts = more abduction (positive angle)
    assert rad[1] > 0 and rad[4] > 0
    np.testing.assert_allclose(radians_to_counts_float(rad), c, atol=1e-9)


def test_starts_at_rest_and_reads_counts(sim):
    pos = sim.read_positions()
    assert pos.dtype == np.int64 and pos.shape == (6,)
    assert np.all(np.abs(pos - 2048) <= 3)


def test_reaches_goal_and_holds(sim):
    goal = np.array([2500, 1800, 3000, 1600, 2600, 1200])
    sim.write_goals(goal, np.full(6, 800.0))
    for _ in range(200):
        sim.update(0.02)
    err = sim.read_positions() - goal
    # gravity droop of a proportional servo plus 0.33 deg backlash: below 1 deg
    assert np.all(np.abs(err) * J.DEG_PER_COUNT < 1.0), err


def test_moves_at_commanded_speed(sim):
    goal = np.full(6, 2048)
    goal[2] = 2048 + 1000  # left shoulder pitch forward
    sim.write_goals(goal, np.array([300.0] * 6))
    p0 = sim.read_positions()[2]
    for _ in range(50):  # 1 s: well inside the move (1000 counts at 300 c/s = 3.3 s)
        sim.update(0.02)
    p1 = sim.read_positions()[2]
    for _ in range(50):
        sim.update(0.02)
    p2 = sim.read_positions()[2]
    assert 250 <= p2 - p1 <= 350  # ~300 counts in the second second
    assert p1 - p0 > 200


def test_speed_is_capped_at_no_load_speed(sim):
    goal = np.full(6, 2048)
    goal[5] = 100  # right shoulder pitch far forward (sign -1)
    sim.write_goals(goal, None)
    p0 = sim.read_positions()[5]
    sim.update(0.1)
    p1 = sim.read_positions()[5]
    assert abs(p1 - p0) <= MX28_MAX_SPEED_COUNTS_PER_S * 0.1 + 5


def test_torque_off_lets_a_raised_arm_fall():
    b = SimBackend(initial_counts=[2048, 2048, 2048 + 1024, 2048, 2048, 2048])  # left arm forward 90 deg
    b.connect()
    b.write_goals(np.array([2048, 2048, 3072, 2048, 2048, 2048]))
    for _ in range(20):
        b.update(0.02)
    held = b.read_positions()[2]
    b.set_torque(False)
    for _ in range(50):
        b.update(0.02)
    assert held - b.read_positions()[2] > 100
    b.disconnect(torque_off=True)


def test_safety_layer_in_front_of_sim(sim):
    s = SafetyLayer(sim)
    sent = s.command([np.nan, -100, 5000, 2048, 2048, 2048], source="replay")
    assert J.within_limits(sent)


def test_not_connected_raises():
    b = SimBackend()
    with pytest.raises(NotConnectedError):
        b.read_positions()


def test_bad_model_path_is_input_error(tmp_path):
    from keyclone.errors import InputError

    p = tmp_path / "bad.xml"
    p.write_text("<mujoco><worldbody><geom type='nonsense'/></worldbody></mujoco>")
    with pytest.raises(InputError):
        SimBackend(model_path=p).connect()
    with pytest.raises(InputError):
        SimBackend(model_path=tmp_path / "missing.xml").connect()


def test_no_load_speed_constant():
    assert MX28_MAX_SPEED_COUNTS_PER_S == pytest.approx(55 * 4096 / 60)
    assert math.isclose(J.DEG_PER_COUNT, 360 / 4096)


def test_update_keeps_time_with_any_period(sim):
    for _ in range(100):
        sim.update(0.005)  # 2.5 physics steps each: the remainder carries over
    assert sim.time_s == pytest.approx(0.5, abs=0.0021)
    sim.update(0.0)
    assert sim.time_s == pytest.approx(0.5, abs=0.0021)
