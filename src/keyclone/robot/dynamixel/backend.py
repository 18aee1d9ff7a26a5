"""``DynamixelBackend``: six MX-28 servos (Protocol 1.0 or 2.0) through the ROBOTIS ``dynamixel_sdk``: the six
goals and speeds in one sync write. On a missing servo, a wrong model, an error bit or a timeout it puts the
robot in its safe state (hold the last good position, or torque off; always torque off after overload,
overheating or voltage errors) and raises a ``HardwareError`` naming the servo ID, its joint and what to check.
It never decides what goal is safe (``robot.safety`` does) and opens no port but the configured one.
"""

from __future__ import annotations

import contextlib
import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import HardwareError, InputError
from ...kinematics.joints import MAX_COUNT, MX28_NO_LOAD_COUNTS_PER_S, N_JOINTS
from ..backend import MotorBackend
from .config import DynamixelConfig, JointServo, load_config
from .tables import (
    MODEL_NAMES,
    P1_ERROR_BITS,
    P2_ALERT,
    P2_ERROR_NUMBERS,
    P2_HARDWARE_ERROR_BITS,
    P2_POSITION_MODE,
    SHUTDOWN_ERRORS,
    TABLES,
    ControlTable,
    describe_bits,
)

COMM_SUCCESS = 0


def _sdk():
    try:
        import dynamixel_sdk
    except ImportError as e:  # pragma: no cover - installed with keyclone
        raise HardwareError("the dynamixel backend needs dynamixel-sdk: pip install dynamixel-sdk") from e
    return dynamixel_sdk


def open_port(name: str, baud: int, latency_timer_ms: float):
    """An open SDK ``PortHandler`` whose status timeout uses ``latency_timer_ms`` (the SDK's: 16 ms fixed)."""

    class _Port(_sdk().PortHandler):
        def setPacketTimeout(self, packet_length):  # noqa: N802 - SDK name
            self.packet_start_time = self.getCurrentTime()
            self.packet_timeout = self.tx_time_per_byte * packet_length + latency_timer_ms * 2.0 + 2.0

    port = _Port(name)
    hint = (
        "check the U2D2/USB2Dynamixel is plugged in, the device name (ls /dev/ttyUSB*), "
        "and that you may open it (group 'dialout')"
    )
    try:
        ok = port.openPort()
    except Exception as e:  # serial.SerialException, OSError
        raise HardwareError(f"cannot open servo port {name}: {e}; {hint}") from e
    if not ok:
        raise HardwareError(f"cannot open servo port {name}; {hint}")
    if not port.setBaudRate(baud):
        port.closePort()
        raise HardwareError(f"port {name}: baud rate {baud} is not supported by the SDK")
    return port


def _le(value: int, n: int) -> list[int]:
    return [(int(value) >> (8 * i)) & 0xFF for i in range(n)]


