"""The Dynamixel backend and servo scan, with the real dynamixel_sdk against a fake bus on a pty."""

from __future__ import annotations

import json
import random

import numpy as np
import pytest

pytest.importorskip("dynamixel_sdk")

from fake_servo_bus import SYNC_WRITE, FakeServo, FakeServoBus, crc16, stuff, unstuff  # noqa: E402
from keyclone.errors import HardwareError, InputError  # noqa: E402
from keyclone.kinematics.joints import JOINT_NAMES, SERVO_IDS  # noqa: E402
from keyclone.robot.dynamixel import DynamixelBackend, DynamixelConfig, JointServo, load_config, scan  # noqa: E402
from keyclone.robot.dynamixel.config import config_from_dict  # noqa: E402
from keyclone.robot.dynamixel.tables import MX28_P1, MX28_P2  # noqa: E402

MODEL = {1: 29, 2: 30}


def _servos(protocol, over=None):
    out = []
    for i in range(1, 7):
        kw = dict(model_number=MODEL[protocol])
        kw.update((over or {}).get(i, {}))
        out.append(FakeServo(i, **kw))
    return out


# generous status timeouts (2 x 100 ms + 2 ms, the longest): the bus thread shares 2 busy cores in CI
LATENCY_MS = 100.0


def _backend(bus, protocol, **cfg):
    cfg.setdefault("latency_timer_ms", LATENCY_MS)
    return DynamixelBackend(config=DynamixelConfig(port=bus.port, protocol=protocol, **cfg))


# -- the fake bus itself ----------------------------------------------------------------------
def test_crc16_matches_the_sdk_table():
    from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler

    rng = random.Random(5)
    ph = Protocol2PacketHandler()
    for _ in range(50):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))
        assert crc16(data) == ph.updateCRC(0, list(data), len(data))


def test_byte_stuffing_round_trip():
    raw = bytes([0x55, 0x00, 0xFF, 0xFF, 0xFD, 0x10])
    s = stuff(raw)
    assert s == bytes([0x55, 0x00, 0xFF, 0xFF, 0xFD, 0xFD, 0x10])
    assert unstuff(s) == raw


# -- scan ------------------------------------------------------------------------------------
@pytest.mark.parametrize("protocol", [1, 2])
def test_scan_lists_what_answers(protocol):
    servos = [s for s in _servos(protocol) if s.servo_id != 4]
    servos[0].model_number = 311
    with FakeServoBus(protocol, servos) as bus:
        found = scan(bus.port, 1000000, protocol, ids=range(0, 8), latency_timer_ms=LATENCY_MS)
    assert [r.servo_id for r in found] == [1, 2, 3, 5, 6]
    assert found[0].model_number == 311 and found[0].model_name == "MX-64(2.0)"
    assert all(r.model_name.startswith("MX-28") for r in found[1:])
    assert all(r.firmware == 41 for r in found)


def test_scan_bad_port_is_hardware_error(tmp_path):
    with pytest.raises(HardwareError, match="cannot open servo port"):
        scan(str(tmp_path / "no-such-tty"), 1000000, 1, ids=[1])


# -- normal operation ------------------------------------------------------------------------
@pytest.mark.parametrize("protocol", [1, 2])
def test_connect_write_read(protocol):
    servos = _servos(protocol)
    with FakeServoBus(protocol, servos) as bus:
        b = _backend(bus, protocol)
        b.connect()
        assert all(s.torque(protocol) == 1 for s in servos)
        np.testing.assert_array_equal(b.read_positions(), [2048] * 6)
        n_sync = sum(1 for p in bus.packets if p[1] == SYNC_WRITE)
        goals = np.array([2100, 2000, 2300, 1900, 2600, 1500])
        b.write_goals(goals, np.full(6, 500.0))
        measured = b.read_positions()  # a round trip: the bus has handled the sync write before it
        syncs = [p for p in bus.packets if p[1] == SYNC_WRITE]
        assert len(syncs) == n_sync + 1  # the six goals + speeds in ONE sync write
        by_id = {s.servo_id: s for s in servos}
        table = MX28_P1 if protocol == 1 else MX28_P2
        for name, g in zip(JOINT_NAMES, goals):
            s = by_id[int(SERVO_IDS[JOINT_NAMES.index(name)])]
            assert s.goal(protocol) == g
            assert s.speed(protocol) == table.counts_per_s_to_raw(500.0)
        np.testing.assert_array_equal(measured, goals)
        b.disconnect(torque_off=True)
        assert all(s.torque(protocol) == 0 for s in servos)


def test_speed_units():
    assert MX28_P1.counts_per_s_to_raw(500.0) == round(500 * 60 / 4096 / 0.114)
    assert MX28_P2.counts_per_s_to_raw(500.0) == round(500 * 60 / 4096 / 0.229)
    assert MX28_P1.counts_per_s_to_raw(0.0) == 1  # never 0 (= no speed control on an MX-28)
    assert MX28_P1.counts_per_s_to_raw(1e9) == 1023


