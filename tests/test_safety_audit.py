"""Safety and robustness audit: each test pins a way the robot side could fail unsafely.

What is checked here: a hardware failure in the middle of a run is reported as itself
(not hidden by a later error) and the robot still stops cleanly; a calibrated servo
offset/direction never turns an in-limits goal into a raw goal outside the servo's
range or the joint's limits; sources reject absurd coordinates with file and line.
"""

from __future__ import annotations

import os
import threading

import numpy as np
import pytest

from keyclone.errors import HardwareError
from keyclone.link.sender import PacketSender
from keyclone.robot.mock import MockBackend
from keyclone.robot.server import RobotConfig, RobotServer

KEY = os.urandom(32)
BASE = np.array([2000, 1500, 2500, 1800, 2000, 1000])


class FailingBackend(MockBackend):
    """Like DynamixelBackend on a bus error: puts itself in a safe state (closed) and raises."""

    name = "failing"

    def __init__(self, fail_on_write: int):
        super().__init__(BASE)
        self.fail_on_write = fail_on_write
        self.writes = 0

    def write_goals(self, counts, speeds_counts_per_s=None):
        self.writes += 1
        if self.writes == self.fail_on_write:
            self._connected = False  # the real backend closes the port in _safe_state
            raise HardwareError("servo ID 3 (r_shoulder_roll): reports overload [robot safe state: torque off]")
        super().write_goals(counts, speeds_counts_per_s)


def test_hardware_error_mid_run_is_reported_as_itself_and_stop_is_clean(tmp_path):
    backend = FailingBackend(fail_on_write=3)
    cfg = RobotConfig(
        listen=("127.0.0.1", 0),
        key=KEY,
        events_path=str(tmp_path / "ev.jsonl"),
        log_commands=str(tmp_path / "cmd.jsonl"),
    )
    srv = RobotServer(cfg, backend=backend)
    srv.start()
    errors: list[BaseException] = []

    def run():
        try:
            srv.run()
        except BaseException as e:  # noqa: BLE001 - the test inspects it
            errors.append(e)

    th = threading.Thread(target=run, daemon=True)
    th.start()
    tx = PacketSender(KEY, srv.address)
    try:
        for i in range(10):
            tx.send(BASE + 10 * i, action=0, frame_time_ms=66 * i)
        th.join(10)
        if th.is_alive():
            srv.stop()
            th.join(10)
    finally:
        tx.close()
    assert not th.is_alive()
    assert len(errors) == 1 and isinstance(errors[0], HardwareError)
    assert "overload" in str(errors[0]), f"the real cause was hidden: {errors[0]}"
    assert srv.receiver.sock is None  # the socket was closed on the way out
    assert srv.summary is not None and srv.summary["stopped_by"].startswith("hardware")


# -- dynamixel: direction and offset are applied after the safety layer ------------------------
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from keyclone.kinematics.joints import JOINT_NAMES, MAX_COUNTS, MIN_COUNTS, N_JOINTS, SERVO_IDS  # noqa: E402
from keyclone.robot.dynamixel.backend import DynamixelBackend  # noqa: E402
from keyclone.robot.dynamixel.config import DynamixelConfig, JointServo  # noqa: E402
from keyclone.robot.safety import SafetyLayer  # noqa: E402


def _bus_free_backend(joints, protocol):
    """A DynamixelBackend whose sync write is captured instead of sent (no port)."""
    b = DynamixelBackend(config=DynamixelConfig(joints=joints, protocol=protocol))
    sent = []
    b._sync_write = lambda raw, sp: sent.append((np.asarray(raw).copy(), np.asarray(sp).copy()))
    b.read_positions = lambda: np.full(N_JOINTS, 2048, dtype=np.int64)
    b._connected = True
    return b, sent


