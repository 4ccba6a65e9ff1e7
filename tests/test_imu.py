"""The IMU on the bus: the OP3's sub-controller (OpenCR, ID 200) byte for byte, in the simulator
and through the driver; the AX-12A profile without one."""

from __future__ import annotations

import math
from pathlib import Path

import dynamixel_sdk as sdk
import numpy as np
import pybullet as pb
import pytest

from capture_port import CapturePort
from mdot_live.core.errors import BusError, ConfigError
from robot.dynamixel import DynamixelDriver
from robot.tables import bus_time_s, imu_read_bytes, sync_write_bytes
from robot.imu import ImuReading, decode_imu_block
from robot.profile import load_profile
from robot.tables import OPENCR_OP3, Reg
from sim.imu import TorsoImu, rotation_from_quat_xyzw
from sim.protocol import crc16
from sim.simulator import Simulator
from sim.virtual_bus import VirtualBus
from sim.serial_port import VirtualPortHandler
from sim.devices import VirtualOpenCR, VirtualServo

H = bytes.fromhex
G = 9.80665

# The e-Manual's control table (ROBOTIS OP3, "Sub Controller (OpenCR)"), row by row:
# (register, address, bytes, access, initial value where the e-Manual gives one).
EMANUAL = [
    (Reg.MODEL_NUMBER, 0, 2, "R", 0x7400), (Reg.FIRMWARE_VERSION, 2, 1, "R", None),
    (Reg.ID, 3, 1, "RW", 200), (Reg.BAUD_RATE, 4, 1, "RW", 1), (Reg.RETURN_DELAY_TIME, 5, 1, "RW", 0),
    (Reg.STATUS_RETURN_LEVEL, 16, 1, "RW", None),      # e-Manual: 0; the firmware's factory reset: 2
    (Reg.DYNAMIXEL_POWER, 24, 1, "RW", 0), (Reg.LED, 25, 1, "RW", 0), (Reg.LED_RGB, 26, 2, "RW", 0),
    (Reg.BUZZER, 28, 2, "RW", 0), (Reg.BUTTON, 30, 1, "R", None), (Reg.PRESENT_VOLTAGE, 31, 1, "R", None),
    (Reg.GYRO_Z, 32, 2, "R", None), (Reg.GYRO_Y, 34, 2, "R", None), (Reg.GYRO_X, 36, 2, "R", None),
    (Reg.ACC_X, 38, 2, "R", None), (Reg.ACC_Y, 40, 2, "R", None), (Reg.ACC_Z, 42, 2, "R", None),
    (Reg.ROLL, 44, 2, "R", None), (Reg.PITCH, 46, 2, "R", None), (Reg.YAW, 48, 2, "R", None),
    (Reg.IMU_CONTROL, 50, 1, "RW", 0),
]

# A known IMU state, body frame, and the registers it must give on the board (x, y reversed):
# gyro 10, -5, 100 deg/s at 16.4 LSB/(deg/s) -> board x -164, y 82, z 1640;
# acc 0.5, -0.25, 1 g at 16384 LSB/g -> board x -8192, y 4096, z 16384;
# roll 3.04, pitch -12.53, yaw 90.07 deg at 10 LSB/deg, truncated -> board -30, 125, 900.
GYRO = np.radians([10.0, -5.0, 100.0])
ACC = np.array([0.5, -0.25, 1.0]) * G
RPY = np.radians([3.04, -12.53, 90.07])
# Gyro_Z Gyro_Y Gyro_X ACC_X ACC_Y ACC_Z Roll Pitch Yaw (e-Manual order, int16 little-endian)
BLOCK = H("68 06  52 00  5C FF  00 E0  00 10  00 40  E2 FF  7D 00  84 03")
READ_IMU = H("FF FF FD 00 C8 07 00 02 20 00 12 00 B0 A3")            # READ ID 200, address 32, 18 bytes
STATUS_IMU = H("FF FF FD 00 C8 16 00 55 00") + BLOCK + H("AA B4")     # its status packet, LEN 22