def test_direction_and_offset_map_counts_to_raw():
    joints = tuple(
        JointServo(n, int(i), direction=-1 if n == "l_elbow" else 1, offset_counts=10 if n == "l_elbow" else 0)
        for n, i in zip(JOINT_NAMES, SERVO_IDS)
    )
    servos = _servos(1)
    with FakeServoBus(1, servos) as bus:
        b = DynamixelBackend(
            config=DynamixelConfig(port=bus.port, protocol=1, joints=joints, latency_timer_ms=LATENCY_MS)
        )
        b.connect()
        goals = np.array([2148, 2048, 2048, 2048, 2048, 2048])
        b.write_goals(goals)
        measured = b.read_positions()
        l_elbow = {s.servo_id: s for s in servos}[6]
        assert l_elbow.goal(1) == 2048 - 100 + 10
        assert measured[0] == 2148
        b.disconnect()


# -- faults ----------------------------------------------------------------------------------
@pytest.mark.parametrize("protocol", [1, 2])
def test_missing_servo_names_the_id(protocol):
    servos = [s for s in _servos(protocol) if s.servo_id != 3]
    with FakeServoBus(protocol, servos) as bus:
        b = _backend(bus, protocol)
        with pytest.raises(HardwareError, match=r"servo ID 3 \(r_shoulder_roll\).*no valid answer to ping.*power"):
            b.connect()
        assert not b.connected
        assert all(s.torque(protocol) == 0 for s in servos)  # torque never enabled


def test_wrong_model_number():
    servos = _servos(1, {2: {"model_number": 12}})
    with FakeServoBus(1, servos) as bus:
        with pytest.raises(HardwareError, match=r"servo ID 2 .*model number 12 \(AX-12A\), expected 29"):
            _backend(bus, 1).connect()


def test_protocol_mismatch_model_is_refused():
    with FakeServoBus(2, _servos(2)) as bus:  # MX-28(2.0) firmware, config says MX-28 on 2.0: fine
        _backend(bus, 2).connect()
    servos = _servos(1, {i: {"model_number": 30} for i in range(1, 7)})
    with FakeServoBus(1, servos) as bus:
        with pytest.raises(HardwareError, match="expected 29"):
            _backend(bus, 1).connect()


def test_p1_overload_bit_turns_torque_off():
    servos = _servos(1)
    with FakeServoBus(1, servos) as bus:
        b = _backend(bus, 1)
        b.connect()
        servos[4].error = 1 << 5  # ID 5 = r_elbow reports overload
        with pytest.raises(HardwareError, match=r"servo ID 5 \(r_elbow\).*overload.*torque off"):
            b.read_positions()
        assert all(s.torque(1) == 0 for s in servos)
        assert not b.connected


def test_p1_angle_limit_bit_holds_position():
    servos = _servos(1)
    with FakeServoBus(1, servos) as bus:
        b = _backend(bus, 1)
        b.connect()
        b.write_goals(np.array([2100, 2000, 2300, 1900, 2600, 1500]))
        b.read_positions()
        servos[0].error = 1 << 1
        servos[0].follow = False
        with pytest.raises(HardwareError, match=r"servo ID 1 .*angle limit.*holding the last good position"):
            b.read_positions()
        assert all(s.torque(1) == 1 for s in servos)


def test_p2_hardware_alert_is_named():
    servos = _servos(2)
    with FakeServoBus(2, servos) as bus:
        b = _backend(bus, 2)
        b.connect()
        servos[1].error = 0x80
        servos[1].hw_error = 1 << 2  # overheating
        with pytest.raises(HardwareError, match=r"servo ID 2 \(l_shoulder_pitch\).*overheating.*torque off"):
            b.read_positions()


@pytest.mark.parametrize("protocol", [1, 2])
def test_timeout_mid_run_names_the_id_and_holds(protocol):
    servos = _servos(protocol)
    with FakeServoBus(protocol, servos) as bus:
        b = _backend(bus, protocol, retries=0)
        b.connect()
        servos[5].silent_after = servos[5].answers  # ID 6 goes quiet now
        with pytest.raises(HardwareError, match=r"servo ID 6 \(l_elbow\).*no valid answer"):
            b.read_positions()
        assert not b.connected


def test_corrupt_checksum_is_an_error():
    servos = _servos(1, {4: {"corrupt": True}})
    with FakeServoBus(1, servos) as bus:
        with pytest.raises(HardwareError, match=r"servo ID 4 .*no valid answer"):
            _backend(bus, 1).connect()


