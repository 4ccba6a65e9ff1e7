"""Dynamixel control tables as data, one per servo model, with the manual each came from.

Register names are an :class:`Reg` enum so that a typo fails at import, not on the robot.
Each model maps a register to ``(address, size_bytes, access, lo, hi)``; ``lo``/``hi`` are the
valid raw values (``None``: any value that fits the size).

Sources
- XM430-W350, Protocol 2.0: ROBOTIS e-Manual, "XM430-W350-T/R" control table
  (https://emanual.robotis.com/docs/en/dxl/x/xm430-w350/), firmware v45.
- AX-12A, Protocol 1.0: ROBOTIS e-Manual, "AX-12/AX-12A" control table
  (https://emanual.robotis.com/docs/en/dxl/ax/ax-12a/).
- OpenCR as the ROBOTIS OP3's sub-controller (Dynamixel ID 200, Protocol 2.0, carries the IMU):
  ROBOTIS e-Manual, ROBOTIS OP3, "Sub Controller (OpenCR)" control table
  (https://emanual.robotis.com/docs/en/platform/op3/quick_start/#sub-controlleropencr). It is not
  a servo, so it is a :class:`DeviceTable` in :data:`DEVICES`, not in :data:`MODELS`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field


class Reg(enum.Enum):
    """Register names shared by every model (a model lists the ones it has)."""

    MODEL_NUMBER = "model_number"
    FIRMWARE_VERSION = "firmware_version"
    ID = "id"
    BAUD_RATE = "baud_rate"
    RETURN_DELAY_TIME = "return_delay_time"
    DRIVE_MODE = "drive_mode"
    OPERATING_MODE = "operating_mode"
    PROTOCOL_TYPE = "protocol_type"
    HOMING_OFFSET = "homing_offset"
    TEMPERATURE_LIMIT = "temperature_limit"
    MAX_VOLTAGE_LIMIT = "max_voltage_limit"
    MIN_VOLTAGE_LIMIT = "min_voltage_limit"
    CURRENT_LIMIT = "current_limit"
    VELOCITY_LIMIT = "velocity_limit"
    MAX_POSITION_LIMIT = "max_position_limit"
    MIN_POSITION_LIMIT = "min_position_limit"
    CW_ANGLE_LIMIT = "cw_angle_limit"
    CCW_ANGLE_LIMIT = "ccw_angle_limit"
    MAX_TORQUE = "max_torque"
    SHUTDOWN = "shutdown"
    ALARM_LED = "alarm_led"
    TORQUE_ENABLE = "torque_enable"
    LED = "led"
    STATUS_RETURN_LEVEL = "status_return_level"
    REGISTERED_INSTRUCTION = "registered_instruction"
    HARDWARE_ERROR_STATUS = "hardware_error_status"
    POSITION_D_GAIN = "position_d_gain"
    POSITION_I_GAIN = "position_i_gain"
    POSITION_P_GAIN = "position_p_gain"
    BUS_WATCHDOG = "bus_watchdog"
    GOAL_CURRENT = "goal_current"
    GOAL_VELOCITY = "goal_velocity"
    PROFILE_ACCELERATION = "profile_acceleration"
    PROFILE_VELOCITY = "profile_velocity"
    GOAL_POSITION = "goal_position"
    MOVING_SPEED = "moving_speed"
    TORQUE_LIMIT = "torque_limit"
    MOVING = "moving"
    PRESENT_CURRENT = "present_current"
    PRESENT_LOAD = "present_load"
    PRESENT_VELOCITY = "present_velocity"
    PRESENT_POSITION = "present_position"
    PRESENT_SPEED = "present_speed"
    PRESENT_INPUT_VOLTAGE = "present_input_voltage"
    PRESENT_VOLTAGE = "present_voltage"
    PRESENT_TEMPERATURE = "present_temperature"
    LOCK = "lock"
    # the OP3 sub-controller (OpenCR)
    DYNAMIXEL_POWER = "dynamixel_power"
    LED_RGB = "led_rgb"
    BUZZER = "buzzer"
    BUTTON = "button"
    GYRO_Z = "gyro_z"
    GYRO_Y = "gyro_y"
    GYRO_X = "gyro_x"
    ACC_X = "acc_x"
    ACC_Y = "acc_y"
    ACC_Z = "acc_z"
    ROLL = "roll"
    PITCH = "pitch"
    YAW = "yaw"
    IMU_CONTROL = "imu_control"


RO, RW = "R", "RW"


@dataclass(frozen=True)
class Register:
    address: int
    size: int
    access: str
    lo: int | None = None
    hi: int | None = None
    default: int = 0


class _Lookup:
    """Register lookup shared by servo and device tables (``registers``: ``{Reg: Register}``)."""

    name: str
    registers: dict

    @property
    def table_size(self) -> int:
        return max(r.address + r.size for r in self.registers.values())

    def has(self, reg: Reg) -> bool:
        return reg in self.registers

    def __getitem__(self, reg: Reg) -> Register:
        try:
            return self.registers[reg]
        except KeyError:
            raise KeyError(f"{self.name} has no register {reg.value}") from None


@dataclass(frozen=True)
class ModelTable(_Lookup):
    """One servo model: identity, resolution, and its control table."""

    name: str
    model_number: int
    protocol: float
    ticks_per_turn: float        # encoder ticks for a full 360 degrees
    position_range_ticks: tuple[int, int]
    center_ticks: int            # tick value at 0 rad
    max_speed_dps: float         # no-load speed at the nominal voltage
    eeprom_end: int              # addresses below this are EEPROM
    registers: dict[Reg, Register] = field(repr=False)
    instructions: frozenset[int] = frozenset()
    manual: str = ""

    @property
    def ticks_per_rad(self) -> float:
        return self.ticks_per_turn / (2.0 * math.pi)

    @property
    def range_deg(self) -> tuple[float, float]:
        lo, hi = self.position_range_ticks
        scale = 360.0 / self.ticks_per_turn
        return ((lo - self.center_ticks) * scale, (hi - self.center_ticks) * scale)


@dataclass(frozen=True)
class DeviceTable(_Lookup):
    """A Dynamixel device that is not a servo (a sub-controller): identity and control table."""

    name: str
    model_number: int
    protocol: float
    eeprom_end: int              # addresses below this are EEPROM
    registers: dict[Reg, Register] = field(repr=False)
    instructions: frozenset[int] = frozenset()
    manual: str = ""


# Instruction codes (Protocol 1.0 and 2.0 share the numbering).
INST_PING, INST_READ, INST_WRITE, INST_REG_WRITE, INST_ACTION = 0x01, 0x02, 0x03, 0x04, 0x05
INST_FACTORY_RESET, INST_REBOOT, INST_CLEAR, INST_STATUS = 0x06, 0x08, 0x10, 0x55
INST_SYNC_READ, INST_SYNC_WRITE, INST_BULK_READ, INST_BULK_WRITE = 0x82, 0x83, 0x92, 0x93

# X series hardware error status bits (address 70).
HW_INPUT_VOLTAGE, HW_OVERHEATING, HW_ENCODER, HW_ELECTRICAL_SHOCK, HW_OVERLOAD = 0x01, 0x04, 0x08, 0x10, 0x20
# Protocol 2.0 status error numbers (low 7 bits) and the alert bit.
P2_RESULT_FAIL, P2_INSTRUCTION, P2_CRC, P2_DATA_RANGE, P2_DATA_LENGTH, P2_DATA_LIMIT, P2_ACCESS = 1, 2, 3, 4, 5, 6, 7
P2_ALERT = 0x80
# Protocol 1.0 status error bits (AX-12A).
P1_VOLTAGE, P1_ANGLE, P1_OVERHEAT, P1_RANGE, P1_CHECKSUM, P1_OVERLOAD, P1_INSTRUCTION = 1, 2, 4, 8, 16, 32, 64
# Bits that mean the servo itself is in trouble (the safe stop triggers on these).
P1_HARDWARE_BITS = P1_VOLTAGE | P1_OVERHEAT | P1_OVERLOAD
HW_FAULT_BITS = HW_INPUT_VOLTAGE | HW_OVERHEATING | HW_ENCODER | HW_ELECTRICAL_SHOCK | HW_OVERLOAD

XM430_W350 = ModelTable(
    name="XM430-W350", model_number=1020, protocol=2.0, ticks_per_turn=4096,
    position_range_ticks=(0, 4095), center_ticks=2048, max_speed_dps=46.0 * 6.0,  # 46 rpm at 12 V
    eeprom_end=64,
    registers={
        Reg.MODEL_NUMBER: Register(0, 2, RO, default=1020),
        Reg.FIRMWARE_VERSION: Register(6, 1, RO, default=45),
        Reg.ID: Register(7, 1, RW, 0, 252, 1),
        Reg.BAUD_RATE: Register(8, 1, RW, 0, 7, 1),
        Reg.RETURN_DELAY_TIME: Register(9, 1, RW, 0, 254, 250),
        Reg.DRIVE_MODE: Register(10, 1, RW, 0, 13, 0),
        Reg.OPERATING_MODE: Register(11, 1, RW, 0, 16, 3),
        Reg.PROTOCOL_TYPE: Register(13, 1, RW, 1, 2, 2),
        Reg.HOMING_OFFSET: Register(20, 4, RW, -1044479, 1044479, 0),
        Reg.TEMPERATURE_LIMIT: Register(31, 1, RW, 0, 100, 80),
        Reg.MAX_VOLTAGE_LIMIT: Register(32, 2, RW, 60, 160, 160),
        Reg.MIN_VOLTAGE_LIMIT: Register(34, 2, RW, 60, 160, 95),
        Reg.CURRENT_LIMIT: Register(38, 2, RW, 0, 1193, 1193),
        Reg.VELOCITY_LIMIT: Register(44, 4, RW, 0, 1023, 200),
        Reg.MAX_POSITION_LIMIT: Register(48, 4, RW, 0, 4095, 4095),
        Reg.MIN_POSITION_LIMIT: Register(52, 4, RW, 0, 4095, 0),
        Reg.SHUTDOWN: Register(63, 1, RW, 0, 63, 52),
        Reg.TORQUE_ENABLE: Register(64, 1, RW, 0, 1, 0),
        Reg.LED: Register(65, 1, RW, 0, 1, 0),
        Reg.STATUS_RETURN_LEVEL: Register(68, 1, RW, 0, 2, 2),
        Reg.REGISTERED_INSTRUCTION: Register(69, 1, RO, default=0),
        Reg.HARDWARE_ERROR_STATUS: Register(70, 1, RO, default=0),
        Reg.POSITION_D_GAIN: Register(80, 2, RW, 0, 16383, 0),
        Reg.POSITION_I_GAIN: Register(82, 2, RW, 0, 16383, 0),
        Reg.POSITION_P_GAIN: Register(84, 2, RW, 0, 16383, 800),
        Reg.BUS_WATCHDOG: Register(98, 1, RW, 0, 127, 0),
        Reg.GOAL_CURRENT: Register(102, 2, RW, -1193, 1193, 0),
        Reg.GOAL_VELOCITY: Register(104, 4, RW, -1023, 1023, 0),
        Reg.PROFILE_ACCELERATION: Register(108, 4, RW, 0, 32767, 0),
        Reg.PROFILE_VELOCITY: Register(112, 4, RW, 0, 32767, 0),
        Reg.GOAL_POSITION: Register(116, 4, RW, 0, 4095, 2048),
        Reg.MOVING: Register(122, 1, RO, default=0),
        Reg.PRESENT_CURRENT: Register(126, 2, RO, default=0),
        Reg.PRESENT_VELOCITY: Register(128, 4, RO, default=0),
        Reg.PRESENT_POSITION: Register(132, 4, RO, default=2048),
        Reg.PRESENT_INPUT_VOLTAGE: Register(144, 2, RO, default=120),
        Reg.PRESENT_TEMPERATURE: Register(146, 1, RO, default=30),
    },
    instructions=frozenset({INST_PING, INST_READ, INST_WRITE, INST_REG_WRITE, INST_ACTION,
                            INST_FACTORY_RESET, INST_REBOOT, INST_CLEAR, INST_SYNC_READ,
                            INST_SYNC_WRITE, INST_BULK_READ, INST_BULK_WRITE}),
    manual="https://emanual.robotis.com/docs/en/dxl/x/xm430-w350/",
)

AX_12A = ModelTable(
    name="AX-12A", model_number=12, protocol=1.0, ticks_per_turn=1024 * 360 / 300,
    position_range_ticks=(0, 1023), center_ticks=512, max_speed_dps=59.0 * 6.0,  # 59 rpm at 12 V
    eeprom_end=24,
    registers={
        Reg.MODEL_NUMBER: Register(0, 2, RO, default=12),
        Reg.FIRMWARE_VERSION: Register(2, 1, RO, default=24),
        Reg.ID: Register(3, 1, RW, 0, 253, 1),
        Reg.BAUD_RATE: Register(4, 1, RW, 0, 254, 1),
        Reg.RETURN_DELAY_TIME: Register(5, 1, RW, 0, 254, 250),
        Reg.CW_ANGLE_LIMIT: Register(6, 2, RW, 0, 1023, 0),
        Reg.CCW_ANGLE_LIMIT: Register(8, 2, RW, 0, 1023, 1023),
        Reg.TEMPERATURE_LIMIT: Register(11, 1, RW, 0, 150, 70),
        Reg.MIN_VOLTAGE_LIMIT: Register(12, 1, RW, 50, 160, 60),
        Reg.MAX_VOLTAGE_LIMIT: Register(13, 1, RW, 50, 160, 140),
        Reg.MAX_TORQUE: Register(14, 2, RW, 0, 1023, 1023),
        Reg.STATUS_RETURN_LEVEL: Register(16, 1, RW, 0, 2, 2),
        Reg.ALARM_LED: Register(17, 1, RW, 0, 127, 36),
        Reg.SHUTDOWN: Register(18, 1, RW, 0, 127, 36),
        Reg.TORQUE_ENABLE: Register(24, 1, RW, 0, 1, 0),
        Reg.LED: Register(25, 1, RW, 0, 1, 0),
        Reg.GOAL_POSITION: Register(30, 2, RW, 0, 1023, 512),
        Reg.MOVING_SPEED: Register(32, 2, RW, 0, 1023, 0),
        Reg.TORQUE_LIMIT: Register(34, 2, RW, 0, 1023, 1023),
        Reg.PRESENT_POSITION: Register(36, 2, RO, default=512),
        Reg.PRESENT_SPEED: Register(38, 2, RO, default=0),
        Reg.PRESENT_LOAD: Register(40, 2, RO, default=0),
        Reg.PRESENT_VOLTAGE: Register(42, 1, RO, default=120),
        Reg.PRESENT_TEMPERATURE: Register(43, 1, RO, default=30),
        Reg.REGISTERED_INSTRUCTION: Register(44, 1, RO, default=0),
        Reg.MOVING: Register(46, 1, RO, default=0),
        Reg.LOCK: Register(47, 1, RW, 0, 1, 0),
    },
    instructions=frozenset({INST_PING, INST_READ, INST_WRITE, INST_REG_WRITE, INST_ACTION,
                            INST_FACTORY_RESET, INST_SYNC_WRITE}),
    manual="https://emanual.robotis.com/docs/en/dxl/ax/ax-12a/",
)

# The OP3's sub-controller, addresses and sizes exactly as the e-Manual's control table gives them
# (EEPROM 0-16, RAM 24-50; the (L)/(H) byte pairs are one little-endian 2-byte register). Note the
# e-Manual's order Gyro_Z, Gyro_Y, Gyro_X at 32, 34, 36 (then ACC_X, ACC_Y, ACC_Z). Initial values
# are the e-Manual's, except two the e-Manual leaves out or contradicts: Firmware Version (no value
# given) and Status Return Level, which the e-Manual lists as 0 (no reply but to PING) although
# ROBOTIS' own OP3 software reads the board every cycle; the OpenCR OP3 firmware's factory reset
# sets it to 2, and so do we. Baud Rate 1 is the e-Manual's initial value (57 600 in its table;
# the OP3 is set up at 2 Mbit/s); the virtual bus ignores it. The 2-byte IMU registers are signed
# (int16); scales below (OPENCR_*).
OPENCR_OP3 = DeviceTable(
    name="OpenCR-OP3", model_number=0x7400, protocol=2.0,   # Model Number (L) 0x00, (H) 0x74 = 29696
    eeprom_end=24,
    registers={
        Reg.MODEL_NUMBER: Register(0, 2, RO, default=0x7400),
        Reg.FIRMWARE_VERSION: Register(2, 1, RO, default=2),
        Reg.ID: Register(3, 1, RW, 0, 252, 200),
        Reg.BAUD_RATE: Register(4, 1, RW, 0, 7, 1),
        Reg.RETURN_DELAY_TIME: Register(5, 1, RW, 0, 254, 0),
        Reg.STATUS_RETURN_LEVEL: Register(16, 1, RW, 0, 2, 2),
        Reg.DYNAMIXEL_POWER: Register(24, 1, RW, 0, 1, 0),
        Reg.LED: Register(25, 1, RW, 0, 7, 0),                 # bits 0-2: LED1-LED3
        Reg.LED_RGB: Register(26, 2, RW, 0, 0x7FFF, 0),        # 5 bits each: R 0-4, G 5-9, B 10-14
        Reg.BUZZER: Register(28, 2, RW, 0, 65535, 0),          # frequency in Hz, 0 = off
        Reg.BUTTON: Register(30, 1, RO, default=0),            # bits 0-3: S1-S4 pressed
        Reg.PRESENT_VOLTAGE: Register(31, 1, RO, default=120),  # e-Manual "Voltage": volts x 10
        Reg.GYRO_Z: Register(32, 2, RO, -32768, 32767, 0),
        Reg.GYRO_Y: Register(34, 2, RO, -32768, 32767, 0),
        Reg.GYRO_X: Register(36, 2, RO, -32768, 32767, 0),
        Reg.ACC_X: Register(38, 2, RO, -32768, 32767, 0),
        Reg.ACC_Y: Register(40, 2, RO, -32768, 32767, 0),
        Reg.ACC_Z: Register(42, 2, RO, -32768, 32767, 16384),  # at rest, level: +1 g
        Reg.ROLL: Register(44, 2, RO, -32768, 32767, 0),
        Reg.PITCH: Register(46, 2, RO, -32768, 32767, 0),
        Reg.YAW: Register(48, 2, RO, -32768, 32767, 0),
        Reg.IMU_CONTROL: Register(50, 1, RW, 0, 15, 0),        # bits: 0 roll, 1 pitch, 2 yaw, 3 gyro calibration
    },
    # the instructions the OpenCR OP3 firmware registers (no REG_WRITE/ACTION, REBOOT or CLEAR)
    instructions=frozenset({INST_PING, INST_READ, INST_WRITE, INST_SYNC_READ, INST_SYNC_WRITE,
                            INST_BULK_READ, INST_BULK_WRITE}),
    manual="https://emanual.robotis.com/docs/en/platform/op3/quick_start/#sub-controlleropencr",
)

# Scales of the OpenCR IMU registers (raw int16 -> physical unit):
# - gyro: the e-Manual gives the range, -2000..+2000 deg/s; the raw value is the sensor's at that
#   full scale, 16.4 LSB per deg/s (the factor ROBOTIS' OP3 software, open_cr_module, divides by).
# - accelerometer: the e-Manual gives -2 g..+2 g over the int16 range: 16384 LSB per g (1 g taken
#   as standard gravity, 9.80665 m/s^2).
# - roll/pitch/yaw: the e-Manual gives no unit; the OpenCR OP3 firmware writes degrees x 10
#   (0.1 deg per LSB), truncated to int16, as the AHRS's Tait-Bryan ZYX angles minus the offsets.
OPENCR_GYRO_LSB_PER_DPS = 16.4
OPENCR_ACC_LSB_PER_G = 16384.0
OPENCR_RPY_LSB_PER_DEG = 10.0
STANDARD_GRAVITY_M_S2 = 9.80665
# How the OpenCR sits in the OP3's torso: its x and y axes point backward and right (a half turn
# about z), so body = sign * board for gyro, accelerometer and roll/pitch (yaw keeps its sign);
# ROBOTIS' OP3 software negates x and y the same way. Body frame: x forward, y left, z up.
OPENCR_OP3_BOARD_TO_BODY = (-1, -1, 1)
# The contiguous IMU block: Gyro_Z (32) through Yaw (49), one READ of 18 bytes.
OPENCR_IMU_BLOCK = (32, 18)

MODELS: dict[str, ModelTable] = {m.name: m for m in (XM430_W350, AX_12A)}
DEVICES: dict[str, DeviceTable] = {d.name: d for d in (OPENCR_OP3,)}
MODELS_BY_NUMBER: dict[int, ModelTable | DeviceTable] = {m.model_number: m for m in (*MODELS.values(),
                                                                                      *DEVICES.values())}

# Units of the speed registers, degrees per second per raw unit.
XM_VELOCITY_UNIT_DPS = 0.229 * 6.0   # Profile Velocity: 0.229 rev/min
AX_SPEED_UNIT_DPS = 0.111 * 6.0      # Moving Speed: 0.111 rev/min (0 = maximum)
XM_ACCEL_UNIT_DPS2 = 214.577 * 360.0 / 3600.0  # Profile Acceleration: 214.577 rev/min^2


def model(name: str) -> ModelTable:
    """The control table of servo model ``name`` (KeyError naming the known models)."""
    try:
        return MODELS[name]
    except KeyError:
        raise KeyError(f"unknown servo model {name!r}; known: {', '.join(MODELS)}") from None


# --- bus time: packet lengths on the wire (robot.dynamixel re-exports these)

BITS_PER_BYTE = 10  # 8N1: start bit, 8 data bits, stop bit


def imu_read_bytes(length: int = OPENCR_IMU_BLOCK[1]) -> tuple[int, int]:
    """``(instruction, status)`` bytes of one Protocol 2.0 READ of ``length`` bytes.

    Instruction: header 4, ID, length 2, instruction, address 2, data length 2, CRC 2 = 14.
    Status: header 4, ID, length 2, instruction 0x55, error, data, CRC 2 = 11 + ``length`` (no
    stuffing needed unless the data holds ``FF FF FD``).
    """
    return 14, 11 + length


def sync_write_bytes(n_servos: int, data_bytes: int = 4, protocol: float = 2.0) -> int:
    """Length of one SYNC_WRITE instruction packet (no stuffing needed for positions < 2^16).

    Protocol 2.0: header 4, ID 1, length 2, instruction 1, address 2, data length 2, CRC 2,
    then ``ID + data`` per servo. Protocol 1.0: header 2, ID, length, instruction, address,
    data length, checksum, then ``ID + data`` per servo.
    """
    fixed = 14 if protocol == 2.0 else 8
    return fixed + n_servos * (1 + data_bytes)


def bus_time_s(n_bytes: int, baud_rate: int) -> float:
    """Seconds that ``n_bytes`` occupy a UART bus at ``baud_rate`` (10 bits a byte)."""
    return n_bytes * BITS_PER_BYTE / baud_rate
