"""Servo config and servo CLI robustness (second user audit, helper-22): each test pins a hole
that was found, fails without its fix and passes with it.

1. an offset the config accepted pushed goals past the servo's 0..4095 (clipped, unreported);
2. config values of the wrong type (``check_model = "no"``, ``id = true``, a quoted number);
3. ``servos scan`` argument checks (latency, baud before the port opens, --ids wording),
   defaults in --help, progress while scanning;
4. ``robot --backend sim --backend-config F``: a constructor error instead of what to do;
5. ``robot --config`` (the README's spelling) as an alias of ``--backend-config``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from keyclone.cli.main import main
from keyclone.errors import InputError
from keyclone.kinematics.joints import CENTER_COUNT, JOINT_NAMES, JOINTS, MAX_COUNTS, MIN_COUNTS
from keyclone.robot.dynamixel import config as config_mod
from keyclone.robot.dynamixel.config import (
    BAUD_RATES,
    DynamixelConfig,
    JointServo,
    allowed_offsets,
    config_from_dict,
    load_config,
)

ROOT = Path(__file__).resolve().parents[1]
LATENCY_MS = 100.0  # generous status timeouts: the fake bus thread shares 2 busy cores


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("keyclone: error:") and "Traceback" not in err, err
    return lines[0]


def _toml(tmp_path, text: str, name: str = "servos.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


# -- 1. offsets that push the Table 6 range off the servo ---------------------------------------
def _brute_force_allowed(name: str, direction: int) -> tuple[int, int]:
    """Every count of the joint's Table 6 range through the mapping, for every offset -2048..2048."""
    j = JOINTS[JOINT_NAMES.index(name)]
    counts = np.arange(j.min_count, j.max_count + 1)
    offsets = np.arange(-2048, 2049)
    raw = CENTER_COUNT + direction * (counts[None, :] - CENTER_COUNT) + offsets[:, None]
    ok = np.all((raw >= 0) & (raw <= 4095), axis=1) & (np.abs(offsets) <= 1024)
    good = offsets[ok]
    assert good.size and np.all(np.diff(good) == 1)  # one interval
    return int(good[0]), int(good[-1])


@pytest.mark.parametrize("name", JOINT_NAMES)
@pytest.mark.parametrize("direction", [1, -1])
def test_allowed_offsets_match_a_brute_force_check_and_the_loader(tmp_path, name, direction):
    lo, hi = allowed_offsets(name, direction)
    assert (lo, hi) == _brute_force_allowed(name, direction)
    for off in (lo, hi):
        cfg = config_from_dict({"joints": {name: {"direction": direction, "offset_counts": off}}}, source="f.toml")
        js = cfg.joints[JOINT_NAMES.index(name)]
        assert js.offset_counts == off and js.range_problem() is None
    for off in (lo - 1, hi + 1):
        with pytest.raises(InputError) as e:
            config_from_dict({"joints": {name: {"direction": direction, "offset_counts": off}}}, source="f.toml")
        msg = str(e.value)
        assert msg.startswith("f.toml: ") and f"joints.{name}" in msg and f"within {lo}..{hi}" in msg


def test_the_reported_offset_1024_config_is_refused_naming_joint_and_range(tmp_path, capsys):
    cfg = _toml(tmp_path, "[joints.l_shoulder_pitch]\noffset_counts = 1024\n")
    with pytest.raises(InputError, match=r"l_shoulder_pitch.*3072\.\.5119.*within -1024\.\.0"):
        load_config(cfg)
    # through the CLI: refused before any port is opened (the config names /dev/ttyUSB0, absent here)
    assert main(["replay", "--input", "demo:I", "--backend", "dynamixel", "--config", str(cfg), "--json"]) == 2
    line = _one_error_line(capsys)
    assert str(cfg) in line and "l_shoulder_pitch" in line and "-1024..0" in line
    assert main(["servos", "read", "--config", str(cfg)]) == 2
    assert "-1024..0" in _one_error_line(capsys)