def test_safe_state_torque_off_config():
    servos = _servos(1)
    with FakeServoBus(1, servos) as bus:
        b = _backend(bus, 1, safe_state="torque_off", retries=0)
        b.connect()
        servos[2].silent_after = servos[2].answers
        with pytest.raises(HardwareError, match="torque off"):
            b.read_positions()
        assert [s.torque(1) for s in servos if s.servo_id != 3] == [0] * 5


# -- config ----------------------------------------------------------------------------------
def test_config_json_and_toml(tmp_path):
    j = tmp_path / "servos.json"
    j.write_text(
        json.dumps(
            {
                "port": "/dev/ttyUSB1",
                "baud": 57600,
                "protocol": 2,
                "joints": {"l_elbow": {"id": 16, "direction": -1, "offset_counts": 12}},
            }
        )
    )
    c = load_config(j)
    assert (c.port, c.baud, c.protocol) == ("/dev/ttyUSB1", 57600, 2)
    assert c.joints[0] == JointServo("l_elbow", 16, -1, 12)
    assert c.ids[1:] == tuple(int(i) for i in SERVO_IDS[1:])
    t = tmp_path / "servos.toml"
    t.write_text('port = "/dev/ttyACM0"\nprotocol = 1\n[joints.r_elbow]\nid = 15\n')
    c2 = load_config(t)
    assert c2.port == "/dev/ttyACM0" and c2.joints[3].servo_id == 15


@pytest.mark.parametrize(
    "text,match",
    [
        ('{"baud": 12345}', "baud"),
        ('{"protocol": 3}', "protocol"),
        ('{"joints": {"l_knee": {"id": 1}}}', "unknown joint"),
        ('{"joints": {"l_elbow": {"id": 1}}}', "distinct"),
        ('{"joints": {"l_elbow": {"id": 7, "direction": 2}}}', "direction"),
        ('{"colour": 1}', "unknown setting"),
        ('{"port": ', "not valid JSON"),
    ],
)
def test_bad_config_is_input_error(tmp_path, text, match):
    p = tmp_path / "c.json"
    p.write_text(text)
    with pytest.raises(InputError, match=match):
        load_config(p)


def test_missing_config_file(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_config(tmp_path / "nope.toml")
    with pytest.raises(InputError):
        config_from_dict([1, 2])


def test_make_backend_finds_dynamixel():
    from keyclone.robot.backends import make_backend

    b = make_backend("dynamixel", port="/dev/null-not-a-tty")
    assert isinstance(b, DynamixelBackend) and b.config.port == "/dev/null-not-a-tty"


def test_servos_read_for_calibration(capsys):
    from keyclone.cli.main import main

    servos = _servos(2)
    for s in servos:
        s.position = 2048 + 10 * s.servo_id
    with FakeServoBus(2, servos) as bus:
        for s in servos:
            s.init_memory(2)
        assert main(["servos", "read", "--port", bus.port, "--protocol", "2", "--json", "--latency-ms", "40"]) == 0
        rows = json.loads(capsys.readouterr().out)
        assert [r["joint"] for r in rows] == list(JOINT_NAMES)
        by = {r["servo_id"]: r for r in rows}
        assert by[6]["raw"] == 2108 and by[6]["offset_if_reference_pose"] == 60
        assert all(s.torque(2) == 0 for s in servos)  # never switched on
        assert all(p[1] != 0x83 for p in bus.packets)  # no sync write either


@pytest.mark.parametrize("protocol,match", [(1, "wheel mode"), (2, "operating mode 1, expected 3")])
def test_servo_not_in_position_control_is_refused(protocol, match):
    servos = _servos(protocol, {4: {"joint_mode": False}})
    with FakeServoBus(protocol, servos) as bus:
        with pytest.raises(HardwareError, match=r"servo ID 4 \(l_shoulder_roll\).*" + match):
            _backend(bus, protocol).connect()
    assert all(s.torque(protocol) == 0 for s in servos)


@pytest.mark.parametrize("protocol", [1, 2])
def test_positions_come_from_one_bulk_read(protocol):
    from fake_servo_bus import BULK_READ, READ

    servos = _servos(protocol)
    with FakeServoBus(protocol, servos) as bus:
        b = _backend(bus, protocol)
        b.connect()
        b.write_goals(np.array([2100, 2000, 2300, 1900, 2600, 1500]))
        b.read_positions()  # a round trip: the sync write has been handled before it
        n0 = len(bus.packets)
        pos = b.read_positions()
        new = bus.packets[n0:]
        assert [p[1] for p in new] == [BULK_READ]  # one instruction packet, six status packets back
        np.testing.assert_array_equal(pos, [2100, 2000, 2300, 1900, 2600, 1500])
        # a servo gone quiet: the bulk read fails, single reads name it
        servos[2].silent_after = servos[2].answers
        with pytest.raises(HardwareError, match=r"servo ID 3 \(r_shoulder_roll\).*no valid answer"):
            b.read_positions()
        assert any(p[1] == READ for p in bus.packets[n0:])
