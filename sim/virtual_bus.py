"""A chain of emulated Dynamixel devices that answers the real protocol bytes.

:class:`VirtualBus` takes instruction bytes (``handle(data, now_s)``) and returns the status packets
(with the time each is on the wire: return delay plus transmission), for PING, READ, WRITE,
REG_WRITE/ACTION, FACTORY_RESET, REBOOT, CLEAR, SYNC_READ, SYNC_WRITE, BULK_READ, BULK_WRITE in
Protocol 2.0 and the Protocol 1.0 subset each model supports. Fault injection: dropped, corrupted
and delayed replies, a servo that disappears, hardware-error flags. The devices are in
:mod:`sim.devices`; the serial and pseudo-terminal ports in :mod:`sim.serial_port`.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np

from robot.tables import (
    INST_ACTION, INST_BULK_READ, INST_BULK_WRITE, INST_CLEAR, INST_FACTORY_RESET, INST_PING,
    INST_READ, INST_REBOOT, INST_REG_WRITE, INST_SYNC_READ, INST_SYNC_WRITE, INST_WRITE,
    P1_CHECKSUM, P1_INSTRUCTION, P1_RANGE, P2_CRC, P2_DATA_LENGTH, P2_INSTRUCTION, Reg,
)
from sim.devices import VirtualOpenCR, VirtualServo
from sim.protocol import BROADCAST_ID, Packet, StreamParser, encode_status_v2, encode_v1


@dataclass
class FaultPlan:
    """What goes wrong on the bus (for tests). Probabilities are per status packet."""

    drop_prob: float = 0.0
    corrupt_prob: float = 0.0
    delay_prob: float = 0.0
    delay_s: float = 0.05
    seed: int = 0
    rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)


@dataclass
class BusStats:
    instructions: int = 0
    replies: int = 0
    dropped_replies: int = 0
    corrupted_replies: int = 0
    delayed_replies: int = 0
    instruction_errors: int = 0   # unsupported or malformed instructions (answered with an error)


class VirtualBus:
    """A daisy chain of :class:`VirtualServo` on one protocol.

    ``handle(data, now_s)`` parses instruction bytes and returns ``[(ready_s, status_bytes)]``.
    With ``realtime`` the reply is ready after the servo's Return Delay Time plus the time its
    bytes take at ``baud_rate``; otherwise at once. ``lock`` guards the tables when a simulator
    thread shares them.
    """

    def __init__(self, servos: list[VirtualServo], *, protocol: float | None = None,
                 baud_rate: int = 1_000_000, realtime: bool = False, faults: FaultPlan | None = None,
                 devices: list[VirtualServo] | None = None):
        if not servos:
            raise ValueError("a virtual bus needs at least one servo")
        self.protocol = protocol if protocol is not None else servos[0].protocol
        self.servos = servos
        self.devices = list(devices or [])   # nodes that are not servos (the OP3's OpenCR)
        self.baud_rate = baud_rate
        self.realtime = realtime
        self.faults = faults or FaultPlan()
        self.parser = StreamParser(self.protocol, status=False)
        self.stats = BusStats()
        self.lock = threading.RLock()
        self.kinematic = True       # without a simulator: present follows goal at the speed limit
        self._last_now: float | None = None
        self.generation = 0           # bumped by every handled packet (a simulator re-reads goals)

    @classmethod
    def from_profile(cls, profile, *, angles_rad=None, **kwargs) -> "VirtualBus":
        """One servo per profile entry (its ID and model), present position at ``angles_rad``."""
        angles = np.zeros(profile.num_servos) if angles_rad is None else np.asarray(angles_rad)
        servos = [VirtualServo(s.id, s.model, position_ticks=s.to_ticks(a)) for s, a in zip(profile.servos, angles)]
        imu = getattr(profile, "imu", None)
        if imu is not None and "devices" not in kwargs:
            kwargs["devices"] = [VirtualOpenCR(imu.id, imu.model)]
        return cls(servos, protocol=profile.protocol, baud_rate=profile.baud_rate, **kwargs)

    @property
    def imu(self) -> VirtualOpenCR | None:
        """The first online IMU device on the bus (None when there is none)."""
        for d in self.devices:
            if isinstance(d, VirtualOpenCR) and d.online:
                return d
        return None

    @property
    def bad_packets(self) -> int:
        return self.parser.stats.bad_packets

    def servo(self, dxl_id: int) -> VirtualServo | None:
        """The online servo (or other device) answering to ``dxl_id`` (None when there is none)."""
        for s in self.servos:
            if s.online and s.mem[s._id_reg.address] == dxl_id:
                return s
        for s in self.devices:
            if s.online and s.mem[s._id_reg.address] == dxl_id:
                return s
        return None

    # -- time --------------------------------------------------------------------------------
    def advance(self, now_s: float) -> None:
        """Move present positions toward goals (only while no simulator drives the servos)."""
        if self._last_now is None:
            self._last_now = now_s
            return
        dt = max(0.0, now_s - self._last_now)
        self._last_now = now_s
        if not self.kinematic or dt == 0.0:
            return
        for s in self.servos:
            if not s.torque_on:
                continue
            goal, pres = s.get(Reg.GOAL_POSITION), s.get(Reg.PRESENT_POSITION)
            step = s.model.max_speed_dps * dt * s.model.ticks_per_turn / 360.0
            s.set(Reg.PRESENT_POSITION, pres + int(np.clip(goal - pres, -step, step)))

    # -- the wire ----------------------------------------------------------------------------
    def handle(self, data: bytes, now_s: float) -> list[tuple[float, bytes]]:
        """Process instruction bytes; never raises on any input."""
        with self.lock:
            self.advance(now_s)
            replies: list[tuple[int, bytes]] = []
            for pkt in self.parser.feed(bytes(data), now_s):
                self.generation += 1
                try:
                    replies.extend(self._dispatch(pkt))
                except (IndexError, ValueError):  # malformed parameters of a well-formed packet
                    self.stats.instruction_errors += 1
            return self._schedule(replies, now_s)

    def _schedule(self, replies: list[tuple[int, bytes]], now_s: float) -> list[tuple[float, bytes]]:
        out = []
        t = now_s
        f = self.faults
        for dxl_id, pkt in replies:
            if f.drop_prob and f.rng.random() < f.drop_prob:
                self.stats.dropped_replies += 1
                continue
            if f.corrupt_prob and f.rng.random() < f.corrupt_prob:
                b = bytearray(pkt)
                i = int(f.rng.integers(2, len(b)))
                b[i] ^= int(f.rng.integers(1, 256))
                pkt = bytes(b)
                self.stats.corrupted_replies += 1
            if self.realtime:
                s = self.servo(dxl_id)
                delay_us = 2 * (s.get(Reg.RETURN_DELAY_TIME) if s else 250)
                t = max(t, now_s) + delay_us * 1e-6 + len(pkt) * 10.0 / self.baud_rate
            ready = t
            if f.delay_prob and f.rng.random() < f.delay_prob:
                ready = t + f.delay_s
                self.stats.delayed_replies += 1
            self.stats.replies += 1
            out.append((ready, pkt))
        return out

    def _status(self, s: VirtualServo, code: int = 0, params: bytes = b"") -> tuple[int, bytes]:
        err = s.status_error(code)
        if self.protocol == 2.0:
            return s.id, encode_status_v2(s.id, err, params)
        return s.id, encode_v1(s.id, err, params)

    def _answers(self, s: VirtualServo, inst: int) -> bool:
        """Status Return Level: 0 only PING, 1 PING and READ, 2 everything."""
        level = s.get(Reg.STATUS_RETURN_LEVEL)
        return inst == INST_PING or level == 2 or (level == 1 and inst in (INST_READ, INST_SYNC_READ, INST_BULK_READ))

    def _dispatch(self, pkt: Packet) -> list[tuple[int, bytes]]:
        self.stats.instructions += 1
        if not pkt.valid:  # corrupt instruction with a readable ID: the addressed servo says so
            s = self.servo(pkt.id)
            if s is None or pkt.id == BROADCAST_ID:
                return []
            return [self._status(s, P2_CRC if self.protocol == 2.0 else P1_CHECKSUM)]
        if pkt.id == BROADCAST_ID:
            return self._broadcast(pkt)
        s = self.servo(pkt.id)
        if s is None:
            return []
        code, params = self._unicast(s, pkt)
        if code is None or not self._answers(s, pkt.instruction):
            return []
        if code:
            self.stats.instruction_errors += 1
        return [self._status(s, code, params)]

    def _addr_len(self, p: bytes) -> tuple[int, int]:
        if self.protocol == 2.0:
            return p[0] | (p[1] << 8), p[2] | (p[3] << 8)
        return p[0], p[1]

    def _unicast(self, s: VirtualServo, pkt: Packet) -> tuple[int | None, bytes]:
        inst, p = pkt.instruction, pkt.params
        p2 = self.protocol == 2.0
        bad_inst = P2_INSTRUCTION if p2 else P1_INSTRUCTION
        bad_len = P2_DATA_LENGTH if p2 else P1_RANGE
        if inst not in s.model.instructions:
            return bad_inst, b""
        if inst == INST_PING:
            if p2:
                mn = s.get(Reg.MODEL_NUMBER)
                return 0, bytes([mn & 0xFF, mn >> 8, s.get(Reg.FIRMWARE_VERSION)])
            return 0, b""
        if inst == INST_READ:
            if len(p) != (4 if p2 else 2):
                return bad_len, b""
            addr, n = self._addr_len(p)
            code, data = s.read(addr, n)
            return code, data
        if inst in (INST_WRITE, INST_REG_WRITE):
            k = 2 if p2 else 1
            if len(p) <= k:
                return bad_len, b""
            addr = p[0] | (p[1] << 8) if p2 else p[0]
            if inst == INST_REG_WRITE:
                code = s.check_write(addr, p[k:])
                if code == 0:
                    s.registered = (addr, bytes(p[k:]))
                return code, b""
            return s.write(addr, p[k:]), b""
        if inst == INST_ACTION:
            if s.registered is None:
                return bad_inst, b""
            addr, data = s.registered
            s.registered = None
            return s.write(addr, data), b""
        if inst == INST_REBOOT:
            s.reboot()
            return 0, b""
        if inst == INST_FACTORY_RESET:
            s.factory_reset(keep_id=bool(p2 and p and p[0] in (0x01, 0x02)))
            return 0, b""
        if inst == INST_CLEAR:
            return 0, b""
        return bad_inst, b""  # SYNC/BULK must be broadcast

    def _broadcast(self, pkt: Packet) -> list[tuple[int, bytes]]:
        inst, p = pkt.instruction, pkt.params
        p2 = self.protocol == 2.0
        out: list[tuple[int, bytes]] = []
        online = [s for s in self.servos + self.devices if s.online]
        if inst == INST_PING:
            if p2:  # every servo answers, in ID order
                for s in sorted(online, key=lambda s: s.id):
                    out.append(self._status(s, 0, self._unicast(s, pkt)[1]))
            return out
        if inst in (INST_WRITE, INST_REG_WRITE, INST_ACTION, INST_REBOOT, INST_FACTORY_RESET, INST_CLEAR):
            for s in online:
                if inst in s.model.instructions:
                    self._unicast(s, pkt)
            return []
        if inst == INST_SYNC_WRITE:
            addr, n = self._addr_len(p)
            k = 4 if p2 else 2
            body = p[k:]
            if n <= 0 or len(body) % (n + 1):
                self.stats.instruction_errors += 1
                return []
            for i in range(0, len(body), n + 1):
                s = self.servo(body[i])
                if s is not None:
                    s.write(addr, bytes(body[i + 1:i + 1 + n]))
            return []
        if inst == INST_SYNC_READ and p2:
            addr, n = self._addr_len(p)
            for dxl_id in p[4:]:
                s = self.servo(dxl_id)
                if s is not None and INST_SYNC_READ in s.model.instructions:
                    code, data = s.read(addr, n)
                    out.append(self._status(s, code, data))
            return out
        if inst == INST_BULK_READ:
            if p2:
                if len(p) % 5:
                    self.stats.instruction_errors += 1
                    return []
                items = [(p[i], p[i + 1] | (p[i + 2] << 8), p[i + 3] | (p[i + 4] << 8)) for i in range(0, len(p), 5)]
            else:
                body = p[1:]
                if len(body) % 3:
                    self.stats.instruction_errors += 1
                    return []
                items = [(body[i + 1], body[i + 2], body[i]) for i in range(0, len(body), 3)]
            for dxl_id, addr, n in items:
                s = self.servo(dxl_id)
                if s is not None and INST_BULK_READ in s.model.instructions:
                    code, data = s.read(addr, n)
                    out.append(self._status(s, code, data))
            return out
        if inst == INST_BULK_WRITE and p2:
            i = 0
            while i + 5 <= len(p):
                dxl_id, addr, n = p[i], p[i + 1] | (p[i + 2] << 8), p[i + 3] | (p[i + 4] << 8)
                s = self.servo(dxl_id)
                if s is not None:
                    s.write(addr, bytes(p[i + 5:i + 5 + n]))
                i += 5 + n
            return []
        self.stats.instruction_errors += 1
        return []