def test_docs_offset_table_matches_allowed_offsets():
    text = (ROOT / "docs" / "hardware.md").read_text(encoding="utf-8")
    rows = {
        m.group(1): m.groups()[1:]
        for m in re.finditer(
            r"^\s*\| (\w+) \| (-?\d+)\.\.(-?\d+) \| (-?\d+)\.\.(-?\d+) \| (-?\d+)\.\.(-?\d+) \|$", text, re.M
        )
    }
    assert set(rows) == set(JOINT_NAMES)
    for i, name in enumerate(JOINT_NAMES):
        got = tuple(int(x) for x in rows[name])
        assert got[:2] == (int(MIN_COUNTS[i]), int(MAX_COUNTS[i]))
        assert got[2:4] == allowed_offsets(name, 1) and got[4:] == allowed_offsets(name, -1)
    assert "keep it within +-1024)" not in text  # the old, insufficient rule


def test_default_config_and_the_docs_examples_still_load(tmp_path):
    assert DynamixelConfig().range_problems() == []
    text = (ROOT / "docs" / "hardware.md").read_text(encoding="utf-8")
    toml_block = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
    json_block = re.search(r"```json\n(.*?)```", text, re.S).group(1)
    assert load_config(_toml(tmp_path, toml_block)).joints[0].servo_id == 6
    assert load_config(_toml(tmp_path, json_block, "servos.json")).joints[3].direction == -1


def test_a_raw_clip_that_gets_past_the_check_is_reported(tmp_path, capsys, monkeypatch):
    """The last line of defence: should the load check ever let such an offset through, the servo
    still gets 0..4095, and replay says so (stderr warning, ``raw_clipped_values`` in --json)."""
    pytest.importorskip("dynamixel_sdk")
    from fake_servo_bus import FakeServo, FakeServoBus

    monkeypatch.setattr(config_mod, "offset_problem", lambda *a: None, raising=False)  # the hole the check closes
    servos = [FakeServo(i) for i in range(1, 7)]
    with FakeServoBus(1, servos) as bus:
        cfg = _toml(
            tmp_path,
            f'port = "{bus.port}"\nlatency_timer_ms = {LATENCY_MS:g}\nretries = 3\n'
            "[joints.l_shoulder_pitch]\noffset_counts = 1024\n",
        )
        rc = main(
            [
                "replay",
                "--input",
                "demo:I",
                "--backend",
                "dynamixel",
                "--config",
                str(cfg),
                "--speed",
                "20",
                "--json",
                "--torque-off",
            ]
        )
        out, err = capsys.readouterr()
    assert rc == 0, err
    d = json.loads(out)
    assert d["raw_clipped_values"] > 0
    assert f"{d['raw_clipped_values']} goal value(s) fell outside the servo's 0..4095" in err
    l_pitch = {s.servo_id: s for s in servos}[2]
    goals = [int.from_bytes(b[:2], "little") for a, b in l_pitch.writes if a == 30 and len(b) >= 2]
    assert goals and max(goals) == 4095  # clipped to the servo's end, never wrapped


def test_robot_warns_when_its_backend_clipped(tmp_path, capsys, monkeypatch):
    from keyclone.robot.mock import MockBackend

    key = tmp_path / "k.key"
    assert main(["keygen", str(key)]) == 0
    monkeypatch.setattr(MockBackend, "raw_clipped_values", 7, raising=False)
    capsys.readouterr()
    events = tmp_path / "events.jsonl"
    assert (
        main(
            ["robot", "--key", str(key), "--listen", "127.0.0.1:0", "--exit-after-idle", "0.2", "--events", str(events)]
        )
        == 0
    )
    assert "7 goal value(s) fell outside the servo's 0..4095" in capsys.readouterr().err
    stats = [json.loads(x) for x in events.read_text().splitlines() if '"stats"' in x][-1]
    assert stats["backend"] == {"raw_clipped_values": 7}  # and in the final stats event


def test_no_clip_no_warning_and_no_field(tmp_path, capsys):
    assert main(["replay", "--input", "demo:I", "--backend", "mock", "--speed", "20", "--json"]) == 0
    out, err = capsys.readouterr()
    assert "raw_clipped_values" not in json.loads(out) and "0..4095" not in err