def _op3_rig(**kw):
    profile = load_profile("op3")
    bus = VirtualBus.from_profile(profile, angles_rad=profile.rest_pose_rad())
    bus.kinematic = False
    port = VirtualPortHandler(bus)
    drv = DynamixelDriver(profile, port_handler=port, sleep=lambda s: None, **kw)
    return profile, bus, port, drv


def test_table_is_the_emanuals():
    assert OPENCR_OP3.model_number == 29696 and OPENCR_OP3.protocol == 2.0 and OPENCR_OP3.eeprom_end == 24
    assert set(OPENCR_OP3.registers) == {row[0] for row in EMANUAL}
    for reg, address, size, access, init in EMANUAL:
        r = OPENCR_OP3[reg]
        assert (r.address, r.size, r.access) == (address, size, access), reg
        if init is not None:
            assert r.default == init, reg
    assert OPENCR_OP3.table_size == 51
    dev = VirtualOpenCR()
    assert bytes(dev.mem[0:6]) == H("00 74 02 C8 01 00")       # model 0x7400 (L, H), fw, ID 200, baud, RDT
    with pytest.raises(KeyError, match="OpenCR-OP3 has no register torque_enable"):
        OPENCR_OP3[Reg.TORQUE_ENABLE]


def test_read_instruction_and_status_byte_for_byte():
    assert crc16(READ_IMU[:-2]) == 0xA3B0 and crc16(STATUS_IMU[:-2]) == 0xB4AA
    port, ph = CapturePort(), sdk.PacketHandler(2.0)
    ph.readTx(port, 200, OPENCR_OP3[Reg.GYRO_Z].address, OPENCR_OP3[Reg.YAW].address + 2 - 32)
    assert port.sent == READ_IMU                                     # what the SDK sends
    dev = VirtualOpenCR()
    dev.set_imu(GYRO, ACC, RPY)
    assert bytes(dev.mem[32:50]) == BLOCK
    bus = VirtualBus([VirtualServo(1, "XM430-W350")], devices=[dev])
    [(_, reply)] = bus.handle(READ_IMU, 0.0)
    assert reply == STATUS_IMU                                       # what the virtual OpenCR answers
    assert imu_read_bytes() == (len(READ_IMU), len(STATUS_IMU)) == (14, 29)
    r = decode_imu_block(BLOCK, 1.5)
    np.testing.assert_allclose(r.gyro_rad_s, GYRO, atol=1e-12)
    np.testing.assert_allclose(r.accel_m_s2, ACC, atol=1e-12)
    np.testing.assert_allclose(np.degrees(r.rpy_rad), [3.0, -12.5, 90.0], atol=1e-9)   # 0.1 deg, truncated
    assert r.time_s == 1.5 and not r.gyro_rad_s.flags.writeable
    # board Gyro_Z = -1 then Gyro_Y = 253: the data holds FF FF FD, so the reply is byte-stuffed
    dev.set_imu(np.radians([0.0, -253 / 16.4, -1 / 16.4]), [0, 0, G], [0, 0, 0])
    [(_, reply)] = bus.handle(READ_IMU, 0.0)
    assert len(reply) == 30 and reply[5:7] == H("17 00") and reply[9:14] == H("FF FF FD FD 00")
    drv = DynamixelDriver(load_profile("op3"), port_handler=VirtualPortHandler(bus)).open()
    np.testing.assert_allclose(np.degrees(drv.read_imu().gyro_rad_s) * 16.4, [0, -253, -1], atol=1e-9)


