"""The virtual servo chain through the real dynamixel-sdk: in process and on a pseudo-terminal."""

from __future__ import annotations

import dynamixel_sdk as sdk
import pytest

from robot.tables import (
    HW_OVERLOAD, P1_ANGLE, P1_OVERLOAD, P2_ACCESS, P2_ALERT, P2_DATA_LIMIT, P2_DATA_RANGE, P2_INSTRUCTION, Reg,
)
from sim.protocol import encode_v2
from sim.virtual_bus import FaultPlan, VirtualBus
from sim.serial_port import PtyBusServer, VirtualPortHandler
from sim.devices import VirtualServo

OK = sdk.COMM_SUCCESS


def _x_bus(n=3, **kw):
    return VirtualBus([VirtualServo(i, "XM430-W350") for i in range(1, n + 1)], **kw)


def _port(bus):
    port = VirtualPortHandler(bus)
    assert port.openPort()
    return port, sdk.PacketHandler(bus.protocol)


def test_ping_read_write_protocol2():
    port, ph = _port(_x_bus())
    assert ph.ping(port, 2) == (1020, OK, 0)
    assert ph.ping(port, 9)[1] == sdk.COMM_RX_TIMEOUT
    assert ph.read4ByteTxRx(port, 1, 132, ) == (2048, OK, 0)
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (OK, 0)
    assert ph.write4ByteTxRx(port, 1, 116, 1000) == (OK, 0)
    assert ph.read4ByteTxRx(port, 1, 116) == (1000, OK, 0)
    found, res = ph.broadcastPing(port)
    assert res == OK and sorted(found) == [1, 2, 3]


def test_servo_rules_protocol2():
    bus = _x_bus()
    port, ph = _port(bus)
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (OK, 0)
    assert ph.write4ByteTxRx(port, 1, 48, 3000) == (OK, P2_ACCESS)       # EEPROM while torque on
    assert ph.write4ByteTxRx(port, 2, 48, 3000) == (OK, 0)               # torque off: allowed
    assert ph.write4ByteTxRx(port, 2, 116, 3500) == (OK, P2_DATA_LIMIT)  # beyond Max Position Limit
    assert ph.write1ByteTxRx(port, 2, 11, 99) == (OK, P2_DATA_RANGE)     # operating mode 99
    assert ph.write4ByteTxRx(port, 2, 132, 5) == (OK, P2_ACCESS)         # present position is read-only
    assert ph.write2ByteTxRx(port, 2, 116, 5) == (OK, 5)                 # half a 4-byte register
    assert bus.servo(2).get(Reg.GOAL_POSITION) == 2048                   # nothing applied


def test_reg_write_action_reboot_and_status_levels():
    bus = _x_bus()
    port, ph = _port(bus)
    assert ph.regWriteTxRx(port, 1, 116, 4, [0, 4, 0, 0]) == (OK, 0)
    assert bus.servo(1).get(Reg.GOAL_POSITION) == 2048
    assert ph.action(port, 1) == OK
    assert bus.servo(1).get(Reg.GOAL_POSITION) == 1024
    bus.servo(3).inject_hardware_error(HW_OVERLOAD)
    assert ph.ping(port, 3)[2] & P2_ALERT
    assert ph.read1ByteTxRx(port, 3, 70)[0] == HW_OVERLOAD
    assert ph.reboot(port, 3) == (OK, 0)
    assert ph.read1ByteTxRx(port, 3, 70) == (0, OK, 0)
    ph.write1ByteTxRx(port, 2, 68, 0)                                   # status return level 0
    assert ph.write1ByteTxRx(port, 2, 65, 1)[0] == sdk.COMM_RX_TIMEOUT   # ... no status to a write
    assert ph.ping(port, 2)[1] == OK                                     # ... but ping answers


