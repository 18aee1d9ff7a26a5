"""Where the servos are: port, baud, protocol, and per joint its ID, direction and offset (a JSON or TOML file,
docs/hardware.md; defaults are the ROBOTIS OP2's). One joint maps as ``raw = 2048 + direction * (counts - 2048)
+ offset_counts``. A file is refused at load (``InputError`` naming the file and the key) for a value of the
wrong type or a direction / offset that maps part of a joint's Table 6 range outside the servo's 0..4095.
This module only reads a file; it never opens a port.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ...errors import InputError
from ...kinematics.joints import CENTER_COUNT, JOINT_NAMES, JOINTS, MAX_COUNT, joint_index

BAUD_RATES = (9600, 57600, 115200, 1000000, 2000000, 3000000, 4000000)
SAFE_STATES = ("hold", "torque_off")
OFFSET_LIMIT_COUNTS = 1024  # |offset_counts| never beyond a quarter turn, whatever the joint
SERVO_RAW_RANGE = (0, MAX_COUNT)  # what an MX-28 goal position register takes

# the type each setting of a file must have (key -> kind) and how a message words each kind
_TYPES = {"int": "an integer", "number": "a number", "bool": "true or false (a boolean)", "str": "a string"}
TOP_KINDS = {
    "port": "str",
    "baud": "int",
    "protocol": "int",
    "latency_timer_ms": "number",
    "check_model": "bool",
    "safe_state": "str",
    "retries": "int",
}
JOINT_KINDS = {"id": "int", "direction": "int", "offset_counts": "int"}


def _is_kind(value, kind: str) -> bool:
    if kind == "bool":
        return isinstance(value, bool)
    if isinstance(value, bool):  # True is an int to Python, never to a config file
        return False
    if kind == "int":
        return isinstance(value, int)
    if kind == "number":
        return isinstance(value, (int, float))
    return isinstance(value, str)


def _type_name(value) -> str:
    names = ((bool, "a boolean"), (int, "an integer"), (float, "a number"), (str, "a string"), (list, "an array"))
    return next((n for t, n in (*names, (dict, "a table/object")) if isinstance(value, t)), type(value).__name__)


def check_kind(value, kind: str, key: str, source: str) -> None:
    """InputError unless ``value`` (of setting ``key`` in file ``source``) is of ``kind`` (see ``_TYPES``)."""
    if _is_kind(value, kind):
        return
    hint = ""
    if isinstance(value, str) and kind in ("int", "number", "bool"):
        text = value.strip().lower()
        if (kind == "bool" and text in ("true", "false")) or (kind != "bool" and _parses(text, kind)):
            hint = f"; write {text} without quotes"
    raise InputError(
        f"{key} must be {_TYPES[kind]}, got {json.dumps(value, default=str)} ({_type_name(value)}){hint}", path=source
    )


def _parses(text: str, kind: str) -> bool:
    try:
        (int if kind == "int" else float)(text)
    except ValueError:
        return False
    return True


def allowed_offsets(name: str, direction: int) -> tuple[int, int]:
    """``(lo, hi)``: the offset_counts (inclusive) with which every goal of joint ``name``'s Table 6
    range maps inside the servo's 0..4095 under ``direction``, and within +-OFFSET_LIMIT_COUNTS."""
    j = JOINTS[joint_index(name)]
    ends = (direction * (j.min_count - CENTER_COUNT), direction * (j.max_count - CENTER_COUNT))
    lo = SERVO_RAW_RANGE[0] - CENTER_COUNT - min(ends)
    hi = SERVO_RAW_RANGE[1] - CENTER_COUNT - max(ends)
    return max(lo, -OFFSET_LIMIT_COUNTS), min(hi, OFFSET_LIMIT_COUNTS)


def offset_problem(name: str, direction: int, offset_counts: int) -> str | None:
    """Why ``offset_counts`` does not fit joint ``name`` with ``direction`` (None when it does): the
    message names the joint, where its Table 6 range would land and the offsets allowed for it."""
    lo, hi = allowed_offsets(name, direction)
    if lo <= offset_counts <= hi:
        return None
    j = JOINTS[joint_index(name)]
    r = sorted(CENTER_COUNT + direction * (c - CENTER_COUNT) + offset_counts for c in (j.min_count, j.max_count))
    where = (
        f"would send its Table 6 range {j.min_count}..{j.max_count} to servo positions {r[0]}..{r[1]}, "
        f"outside the servo's {SERVO_RAW_RANGE[0]}..{SERVO_RAW_RANGE[1]}"
        if r[0] < SERVO_RAW_RANGE[0] or r[1] > SERVO_RAW_RANGE[1]
        else f"is beyond +-{OFFSET_LIMIT_COUNTS} (a quarter turn: is the horn on the right spline?)"
    )
    return (
        f"joints.{name}: offset_counts = {offset_counts} with direction = {direction} {where}; "
        f"with direction = {direction}, offset_counts for {name} must be within {lo}..{hi} "
        "(docs/hardware.md, section 3)"
    )


