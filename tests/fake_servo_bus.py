"""A fake Dynamixel bus on a pseudo-terminal, speaking the real protocol bytes.

``FakeServoBus(protocol, servos)`` opens a pty; the real ``dynamixel_sdk`` opens the
slave end (``bus.port``) like a U2D2, and a thread answers on the master end:

- Protocol 1.0: ``FF FF ID LEN INSTR PARAMS CHECKSUM`` (checksum = ~sum & 0xFF over
  ID..PARAMS), status ``FF FF ID LEN ERROR PARAMS CHECKSUM``; PING, READ, WRITE,
  SYNC WRITE (0x83, no status).
- Protocol 2.0: ``FF FF FD 00 ID LEN_L LEN_H INSTR PARAMS CRC_L CRC_H`` (CRC-16/IBM
  poly 0x8005 over everything before it, byte stuffing FF FF FD -> FF FF FD FD),
  status instruction 0x55 with an error byte; PING (model + firmware), READ, WRITE,
  SYNC WRITE.
- BULK READ (0x92) in both: every listed servo answers with its own status packet, in
  the order listed (P1 params ``00 (LEN ID ADDR)*``, P2 ``(ID ADDR_L ADDR_H LEN_L LEN_H)*``).

Faults to configure per servo: missing (not on the bus), a wrong model number, not in
position control (P1 wheel mode / P2 velocity mode), error bits in every status packet,
silence after N answers (timeout), a corrupt checksum. Packets with a bad checksum/CRC
are ignored, as a real servo does.
"""

from __future__ import annotations

import os
import select
import threading
import tty
from dataclasses import dataclass, field

PING, READ, WRITE, SYNC_WRITE, BULK_READ, STATUS2 = 0x01, 0x02, 0x03, 0x83, 0x92, 0x55
BROADCAST = 0xFE

# where the fake servo keeps things (the real MX-28 addresses, see tables.py)
P1_ADDR = {"model": 0, "firmware": 2, "torque": 24, "goal": 30, "speed": 32, "present": 36}
P2_ADDR = {"model": 0, "firmware": 6, "torque": 64, "hw_error": 70, "speed": 112, "goal": 116, "present": 132}


def crc16(data: bytes) -> int:
    """CRC-16 (poly 0x8005, init 0, no reflection) as in the Protocol 2.0 e-manual; bitwise."""
    crc = 0
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def p1_checksum(body: bytes) -> int:
    return (~sum(body)) & 0xFF


def stuff(payload: bytes) -> bytes:
    """Protocol 2.0 byte stuffing of INSTR..PARAMS: after FF FF FD (in the original bytes) add FD."""
    out = bytearray()
    for i, b in enumerate(payload):
        out.append(b)
        if b == 0xFD and i >= 2 and payload[i - 2 : i] == b"\xff\xff":
            out.append(0xFD)
    return bytes(out)


def unstuff(payload: bytes) -> bytes:
    out = bytearray()
    i = 0
    while i < len(payload):
        out.append(payload[i])
        if len(out) >= 3 and out[-3:] == b"\xff\xff\xfd" and i + 1 < len(payload) and payload[i + 1] == 0xFD:
            i += 1  # skip the stuffed FD
        i += 1
    return bytes(out)