class DynamixelBackend(MotorBackend):
    name = "dynamixel"
    simulated = False

    def __init__(
        self,
        config_path: str | Path | None = None,
        *,
        config: DynamixelConfig | None = None,
        port: str | None = None,
        baud: int | None = None,
        protocol: int | None = None,
    ) -> None:
        super().__init__()
        cfg = config if config is not None else (load_config(config_path) if config_path else DynamixelConfig())
        over = {k: v for k, v in (("port", port), ("baud", baud), ("protocol", protocol)) if v is not None}
        if over:
            try:
                cfg = dataclasses.replace(cfg, **over)
            except ValueError as e:
                raise InputError(str(e)) from e
        self.config = cfg
        self.table: ControlTable = TABLES[cfg.protocol]
        self._port = None
        self._ph = None
        self._last_good: np.ndarray | None = None  # raw present positions last read without error
        #: goals a calibrated offset/direction put outside the servo's 0..4095: sent as the nearest end
        self.raw_clipped_values = 0

    # -- bus primitives ------------------------------------------------------------------------
    def _where(self, js: JointServo) -> str:
        c = self.config
        return f"servo ID {js.servo_id} ({js.name}) on {c.port} at {c.baud} bps, protocol {c.protocol}.0"

    def _check_status(self, js: JointServo, result: int, error: int, what: str) -> None:
        if result != COMM_SUCCESS:
            text = self._ph.getTxRxResult(result)
            raise HardwareError(
                f"{self._where(js)}: no valid answer to {what} ({text.strip()}); check the servo has power "
                "(12 V), the cable daisy chain, its ID and baud rate (run `keyclone servos scan`)"
            )
        if error:
            problems = self._describe_error(js, error)
            names = ", ".join(p for p, _ in problems) or f"error 0x{error:02x}"
            hints = "; ".join(h for _, h in problems)
            err = HardwareError(f"{self._where(js)}: reports {names} during {what}" + (f": {hints}" if hints else ""))
            err.problems = [p for p, _ in problems]  # type: ignore[attr-defined]
            raise err

    def _describe_error(self, js: JointServo, error: int) -> list[tuple[str, str]]:
        if self.config.protocol == 1:
            return describe_bits(P1_ERROR_BITS, error)
        out: list[tuple[str, str]] = []
        num = error & 0x7F
        if num:
            out.append((P2_ERROR_NUMBERS.get(num, f"error number {num}"), "check the instruction and values sent"))
        if error & P2_ALERT and self.table.hardware_error_addr is not None:
            addr, _ = self.table.hardware_error_addr
            status, res, _err = self._ph.read1ByteTxRx(self._port, js.servo_id, addr)
            hw = describe_bits(P2_HARDWARE_ERROR_BITS, status) if res == COMM_SUCCESS else []
            out.extend(hw or [("hardware alert", "read Hardware Error Status (address 70) with Dynamixel Wizard")])
        return out

    def _read(self, js: JointServo, addr_size: tuple[int, int], what: str) -> int:
        addr, size = addr_size
        fn = {1: self._ph.read1ByteTxRx, 2: self._ph.read2ByteTxRx, 4: self._ph.read4ByteTxRx}[size]
        for attempt in range(self.config.retries + 1):
            value, result, error = fn(self._port, js.servo_id, addr)
            if result == COMM_SUCCESS or attempt == self.config.retries:
                break
        self._check_status(js, result, error, what)
        return int(value)

    def _write1(self, js: JointServo, addr: int, value: int, what: str) -> None:
        result, error = self._ph.write1ByteTxRx(self._port, js.servo_id, addr, value)
        self._check_status(js, result, error, what)

    def _sync_write(self, raw_goals: np.ndarray, raw_speeds: np.ndarray) -> None:
        sdk = _sdk()
        t = self.table
        group = sdk.GroupSyncWrite(self._port, self._ph, t.sync_start, t.sync_len)
        half = t.sync_len // 2
        for js, g, s in zip(self.config.joints, raw_goals, raw_speeds):
            data = _le(g, half) + _le(s, half) if t.goal_first else _le(s, half) + _le(g, half)
            if not group.addParam(js.servo_id, data):
                raise HardwareError(f"sync write: could not add servo ID {js.servo_id} ({js.name})")
        result = group.txPacket()
        if result != COMM_SUCCESS:
            raise HardwareError(
                f"sync write of the six goals failed on {self.config.port}: "
                f"{self._ph.getTxRxResult(result).strip()}; check the port and cable"
            )

    # -- safe state ----------------------------------------------------------------------------
    def _torque_all(self, on: bool) -> None:
        addr, _ = self.table.torque_enable_addr
        for js in self.config.joints:
            with contextlib.suppress(Exception):  # best effort: the bus may be what failed
                self._ph.write1ByteTxRx(self._port, js.servo_id, addr, 1 if on else 0)

    def _safe_state(self, problems: list[str] | None = None) -> str:
        """Hold the last good position (or relax); returns what was done. Closes the port."""
        done = "none"
        if self._port is None:
            return done
        try:
            if self.config.safe_state == "torque_off" or set(problems or ()) & SHUTDOWN_ERRORS:
                self._torque_all(False)
                done = "torque off"
            elif self._last_good is not None:
                speeds = np.full(N_JOINTS, self.table.counts_per_s_to_raw(MX28_NO_LOAD_COUNTS_PER_S / 4))
                self._sync_write(self._last_good, speeds)
                done = "holding the last good position"
        except Exception:
            pass
        finally:
            with contextlib.suppress(Exception):
                self._port.closePort()
            self._port = None
            self._connected = False
        return done

    def _guard(self, fn, *args):
        try:
            return fn(*args)
        except HardwareError as e:
            done = self._safe_state(getattr(e, "problems", None))
            raise HardwareError(f"{e} [robot safe state: {done}]") from e

    # -- MotorBackend ----------------------------------------------------------------------------
    def _open(self) -> None:
        cfg = self.config
        self._port = open_port(cfg.port, cfg.baud, cfg.latency_timer_ms)
        self._ph = _sdk().PacketHandler(float(cfg.protocol))

    def connect(self) -> None:
        self._open()
        self._guard(self._connect_servos)
        self._connected = True

    def _connect_servos(self) -> None:
        t = self.table
        for js in self.config.joints:
            model, result, error = self._ph.ping(self._port, js.servo_id)
            self._check_status(js, result, error, "ping")
            if self.config.check_model and model != t.model_number:
                raise HardwareError(
                    f"{self._where(js)}: model number {model} ({MODEL_NAMES.get(model, 'unknown model')}), "
                    f"expected {t.model_number} ({t.model_name}); check the ID map in the config and the "
                    f"protocol (MX-28 firmware 1.0 = 29, 2.0 = 30)"
                )
        for js in self.config.joints:
            self._check_mode(js)
        raw = np.array([self._read(js, t.present_position_addr, "read present position") for js in self.config.joints])
        self._last_good = raw
        slow = np.full(N_JOINTS, t.counts_per_s_to_raw(MX28_NO_LOAD_COUNTS_PER_S / 4))
        self._sync_write(raw, slow)  # goal = where it is: torque on must not make it jump
        for js in self.config.joints:
            self._write1(js, t.torque_enable_addr[0], 1, "torque enable")

    def _check_mode(self, js: JointServo) -> None:
        """Refuse a servo that is not in position control (it would spin, not go to a goal)."""
        t = self.table
        if t.protocol == 1:
            cw = self._read(js, t.mode_addrs[0], "read CW angle limit")
            ccw = self._read(js, t.mode_addrs[1], "read CCW angle limit")
            if cw == 0 and ccw == 0:
                raise HardwareError(
                    f"{self._where(js)}: is in wheel mode (CW and CCW angle limits both 0); "
                    "set joint mode limits (e.g. 0 and 4095) with Dynamixel Wizard, torque off"
                )
        else:
            mode = self._read(js, t.mode_addrs[0], "read operating mode")
            if mode != P2_POSITION_MODE:
                raise HardwareError(
                    f"{self._where(js)}: operating mode {mode}, expected {P2_POSITION_MODE} "
                    "(position control); set it with Dynamixel Wizard, torque off"
                )

    def disconnect(self, *, torque_off: bool = False) -> None:
        if self._port is None:
            self._connected = False
            return
        if torque_off:
            self._torque_all(False)
        try:
            self._port.closePort()
        finally:
            self._port = None
            self._connected = False

    def write_goals(self, counts: np.ndarray, speeds_counts_per_s: np.ndarray | None = None) -> None:
        self._require_connected()
        c = np.asarray(counts).reshape(-1)
        if c.shape != (N_JOINTS,):
            raise ValueError(f"goals must be {N_JOINTS} counts, got shape {np.shape(counts)}")
        want = np.array([js.to_raw(int(v)) for js, v in zip(self.config.joints, c)], dtype=np.int64)
        raw = np.clip(want, 0, MAX_COUNT)
        self.raw_clipped_values += int(np.count_nonzero(raw != want))
        sp = np.full(N_JOINTS, MX28_NO_LOAD_COUNTS_PER_S) if speeds_counts_per_s is None else speeds_counts_per_s
        sp = [
            s if np.isfinite(s) and s > 0 else MX28_NO_LOAD_COUNTS_PER_S
            for s in np.asarray(sp, dtype=np.float64).reshape(-1)
        ]
        raw_sp = np.array([self.table.counts_per_s_to_raw(s) for s in sp])
        self._guard(self._sync_write, raw.astype(np.int64), raw_sp)

    def read_positions(self) -> np.ndarray:
        self._require_connected()
        raw = self._guard(self._read_present)
        return np.array([js.from_raw(r) for js, r in zip(self.config.joints, raw)], dtype=np.int64)

    def _read_present(self) -> np.ndarray:
        t = self.table
        raw = self._bulk_read_present()
        if raw is None:  # single reads name the servo when the bulk read fails
            raw = np.array(
                [self._read(js, t.present_position_addr, "read present position") for js in self.config.joints]
            )
        self._last_good = raw
        return raw

    def _bulk_read_present(self) -> np.ndarray | None:
        """One bulk read (0x92), six status packets; None when any answer is missing or bad."""
        addr, size = self.table.present_position_addr
        param: list[int] = []
        for js in self.config.joints:
            if self.config.protocol == 1:
                param += [size, js.servo_id, addr]
            else:
                param += [js.servo_id, addr & 0xFF, addr >> 8, size & 0xFF, size >> 8]
        if self.config.protocol == 1:
            result = self._ph.bulkReadTx(self._port, param, len(param))
        else:
            result = self._ph.bulkReadTx(self._port, param, len(param), False)
        if result != COMM_SUCCESS:
            return None
        raw = []
        for js in self.config.joints:
            data, result, error = self._ph.readRx(self._port, js.servo_id, size)
            if result != COMM_SUCCESS or len(data) != size:
                self._port.is_using = False
                return None
            self._check_status(js, result, error, "bulk read of present position")
            raw.append(int.from_bytes(bytes(data), "little"))
        return np.array(raw)


