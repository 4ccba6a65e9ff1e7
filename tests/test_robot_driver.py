"""The driver through dynamixel-sdk on the virtual bus: configuration, safety, safe stop, bus time."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mdot_live.core import rotations as R
from mdot_live.core.errors import BusError
from robot.dynamixel import DynamixelDriver, bus_time_s, sync_write_bytes
from robot.profile import load_profile
from robot.retarget import Retargeter
from robot.tables import HW_OVERHEATING, P1_OVERLOAD, Reg
from sim.virtual_bus import VirtualBus
from sim.serial_port import VirtualPortHandler
from sim.devices import VirtualServo


class Clock:
    """A fake sleep that advances the kinematic servos instead of waiting."""

    def __init__(self, bus):
        self.bus, self.t = bus, 0.0

    def __call__(self, dt):
        self.t += dt
        self.bus.advance(self.t)


def _rig(name="op3", **kw):
    profile = load_profile(name)
    bus = VirtualBus.from_profile(profile)
    bus.kinematic = False        # present positions stay where the test puts them
    port = VirtualPortHandler(bus)
    drv = DynamixelDriver(profile, port_handler=port, sleep=lambda s: None, **kw)
    return profile, bus, port, drv


@pytest.mark.parametrize("name", ["op3", "bioloid_ax12"])
def test_configure_start_and_stream(name):
    profile, bus, _, drv = _rig(name)
    drv.open()
    drv.check_models()
    drv.configure()
    s = bus.servo(profile.servos[0].id)
    assert s.get(Reg.RETURN_DELAY_TIME) == 0
    if profile.protocol == 2.0:
        assert s.get(Reg.OPERATING_MODE) == 3 and s.get(Reg.PROFILE_VELOCITY) > 0
    drv.start()
    assert all(v.torque_on for v in bus.servos)
    target = profile.rest_pose_rad()
    sent = drv.write_goals(target)
    got = profile.to_rad([bus.servo(i).get(Reg.GOAL_POSITION) for i in profile.ids])
    np.testing.assert_allclose(got, sent, atol=2 * np.pi / 1000)
    drv.close()
    assert not any(v.torque_on for v in bus.servos)


def test_write_path_clips_to_limits_and_speed():
    profile, bus, _, drv = _rig()
    drv.open()
    drv.start()
    wild = np.full(profile.num_servos, 10.0)           # far outside every limit
    sent = drv.write_goals(wild)
    step = profile.velocity_limit_rad_s / profile.control_rate_hz
    assert np.all(sent <= profile.upper_rad + 1e-9)
    assert np.all(np.abs(sent - 0.0) <= step + 1e-9)    # started at zero: one tick at most
    for _ in range(200):
        sent = drv.write_goals(wild)
    np.testing.assert_allclose(sent, profile.upper_rad)


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(["stable", "full", "upper"]), st.sampled_from(["op3", "bioloid_ax12"]),
       st.integers(0, 2**32 - 1), st.floats(0.1, 3.0))
def test_random_poses_never_break_limits_or_speed(mode, name, seed, scale):
    """Retargeted random poses through the write path: what the driver sends never leaves the
    limits and never steps faster than the velocity limit (the clip is the driver's alone)."""
    profile = load_profile(name)
    bus = VirtualBus.from_profile(profile, angles_rad=profile.rest_pose_rad())
    bus.kinematic = False
    drv = DynamixelDriver(profile, port_handler=VirtualPortHandler(bus), sleep=lambda s: None).open()
    drv.start()
    rt = Retargeter(profile, mode)
    rt.reset(drv.last_goal_rad)
    rng = np.random.default_rng(seed)
    step = profile.velocity_limit_rad_s / rt.control_rate_hz
    prev = drv.last_goal_rad.copy()
    for _ in range(8):
        rot = R.axis_angle_to_matrix(rng.normal(0, scale, (24, 3)))
        a = drv.write_goals(rt.retarget(rot))
        assert np.all(a >= profile.lower_rad - 1e-12) and np.all(a <= profile.upper_rad + 1e-12)
        assert np.all(np.abs(a - prev) <= step + 1e-12)
        prev = a
    drv.close(ease=False)


def test_write_path_counts_what_it_clipped_at_its_control_rate():
    profile, bus, _, drv = _rig(control_rate_hz=100.0)
    assert drv.control_rate_hz == 100.0 and drv.dt_s == 0.01
    drv.open()
    drv.start()                                         # started at zero
    step = profile.velocity_limit_rad_s * 0.01          # one tick at 100 Hz
    assert drv.counters.clamped_limit == 0 and drv.counters.clamped_velocity == 0
    goal = np.zeros(profile.num_servos)
    goal[0] = profile.upper_rad[0] + 1.0                # outside the limits (and too far for a tick)
    goal[1] = 0.5 * step[1]                             # neither
    goal[2] = -3.0 * step[2]                            # within the limits, three ticks away
    assert profile.lower_rad[2] < goal[2] and profile.upper_rad[0] > step[0]
    sent = drv.write_goals(goal)
    assert drv.counters.clamped_limit == 1 and drv.counters.clamped_velocity == 2
    np.testing.assert_allclose(sent[:3], [step[0], goal[1], -step[2]])
    drv.write_goals(goal)
    assert drv.counters.clamped_limit == 2 and drv.counters.clamped_velocity == 4
    with pytest.raises(AttributeError):
        drv.dt_s = 0.02                                 # fixed at construction
    drv.close(ease=False)


def test_a_sink_refuses_a_driver_at_another_control_rate():
    from mdot_live.core.errors import ConfigError
    from robot.sink import RobotSink

    profile, _, _, drv = _rig()
    with pytest.raises(ConfigError, match="control_rate_hz=100"):
        RobotSink(profile, control_rate_hz=100.0, driver=drv)
    assert RobotSink(profile, driver=drv).driver is drv


def test_model_mismatch_and_missing_servo_are_named():
    profile, bus, _, drv = _rig()
    bus.servos[12] = VirtualServo(13, "AX-12A")          # wrong model on ID 13 (r_knee)
    drv.open()
    with pytest.raises(BusError, match=r"r_knee \(ID 13\) is model 12"):
        drv.check_models()
    bus.servos[12].online = False
    with pytest.raises(BusError, match=r"no answer .* r_knee \(ID 13\)$"):
        drv.check_models()


def test_garbled_replies_are_said_when_servos_do_not_answer():
    from sim.virtual_bus import FaultPlan

    profile, bus, _, drv = _rig()
    bus.faults = FaultPlan(corrupt_prob=1.0, seed=0)
    drv.open()
    with pytest.raises(BusError, match=r"no answer .*r_sho_pitch \(ID 1\).*\(\d+ garbled replies: check the baud rate"):
        drv.check_models()


@pytest.mark.parametrize("name, bits", [("op3", HW_OVERHEATING), ("bioloid_ax12", P1_OVERLOAD)])
def test_hardware_error_triggers_safe_stop(name, bits):
    profile, bus, _, drv = _rig(name, state_every=1)
    drv.open()
    drv.start()
    for _ in range(3):
        drv.write_goals(profile.rest_pose_rad())
    victim = bus.servo(profile.ids[3])
    victim.inject_hardware_error(bits)
    with pytest.raises(BusError, match=rf"hardware error on servo {profile.servos[3].joint}"):
        for _ in range(profile.num_servos + 2):      # Protocol 1.0 reads one servo per tick
            drv.write_goals(profile.rest_pose_rad())
    assert not drv.streaming
    assert not any(v.torque_on for v in bus.servos)
    with pytest.raises(BusError, match="not streaming"):
        drv.write_goals(profile.rest_pose_rad())


def test_lost_bus_triggers_safe_stop():
    profile, bus, port, drv = _rig(state_every=1)
    drv.open()
    drv.start()
    drv.write_goals(np.zeros(profile.num_servos))
    for s in bus.servos:
        s.online = False                              # every servo silent
    with pytest.raises(BusError, match="bus lost"):
        for _ in range(10):
            drv.write_goals(np.zeros(profile.num_servos))
    assert not drv.streaming and drv.counters.rx_timeouts > 0


def test_unplugged_port_triggers_safe_stop():
    profile, bus, port, drv = _rig(state_every=1)
    drv.open()
    drv.start()
    port.ser.unplugged = True
    with pytest.raises(BusError, match="bus lost"):
        drv.write_goals(np.zeros(profile.num_servos))
    assert not drv.streaming
    drv.close()                                       # still safe


def test_vanished_device_termios_error_is_a_bus_error():
    """A USB adapter pulled (or a pty closed) mid-show: pyserial's tcflush raises termios.error."""
    termios = pytest.importorskip("termios")
    profile, bus, port, drv = _rig(state_every=1)
    drv.open()
    drv.start()
    drv.write_goals(np.zeros(profile.num_servos))

    def gone(*_):
        raise termios.error(5, "Input/output error")

    port.ser.reset_input_buffer = gone
    port.ser.write = gone
    port.ser.close = gone
    with pytest.raises(BusError, match=r"bus lost on .*Input/output error"):
        drv.write_goals(np.zeros(profile.num_servos))
    assert not drv.streaming
    drv.close()                                       # still safe: no termios.error escapes
    assert drv.scan() == {}                           # nor from a scan on the dead port


def test_one_servo_disappearing_is_named():
    profile, bus, _, drv = _rig(state_every=1)
    drv.open()
    drv.start()
    bus.servo(7).online = False
    with pytest.raises(BusError, match=r"r_hip_yaw \(ID 7\) stopped answering"):
        for _ in range(10):
            drv.write_goals(np.zeros(profile.num_servos))


def test_close_eases_to_rest_then_torque_off():
    profile = load_profile("op3")
    bus = VirtualBus.from_profile(profile)
    clock = Clock(bus)
    drv = DynamixelDriver(profile, port_handler=VirtualPortHandler(bus), sleep=clock, ease_speed_dps=60)
    drv.open()
    drv.start()
    drv.write_goals(np.zeros(profile.num_servos))
    goals_seen = []
    orig = drv._send

    def spy(a):
        goals_seen.append(np.array(a))
        return orig(a)

    drv._send = spy
    drv.close()
    np.testing.assert_allclose(goals_seen[-1], profile.rest_pose_rad(), atol=1e-9)
    steps = np.abs(np.diff(np.array(goals_seen), axis=0)).max()
    assert steps <= np.radians(60) / profile.control_rate_hz + 1e-9    # at the safe speed
    assert not any(v.torque_on for v in bus.servos)
    assert clock.t >= np.radians(30) / np.radians(60) - 0.05          # 30 deg of knee took >= 0.5 s


def test_port_that_does_not_exist_is_named():
    profile = load_profile("op3")
    with pytest.raises(BusError, match="/dev/does-not-exist"):
        DynamixelDriver(profile, port="/dev/does-not-exist").open()


def test_sync_write_fits_the_bus_at_100_hz():
    profile, bus, port, drv = _rig()
    drv.open()
    written = []
    orig = port.ser.write
    port.ser.write = lambda data: (written.append(len(data)), orig(data))[1]
    drv.last_goal_rad = np.zeros(profile.num_servos)
    drv.streaming = True
    drv.write_goals(np.zeros(profile.num_servos))
    assert written == [sync_write_bytes(20, 4, 2.0), 14] == [114, 14]   # then the IMU's READ (ID 200)
    for baud in (1_000_000, 2_000_000, 3_000_000, 4_000_000):
        assert bus_time_s(written[0], baud) < 0.25 * 0.01              # < a quarter of a 10 ms tick
    assert bus_time_s(written[0], 57_600) > 0.01                        # the 57600 default does not fit