@dataclass
class FakeServo:
    servo_id: int
    model_number: int = 29  # MX-28 (Protocol 1.0); 30 for MX-28(2.0)
    firmware: int = 41
    position: int = 2048  # present position (raw)
    error: int = 0  # status error byte sent with every answer
    hw_error: int = 0  # P2 Hardware Error Status (address 70)
    silent_after: int | None = None  # stop answering after this many status packets
    corrupt: bool = False  # send a wrong checksum / CRC
    follow: bool = True  # present position jumps to each goal written
    joint_mode: bool = True  # False: P1 wheel mode (both angle limits 0) / P2 velocity mode
    answers: int = 0
    memory: bytearray = field(default_factory=lambda: bytearray(256))
    writes: list = field(default_factory=list)  # (address, bytes) of every write / sync write received

    def init_memory(self, protocol: int) -> None:
        a = P1_ADDR if protocol == 1 else P2_ADDR
        self.memory[a["model"] : a["model"] + 2] = self.model_number.to_bytes(2, "little")
        if protocol == 1:  # joint mode: CW limit 0, CCW limit 4095 (factory setting)
            self.memory[6:8] = (0).to_bytes(2, "little")
            self.memory[8:10] = (4095 if self.joint_mode else 0).to_bytes(2, "little")
        else:  # operating mode 3 = position control (factory setting)
            self.memory[11] = 3 if self.joint_mode else 1
        self.memory[a["firmware"]] = self.firmware
        self._sync_present(protocol)
        if protocol == 2:
            self.memory[a["hw_error"]] = self.hw_error

    def _sync_present(self, protocol: int) -> None:
        if protocol == 1:
            self.memory[36:38] = int(self.position).to_bytes(2, "little")
        else:
            self.memory[132:136] = int(self.position).to_bytes(4, "little", signed=True)

    def write(self, protocol: int, addr: int, data: bytes) -> None:
        self.writes.append((addr, bytes(data)))
        self.memory[addr : addr + len(data)] = data
        a = P1_ADDR if protocol == 1 else P2_ADDR
        size = 2 if protocol == 1 else 4
        g = a["goal"]
        if self.follow and addr <= g and addr + len(data) >= g + size:
            self.position = int.from_bytes(self.memory[g : g + size], "little")
            self._sync_present(protocol)

    def torque(self, protocol: int) -> int:
        return self.memory[(P1_ADDR if protocol == 1 else P2_ADDR)["torque"]]

    def goal(self, protocol: int) -> int:
        a = (P1_ADDR if protocol == 1 else P2_ADDR)["goal"]
        return int.from_bytes(self.memory[a : a + (2 if protocol == 1 else 4)], "little")

    def speed(self, protocol: int) -> int:
        a = (P1_ADDR if protocol == 1 else P2_ADDR)["speed"]
        return int.from_bytes(self.memory[a : a + (2 if protocol == 1 else 4)], "little")


