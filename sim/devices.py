"""The emulated devices on the virtual bus, each with its control table and its own checks.

- :class:`VirtualServo`: one servo's control table (X series or AX-12A, from :mod:`robot.tables`):
  read-only and EEPROM-while-torque-on writes refused, value ranges, position limits,
  hardware-error flags.
- :class:`VirtualOpenCR`: the ROBOTIS OP3's sub-controller (OpenCR, ID 200) with its IMU
  registers, which a simulator sets from the torso's state (:meth:`VirtualOpenCR.set_imu`).
"""

from __future__ import annotations

import math
import struct


from robot.tables import (
    P1_ANGLE, P1_HARDWARE_BITS, P1_RANGE, P2_ACCESS, P2_ALERT,
    P2_DATA_LENGTH, P2_DATA_LIMIT, P2_DATA_RANGE, OPENCR_ACC_LSB_PER_G, OPENCR_GYRO_LSB_PER_DPS, OPENCR_OP3, OPENCR_OP3_BOARD_TO_BODY, OPENCR_RPY_LSB_PER_DEG,
    STANDARD_GRAVITY_M_S2, DeviceTable, ModelTable, Reg, model,
)


class VirtualServo:
    """One emulated servo: a control table in a bytearray plus the servo's write rules."""

    def __init__(self, dxl_id: int, table: ModelTable | str, *, position_ticks: int | None = None):
        self.model = model(table) if isinstance(table, str) else table
        self.mem = bytearray(self.model.table_size)
        self._id_reg = self.model[Reg.ID]
        self._factory_defaults()
        self.set(Reg.ID, dxl_id)
        if position_ticks is not None:
            self.set(Reg.PRESENT_POSITION, position_ticks)
            self.set(Reg.GOAL_POSITION, position_ticks)
        self.online = True           # False: the servo has disappeared from the bus
        self.registered: tuple[int, bytes] | None = None
        self.goal_writes = 0

    def _factory_defaults(self) -> None:
        for reg, r in self.model.registers.items():
            self._put(r.address, r.size, r.default)

    @property
    def id(self) -> int:
        return self.mem[self._id_reg.address]      # ID is one byte on every model

    @property
    def protocol(self) -> float:
        return self.model.protocol

    def _put(self, address: int, size: int, value: int) -> None:
        self.mem[address:address + size] = int(value).to_bytes(size, "little", signed=value < 0)

    def get(self, reg: Reg) -> int:
        r = self.model[reg]
        signed = r.lo is not None and r.lo < 0
        if not signed and reg in (Reg.PRESENT_CURRENT, Reg.PRESENT_VELOCITY):
            signed = True
        return int.from_bytes(self.mem[r.address:r.address + r.size], "little", signed=signed)

    def set(self, reg: Reg, value: int) -> None:
        """Set a register directly (the servo's own firmware side: no access checks)."""
        r = self.model[reg]
        lim = 1 << (8 * r.size)
        value = int(value)
        if value < 0:
            value = max(value, -(lim >> 1))
        else:
            value = min(value, lim - 1)
        self._put(r.address, r.size, value)

    @property
    def torque_on(self) -> bool:
        return self.get(Reg.TORQUE_ENABLE) == 1

    @property
    def hardware_error(self) -> int:
        """X series: the Hardware Error Status register; AX-12A: the latched error bits."""
        if self.protocol == 2.0:
            return self.get(Reg.HARDWARE_ERROR_STATUS)
        return getattr(self, "_p1_hw", 0)

    def inject_hardware_error(self, bits: int) -> None:
        """Latch a hardware error (as the firmware does); its shutdown turns torque off."""
        if self.protocol == 2.0:
            self.set(Reg.HARDWARE_ERROR_STATUS, self.get(Reg.HARDWARE_ERROR_STATUS) | bits)
        else:
            self._p1_hw = getattr(self, "_p1_hw", 0) | (bits & P1_HARDWARE_BITS)
        self.set(Reg.TORQUE_ENABLE, 0)

    def status_error(self, code: int = 0) -> int:
        """The error byte of a status packet carrying instruction error ``code``."""
        if self.protocol == 2.0:
            return code | (P2_ALERT if self.hardware_error else 0)
        return code | self.hardware_error

    # -- the servo's rules -----------------------------------------------------------------
    def _err(self, which: str) -> int:
        p2 = {"access": P2_ACCESS, "length": P2_DATA_LENGTH, "range": P2_DATA_RANGE, "limit": P2_DATA_LIMIT}
        p1 = {"access": P1_RANGE, "length": P1_RANGE, "range": P1_RANGE, "limit": P1_ANGLE}
        return (p2 if self.protocol == 2.0 else p1)[which]

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        """``(error_code, data)`` for a read of ``length`` bytes at ``address``."""
        if length <= 0 or address < 0 or address + length > len(self.mem):
            return self._err("access"), b""
        return 0, bytes(self.mem[address:address + length])

    def check_write(self, address: int, data: bytes) -> int:
        """The error code a write would get (0: accepted)."""
        end = address + len(data)
        if not data or address < 0 or end > len(self.mem):
            return self._err("access")
        covered = []
        for reg, r in self.model.registers.items():
            if r.address < end and address < r.address + r.size:
                if r.address < address or r.address + r.size > end:
                    return self._err("length")
                covered.append((reg, r))
        if not covered:
            return self._err("access")
        eeprom_locked = self.torque_on if self.protocol == 2.0 else (
            self.model.has(Reg.LOCK) and self.get(Reg.LOCK) == 1)
        for reg, r in covered:
            if r.access != "RW":
                return self._err("access")
            if r.address < self.model.eeprom_end and eeprom_locked:
                return self._err("access")
            raw = data[r.address - address:r.address - address + r.size]
            val = int.from_bytes(raw, "little", signed=r.lo is not None and r.lo < 0)
            if r.lo is not None and not r.lo <= val <= r.hi:
                return self._err("range")
            if reg is Reg.GOAL_POSITION and not self._within_position_limits(val):
                return self._err("limit")
        return 0

    def _within_position_limits(self, ticks: int) -> bool:
        if self.protocol == 2.0:
            return self.get(Reg.MIN_POSITION_LIMIT) <= ticks <= self.get(Reg.MAX_POSITION_LIMIT)
        return self.get(Reg.CW_ANGLE_LIMIT) <= ticks <= self.get(Reg.CCW_ANGLE_LIMIT)

    def write(self, address: int, data: bytes) -> int:
        """Apply a write if the servo accepts it; return the error code."""
        code = self.check_write(address, data)
        if code == 0:
            goal = self.model[Reg.GOAL_POSITION]
            self.mem[address:address + len(data)] = data
            if address <= goal.address < address + len(data):
                self.goal_writes += 1
        return code

    def reboot(self) -> None:
        if self.protocol == 2.0:
            self.set(Reg.HARDWARE_ERROR_STATUS, 0)
        self._p1_hw = 0
        self.set(Reg.TORQUE_ENABLE, 0)

    def factory_reset(self, keep_id: bool) -> None:
        dxl_id = self.id
        self._factory_defaults()
        if keep_id:
            self.set(Reg.ID, dxl_id)