@dataclass(frozen=True)
class JointServo:
    name: str  # keyclone joint name (kinematics.joints.JOINT_NAMES)
    servo_id: int  # Dynamixel ID, 0..252
    direction: int = 1  # +1, or -1 when the servo is mounted the other way round
    offset_counts: int = 0  # raw count of the servo when keyclone says 2048 (minus 2048)

    def __post_init__(self) -> None:
        if self.name not in JOINT_NAMES:
            raise ValueError(f"unknown joint {self.name!r}; expected one of {', '.join(JOINT_NAMES)}")
        if not (_is_kind(self.servo_id, "int") and 0 <= self.servo_id <= 252):
            raise ValueError(f"{self.name}: servo ID must be an integer 0..252, got {self.servo_id!r}")
        if not (_is_kind(self.direction, "int") and self.direction in (1, -1)):
            raise ValueError(f"{self.name}: direction must be 1 or -1, got {self.direction!r}")
        if not (_is_kind(self.offset_counts, "int") and abs(self.offset_counts) <= OFFSET_LIMIT_COUNTS):
            raise ValueError(f"{self.name}: offset_counts must be an integer within +-1024, got {self.offset_counts!r}")

    def to_raw(self, counts: int) -> int:
        return CENTER_COUNT + self.direction * (int(counts) - CENTER_COUNT) + self.offset_counts

    def from_raw(self, raw: int) -> int:
        return CENTER_COUNT + self.direction * (int(raw) - self.offset_counts - CENTER_COUNT)

    def range_problem(self) -> str | None:
        """Why this joint's Table 6 range does not fit the servo's 0..4095 (None when it does)."""
        return offset_problem(self.name, self.direction, self.offset_counts)


def _default_joints() -> tuple[JointServo, ...]:
    return tuple(JointServo(j.name, j.servo_id) for j in JOINTS)


@dataclass(frozen=True)
class DynamixelConfig:
    port: str = "/dev/ttyUSB0"  # U2D2 / USB2Dynamixel serial device
    baud: int = 1000000  # bus speed (bps); the OP2 runs at 1 Mbps
    protocol: int = 1  # 1 = MX-28 Protocol 1.0 firmware, 2 = MX-28 (2.0) firmware
    joints: tuple[JointServo, ...] = field(default_factory=_default_joints)  # one per joint, in JOINT_NAMES order
    latency_timer_ms: float = 16.0  # USB-serial latency used for status timeouts (SDK default 16)
    check_model: bool = True  # refuse a servo whose model number is not an MX-28 for this protocol
    safe_state: str = "hold"  # on a bus error: "hold" the last good position, or "torque_off"
    retries: int = 1  # extra attempts of a read before it counts as a timeout

    def __post_init__(self) -> None:
        if not isinstance(self.port, str) or not self.port:
            raise ValueError("port must be a device path such as /dev/ttyUSB0")
        if not (_is_kind(self.baud, "int") and self.baud in BAUD_RATES):
            raise ValueError(f"baud must be one of {', '.join(map(str, BAUD_RATES))}, got {self.baud!r}")
        if not (_is_kind(self.protocol, "int") and self.protocol in (1, 2)):
            raise ValueError(f"protocol must be 1 or 2, got {self.protocol!r}")
        names = tuple(j.name for j in self.joints)
        if names != JOINT_NAMES:
            raise ValueError(f"joints must be exactly {', '.join(JOINT_NAMES)} in that order, got {', '.join(names)}")
        ids = [j.servo_id for j in self.joints]
        if len(set(ids)) != len(ids):
            dup = next(i for i in ids if ids.count(i) > 1)
            who = " and ".join(j.name for j in self.joints if j.servo_id == dup)
            raise ValueError(f"servo IDs must be distinct: {who} both have ID {dup} (IDs {ids})")
        if not (_is_kind(self.latency_timer_ms, "number") and 0 < self.latency_timer_ms <= 100):
            raise ValueError(f"latency_timer_ms must be a number in (0, 100], got {self.latency_timer_ms!r}")
        if not isinstance(self.check_model, bool):
            raise ValueError(f"check_model must be True or False, got {self.check_model!r}")
        if self.safe_state not in SAFE_STATES:
            raise ValueError(f"safe_state must be one of {SAFE_STATES}, got {self.safe_state!r}")
        if not (_is_kind(self.retries, "int") and 0 <= self.retries <= 10):
            raise ValueError(f"retries must be an integer 0..10, got {self.retries!r}")

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(j.servo_id for j in self.joints)

    def range_problems(self) -> list[str]:
        """One message per joint whose direction/offset maps part of its Table 6 range outside 0..4095."""
        return [p for p in (js.range_problem() for js in self.joints) if p is not None]