def test_ping_sync_and_bulk_read_reach_the_opencr():
    dev = VirtualOpenCR()
    dev.set_imu(GYRO, ACC, RPY)
    bus = VirtualBus([VirtualServo(1, "XM430-W350"), VirtualServo(2, "XM430-W350")], devices=[dev])
    port = VirtualPortHandler(bus)
    assert port.openPort()
    ph = sdk.PacketHandler(2.0)
    assert bus.handle(H("FF FF FD 00 C8 03 00 01 3B FA"), 0.0)[0][1] == H("FF FF FD 00 C8 07 00 55 00 00 74 02 5D EF")
    assert ph.ping(port, 200) == (29696, sdk.COMM_SUCCESS, 0)
    found, res = ph.broadcastPing(port)
    assert res == sdk.COMM_SUCCESS and found[200][0] == 29696 and sorted(found) == [1, 2, 200]
    br = sdk.GroupBulkRead(port, ph)                  # as ROBOTIS' OP3 software reads it
    br.addParam(1, 132, 4)
    br.addParam(200, 32, 18)
    assert br.txRxPacket() == sdk.COMM_SUCCESS
    assert br.getData(1, 132, 4) == 2048 and br.getData(200, 42, 2) == 16384
    gr = sdk.GroupSyncRead(port, ph, 38, 2)
    gr.addParam(200)
    assert gr.txRxPacket() == sdk.COMM_SUCCESS and gr.getData(200, 38, 2) == 0xE000
    assert ph.write1ByteTxRx(port, 200, 24, 1) == (sdk.COMM_SUCCESS, 0)          # DYNAMIXEL Power on
    assert ph.write2ByteTxRx(port, 200, 42, 5)[1] == 7                          # ACC_Z is read-only
    assert ph.write1ByteTxRx(port, 200, 4, 9)[1] == 4                           # baud index 0..7
    assert ph.reboot(port, 200)[1] == 2                                          # no REBOOT on this firmware
    assert dev.get(Reg.DYNAMIXEL_POWER) == 1 and dev.get(Reg.ACC_Z) == 16384


def test_unit_scaling_round_trip_and_saturation():
    rng = np.random.default_rng(0)
    dev = VirtualOpenCR()
    for _ in range(200):
        gyro = rng.uniform(-30, 30, 3)                   # rad/s, inside +-2000 deg/s
        acc = rng.uniform(-19, 19, 3)                    # m/s^2, inside +-2 g
        rpy = rng.uniform([-math.pi, -1.5, -math.pi], [math.pi, 1.5, math.pi])
        dev.set_imu(gyro, acc, rpy)
        r = decode_imu_block(bytes(dev.mem[32:50]), 0.0)
        assert np.all(np.abs(r.gyro_rad_s - gyro) <= math.radians(0.5 / 16.4) + 1e-12)
        assert np.all(np.abs(r.accel_m_s2 - acc) <= 0.5 * G / 16384 + 1e-12)
        assert np.all(np.abs(r.rpy_rad - rpy) < math.radians(0.1))
    dev.set_imu([0, 0, 100.0], [0, 0, 5 * G], [0, 0, float("nan")])            # beyond full scale
    r = decode_imu_block(bytes(dev.mem[32:50]), 0.0)
    assert r.gyro_rad_s[2] == pytest.approx(math.radians(32767 / 16.4))
    assert r.accel_m_s2[2] == pytest.approx(32767 / 16384 * G)
    assert r.rpy_rad[2] == 0.0
    dev.write(50, bytes([0b011]))                     # IMU_Control: calibrate roll and pitch
    dev.set_imu([0, 0, 0], [0, 0, G], np.radians([5.0, -4.0, 30.05]))
    r = decode_imu_block(bytes(dev.mem[32:50]), 0.0)
    np.testing.assert_allclose(np.degrees(r.rpy_rad), [0.0, 0.0, 30.0], atol=1e-9)   # yaw not calibrated
    assert dev.get(Reg.IMU_CONTROL) == 0


def test_torso_imu_signs_without_pybullet():
    imu = TorsoImu(9.81)
    half = math.radians(20) / 2
    pitched = [0.0, math.sin(half), 0.0, math.cos(half)]             # +20 deg about y: leaning forward
    gyro, acc, rpy = imu.update(0.0, pitched, [0, 0, 0], [0, 0, 0])
    np.testing.assert_allclose(acc, [-9.81 * math.sin(2 * half), 0, 9.81 * math.cos(2 * half)], atol=1e-12)
    np.testing.assert_allclose(rpy, [0, 2 * half, 0], atol=1e-12)
    gyro, acc, _ = imu.update(0.01, [0, 0, 0, 1], [0, 0, -0.0981], [0.3, 0, 2.0])    # falling at g, yawing
    np.testing.assert_allclose(acc, [0, 0, 0], atol=1e-9)                            # free fall reads 0
    np.testing.assert_allclose(gyro, [0.3, 0, 2.0])
    q = [math.sin(0.25), 0, 0, math.cos(0.25)]                                   # rolled 0.5 rad, left side up
    np.testing.assert_allclose(rotation_from_quat_xyzw(q) @ [0, 1, 0], [0, math.cos(0.5), math.sin(0.5)])
    imu.reset()
    gyro, acc, rpy = imu.update(0.02, q, [0, 0, 0], [0, 0, 0])
    np.testing.assert_allclose(acc, [0, 9.81 * math.sin(0.5), 9.81 * math.cos(0.5)], atol=1e-12)
    assert rpy[0] == pytest.approx(0.5)