# -- 2. types ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "line,key,expected",
    [
        ('check_model = "no"', "check_model", "true or false (a boolean)"),
        ("check_model = 1", "check_model", "true or false (a boolean)"),
        ('latency_timer_ms = "16"', "latency_timer_ms", "a number"),
        ('baud = "1000000"', "baud", "an integer"),
        ("baud = 1000000.0", "baud", "an integer"),
        ("protocol = true", "protocol", "an integer"),
        ("retries = 1.5", "retries", "an integer"),
        ("port = 5", "port", "a string"),
        ("safe_state = 1", "safe_state", "a string"),
        ("[joints.l_elbow]\nid = true", "joints.l_elbow.id", "an integer"),
        ('[joints.l_elbow]\nid = "6"', "joints.l_elbow.id", "an integer"),
        ("[joints.r_elbow]\ndirection = true", "joints.r_elbow.direction", "an integer"),
        ("[joints.r_elbow]\noffset_counts = 1.5", "joints.r_elbow.offset_counts", "an integer"),
    ],
)
def test_wrong_type_names_key_file_and_type(tmp_path, line, key, expected):
    cfg = _toml(tmp_path, line + "\n")
    with pytest.raises(InputError) as e:
        load_config(cfg)
    msg = str(e.value)
    assert msg.startswith(f"{cfg}: {key} must be {expected}, got "), msg
    assert "not supported between" not in msg and "distinct" not in msg


def test_quoted_number_gets_a_hint_and_json_too(tmp_path, capsys):
    cfg = _toml(tmp_path, json.dumps({"latency_timer_ms": "16"}), "servos.json")
    assert main(["servos", "read", "--config", str(cfg)]) == 2
    assert (
        "latency_timer_ms must be a number" in (line := _one_error_line(capsys)) and "write 16 without quotes" in line
    )
    assert str(cfg) in line


def test_code_built_config_checks_types_too():
    with pytest.raises(ValueError, match="check_model"):
        DynamixelConfig(check_model="no")
    with pytest.raises(ValueError, match="latency_timer_ms"):
        DynamixelConfig(latency_timer_ms="16")
    with pytest.raises(ValueError, match="protocol"):
        DynamixelConfig(protocol=True)
    with pytest.raises(ValueError, match="servo ID"):
        JointServo("l_elbow", True)
    with pytest.raises(ValueError, match="l_elbow and r_shoulder_pitch both have ID 1"):
        DynamixelConfig(joints=(JointServo("l_elbow", 1),) + tuple(JointServo(j.name, j.servo_id) for j in JOINTS[1:]))


# -- 3. servos scan ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "args,words",
    [
        (["--latency-ms", "-1"], "--latency-ms must be > 0 and <= 100 ms, got -1"),
        (["--latency-ms", "0"], "--latency-ms must be > 0"),
        (["--latency-ms", "101"], "--latency-ms must be > 0"),
        (["--baud", "12345"], "--baud 12345 is not a rate the MX-28 runs at; use one of 9600, 57600"),
        (["--ids", "5-1"], "the range 5-1 is reversed; write 1-5"),
        (["--ids", ""], "--ids is empty"),
        (["--ids", " "], "--ids is empty"),
        (["--ids", "1,,2"], "empty item"),
        (["--ids", "3-300"], "ID 300 is outside 0..252"),
        (["--ids", "253"], "ID 253 is outside 0..252"),
        (["--ids", "a-b"], "'a-b' is not an ID or a range"),
    ],
)
def test_scan_arguments_are_checked_before_the_port_opens(tmp_path, capsys, args, words):
    port = str(tmp_path / "ttyNOPE")  # opening it would fail with "cannot open servo port", exit 1
    assert main(["servos", "scan", "--port", port, *args]) == 2
    line = _one_error_line(capsys)
    assert words in line and "cannot open" not in line


def test_scan_function_refuses_a_bad_baud_before_opening(tmp_path):
    from keyclone.robot.dynamixel import scan

    with pytest.raises(InputError, match="baud must be one of .*got 12345"):
        scan(str(tmp_path / "ttyNOPE"), 12345, 1, ids=[1])
    with pytest.raises(InputError, match="latency"):
        scan(str(tmp_path / "ttyNOPE"), 1000000, 1, ids=[1], latency_timer_ms=-1)


def test_scan_ids_parse():
    from keyclone.robot.dynamixel.config import parse_ids

    assert parse_ids("1-3,2,7") == [1, 2, 3, 7]
    assert parse_ids(" 4 , 0-1") == [4, 0, 1]
    assert parse_ids("0-252") == list(range(253))


