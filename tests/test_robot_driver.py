"""The driver through dynamixel-sdk on the virtual bus: configuration, safety, safe stop, bus time."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mdot_live.core import rotations as R
from mdot_live.core.errors import BusError
from robot.dynamixel import DynamixelDriver
from robot.tables import bus_time_s, sync_write_bytes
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


# --- stops during the eases (open and close) -----------------------------------------------------

class Ticks:
    """A fake sleep: advances the kinematic servos, counts the ease's ticks (``sleep(dt_s)``) and
    keeps every other wait (the hold) apart; ``at`` = (tick, action) runs the action after that tick."""

    def __init__(self, bus, dt_s, at=None):
        self.bus, self.dt_s, self.at = bus, dt_s, at
        self.t, self.ticks, self.others = 0.0, 0, []

    def __call__(self, dt):
        self.t += dt
        self.bus.advance(self.t)
        if dt == self.dt_s:
            self.ticks += 1
            if self.at is not None and self.ticks == self.at[0]:
                self.at[1]()
        else:
            self.others.append(dt)


def _eased_rig(at=None):
    """The OP3 on the virtual bus, all servos at zero (30 deg from rest: 34 ease ticks at 45 deg/s)."""
    profile = load_profile("op3")
    bus = VirtualBus.from_profile(profile)
    drv = DynamixelDriver(profile, port_handler=VirtualPortHandler(bus))
    drv.sleep = clock = Ticks(bus, drv.dt_s, at)
    return profile, bus, drv, clock


def _goals(profile, bus):
    return profile.to_rad([bus.servo(i).get(Reg.GOAL_POSITION) for i in profile.ids])


def test_a_stop_during_the_ease_at_open_holds_where_it_is_then_lets_go():
    """start(ease_to=rest, stop=...): the stop is obeyed at the next tick (no further goal), the
    servos hold their last goal hold_s, torque goes off and StopRequested says so."""
    from mdot_live.core.shutdown import StopRequested

    profile, bus, drv, clock = _eased_rig()
    drv.open()
    drv.configure()
    with pytest.raises(StopRequested, match=r"easing to the start pose .*held 0\.3 s where it stood, torque off"):
        drv.start(ease_to=profile.rest_pose_rad(), stop=lambda: clock.ticks >= 5)
    assert clock.ticks == 5 and clock.others == [drv.hold_s]        # 5 ticks, then the hold: no waiting for rest
    assert drv.counters.sync_writes == 1 + 5                         # the hold-where-you-are write, 5 ease steps
    step = np.radians(drv.ease_speed_dps) * drv.dt_s
    np.testing.assert_allclose(np.abs(drv.last_goal_rad).max(), 5 * step, rtol=0.05)  # part-way, not at rest
    np.testing.assert_allclose(_goals(profile, bus), drv.last_goal_rad, atol=2 * np.pi / 4096)
    assert not any(s.torque_on for s in bus.servos) and not drv.streaming
    assert "start pose" in drv.stopped_reason
    with pytest.raises(BusError, match="not streaming"):
        drv.write_goals(drv.last_goal_rad)
    drv.close()                                                      # nothing left to ease; safe
    assert clock.ticks == 5


def test_a_stop_already_in_at_open_turns_no_torque_on():
    from mdot_live.core.shutdown import StopRequested

    profile, bus, drv, clock = _eased_rig()
    drv.open()
    with pytest.raises(StopRequested, match="before torque on"):
        drv.start(ease_to=profile.rest_pose_rad(), stop=lambda: True)
    assert drv.counters.sync_writes == 0 and not any(s.torque_on for s in bus.servos) and clock.ticks == 0


def test_without_a_stop_the_eases_run_to_the_end():
    profile, bus, drv, clock = _eased_rig()
    drv.open()
    drv.start(ease_to=profile.rest_pose_rad(), stop=lambda: False)
    np.testing.assert_allclose(drv.last_goal_rad, profile.rest_pose_rad(), atol=1e-12)
    assert clock.ticks == 34 and drv.streaming and all(s.torque_on for s in bus.servos)
    assert drv.ease_to(np.zeros(profile.num_servos), stop=lambda: False) is True
    assert clock.ticks == 68


@pytest.mark.parametrize("torque_off", [True, False])
def test_a_stop_during_the_ease_at_close_ends_it_where_it_is_and_torque_goes_off(torque_off):
    """close(stop=...): a stop while easing to rest ends the ease at once; the last goal held
    hold_s, then torque off (even with torque_off=False: a pose part-way is not held), port closed."""
    profile, bus, drv, clock = _eased_rig()
    drv.open()
    drv.start()                                                      # at zero, 34 ticks from rest
    drv.close(stop=lambda: clock.ticks >= 3, torque_off=torque_off)
    assert clock.ticks == 3 and clock.others == [drv.hold_s]
    assert np.abs(drv.last_goal_rad - profile.rest_pose_rad()).max() > np.radians(20)  # not eased to rest
    assert not any(s.torque_on for s in bus.servos) and not drv.is_open
    assert drv.stopped_reason == "stopped while easing to rest"


def test_a_stop_whose_sleep_raises_during_the_hold_still_turns_torque_off():
    """The hold's sleep may itself raise (``mdot robot pose``'s stoppable sleep): torque still goes off."""
    from mdot_live.core.shutdown import StopRequested

    profile, bus, drv, clock = _eased_rig()
    drv.open()
    drv.start()

    def sleep(dt):
        if dt != drv.dt_s:
            raise StopRequested("SIGINT")
        clock(dt)

    drv.sleep = sleep
    with pytest.raises(StopRequested):
        drv.close(stop=lambda: clock.ticks >= 2)
    assert not any(s.torque_on for s in bus.servos) and not drv.is_open


def test_the_robot_sink_heeds_this_process_stops_at_open_and_a_second_stop_at_close():
    """RobotSink: a stop request (mdot_live.core.shutdown) during the ease at open gives the open up
    (held, torque off); at close the stop that ended the show does not cut the ease to rest short,
    a second one does."""
    from mdot_live.core import shutdown
    from robot.sink import RobotSink

    with shutdown.routed():
        profile, bus, drv, clock = _eased_rig(at=(4, shutdown.request))
        sink = RobotSink(profile, driver=drv)
        with pytest.raises(shutdown.StopRequested, match="start pose"):
            sink.open()
        assert clock.ticks == 4 and not any(s.torque_on for s in bus.servos) and not drv.is_open

    for second in (False, True):
        with shutdown.routed():
            profile, bus, drv, clock = _eased_rig()
            sink = RobotSink(profile, driver=drv).open()
            drv.ease_to(np.zeros(profile.num_servos))                # the dance left it at zero
            shutdown.request()                                       # the stop that ends the show
            ticks = clock.ticks
            clock.at = (ticks + 6, shutdown.request) if second else None
            sink.close()
            at_rest = np.allclose(drv.last_goal_rad, profile.rest_pose_rad(), atol=1e-12)
            assert clock.ticks - ticks == (6 if second else 34) and at_rest == (not second)
            assert not any(s.torque_on for s in bus.servos)


def test_since_is_true_for_the_next_stop_only():
    from mdot_live.core import shutdown

    with shutdown.routed():
        shutdown.request()
        later = shutdown.since()
        assert shutdown.requests() == 1 and not later()
        shutdown.request()
        assert shutdown.requests() == 2 and later()
    assert shutdown.requests() == 0


# --- the same through a robot in its own process (ProcessSink passes the parent's stops on) ------

def _robot_in_a_process(log: str, marker: str, phase: str):
    """Built in a ProcessSink's child: a RobotSink on a virtual bus whose ease in ``phase`` ("open"
    or "close") touches ``marker`` at its first tick and then waits for a stop request (passed on
    from the parent); it logs, after open and after close, the torque and the ticks eased."""
    import json
    from pathlib import Path

    from mdot_live.core import shutdown
    from robot.sink import RobotSink

    profile, bus, drv, clock = _eased_rig()
    now = {"phase": "open"}

    def sleep(dt):
        clock(dt)
        if now["phase"] == phase and dt == drv.dt_s and clock.ticks == 1:
            Path(marker).touch()
            shutdown.wait(30.0)   # until the parent's stop is requested here too

    def write(event):
        with open(log, "a") as fh:
            fh.write(json.dumps({"event": event, "ticks": clock.ticks, "torque": any(s.torque_on for s in bus.servos),
                                 "at_rest": bool(np.allclose(drv.last_goal_rad, profile.rest_pose_rad()))}) + "\n")

    class Logged(RobotSink):
        def open(self):
            try:
                return super().open()
            finally:
                write("open")

        def close(self):
            now["phase"] = "close"
            drv.last_goal_rad = np.zeros(profile.num_servos)   # as if the dance left it at zero
            clock.ticks = 0
            super().close()
            write("close")

    drv.sleep = sleep
    return Logged(profile, driver=drv)


def _read_log(path):
    import json

    return [json.loads(line) for line in open(path)]


def test_a_stop_while_the_robots_process_eases_at_open_gives_the_open_up(tmp_path):
    from mdot_live.core.shutdown import StopRequested
    from mdot_live.live.process_sink import ProcessSink

    log, marker = tmp_path / "log", tmp_path / "easing"
    sink = ProcessSink(_robot_in_a_process, {"log": str(log), "marker": str(marker), "phase": "open"}, name="robot",
                       holds_hardware=True)
    with pytest.raises(StopRequested, match=r"robot process .*start pose.*torque off"):
        sink.open_unless(marker.exists)      # the stop comes once the child eases
    assert _read_log(log) == [{"event": "open", "ticks": 1, "torque": False, "at_rest": False}]


def test_a_second_stop_while_the_robots_process_eases_to_rest_lets_it_go(tmp_path):
    import threading

    from mdot_live.core import shutdown
    from mdot_live.live.process_sink import ProcessSink

    log, marker = tmp_path / "log", tmp_path / "easing"
    with shutdown.routed():
        sink = ProcessSink(_robot_in_a_process, {"log": str(log), "marker": str(marker), "phase": "close"},
                           name="robot", holds_hardware=True)
        assert sink.open_unless(lambda: False)
        shutdown.request()                   # the first stop ends the show: not passed on
        done = threading.Event()

        def second_stop():
            while not marker.exists() and not done.wait(0.01):
                pass
            shutdown.request()

        threading.Thread(target=second_stop, daemon=True).start()
        try:
            sink.close()
        finally:
            done.set()
    assert [(r["event"], r["torque"], r["at_rest"]) for r in _read_log(log)] == [("open", True, True),
                                                                                 ("close", False, False)]
    assert _read_log(log)[1]["ticks"] == 1