def test_standing_robot_reads_gravity_up_and_no_rotation():
    profile, bus, port, drv = _op3_rig()
    sim = Simulator(profile, bus)
    try:
        drv.sleep = lambda s: sim.step_until(sim.time_s + s, 0.02)
        drv.open()
        drv.check_models()
        assert bus.imu.get(Reg.DYNAMIXEL_POWER) == 1           # the servos' power switched on through ID 200
        drv.configure()
        drv.start()
        rest = profile.rest_pose_rad()
        readings = []
        for k in range(75):                                     # 1.5 s at 50 Hz
            drv.write_goals(rest)
            sim.step_until(sim.time_s + 0.02, 0.02)
            if k >= 25:
                readings.append(drv.imu)
        assert all(isinstance(r, ImuReading) for r in readings) and sim.metrics.falls == 0
        acc = np.array([r.accel_m_s2 for r in readings])
        gyro = np.array([r.gyro_rad_s for r in readings])
        np.testing.assert_allclose(acc.mean(axis=0), [0, 0, 9.81], atol=0.15)
        assert np.all(np.abs(gyro.mean(axis=0)) < 0.02) and np.all(np.sqrt((gyro ** 2).mean(axis=0)) < 0.05)
        assert readings[-1].tilt_rad < math.radians(3)          # the contact solver's jitter, a few deg/s
        assert drv.counters.imu_failures == 0 and drv.counters.imu_reads >= 75
        assert readings[-1].time_s > readings[0].time_s
    finally:
        sim.close()


def test_tilted_and_spinning_torso_read_the_right_signs():
    profile, bus, port, drv = _op3_rig()
    sim = Simulator(profile, bus, fixed_base=True)
    try:
        drv.open()
        half = math.radians(15) / 2                                    # leaning forward by 15 deg
        pos, _ = pb.getBasePositionAndOrientation(sim.robot, physicsClientId=sim.client)
        pb.resetBasePositionAndOrientation(sim.robot, pos, [0, math.sin(half), 0, math.cos(half)],
                                           physicsClientId=sim.client)
        sim.imu.reset()
        sim.step()
        r = drv.read_imu()
        assert r.accel_m_s2[0] == pytest.approx(-9.81 * math.sin(2 * half), abs=0.02)     # up is behind
        assert r.rpy_rad[1] == pytest.approx(2 * half, abs=math.radians(0.2))
        assert bus.imu.get(Reg.ACC_X) > 0 and bus.imu.get(Reg.PITCH) < 0                # board axes reversed
    finally:
        sim.close()
    profile, bus, port, drv = _op3_rig()
    sim = Simulator(profile, bus)                                      # free: spin it in the air
    try:
        drv.open()
        pb.resetBasePositionAndOrientation(sim.robot, [0, 0, 2.0], [0, 0, 0, 1], physicsClientId=sim.client)
        pb.resetBaseVelocity(sim.robot, [0, 0, 0], [0, 0, 1.5], physicsClientId=sim.client)
        sim.imu.reset()
        for _ in range(3):
            sim.step()
        r = drv.read_imu()
        assert r.gyro_rad_s[2] == pytest.approx(1.5, abs=0.05)                # yawing left: +z
        assert np.abs(r.accel_m_s2).max() < 0.3                              # falling freely
        assert bus.imu.get(Reg.GYRO_Z) > 0
    finally:
        sim.close()