_any_float = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-(10**6), 10**6))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    directions=st.lists(st.sampled_from([1, -1]), min_size=N_JOINTS, max_size=N_JOINTS),
    offsets=st.lists(st.integers(-1024, 1024), min_size=N_JOINTS, max_size=N_JOINTS),
    goals=st.lists(st.lists(_any_float, min_size=N_JOINTS, max_size=N_JOINTS), min_size=1, max_size=5),
    speeds=st.lists(_any_float, min_size=N_JOINTS, max_size=N_JOINTS),
    protocol=st.sampled_from([1, 2]),
)
def test_calibrated_raw_goals_stay_in_servo_range_and_joint_limits(directions, offsets, goals, speeds, protocol):
    joints = tuple(JointServo(n, int(i), d, o) for n, i, d, o in zip(JOINT_NAMES, SERVO_IDS, directions, offsets))
    b, sent = _bus_free_backend(joints, protocol)
    safety = SafetyLayer(b)
    for g in goals:
        safety.command(g, speeds, source="replay")
    assert len(sent) == len(goals)
    for raw, raw_speed in sent:
        assert raw.dtype.kind == "i" and np.all((raw >= 0) & (raw <= 4095))
        back = np.array([js.from_raw(int(r)) for js, r in zip(joints, raw)])
        assert np.all((back >= MIN_COUNTS) & (back <= MAX_COUNTS)), (raw, back)
        assert np.all((raw_speed >= 1) & (raw_speed <= 1023))  # 0 would mean "no speed limit"
    # what was sent equals what the safety layer logged, except where the servo's range cut it (counted)
    exp = np.array([js.to_raw(int(v)) for js, v in zip(joints, safety.last_command)])
    cut = int(np.sum((exp < 0) | (exp > 4095)))
    assert np.array_equal(sent[-1][0], np.clip(exp, 0, 4095))
    assert b.raw_clipped_values >= cut


class HardwareLikeMock(MockBackend):
    """Real-time hardware stand-in: sync writes have no status packet, so only a read sees an error bit."""

    name = "hardware-like"
    simulated = False

    def __init__(self, fail_after_reads: int):
        super().__init__(BASE)
        self.reads = 0
        self.fail_after_reads = fail_after_reads

    def read_positions(self):
        self.reads += 1
        if self.reads > self.fail_after_reads:
            self._connected = False
            raise HardwareError("servo ID 4 (l_shoulder_roll): reports overheating [robot safe state: torque off]")
        return super().read_positions()


def test_servo_error_bit_mid_run_is_noticed_without_any_packet(tmp_path):
    backend = HardwareLikeMock(fail_after_reads=3)
    cfg = RobotConfig(listen=("127.0.0.1", 0), key=KEY, events_path=str(tmp_path / "ev.jsonl"), health_check_ms=20.0)
    srv = RobotServer(cfg, backend=backend)
    srv.start()
    errors: list[BaseException] = []
    th = threading.Thread(target=lambda: _run_catching(srv, errors), daemon=True)
    th.start()
    th.join(10)
    if th.is_alive():  # the hole: a robot whose servo shut down keeps "running"
        srv.stop()
        th.join(10)
    assert len(errors) == 1 and "overheating" in str(errors[0])
    assert srv.summary["stopped_by"].startswith("hardware error")


def _run_catching(srv, errors):
    try:
        srv.run()
    except BaseException as e:  # noqa: BLE001
        errors.append(e)


def test_health_check_config_is_validated():
    with pytest.raises(ValueError, match="health_check_ms"):
        RobotConfig(key=KEY, health_check_ms=-1.0)


# -- CLI: an output or database path that cannot be opened is bad input, not a traceback ------
from keyclone.cli.main import main  # noqa: E402


@pytest.mark.parametrize(
    "extra",
    [
        ["replay", "--backend", "mock", "--input", "demo:I", "--log-commands", "{missing}/cmd.jsonl"],
        ["replay", "--backend", "mock", "--input", "demo:I", "--log-positions", "{dir}"],
        ["library", "--db", "{dir}", "list"],
    ],
)
def test_unopenable_path_is_one_line_exit_2(tmp_path, capsys, extra):
    argv = [a.format(missing=tmp_path / "no" / "such", dir=tmp_path) for a in extra]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("keyclone: error: ") and str(tmp_path) in err[0], err