@dataclass(frozen=True)
class ScanResult:
    servo_id: int
    model_number: int
    model_name: str
    firmware: int | None  # firmware version, None when it could not be read
    error: int  # status error byte of the ping (0 = fine)


def scan(
    port: str, baud: int = 1000000, protocol: int = 1, ids=range(0, 253), latency_timer_ms: float = 16.0, progress=None
) -> list[ScanResult]:
    """Ping every ID in ``ids``; list what answers with its model and firmware. ``progress(done, total, found)``
    is called after each ping. Bad arguments are an ``InputError`` before the port is opened."""
    ids = [int(i) for i in ids]
    try:
        DynamixelConfig(port=port, baud=baud, protocol=protocol, latency_timer_ms=latency_timer_ms)
    except ValueError as e:
        raise InputError(str(e)) from e
    if not ids or min(ids) < 0 or max(ids) > 252:
        raise InputError("servo IDs to scan must be within 0..252")
    sdk = _sdk()
    p = open_port(port, baud, latency_timer_ms)
    ph = sdk.PacketHandler(float(protocol))
    t = TABLES[protocol]
    found: list[ScanResult] = []
    try:
        for n, i in enumerate(ids, 1):
            model, result, error = ph.ping(p, i)
            if result == COMM_SUCCESS:
                fw, res, _ = ph.read1ByteTxRx(p, i, t.firmware_addr[0])
                fw = int(fw) if res == COMM_SUCCESS else None
                found.append(ScanResult(i, int(model), MODEL_NAMES.get(int(model), "unknown"), fw, int(error)))
            if progress is not None:
                progress(n, len(ids), found)
    finally:
        p.closePort()
    return found


def read_present(config: DynamixelConfig) -> list[dict]:
    """Ping each configured servo and read its present position, torque untouched (calibration: in the
    reference pose, arms hanging and elbows straight, ``raw - 2048`` is the joint's ``offset_counts``)."""
    b = DynamixelBackend(config=config)
    b._open()
    out = []
    try:
        for js in config.joints:
            model, result, error = b._ph.ping(b._port, js.servo_id)
            b._check_status(js, result, error, "ping")
            raw = b._read(js, b.table.present_position_addr, "read present position")
            out.append(
                {
                    "joint": js.name,
                    "servo_id": js.servo_id,
                    "model_number": int(model),
                    "raw": int(raw),
                    "counts": js.from_raw(raw),
                    "offset_if_reference_pose": int(raw) - 2048,
                }
            )
    finally:
        b._port.closePort()
    return out