def test_scan_offers_the_rates_the_servo_config_accepts(capsys):
    with pytest.raises(SystemExit):
        main(["servos", "scan", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"one of {', '.join(map(str, BAUD_RATES))} " in text


def test_scan_help_shows_the_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["servos", "scan", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for words in ("(default 0-252)", "(default 1000000)", "(default 1)", "(default 16)", "stderr"):
        assert words in text, words


def test_scan_prints_progress_on_stderr(capsys):
    pytest.importorskip("dynamixel_sdk")
    from fake_servo_bus import FakeServo, FakeServoBus

    with FakeServoBus(1, [FakeServo(1), FakeServo(5)]) as bus:
        assert (
            main(["servos", "scan", "--port", bus.port, "--ids", "0-6", "--json", "--latency-ms", f"{LATENCY_MS:g}"])
            == 0
        )
    out, err = capsys.readouterr()
    assert [r["servo_id"] for r in json.loads(out)] == [1, 5]  # stdout stays pure JSON
    assert "ID 1 answered" in err and "ID 5 answered" in err
    assert err.index("ID 1 answered") < err.index("ID 5 answered")
    assert "7 of 7 IDs pinged, 2 answered" in err


# -- 4./5. robot's servo config option --------------------------------------------------------
@pytest.fixture()
def key(tmp_path):
    p = tmp_path / "k.key"
    assert main(["keygen", str(p)]) == 0
    return p


@pytest.mark.parametrize("backend", ["sim", "mock"])
@pytest.mark.parametrize("option", ["--backend-config", "--config"])
def test_robot_backend_config_needs_dynamixel(tmp_path, capsys, key, backend, option):
    cfg = _toml(tmp_path, 'port = "/dev/ttyUSB0"\n')
    capsys.readouterr()
    assert main(["robot", "--key", str(key), "--listen", "127.0.0.1:0", "--backend", backend, option, str(cfg)]) == 2
    line = _one_error_line(capsys)
    assert "applies to --backend dynamixel" in line and "unexpected keyword" not in line


@pytest.mark.parametrize("option", ["--backend-config", "--config"])
def test_robot_config_alias_reaches_the_servo_config(tmp_path, capsys, key, option):
    cfg = _toml(tmp_path, 'check_model = "no"\n')  # refused at load: proves the file was read
    capsys.readouterr()
    assert (
        main(["robot", "--key", str(key), "--listen", "127.0.0.1:0", "--backend", "dynamixel", option, str(cfg)]) == 2
    )
    assert "check_model must be true or false" in _one_error_line(capsys)


def test_robot_with_config_drives_the_fake_bus_as_the_readme_says(tmp_path, capsys, key):
    """README: ``keyclone robot ... --backend dynamixel --config servos.toml``."""
    pytest.importorskip("dynamixel_sdk")
    from fake_servo_bus import FakeServo, FakeServoBus

    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "keyclone robot ... --backend dynamixel --config servos.toml" in readme
    servos = [FakeServo(i) for i in range(1, 7)]
    with FakeServoBus(1, servos) as bus:
        cfg = _toml(tmp_path, f'port = "{bus.port}"\nlatency_timer_ms = {LATENCY_MS:g}\nretries = 3\n')
        rc = main(
            [
                "robot",
                "--key",
                str(key),
                "--listen",
                "127.0.0.1:0",
                "--backend",
                "dynamixel",
                "--config",
                str(cfg),
                "--exit-after-idle",
                "0.3",
                "--on-stop",
                "torque-off",
            ]
        )
        err = capsys.readouterr().err
        assert rc == 0, err
        assert all(any(a == 24 and b[:1] == b"\x01" for a, b in s.writes) for s in servos)  # torque went on
        assert all(s.torque(1) == 0 for s in servos)  # and off at the end (--on-stop torque-off)


@pytest.mark.parametrize("value", ["-1", "0", "101"])
def test_servos_read_checks_latency_as_the_option_before_the_port_opens(tmp_path, capsys, value):
    assert main(["servos", "read", "--port", str(tmp_path / "ttyNOPE"), "--latency-ms", value]) == 2
    err = capsys.readouterr().err
    assert f"--latency-ms must be > 0 and <= 100 ms, got {value}" in err and "latency_timer_ms" not in err