def test_missing_or_wrong_imu_is_a_clear_bus_error():
    profile, bus, port, drv = _op3_rig()
    drv.open()
    bus.imu.online = False
    with pytest.raises(BusError, match=r"no answer .* from the IMU OpenCR-OP3 \(ID 200\)$"):
        drv.check_models()
    bus.devices[0] = VirtualServo(200, "XM430-W350")
    with pytest.raises(BusError, match=r"wrong model .*IMU \(ID 200\) is model 1020, profile says OpenCR-OP3"):
        drv.check_models()


def test_failed_imu_reads_are_counted_never_raised():
    profile, bus, port, drv = _op3_rig()
    drv.open()
    drv.start()
    rest = profile.rest_pose_rad()
    drv.write_goals(rest)
    assert drv.imu is not None and drv.imu.accel_m_s2[2] == pytest.approx(G)
    bus.imu.online = False
    for _ in range(7):
        drv.write_goals(rest)                     # the servos still answer: the dance goes on
    assert drv.imu is None and drv.counters.imu_failures == 7 and drv.streaming
    bus.devices[0].online = True
    drv.write_goals(rest)
    assert drv.imu is not None and drv.counters.imu_failures == 7


def test_ax12_profile_has_no_imu_and_the_driver_works_without_one():
    profile = load_profile("bioloid_ax12")
    assert profile.imu is None
    bus = VirtualBus.from_profile(profile)
    assert bus.devices == [] and bus.imu is None
    port = VirtualPortHandler(bus)
    drv = DynamixelDriver(profile, port_handler=port, sleep=lambda s: None).open()
    drv.check_models()
    drv.start()
    written = []
    orig = port.ser.write
    port.ser.write = lambda data: (written.append(len(data)), orig(data))[1]
    drv.write_goals(profile.rest_pose_rad())
    assert written == [sync_write_bytes(18, 2, 1.0)]                 # the sync write only
    assert drv.imu is None and drv.read_imu() is None and drv.counters.imu_reads == 0


def test_imu_read_fits_the_tick():
    profile, bus, port, drv = _op3_rig()
    drv.open()
    sent, recv = [], []
    orig_write, orig_handle = port.ser.write, bus.handle
    port.ser.write = lambda data: (sent.append(len(data)), orig_write(data))[1]
    bus.handle = lambda data, now: (lambda out: (recv.append(sum(len(p) for _, p in out)), out)[1])(
        orig_handle(data, now))
    assert drv.read_imu() is not None
    assert (sent, recv) == ([14], [29])
    assert bus_time_s(14 + 29, 1_000_000) == pytest.approx(0.43e-3)     # 4.3 % of a 10 ms tick


@pytest.mark.parametrize("entry, message", [
    ("imu: {id: 200, model: OpenCR}", "imu: unknown model 'OpenCR' \\(known: OpenCR-OP3\\)"),
    ("imu: {id: 13, model: OpenCR-OP3}", "imu: ID 13 is also the servo on line"),
    ("imu: {id: 300, model: OpenCR-OP3}", "imu: ID 300 outside 0..252"),
    ("imu: {model: OpenCR-OP3}", "imu is missing 'id'"),
])
def test_imu_profile_errors_name_the_line(tmp_path, entry, message):
    text = (Path(__file__).resolve().parents[1] / "configs" / "robots" / "op3.yaml").read_text()
    old = "imu: {id: 200, model: OpenCR-OP3}"
    assert old in text
    text = text.replace(old, entry)
    line = next(i for i, ln in enumerate(text.splitlines(), 1) if ln.startswith("imu:"))
    p = tmp_path / "bot.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=rf"bot.yaml:{line}: {message}"):
        load_profile(p)


def test_imu_on_a_protocol1_profile_is_refused(tmp_path):
    text = (Path(__file__).resolve().parents[1] / "configs" / "robots" / "bioloid_ax12.yaml").read_text()
    p = tmp_path / "ax.yaml"
    p.write_text(text.replace("control_rate_hz: 50\n", "control_rate_hz: 50\nimu: {id: 200, model: OpenCR-OP3}\n"))
    with pytest.raises(ConfigError, match=r"ax.yaml:\d+: imu: OpenCR-OP3 speaks Protocol 2.0, profile says 1.0"):
        load_profile(p)