# -- sources: absurd coordinates and a directory where a file is expected ----------------------
from keyclone.errors import InputError  # noqa: E402
from keyclone.source.loader import load  # noqa: E402


def _msr_text(value: str, bad_row: int, frames: int = 6) -> str:
    rows = []
    for f in range(frames):
        for j in range(20):
            rows.append(f"{0.1 * (j % 5) + 0.01 * f:.3f} {0.1 * (j // 5):.3f} 2.5 1.0")
    rows[bad_row] = f"{value} 0.3 2.5 1.0"
    return "\n".join(rows) + "\n"


@pytest.mark.parametrize("value", ["1e308", "1e200", "-3e7"])
def test_absurd_coordinate_is_input_error_with_line(tmp_path, value):
    p = tmp_path / "a01_s01_e01_skeleton3D.txt"
    p.write_text(_msr_text(value, bad_row=45))  # frame 2 (lines 41..60), joint row 46
    with pytest.raises(InputError) as ei:
        load(p)
    msg = ei.value.one_line()
    assert msg.startswith(f"{p}:41:") and "metres" in msg, msg


def test_plausible_coordinates_in_millimetres_still_load(tmp_path):
    p = tmp_path / "a01_s01_e01_skeleton3D.txt"
    p.write_text(_msr_text("2500", bad_row=45))  # 2.5 km is odd but not absurd: IK is scale-free
    assert load(p).n_frames == 6


def test_directory_named_like_a_recording_says_so(tmp_path):
    d = tmp_path / "a01_s01_e01_skeleton3D.txt"
    d.mkdir()
    with pytest.raises(InputError, match="is a directory"):
        load(d)


# -- safety layer: a failed reading is not replaced by a guess -----------------------------------
class ReadFailsBackend(MockBackend):
    """First reading fails the way DynamixelBackend's does: safe state (port closed), HardwareError."""

    def read_positions(self):
        self._connected = False
        raise HardwareError("servo ID 2 (l_shoulder_pitch): no valid answer to read present position")


def test_first_command_with_a_failed_reading_reports_the_reading_error():
    b = ReadFailsBackend(BASE)
    b.connect()
    safety = SafetyLayer(b)
    with pytest.raises(HardwareError, match="no valid answer"):
        safety.command(BASE + 50, source="emulate")
    assert b.n_commands == 0 and safety.stats.commands == 0


def test_first_command_with_an_unusable_reading_still_starts_from_the_safe_centre():
    class Garbage(MockBackend):
        def read_positions(self):
            return np.array([np.nan] * N_JOINTS)

    b = Garbage(BASE)
    b.connect()
    out = SafetyLayer(b).command(BASE, source="emulate")
    assert np.all((out >= MIN_COUNTS) & (out <= MAX_COUNTS)) and b.violations == 0


# -- IK: any skeleton, degenerate or not, gives finite angles and counted clamps ---------------
from hypothesis.extra import numpy as hnp  # noqa: E402

from keyclone.kinematics.ik import FrameSolver, solve_angles, to_trajectory  # noqa: E402
from keyclone.source.skeleton import KINECT_JOINTS  # noqa: E402

_coord = st.one_of(
    st.sampled_from([0.0, 0.5, 1.0, -1.0]),  # coincident points are likely
    st.floats(-1e4, 1e4),
    st.floats(allow_nan=True, allow_infinity=True),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    pos=hnp.arrays(np.float64, st.tuples(st.integers(1, 6), st.just(len(KINECT_JOINTS)), st.just(3)), elements=_coord)
)
def test_ik_on_arbitrary_skeletons_is_finite_and_counted(pos):
    angles = solve_angles(pos, KINECT_JOINTS)
    tr = to_trajectory(angles, np.arange(pos.shape[0], dtype=np.float64))
    assert np.all(np.isfinite(tr.angles_deg))
    assert np.all((tr.counts >= MIN_COUNTS) & (tr.counts <= MAX_COUNTS))
    assert np.all(tr.clamped[~np.isfinite(angles)])  # every unsolvable angle is reported
    fs = FrameSolver()
    for frame in pos:
        a = fs.step(frame, KINECT_JOINTS)
        assert a.shape == (N_JOINTS,) and np.all(np.isfinite(a))