def config_from_dict(d: dict, *, source: str = "<dict>") -> DynamixelConfig:
    """Build a config from a parsed file: top-level port/baud/protocol/...; ``joints``
    maps a joint name to ``{id, direction, offset_counts}`` (missing joints keep defaults)."""
    if not isinstance(d, dict):
        raise InputError("expected a table/object at the top level", path=source)
    known = {*TOP_KINDS, "joints"}
    unknown = set(d) - known
    if unknown:
        raise InputError(
            f"unknown setting(s) {', '.join(sorted(unknown))}; expected {', '.join(sorted(known))}", path=source
        )
    joints_in = d.get("joints", {}) or {}
    if not isinstance(joints_in, dict):
        raise InputError("'joints' must map joint names to {id, direction, offset_counts}", path=source)
    bad = set(joints_in) - set(JOINT_NAMES)
    if bad:
        raise InputError(f"unknown joint(s) {', '.join(sorted(bad))}; expected {', '.join(JOINT_NAMES)}", path=source)
    for k, kind in TOP_KINDS.items():
        if k in d:
            check_kind(d[k], kind, k, source)
    joints = []
    try:
        for j in JOINTS:
            e = joints_in.get(j.name, {}) or {}
            if not isinstance(e, dict) or set(e) - set(JOINT_KINDS):
                raise ValueError(f"joints.{j.name}: expected keys id, direction, offset_counts, got {e!r}")
            for k, kind in JOINT_KINDS.items():
                if k in e:
                    check_kind(e[k], kind, f"joints.{j.name}.{k}", source)
            js = JointServo(j.name, e.get("id", j.servo_id), e.get("direction", 1))  # checks id and direction
            offset = e.get("offset_counts", 0)
            if (problem := offset_problem(j.name, js.direction, offset)) is not None:
                raise ValueError(problem)
            joints.append(JointServo(j.name, js.servo_id, js.direction, offset))
        kw = {k: d[k] for k in known - {"joints"} if k in d}
        return DynamixelConfig(joints=tuple(joints), **kw)
    except (ValueError, TypeError) as e:
        raise InputError(str(e), path=source) from e


def load_config(path: str | Path) -> DynamixelConfig:
    """Read a ``.json`` or ``.toml`` servo configuration file."""
    p = Path(path)
    if not p.is_file():
        raise InputError("servo configuration file not found (see docs/hardware.md for an example)", path=str(p))
    text = p.read_text(encoding="utf-8")
    try:
        if p.suffix.lower() == ".toml":
            data = tomllib.loads(text)
        elif p.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            raise InputError("servo configuration must be a .json or .toml file", path=str(p))
    except json.JSONDecodeError as e:
        raise InputError(f"not valid JSON: {e.msg}", path=str(p), line=e.lineno) from e
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"not valid TOML: {e}", path=str(p)) from e
    return config_from_dict(data, source=str(p))


def parse_ids(text: str) -> list[int]:
    """``--ids`` (``1-20``, ``1,2,3``, ``1-6,10``) -> the IDs in the order given, each once; an InputError
    says what is wrong (empty, not a number, a reversed range, an ID outside 0..252)."""
    if not text.strip():
        raise InputError("--ids is empty: give IDs within 0..252 such as 1-20, 1,2,3 or 1-6,10")
    ids: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            raise InputError(f"--ids {text!r}: an empty item between commas; write e.g. 1,2,3")
        a, dash, b = part.partition("-")
        try:
            lo, hi = (int(a), int(b)) if dash else (int(part), int(part))
        except ValueError:
            raise InputError(f"--ids {text!r}: {part!r} is not an ID or a range; write e.g. 1-20 or 1,2,3") from None
        if dash and lo > hi:
            raise InputError(f"--ids {text!r}: the range {part} is reversed; write {hi}-{lo}")
        for v in (lo, hi):
            if not 0 <= v <= 252:
                raise InputError(
                    f"--ids {text!r}: ID {v} is outside 0..252 (Dynamixel IDs; 253 and up are "
                    "reserved, 254 is broadcast)"
                )
        ids.extend(i for i in range(lo, hi + 1) if i not in ids)
    return ids