def test_sync_and_bulk_protocol2():
    bus = _x_bus(4)
    port, ph = _port(bus)
    gw = sdk.GroupSyncWrite(port, ph, 116, 4)
    for i in range(1, 5):
        gw.addParam(i, list((1000 + i).to_bytes(4, "little")))
    assert gw.txPacket() == OK
    gr = sdk.GroupSyncRead(port, ph, 116, 4)
    for i in range(1, 5):
        gr.addParam(i)
    assert gr.txRxPacket() == OK
    assert [gr.getData(i, 116, 4) for i in range(1, 5)] == [1001, 1002, 1003, 1004]
    br = sdk.GroupBulkRead(port, ph)
    br.addParam(1, 116, 4)
    br.addParam(3, 7, 1)
    assert br.txRxPacket() == OK
    assert br.getData(1, 116, 4) == 1001 and br.getData(3, 7, 1) == 3
    bw = sdk.GroupBulkWrite(port, ph)
    bw.addParam(2, 65, 1, [1])
    bw.addParam(4, 116, 4, [0, 2, 0, 0])
    assert bw.txPacket() == OK
    assert bus.servo(2).get(Reg.LED) == 1 and bus.servo(4).get(Reg.GOAL_POSITION) == 512


def test_protocol1_ax12():
    bus = VirtualBus([VirtualServo(i, "AX-12A") for i in (1, 2)])
    port, ph = _port(bus)
    assert ph.ping(port, 1) == (12, OK, 0)
    assert ph.write2ByteTxRx(port, 1, 30, 700) == (OK, 0)
    assert ph.read2ByteTxRx(port, 1, 30) == (700, OK, 0)
    assert ph.write2ByteTxRx(port, 2, 8, 600) == (OK, 0)          # CCW limit
    assert ph.write2ByteTxRx(port, 2, 30, 900) == (OK, P1_ANGLE)  # goal beyond it
    gw = sdk.GroupSyncWrite(port, ph, 30, 2)
    gw.addParam(1, [0, 2])
    gw.addParam(2, [44, 1])
    assert gw.txPacket() == OK
    assert bus.servo(1).get(Reg.GOAL_POSITION) == 512 and bus.servo(2).get(Reg.GOAL_POSITION) == 300
    bus.servo(2).inject_hardware_error(P1_OVERLOAD)
    assert ph.read2ByteTxRx(port, 2, 36)[2] & P1_OVERLOAD
    assert ph.reboot(port, 1)[0] == sdk.COMM_NOT_AVAILABLE        # Protocol 1.0 has no reboot


def test_unsupported_instruction_gets_an_error():
    bus = _x_bus(1)
    replies = bus.handle(encode_v2(1, 0x77), 0.0)
    assert len(replies) == 1 and replies[0][1][8] == P2_INSTRUCTION


def test_faults_dropped_corrupted_missing():
    bus = _x_bus(2, faults=FaultPlan(drop_prob=1.0))
    port, ph = _port(bus)
    assert ph.ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT
    assert bus.stats.dropped_replies == 1
    bus.faults = FaultPlan(corrupt_prob=1.0, seed=3)
    results = {ph.ping(port, 1)[1] for _ in range(10)}
    assert results <= {sdk.COMM_RX_CORRUPT, sdk.COMM_RX_TIMEOUT} and bus.stats.corrupted_replies == 10
    bus.faults = FaultPlan()
    bus.servo(2).online = False
    assert ph.ping(port, 2)[1] == sdk.COMM_RX_TIMEOUT
    assert ph.ping(port, 1)[1] == OK


def test_delayed_reply_is_late():
    bus = _x_bus(1, faults=FaultPlan(delay_prob=1.0, delay_s=0.2))
    port, ph = _port(bus)
    assert ph.ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT
    bus.faults = FaultPlan()
    assert ph.ping(port, 1)[1] == OK          # the late reply was flushed before the next packet


def test_sdk_over_a_pseudo_terminal():
    bus = VirtualBus([VirtualServo(i, "XM430-W350") for i in (1, 2)], realtime=True)
    with PtyBusServer(bus) as server:
        port = sdk.PortHandler(server.path)     # the SDK's own port handler on a real tty device
        assert port.openPort()
        ph = sdk.PacketHandler(2.0)
        try:
            assert ph.ping(port, 1) == (1020, OK, 0)
            assert ph.write4ByteTxRx(port, 2, 116, 1234) == (OK, 0)
            gr = sdk.GroupSyncRead(port, ph, 116, 4)
            gr.addParam(1)
            gr.addParam(2)
            assert gr.txRxPacket() == OK and gr.getData(2, 116, 4) == 1234
        finally:
            port.closePort()
    assert server.errors == 0


def test_bus_needs_servos():
    with pytest.raises(ValueError):
        VirtualBus([])