def _degenerate(kind: str):
    sk = load("demo:I")
    p = sk.positions_m.copy()
    ix = {n: i for i, n in enumerate(sk.joint_names)}
    if kind == "one_point":
        p[:] = 0.7
    elif kind == "shoulders_coincident":
        p[:, ix["shoulder_right"]] = p[:, ix["shoulder_left"]]
    elif kind == "zero_upper_arm":
        p[:, ix["elbow_left"]] = p[:, ix["shoulder_left"]]
    elif kind == "zero_forearm":
        p[:, ix["wrist_right"]] = p[:, ix["elbow_right"]]
    return p, sk.joint_names


@pytest.mark.parametrize("kind", ["one_point", "shoulders_coincident", "zero_upper_arm", "zero_forearm"])
def test_ik_degenerate_skeletons_finite_with_counted_clamps(kind):
    p, names = _degenerate(kind)
    with np.errstate(all="raise"):  # no floating-point warning escapes the IK either
        angles = solve_angles(p, names)
    tr = to_trajectory(angles, np.arange(len(p), dtype=np.float64))
    bad = ~np.isfinite(angles)
    assert bad.any(), "this pose is degenerate: some angle cannot be solved"
    assert np.all(np.isfinite(tr.angles_deg)) and np.all(tr.clamped[bad])
    assert np.all((tr.counts >= MIN_COUNTS) & (tr.counts <= MAX_COUNTS))


# -- replay: pushed goals and speeds reach the backend only inside the limits -------------------
from keyclone.robot.replay import ReplayConfig, run_replay  # noqa: E402


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    kp=hnp.arrays(
        np.int64,
        st.tuples(st.integers(1, 5), st.just(N_JOINTS)),
        elements=st.one_of(st.integers(-500, 4600), st.sampled_from([0, 4095, 2048])),
    ),
    gaps=st.lists(st.floats(0.0, 0.4), min_size=5, max_size=5),
    continuous=st.booleans(),
    advance=st.sampled_from(["auto", "taken", "joint", "track"]),
    push=st.integers(0, 3000),
)
def test_replay_never_sends_a_goal_or_speed_outside_the_limits(kp, gaps, continuous, advance, push):
    t = np.concatenate([[0.0], np.cumsum(gaps[: len(kp) - 1])])
    cfg = ReplayConfig(continuous=continuous, advance=advance, push_counts=push, start_timeout_s=0.2, max_wait_s=0.2)
    plan = cfg.plan(kp, t)
    assert np.all((plan.goal >= MIN_COUNTS) & (plan.goal <= MAX_COUNTS))  # pushed goals are clipped
    assert np.all(np.isfinite(plan.speed_counts_per_s)) and np.all(plan.speed_counts_per_s >= 0)
    b = MockBackend(BASE)
    b.connect()
    run_replay(b, SafetyLayer(b), plan, cfg)
    assert b.violations == 0  # the mock refuses (and counts) a goal outside Table 6 or a speed <= 0 / inf
    for c in b.commands:
        assert np.all((c.counts >= MIN_COUNTS) & (c.counts <= MAX_COUNTS))
        assert c.speeds_counts_per_s is None or np.all(c.speeds_counts_per_s > 0)