class FakeServoBus:
    """Context manager: ``with FakeServoBus(1, servos) as bus: ... bus.port ...``."""

    def __init__(self, protocol: int, servos: list[FakeServo]) -> None:
        if protocol not in (1, 2):
            raise ValueError("protocol must be 1 or 2")
        self.protocol = protocol
        self.servos = {s.servo_id: s for s in servos}
        for s in servos:
            s.init_memory(protocol)
        self.packets: list[tuple[int, int, bytes]] = []  # (id, instruction, params) of every valid packet
        self.bad_packets = 0
        self._stop = threading.Event()
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        self._buf = bytearray()
        self._thread = threading.Thread(target=self._run, name="fake-servo-bus", daemon=True)

    def __enter__(self) -> FakeServoBus:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    # -- the bus thread ------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            r, _, _ = select.select([self._master], [], [], 0.02)
            if not r:
                continue
            try:
                chunk = os.read(self._master, 4096)
            except OSError:
                return
            self._buf.extend(chunk)
            while self._parse_one():
                pass

    def _send(self, data: bytes) -> None:
        os.write(self._master, data)

    def _parse_one(self) -> bool:
        return self._parse_p1() if self.protocol == 1 else self._parse_p2()

    def _parse_p1(self) -> bool:
        b = self._buf
        i = b.find(b"\xff\xff")
        if i < 0:
            del b[: max(0, len(b) - 1)]
            return False
        del b[:i]
        if len(b) < 4:
            return False
        length = b[3]
        total = length + 4
        if len(b) < total:
            return False
        pkt = bytes(b[:total])
        del b[:total]
        body = pkt[2:-1]
        if p1_checksum(body) != pkt[-1] or length < 2:
            self.bad_packets += 1
            return True
        self._handle(pkt[2], pkt[4], pkt[5:-1])
        return True

    def _parse_p2(self) -> bool:
        b = self._buf
        i = b.find(b"\xff\xff\xfd\x00")
        if i < 0:
            del b[: max(0, len(b) - 3)]
            return False
        del b[:i]
        if len(b) < 7:
            return False
        length = b[5] | (b[6] << 8)
        total = 7 + length
        if len(b) < total:
            return False
        pkt = bytes(b[:total])
        del b[:total]
        if crc16(pkt[:-2]) != (pkt[-2] | (pkt[-1] << 8)) or length < 3:
            self.bad_packets += 1
            return True
        payload = unstuff(pkt[7:-2])
        self._handle(pkt[4], payload[0], payload[1:])
        return True

    def _handle(self, sid: int, instr: int, params: bytes) -> None:
        self.packets.append((sid, instr, bytes(params)))
        p = self.protocol
        if instr == SYNC_WRITE:
            if p == 1:
                addr, n = params[0], params[1]
                rest = params[2:]
                step = 1 + n
            else:
                addr, n = params[0] | (params[1] << 8), params[2] | (params[3] << 8)
                rest = params[4:]
                step = 1 + n
            for k in range(0, len(rest) - step + 1, step):
                s = self.servos.get(rest[k])
                if s is not None and not self._silent(s):
                    s.write(p, addr, rest[k + 1 : k + step])
            return
        if instr == BULK_READ:
            if p == 1:
                items = [(params[k + 1], params[k + 2], params[k]) for k in range(1, len(params) - 2, 3)]
            else:
                items = [
                    (params[k], params[k + 1] | (params[k + 2] << 8), params[k + 3] | (params[k + 4] << 8))
                    for k in range(0, len(params) - 4, 5)
                ]
            for bid, addr, n in items:
                s = self.servos.get(bid)
                if s is not None and not self._silent(s):
                    if p == 2:
                        s.memory[P2_ADDR["hw_error"]] = s.hw_error
                    self._status(s, bytes(s.memory[addr : addr + n]))
            return
        s = self.servos.get(sid)
        if s is None or sid == BROADCAST or self._silent(s):
            return  # nobody answers: the SDK times out
        if instr == PING:
            data = b"" if p == 1 else s.model_number.to_bytes(2, "little") + bytes([s.firmware])
            self._status(s, data)
        elif instr == READ:
            if p == 1:
                addr, n = params[0], params[1]
            else:
                addr, n = params[0] | (params[1] << 8), params[2] | (params[3] << 8)
            if p == 2:
                s.memory[P2_ADDR["hw_error"]] = s.hw_error
            self._status(s, bytes(s.memory[addr : addr + n]))
        elif instr == WRITE:
            addr = params[0] if p == 1 else params[0] | (params[1] << 8)
            s.write(p, addr, params[1:] if p == 1 else params[2:])
            self._status(s, b"")
        else:  # unknown instruction: instruction error
            self._status(s, b"", error=(1 << 6) if p == 1 else 0x02)

    def _silent(self, s: FakeServo) -> bool:
        return s.silent_after is not None and s.answers >= s.silent_after

    def _status(self, s: FakeServo, data: bytes, error: int | None = None) -> None:
        err = s.error if error is None else error
        s.answers += 1
        if self.protocol == 1:
            body = bytes([s.servo_id, len(data) + 2, err]) + data
            chk = p1_checksum(body) ^ (0xFF if s.corrupt else 0)
            self._send(b"\xff\xff" + body + bytes([chk]))
        else:
            payload = stuff(bytes([STATUS2, err]) + data)
            n = len(payload) + 2
            head = b"\xff\xff\xfd\x00" + bytes([s.servo_id, n & 0xFF, n >> 8])
            crc = crc16(head + payload) ^ (0xFFFF if s.corrupt else 0)
            self._send(head + payload + bytes([crc & 0xFF, crc >> 8]))