def _int16(x: float, rounding=round) -> int:
    """``x`` rounded (or truncated: ``rounding=int``) into int16, saturating; NaN reads 0."""
    if x != x:
        return 0
    return int(rounding(min(32767.0, max(-32768.0, x))))


class VirtualOpenCR(VirtualServo):
    """The OP3's sub-controller: the OpenCR control table (e-Manual layout) with an IMU behind it.

    It answers PING, READ, WRITE, SYNC_READ/WRITE and BULK_READ/WRITE (Protocol 2.0) like any node
    of the chain; it has no torque, no goal and no hardware-error register. :meth:`set_imu` writes
    the IMU registers from physical values in the robot's body frame, converting them to the
    board's axes, units and int16 range (saturating as the sensor does).
    """

    def __init__(self, dxl_id: int = 200, table: DeviceTable = OPENCR_OP3, *,
                 board_to_body=OPENCR_OP3_BOARD_TO_BODY):
        super().__init__(dxl_id, table)
        self.board_sign = tuple(float(v) for v in board_to_body)
        self.imu_updates = 0
        # the nine int16 IMU registers in address order (contiguous in the e-Manual's table)
        imu = [Reg.GYRO_X, Reg.GYRO_Y, Reg.GYRO_Z, Reg.ACC_X, Reg.ACC_Y, Reg.ACC_Z, Reg.ROLL, Reg.PITCH, Reg.YAW]
        order = sorted(imu, key=lambda reg: self.model[reg].address)
        self._imu_start = self.model[order[0]].address
        if [self.model[reg].address for reg in order] != list(range(self._imu_start, self._imu_start + 18, 2)):
            raise ValueError(f"{self.model.name}: the IMU registers are not one contiguous int16 block")
        self._imu_perm = [imu.index(reg) for reg in order]
        self.rpy_offset_deg = [0.0, 0.0, 0.0]   # set by IMU_Control bits 0-2, as the firmware's calibration

    @property
    def torque_on(self) -> bool:
        return False

    @property
    def hardware_error(self) -> int:
        return 0

    def inject_hardware_error(self, bits: int) -> None:
        raise ValueError(f"{self.model.name} has no hardware error status")

    def write(self, address: int, data: bytes) -> int:
        code = self.check_write(address, data)
        if code == 0:
            self.mem[address:address + len(data)] = data
        return code

    def reboot(self) -> None:
        pass

    def set_imu(self, gyro_rad_s, accel_m_s2, rpy_rad) -> None:
        """Write the IMU registers from body-frame values (x forward, y left, z up).

        Parameters
        ----------
        gyro_rad_s : array-like, shape (3,)
            Angular velocity in the body frame, rad/s (register: 16.4 LSB per deg/s, rounded).
        accel_m_s2 : array-like, shape (3,)
            Specific force in the body frame, m/s^2 (register: 16384 LSB per g, rounded; +-2 g).
        rpy_rad : array-like, shape (3,)
            Roll, pitch, yaw of the body (ZYX), rad (register: degrees x 10 minus the calibrated
            offset, truncated toward zero as the firmware's int16 cast does).
        """
        sx, sy, sz = self.board_sign
        kg = math.degrees(1.0) * OPENCR_GYRO_LSB_PER_DPS
        ka = OPENCR_ACC_LSB_PER_G / STANDARD_GRAVITY_M_S2
        gx, gy, gz = (float(v) for v in gyro_rad_s)
        ax, ay, az = (float(v) for v in accel_m_s2)
        rpy_deg = [sg * math.degrees(float(v)) for sg, v in zip((sx, sy, sz), rpy_rad)]
        ctl = self.get(Reg.IMU_CONTROL)
        if ctl:                                   # calibration asked for: the present angles become 0
            for i in range(3):
                if ctl & (1 << i):
                    self.rpy_offset_deg[i] = rpy_deg[i]
            self.set(Reg.IMU_CONTROL, 0)
        off = self.rpy_offset_deg
        raw = [_int16(sx * gx * kg), _int16(sy * gy * kg), _int16(sz * gz * kg),
               _int16(sx * ax * ka), _int16(sy * ay * ka), _int16(sz * az * ka),
               *(_int16((d - o) * OPENCR_RPY_LSB_PER_DEG, int) for d, o in zip(rpy_deg, off))]
        struct.pack_into("<9h", self.mem, self._imu_start, *(raw[i] for i in self._imu_perm))
        self.imu_updates += 1
