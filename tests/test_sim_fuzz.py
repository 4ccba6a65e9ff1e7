"""Random and mutated bytes into the virtual bus and into the driver's reply parsing."""

from __future__ import annotations

import dynamixel_sdk as sdk
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robot.dynamixel import DynamixelDriver
from robot.profile import load_profile
from sim.protocol import encode_v1, encode_v2
from sim.virtual_bus import FaultPlan, VirtualBus
from sim.serial_port import VirtualPortHandler
from sim.devices import VirtualServo

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _answered_ping(bus, now, protocol=2.0):
    pkt = encode_v2(1, 1) if protocol == 2.0 else encode_v1(1, 1)
    replies = bus.handle(pkt, now)
    return len(replies) == 1


@FUZZ
@given(st.binary(max_size=400))
def test_random_bytes_never_break_the_bus(data):
    for protocol, model in ((2.0, "XM430-W350"), (1.0, "AX-12A")):
        bus = VirtualBus([VirtualServo(1, model), VirtualServo(2, model)])
        bus.handle(data, 0.0)                                   # must not raise
        assert _answered_ping(bus, 10.0, protocol)              # good traffic after it still works


def _valid_packets():
    return st.sampled_from([
        encode_v2(1, 1), encode_v2(2, 2, bytes([132, 0, 4, 0])), encode_v2(1, 3, bytes([65, 0, 1])),
        encode_v2(0xFE, 0x83, bytes([116, 0, 4, 0, 1, 0, 8, 0, 0, 2, 0, 8, 0, 0])),
        encode_v2(0xFE, 0x82, bytes([132, 0, 4, 0, 1, 2])),
    ])


@FUZZ
@given(_valid_packets(), st.data())
def test_every_mutated_packet_is_counted(pkt, data):
    bus = VirtualBus([VirtualServo(1, "XM430-W350"), VirtualServo(2, "XM430-W350")])
    i = data.draw(st.integers(0, len(pkt) - 1))
    b = data.draw(st.integers(0, 255).filter(lambda v: v != pkt[i]))
    bad = bytearray(pkt)
    bad[i] = b
    before = bus.parser.stats
    b0, j0 = before.bad_packets, before.junk_bytes
    bus.handle(bytes(bad), 0.0)
    bus.handle(b"", 1.0)                                       # a stalled packet expires
    st_ = bus.parser.stats
    assert st_.packets == 0                                    # a one-byte change never passes
    assert st_.bad_packets > b0 or st_.junk_bytes > j0         # ... and is counted
    assert _answered_ping(bus, 2.0)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(min_size=1, max_size=40))
def test_driver_survives_garbage_replies(garbage):
    profile = load_profile("op3")
    bus = VirtualBus.from_profile(profile)
    port = VirtualPortHandler(bus)
    drv = DynamixelDriver(profile, port_handler=port, sleep=lambda s: None).open()
    port.ser.injected.extend(garbage)              # bytes on the wire before the next reply
    ok = drv.read_state()                          # never raises
    errors = drv.counters.errors
    assert ok or errors > 0
    assert drv.read_state() and np.isfinite(drv.state.position_rad).all()   # good traffic after


def test_driver_counts_every_corrupted_reply():
    profile = load_profile("op3")
    bus = VirtualBus.from_profile(profile, faults=FaultPlan(corrupt_prob=1.0, seed=1))
    drv = DynamixelDriver(profile, port_handler=VirtualPortHandler(bus), retries=0, sleep=lambda s: None).open()
    for i in profile.ids[:5]:
        assert drv.ping(i) is None
    assert bus.stats.corrupted_replies == 5
    assert drv.counters.rx_corrupt + drv.counters.rx_timeouts == 5
    bus.faults = FaultPlan()
    assert drv.ping(1) == 1020
