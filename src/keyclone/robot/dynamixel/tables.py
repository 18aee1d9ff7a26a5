"""Dynamixel MX-28 control tables, Protocol 1.0 and 2.0 (ROBOTIS e-manual); every address is (address, bytes).
Data, unit conversion and error-bit names only; it never talks to a port."""

from __future__ import annotations

from dataclasses import dataclass

from ...kinematics.joints import COUNTS_PER_TURN


@dataclass(frozen=True)
class ControlTable:
    protocol: int  # 1 or 2 (Dynamixel protocol version)
    model_name: str  # what a human calls it
    model_number: int  # value at address 0 (2 bytes) -- MX-28 = 29 (P1), MX-28(2.0) = 30
    firmware_addr: tuple[int, int]
    torque_enable_addr: tuple[int, int]
    present_position_addr: tuple[int, int]
    hardware_error_addr: tuple[int, int] | None  # P2 "Hardware Error Status"; P1 has none (error byte only)
    mode_addrs: tuple[tuple[int, int], ...]  # P1: CW, CCW angle limit (both 0 = wheel mode); P2: operating mode
    speed_unit_rpm: float  # one raw speed unit, rpm
    speed_max_raw: int  # largest raw speed keyclone sends
    #: one sync write covers goal + speed (P1: goal 30, moving speed 32; P2: profile velocity 112, goal 116)
    sync_start: int
    sync_len: int
    goal_first: bool

    def counts_per_s_to_raw(self, counts_per_s: float) -> int:
        """Counts/s -> raw speed value, at least 1 (0 means 'no speed control' on an MX-28)."""
        rpm = abs(float(counts_per_s)) * 60.0 / COUNTS_PER_TURN
        raw = int(round(rpm / self.speed_unit_rpm))
        return max(1, min(self.speed_max_raw, raw))


# fields in ControlTable's order. P1: moving speed unit 0.114 rpm (0..1023), goal 30 then moving speed 32.
# P2: profile velocity unit 0.229 rpm at 112..115, right before goal position 116..119: one 8-byte sync write.
MX28_P1 = ControlTable(1, "MX-28", 29, (2, 1), (24, 1), (36, 2), None, ((6, 2), (8, 2)), 0.114, 1023, 30, 4, True)
MX28_P2 = ControlTable(2, "MX-28(2.0)", 30, (6, 1), (64, 1), (132, 4), (70, 1), ((11, 1),), 0.229, 1023, 112, 8, False)
TABLES = {1: MX28_P1, 2: MX28_P2}
P2_POSITION_MODE = 3  # Operating Mode value of position control (MX-28 (2.0) default)

#: Model numbers a scan may meet, for naming what answered (ROBOTIS e-manual).
MODEL_NAMES = {12: "AX-12A", 18: "AX-18A", 24: "RX-24F", 28: "RX-28", 29: "MX-28", 30: "MX-28(2.0)", 310: "MX-64"}
MODEL_NAMES |= {311: "MX-64(2.0)", 320: "MX-106", 321: "MX-106(2.0)", 1020: "XM430-W350", 1030: "XM430-W210"}
MODEL_NAMES |= {1060: "XL430-W250", 1190: "XL330-M077", 1200: "XL330-M288"}

#: Protocol 1.0 status-packet error byte.
P1_ERROR_BITS = {
    0: ("input voltage", "check the supply is 10-14.8 V (12 V recommended)"),
    1: ("angle limit", "a goal was outside the servo's CW/CCW angle limits (addresses 6/8)"),
    2: ("overheating", "let the servo cool; lower the load or duty"),
    3: ("range", "a value written was out of range"),
    4: ("checksum", "noise on the bus: check cables and termination, lower the baud rate"),
    5: ("overload", "the arm is blocked or overloaded: free it, then power-cycle the servo"),
    6: ("instruction", "unknown instruction: wrong protocol version?"),
}

#: Protocol 2.0 status error byte: bit 7 = alert (see Hardware Error Status), bits 0-6 = number.
P2_ERROR_NUMBERS = dict(enumerate(("result fail", "instruction error", "CRC error", "data range error"), 1))
P2_ERROR_NUMBERS |= {5: "data length error", 6: "data limit error", 7: "access error"}
P2_ALERT = 0x80

#: Protocol 2.0 Hardware Error Status (address 70) bits.
P2_HARDWARE_ERROR_BITS = {
    0: ("input voltage", "check the supply is 10-14.8 V (12 V recommended)"),
    2: ("overheating", "let the servo cool; lower the load or duty"),
    3: ("motor encoder", "the position sensor failed: contact ROBOTIS"),
    4: ("electrical shock", "power-cycle; check the wiring for shorts"),
    5: ("overload", "the arm is blocked or overloaded: free it, then reboot the servo"),
}

#: Errors after which the servo must not keep torque (it shuts down itself anyway).
SHUTDOWN_ERRORS = {"overheating", "overload", "electrical shock", "input voltage", "motor encoder"}


def describe_bits(bits: dict, value: int) -> list[tuple[str, str]]:
    """The (problem, hint) of each bit of ``value`` set in ``bits`` (P1_ERROR_BITS, P2_HARDWARE_ERROR_BITS)."""
    return [bits[b] for b in sorted(bits) if value & (1 << b)]