def test_robot_server_on_the_servo_bus_stops_on_an_overload_mid_run(tmp_path):
    import time

    from fake_servo_bus import FakeServo, FakeServoBus

    servos = [FakeServo(i, model_number=29) for i in range(1, 7)]
    with FakeServoBus(1, servos) as bus:
        # the longest status timeout and 3 retries: the bus thread shares 2 busy cores in CI (a ping once went
        # unanswered for 2 x 82 ms there); an overload is a status error, never retried, so the test is unchanged
        b = DynamixelBackend(config=DynamixelConfig(port=bus.port, protocol=1, latency_timer_ms=100.0, retries=3))
        srv = RobotServer(
            RobotConfig(listen=("127.0.0.1", 0), key=KEY, events_path=str(tmp_path / "ev.jsonl"), health_check_ms=50.0),
            backend=b,
        )
        srv.start()
        errors: list[BaseException] = []
        th = threading.Thread(target=lambda: _run_catching(srv, errors), daemon=True)
        th.start()
        time.sleep(0.3)
        assert th.is_alive() and not errors  # healthy servos: the health reads pass
        servos[2].error = 1 << 5  # ID 3 = r_shoulder_roll reports overload
        th.join(10)
        if th.is_alive():
            srv.stop()
            th.join(10)
    assert len(errors) == 1 and "servo ID 3" in str(errors[0]) and "overload" in str(errors[0])
    assert "torque off" in str(errors[0])
    assert all(s.torque(1) == 0 for s in servos)
    assert srv.summary["stopped_by"].startswith("hardware error")


def test_absurd_time_gap_between_frames_is_input_error_with_line(tmp_path):
    """A pause of days between two rows would make stream/replay wait that long (Ctrl-C unheard)."""
    from keyclone.source.csvsrc import write_csv

    sk = load("demo:I")
    p = tmp_path / "gap.csv"
    write_csv(sk, p)
    lines = p.read_text().splitlines()
    h = next(i for i, x in enumerate(lines) if x.startswith("time_s"))
    for i in range(h + 11, len(lines)):  # data row 10 onwards: +1e6 s
        f = lines[i].split(",")
        f[0] = repr(float(f[0]) + 1e6)
        lines[i] = ",".join(f)
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as ei:
        load(p)
    assert ei.value.one_line().startswith(f"{p}:{h + 12}:") and "--frames" in ei.value.message
    n = load(p, frames=(0, 9)).n_frames  # the part before the gap is usable
    assert n == 10


def test_replay_speed_factor_and_control_period_are_bounded():
    import pytest

    from keyclone.robot.replay import ReplayConfig

    for bad in (1e-300, 0.0, -1.0, float("nan"), 21.0):
        with pytest.raises(ValueError):
            ReplayConfig(speed_factor=bad)
    for bad in (0.0, 1e-6, 2.0, float("inf")):
        with pytest.raises(ValueError):
            ReplayConfig(control_period_s=bad)
    ReplayConfig(speed_factor=0.05, control_period_s=0.001)  # the ends are allowed


def test_library_open_on_a_directory_is_input_error(tmp_path):
    import pytest

    from keyclone.errors import InputError
    from keyclone.library import Library

    with pytest.raises(InputError, match="is a directory"):
        Library.open(tmp_path)


def test_interrupted_replay_holds_where_the_arms_are(tmp_path):
    """Ctrl-C (or SIGTERM) mid-replay: the last command is a hold at the measured position."""
    import json

    import pytest

    from keyclone.robot.mock import MockBackend
    from keyclone.robot.session import SessionConfig, replay_source, run_session

    class Interrupted(MockBackend):
        steps = 0

        def update(self, dt_s):
            super().update(dt_s)
            Interrupted.steps += 1
            if Interrupted.steps == 120:  # mid-action (demo:I lasts ~16 s of 20 ms steps)
                self.at_interrupt = self.read_positions().copy()
                raise KeyboardInterrupt

    backend = Interrupted()
    log = tmp_path / "cmds.jsonl"
    with pytest.raises(KeyboardInterrupt):
        run_session(SessionConfig(replay_source(input="demo:I"), backend=backend, log_commands=str(log)))
    lines = [json.loads(x) for x in log.read_text().splitlines()]
    assert lines[-1]["source"] == "hold"
    assert lines[-1]["counts"] == [int(c) for c in backend.at_interrupt]
    assert any(x["source"] == "replay" for x in lines[:-1])
