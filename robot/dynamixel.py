"""The Dynamixel driver: a robot profile on a serial bus, through dynamixel-sdk only.

One :class:`DynamixelDriver` opens the port, finds and checks the servos, configures position
mode and speed limits, streams one ``GroupSyncWrite`` of all goal positions per control tick, and
reads position, current or load, temperature and hardware-error status at a lower rate
(``GroupSyncRead`` on Protocol 2.0; one READ per servo, round-robin, on Protocol 1.0, whose
AX-12A has no sync read and whose bulk read dynamixel-sdk 4.1 cannot send).

When the profile has an IMU (the OP3's sub-controller, OpenCR, ID 200), :meth:`check_models`
checks it too (and switches the servos' power on through it), and every control tick reads its
contiguous gyro/accelerometer/roll-pitch-yaw block with one READ after the sync write;
:attr:`DynamixelDriver.imu` holds the latest :class:`~robot.imu.ImuReading` (None without an IMU
or after a failed read, which is counted, never raised).

Safety sits in the write path, and only there: every goal is clipped to the profile limits and
to the velocity limit for one tick at the control rate (both counted in ``counters.clamped_limit``
and ``counters.clamped_velocity``), and the angles actually sent are returned. A servo hardware error
(overload, overheating, voltage, ...) or a lost bus triggers :meth:`safe_stop`: stop streaming,
hold the present position, then torque off, and raise :class:`~mdot_live.core.errors.BusError`
naming the servo. :meth:`close` eases to the rest pose at a safe speed before torque off. A
``stop`` callable ends an ease within a tick (:meth:`ease_to`, :meth:`start`, :meth:`close`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import dynamixel_sdk as sdk
import numpy as np

from mdot_live.core.errors import BusError
from mdot_live.core.shutdown import StopRequested
from robot.imu import ImuReading, decode_imu_block
from robot.profile import RobotProfile
from robot.tables import (
    HW_FAULT_BITS, OPENCR_IMU_BLOCK, P1_HARDWARE_BITS, XM_ACCEL_UNIT_DPS2, XM_VELOCITY_UNIT_DPS, AX_SPEED_UNIT_DPS,
    Reg,
)

try:  # pyserial lets termios.error (not an OSError) escape when the device vanishes mid-exchange
    from termios import error as _TermiosError
except ImportError:  # pragma: no cover - no termios off POSIX
    class _TermiosError(Exception):
        pass

COMM_OK = sdk.COMM_SUCCESS
# What a serial exchange can raise when the port fails: SerialException (an OSError), termios.error
# from tcflush on an unplugged USB adapter or a closed pseudo-terminal, and the SDK's own slips.
TRANSPORT_ERRORS = (OSError, _TermiosError, ValueError, IndexError, TypeError)
POWER_ON_SETTLE_S = 0.5  # after the OP3's sub-controller switches the servos' power on


@dataclass
class BusCounters:
    """Communication counters (every failed exchange is counted once per try)."""

    sync_writes: int = 0
    reads: int = 0
    tx_errors: int = 0
    rx_timeouts: int = 0
    rx_corrupt: int = 0
    status_errors: int = 0
    retries: int = 0
    imu_reads: int = 0
    imu_failures: int = 0       # IMU reads that failed (driver.imu is None until the next good one)
    clamped_limit: int = 0      # joint-ticks whose wanted angle was outside the profile limits
    clamped_velocity: int = 0   # joint-ticks whose step the velocity limit cut (see safe_goal)

    @property
    def errors(self) -> int:
        return self.tx_errors + self.rx_timeouts + self.rx_corrupt + self.status_errors


@dataclass
class ServoState:
    """The last state read from the servos (``nan`` where never read)."""

    position_rad: np.ndarray
    current_or_load: np.ndarray
    temperature_c: np.ndarray
    hardware_error: np.ndarray


class DynamixelDriver:
    """Drive the servos of ``profile`` on ``port`` (or an injected ``port_handler``).

    Parameters
    ----------
    profile : RobotProfile
    port : str, optional
        Serial device; the profile's port when omitted.
    port_handler : dynamixel_sdk.PortHandler, optional
        Use this handler instead of opening ``port`` (e.g. the in-process virtual bus).
    state_every : int
        Read the servos' state every this many ticks.
    retries : int
        Extra tries of a failed read before it counts as lost.
    lost_after : int
        Consecutive failed state reads after which the bus is considered lost.
    sleep : callable
        ``sleep(seconds)``, the pacing of easing and holding (a simulator's stepper, a test's fake).
    clock : callable
        ``clock()`` in seconds, the time stamp of IMU readings.
    control_rate_hz : float, optional
        Rate of :meth:`write_goals` calls (the profile's when omitted): the write path's velocity
        clip allows one tick of ``1 / control_rate_hz`` per call.
    """

    def __init__(self, profile: RobotProfile, *, port: str | None = None, port_handler=None,
                 baud_rate: int | None = None, state_every: int = 5, retries: int = 2,
                 lost_after: int = 3, hold_s: float = 0.3, ease_speed_dps: float = 45.0, sleep=time.sleep,
                 clock=time.monotonic, control_rate_hz: float | None = None):
        self.profile = profile
        self.port_name = port or profile.port
        self.baud_rate = baud_rate or profile.baud_rate
        self.port = port_handler
        self._own_port = port_handler is None
        self.packet = sdk.PacketHandler(profile.protocol)
        self.state_every = max(1, int(state_every))
        self.retries = retries
        self.lost_after = lost_after
        self.hold_s = hold_s
        self.ease_speed_dps = ease_speed_dps
        self.sleep = sleep
        self.clock = clock
        self.imu: ImuReading | None = None   # the latest IMU reading (None: no IMU, or the last read failed)
        self.control_rate_hz = float(control_rate_hz or profile.control_rate_hz)
        self._dt_s = 1.0 / self.control_rate_hz
        self.counters = BusCounters()
        n = profile.num_servos
        self.state = ServoState(np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan), np.zeros(n, int))
        self.last_goal_rad: np.ndarray | None = None
        self.streaming = False
        self.stopped_reason: str | None = None
        self.is_open = False
        self._tick = 0
        self._read_fail_streak = 0
        self._rr = 0  # round-robin index (Protocol 1.0 reads)
        m = profile.servos[0].model
        self._goal = m[Reg.GOAL_POSITION]
        self._sync_write = None
        self._sync_state = None
        self._sync_hw = None
        self._transport_error: Exception | None = None

    # -- connection ----------------------------------------------------------------------------
    def _where(self) -> str:
        return f"{self.port_name} at {self.baud_rate} baud"

    def _name(self, dxl_id: int) -> str:
        for s in self.profile.servos:
            if s.id == dxl_id:
                return f"servo {s.joint} (ID {dxl_id})"
        imu = self.profile.imu
        if imu is not None and imu.id == dxl_id:
            return f"IMU {imu.model.name} (ID {dxl_id})"
        return f"servo ID {dxl_id}"

    def open(self) -> "DynamixelDriver":
        """Open the port at the baud rate (BusError naming the port on failure)."""
        if self.port is None:
            self.port = sdk.PortHandler(self.port_name)
        try:
            ok = self.port.openPort() and self.port.setBaudRate(self.baud_rate)
        except Exception as exc:  # pyserial raises SerialException (an OSError) or ValueError
            raise BusError(f"cannot open {self._where()}: {exc}") from exc
        if not ok:
            raise BusError(f"cannot open {self._where()} (unsupported baud rate?)")
        self.is_open = True
        self._sync_write = sdk.GroupSyncWrite(self.port, self.packet, self._goal.address, self._goal.size)
        for s in self.profile.servos:
            self._sync_write.addParam(s.id, [0] * self._goal.size)
        if self.profile.protocol == 2.0:
            m = self.profile.servos[0].model
            start = m[Reg.PRESENT_CURRENT].address
            end = m[Reg.PRESENT_TEMPERATURE].address + 1
            self._state_span = (start, end - start)
            self._sync_state = sdk.GroupSyncRead(self.port, self.packet, start, end - start)
            hw = m[Reg.HARDWARE_ERROR_STATUS]
            self._sync_hw = sdk.GroupSyncRead(self.port, self.packet, hw.address, hw.size)
            for s in self.profile.servos:
                self._sync_state.addParam(s.id)
                self._sync_hw.addParam(s.id)
        return self

    def _result(self, result: int, error: int = 0) -> bool:
        """Count the outcome of one exchange; True when it succeeded without a status error."""
        if result == COMM_OK:
            if error and self._status_is_comm_error(error):
                self.counters.status_errors += 1
                return False
            return True
        if result == sdk.COMM_RX_TIMEOUT:
            self.counters.rx_timeouts += 1
        elif result == sdk.COMM_RX_CORRUPT:
            self.counters.rx_corrupt += 1
        else:
            self.counters.tx_errors += 1
        return False

    def _status_is_comm_error(self, error: int) -> bool:
        if self.profile.protocol == 2.0:
            return bool(error & 0x7F)
        return bool(error & ~P1_HARDWARE_BITS & 0x7F)

    def _call(self, fn, *args):
        """Run one SDK exchange; a transport exception is a counted failure, never an escape."""
        try:
            return fn(*args)
        except TRANSPORT_ERRORS as exc:
            self.counters.tx_errors += 1
            self._transport_error = exc
            self.port.is_using = False
            return None

    def ping(self, dxl_id: int) -> int | None:
        """Model number of servo ``dxl_id``, or None when it does not answer."""
        for _ in range(1 + self.retries):
            r = self._call(self.packet.ping, self.port, dxl_id)
            if r is not None and self._result(r[1], r[2] & 0x7F if self.profile.protocol == 2.0 else 0):
                return r[0]
        return None

    def scan(self, ids=None) -> dict[int, int]:
        """``{id: model_number}`` of every servo that answers (Protocol 2.0: broadcast ping)."""
        if self.profile.protocol == 2.0 and ids is None:
            r = self._call(self.packet.broadcastPing, self.port)
            if r is not None and r[1] == COMM_OK:
                return {i: v[0] for i, v in sorted(r[0].items())}
            ids = range(0, 253)
        ids = range(0, 253) if ids is None else ids
        found = {}
        for i in ids:
            m = self.ping(i)
            if m is not None:
                found[i] = m
        return found

    def check_models(self) -> None:
        """Every profile servo (and the IMU, if the profile has one) answers with its model number.

        On the OP3 the sub-controller carrying the IMU also switches the servos' power: when its
        DYNAMIXEL Power register reads 0 it is set to 1 and the servos get
        :data:`POWER_ON_SETTLE_S` to start before they are pinged.
        """
        missing, wrong = [], []
        garbled = self.counters.rx_corrupt
        imu = self.profile.imu
        imu_model = None
        if imu is not None:
            imu_model = self.ping(imu.id)
            if imu_model == imu.model.model_number:
                self._servo_power_on(imu)
        for s in self.profile.servos:
            m = self.ping(s.id)
            if m is None:
                missing.append(f"{s.joint} (ID {s.id})")
            elif m != s.model.model_number:
                wrong.append(f"{s.joint} (ID {s.id}) is model {m}, profile says {s.model.name} ({s.model.model_number})")
        what = "servo model"
        if imu is not None and imu_model is not None and imu_model != imu.model.model_number:
            what = "model"
            wrong.append(f"IMU (ID {imu.id}) is model {imu_model}, profile says {imu.model.name} "
                         f"({imu.model.model_number})")
        garbled = self.counters.rx_corrupt - garbled
        silent = [f"servo(s) {', '.join(missing)}"] if missing else []
        if imu is not None and imu_model is None:
            silent.append(f"the IMU {imu.model.name} (ID {imu.id})")
        if silent:
            raise BusError(f"no answer on {self._where()} from {' and '.join(silent)}"
                           + (f" ({garbled} garbled replies: check the baud rate and the protocol)" if garbled else ""))
        if wrong:
            raise BusError(f"wrong {what} on {self._where()}: {'; '.join(wrong)}")

    def _servo_power_on(self, imu) -> None:
        """Through the OP3's sub-controller: DYNAMIXEL Power on (if off), then let the servos start."""
        reg = imu.model[Reg.DYNAMIXEL_POWER]
        r = self._call(self.packet.read1ByteTxRx, self.port, imu.id, reg.address)
        if r is not None and self._result(r[1], r[2] & 0x7F) and r[0] == 0:
            self._write(imu.id, Reg.DYNAMIXEL_POWER, 1, table=imu.model)
            self.sleep(POWER_ON_SETTLE_S)

    def _write(self, dxl_id: int, reg: Reg, value: int, *, table=None) -> None:
        m = table or self.profile.servos[0].model
        r = m[reg]
        fn = {1: self.packet.write1ByteTxRx, 2: self.packet.write2ByteTxRx, 4: self.packet.write4ByteTxRx}[r.size]
        for _ in range(1 + self.retries):
            res = self._call(fn, self.port, dxl_id, r.address, int(value) & ((1 << (8 * r.size)) - 1))
            if res is not None and self._result(*res):
                return
            self.counters.retries += 1
        raise BusError(f"{self._name(dxl_id)} on {self._where()}: writing {reg.value} = {value} failed")

    def set_torque(self, on: bool, *, strict: bool = True) -> list[int]:
        """Torque on/off for every servo; returns the IDs that did not confirm."""
        failed = []
        for s in self.profile.servos:
            try:
                self._write(s.id, Reg.TORQUE_ENABLE, 1 if on else 0)
            except BusError:
                failed.append(s.id)
        if failed and strict:
            raise BusError(f"torque {'on' if on else 'off'} not confirmed by "
                           + ", ".join(self._name(i) for i in failed) + f" on {self._where()}")
        if not on:
            self.streaming = False
        return failed

    def configure(self) -> None:
        """Torque off, then position mode, position limits and speed limits from the profile."""
        self.set_torque(False)
        for s in self.profile.servos:
            lo, hi = sorted((s.to_ticks(np.radians(s.min_deg)), s.to_ticks(np.radians(s.max_deg))))
            self._write(s.id, Reg.RETURN_DELAY_TIME, 0)                   # answer at once (default: 500 us)
            if self.profile.protocol == 2.0:
                self._write(s.id, Reg.OPERATING_MODE, 3)                  # position control
                self._write(s.id, Reg.MIN_POSITION_LIMIT, lo)
                self._write(s.id, Reg.MAX_POSITION_LIMIT, hi)
                self._write(s.id, Reg.PROFILE_VELOCITY, max(1, round(self._servo_speed_dps(s) / XM_VELOCITY_UNIT_DPS)))
                self._write(s.id, Reg.PROFILE_ACCELERATION, max(1, round(4000.0 / XM_ACCEL_UNIT_DPS2)))
            else:
                self._write(s.id, Reg.CW_ANGLE_LIMIT, lo)
                self._write(s.id, Reg.CCW_ANGLE_LIMIT, hi)
                self._write(s.id, Reg.MOVING_SPEED, min(1023, max(1, round(self._servo_speed_dps(s) / AX_SPEED_UNIT_DPS))))

    @staticmethod
    def _servo_speed_dps(s) -> float:
        """The servo's own speed cap: 15 % above the velocity limit the write path enforces
        (so jitter in the tick timing never leaves the servo behind), at most its no-load speed."""
        return min(s.model.max_speed_dps, 1.15 * s.velocity_limit_dps)

    def start(self, *, ease_to: np.ndarray | None = None, stop: Callable[[], bool] | None = None) -> None:
        """Read where the servos are, torque on, and (optionally) ease to ``ease_to``.

        ``stop()`` true (asked before torque on and every tick of the ease) aborts the start: the
        servos stop at their last goal, hold it ``hold_s``, torque off (limp, as before the start),
        then :class:`~mdot_live.core.shutdown.StopRequested`. No ease on to rest: a stop is obeyed.
        """
        if not self.read_state(strict=True):
            raise BusError(f"cannot read the servos' positions on {self._where()}")
        self.read_imu()
        self.last_goal_rad = self.state.position_rad.copy()
        if stop is not None and stop():
            raise StopRequested(f"stopped before torque on, on {self._where()}")
        self._send(self.last_goal_rad)   # hold where they are before torque comes on
        self.set_torque(True)
        self.streaming = True
        self.stopped_reason = None
        if ease_to is not None and not self.ease_to(ease_to, stop=stop):
            self.streaming, self.stopped_reason = False, "stopped while easing to the start pose"
            try:
                self.sleep(self.hold_s)   # the last goal is a tick's step ahead: they settle on it
            finally:
                self._torque_off_best_effort()
            raise StopRequested(f"stopped while easing to the start pose on {self._where()}: held "
                                f"{self.hold_s:g} s where it stood, torque off")

    # -- streaming -------------------------------------------------------------------------------
    @property
    def dt_s(self) -> float:
        """One control tick (s), ``1 / control_rate_hz``; fixed at construction."""
        return self._dt_s

    def safe_goal(self, angles_rad: np.ndarray) -> np.ndarray:
        """Clip to the profile limits and to one tick at the velocity limit (the safety layer).

        The only place where goals are clipped. Counts, per joint, the ticks where the wanted
        angle was outside ``[lower, upper]`` (``counters.clamped_limit``) and where the velocity
        limit cut the step from the last goal (``counters.clamped_velocity``).
        """
        lower, upper = self.profile.lower_rad, self.profile.upper_rad
        wanted = np.asarray(angles_rad, dtype=float)
        with np.errstate(invalid="ignore"):
            self.counters.clamped_limit += int(np.count_nonzero((wanted < lower) | (wanted > upper)))
        a = np.clip(wanted, lower, upper)
        if self.last_goal_rad is not None:
            step = self.profile.velocity_limit_rad_s * self._dt_s
            d = a - self.last_goal_rad
            self.counters.clamped_velocity += int(np.count_nonzero(np.abs(d) > step))
            a = self.last_goal_rad + np.clip(d, -step, step)
        return a

    def _send(self, angles_rad: np.ndarray) -> bool:
        ticks = self.profile.to_ticks(angles_rad)
        size = self._goal.size
        for s, t in zip(self.profile.servos, ticks):
            self._sync_write.changeParam(s.id, list(int(t).to_bytes(size, "little")))
        self._transport_error = None
        res = self._call(self._sync_write.txPacket)
        self.counters.sync_writes += 1
        if res is None:
            return False
        return self._result(res)

    def write_goals(self, angles_rad: np.ndarray) -> np.ndarray:
        """One control tick: send all goals in one sync write; returns the angles sent.

        Every ``state_every`` ticks the state is read and checked; a hardware error or a lost
        bus runs :meth:`safe_stop`, which raises BusError.
        """
        if not self.streaming:
            raise BusError(f"not streaming on {self._where()}"
                           + (f" (stopped: {self.stopped_reason})" if self.stopped_reason else ""))
        goal = self.safe_goal(angles_rad)
        if not self._send(goal) and self._transport_error is not None:
            self.safe_stop(f"bus lost on {self._where()}: {self._transport_error}")
        self.last_goal_rad = goal
        if self.profile.imu is not None:
            self.read_imu()
        self._tick += 1
        if self._tick % self.state_every == 0:
            # Protocol 2.0 alternates the state block and the hardware-error byte, so that no tick
            # carries both reads (at 1 Mbit/s and 100 Hz both would not fit in one tick).
            part = ("state", "hardware")[(self._tick // self.state_every) % 2]
            ok = self.read_state(part=part)
            self._read_fail_streak = 0 if ok else self._read_fail_streak + 1
            self._check_faults()
        return goal

    def read_imu(self) -> ImuReading | None:
        """One READ of the IMU block (gyro, accelerometer, roll/pitch/yaw); sets :attr:`imu`.

        No retry (it is part of every tick's bus budget): a failed read leaves :attr:`imu` None
        until the next good one and is counted in ``counters.imu_failures``; it never raises.
        Returns None at once when the profile has no IMU.
        """
        imu = self.profile.imu
        if imu is None:
            return None
        start, n = OPENCR_IMU_BLOCK
        self.counters.imu_reads += 1
        r = self._call(self.packet.readTxRx, self.port, imu.id, start, n)
        reading = None
        if r is not None and self._result(r[1], r[2] & 0x7F) and len(r[0]) == n:
            reading = decode_imu_block(r[0], self.clock())
        else:
            self.counters.imu_failures += 1
        self.imu = reading
        return reading

    def read_state(self, *, strict: bool = False, part: str = "all") -> bool:
        """Read position, current/load, temperature and hardware errors; True on success.

        ``part`` (Protocol 2.0): ``"state"`` (position, current, temperature), ``"hardware"``
        (hardware error status) or ``"all"``. Protocol 1.0 reads one servo (all of a servo
        with ``strict``: every servo).
        """
        if self.profile.protocol == 2.0:
            return self._read_state_p2(part)
        ids = range(self.profile.num_servos) if strict else [self._rr % self.profile.num_servos]
        self._rr += 0 if strict else 1
        return all([self._read_one_p1(i) for i in ids])

    def _sync_read_retried(self, group) -> bool:
        """One GroupSyncRead transaction, retried up to ``self.retries`` times (each retry counted)."""
        for _ in range(1 + self.retries):
            res = self._call(group.txRxPacket)
            if res is not None and self._result(res):
                return True
            self.counters.retries += 1
        return False

    def _read_state_p2(self, part: str = "all") -> bool:
        m = self.profile.servos[0].model
        self.counters.reads += 1
        if part in ("all", "state"):
            if not self._sync_read_retried(self._sync_state):
                return False
            cur_a, pos_a, tmp_a = (m[r].address for r in (Reg.PRESENT_CURRENT, Reg.PRESENT_POSITION,
                                                          Reg.PRESENT_TEMPERATURE))
            for i, s in enumerate(self.profile.servos):
                pos = self._sync_state.getData(s.id, pos_a, 4)
                cur = self._sync_state.getData(s.id, cur_a, 2)
                self.state.position_rad[i] = s.to_rad(pos - (1 << 32) if pos >= 1 << 31 else pos)
                self.state.current_or_load[i] = cur - (1 << 16) if cur >= 1 << 15 else cur
                self.state.temperature_c[i] = self._sync_state.getData(s.id, tmp_a, 1)
        if part in ("all", "hardware"):
            if not self._sync_read_retried(self._sync_hw):
                return False
            hw_a = m[Reg.HARDWARE_ERROR_STATUS].address
            for i, s in enumerate(self.profile.servos):
                self.state.hardware_error[i] = self._sync_hw.getData(s.id, hw_a, 1)
        return True

    def _read_one_p1(self, i: int) -> bool:
        s = self.profile.servos[i]
        m = s.model
        start = m[Reg.PRESENT_POSITION].address
        n = m[Reg.PRESENT_TEMPERATURE].address + 1 - start
        for _ in range(1 + self.retries):
            r = self._call(self.packet.readTxRx, self.port, s.id, start, n)
            if r is not None:
                data, result, error = r
                if self._result(result, error) and len(data) == n:
                    self.counters.reads += 1
                    self.state.position_rad[i] = s.to_rad(data[0] | (data[1] << 8))
                    load = data[4] | (data[5] << 8)
                    self.state.current_or_load[i] = -(load & 0x3FF) if load & 0x400 else load & 0x3FF
                    self.state.temperature_c[i] = data[7]
                    self.state.hardware_error[i] = error & P1_HARDWARE_BITS
                    return True
            self.counters.retries += 1
        self.counters.reads += 1
        return False

    def _check_faults(self) -> None:
        bits = HW_FAULT_BITS if self.profile.protocol == 2.0 else P1_HARDWARE_BITS
        bad = [i for i, e in enumerate(self.state.hardware_error) if int(e) & bits]
        if bad:
            names = ", ".join(f"{self._name(self.profile.servos[i].id)}: error 0x{int(self.state.hardware_error[i]):02x}"
                              for i in bad)
            self.safe_stop(f"hardware error on {names}")
        if self._read_fail_streak >= self.lost_after:
            missing = [s for s in self.profile.servos if self.ping(s.id) is None]
            who = ", ".join(self._name(s.id) for s in missing) if missing else "every servo"
            if missing and len(missing) < self.profile.num_servos:
                self.safe_stop(f"{who} stopped answering on {self._where()}")
            self.safe_stop(f"bus lost on {self._where()} ({who} silent)")

    def safe_stop(self, reason: str) -> None:
        """Stop streaming, hold the present position, then torque off; raise BusError(reason)."""
        self.streaming = False
        self.stopped_reason = reason
        hold = self.state.position_rad if np.isfinite(self.state.position_rad).all() else self.last_goal_rad
        if hold is not None:
            self._send(np.clip(hold, self.profile.lower_rad, self.profile.upper_rad))
            self.sleep(self.hold_s)
        self._torque_off_best_effort()
        raise BusError(f"safe stop: {reason}; streaming stopped, torque off")

    def _torque_off_best_effort(self) -> None:
        r = self.profile.servos[0].model[Reg.TORQUE_ENABLE]
        self._call(self.packet.write1ByteTxOnly, self.port, sdk.BROADCAST_ID, r.address, 0)
        self.set_torque(False, strict=False)

    def ease_to(self, target_rad: np.ndarray, *, speed_dps: float | None = None,
                stop: Callable[[], bool] | None = None) -> bool:
        """Move from the last goal to ``target_rad`` at ``speed_dps``, a write and a ``sleep(dt_s)``
        a tick; True once there. False as soon as ``stop()`` (asked every tick) is true: no more
        goals, the servos hold the last one (a tick's step away), torque on; the caller goes on."""
        speed = np.radians(speed_dps or self.ease_speed_dps)
        target = np.clip(np.asarray(target_rad, float), self.profile.lower_rad, self.profile.upper_rad)
        start = self.last_goal_rad if self.last_goal_rad is not None else target
        n = int(np.ceil(np.max(np.abs(target - start)) / (speed * self.dt_s))) if len(start) else 0
        for k in range(1, n + 1):
            if stop is not None and stop():
                return False
            self.write_goals(start + (target - start) * (k / n))
            self.sleep(self.dt_s)
        return True

    def close(self, *, ease: bool = True, torque_off: bool = True, stop: Callable[[], bool] | None = None) -> None:
        """Ease to the rest pose (when streaming), torque off, close the port. Safe to repeat.

        ``torque_off=False`` leaves the servos holding their last goal (``mdot robot pose``).
        ``stop()`` true during the ease (a stop after the close began, :func:`mdot_live.core.shutdown.since`)
        ends it where it is: the last goal held ``hold_s``, then torque off even with ``torque_off=False``.
        """
        if not self.is_open:
            return
        try:
            if ease and self.streaming:
                try:
                    if not self.ease_to(self.profile.rest_pose_rad(), stop=stop):
                        self.streaming, self.stopped_reason, torque_off = False, "stopped while easing to rest", True
                        self.sleep(self.hold_s)   # torque off below, whatever the sleep raises
                except BusError:
                    pass  # safe_stop already turned torque off
        finally:
            self.streaming = False
            try:
                if torque_off:
                    self._torque_off_best_effort()
            finally:
                try:
                    self.port.closePort()
                except (OSError, _TermiosError, AttributeError):
                    pass
                self.is_open = False

    def __enter__(self) -> "DynamixelDriver":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()
