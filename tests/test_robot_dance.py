"""The ``dance`` mode: step detection, the ZMP planner, and whole dances in the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mdot_live.core import rotations as R
from mdot_live.core.motion import Motion
from mdot_live.core.skeleton import JOINT_INDEX as J
from robot.balance import ComPlanner
from robot.kinematics import convex_hull_2d, inside_margin_m
from robot.steps import foot_contacts, lift_offs, step_f_measure
from sim.play import play, synthetic_dance

FPS = 25.0


def marching(lifts: list[tuple[str, float, float]], duration_s: float = 6.0, *, height: float = 1.0,
             arms: bool = True) -> Motion:
    """SMPL poses stepping in place: each ``(side, start_s, end_s)`` bends that hip and knee
    (``height`` scales the lift; 1 raises the foot about 0.2 m) with a smooth bump."""
    t = np.arange(int(duration_s * FPS)) / FPS
    aa = np.zeros((len(t), 24, 3))
    if arms:
        aa[:, J["left_shoulder"], 2] = -1.3
        aa[:, J["right_shoulder"], 2] = 1.3
    for side, a, b in lifts:
        u = np.clip((t - a) / (b - a), 0.0, 1.0)
        bump = height * np.sin(np.pi * u) ** 2
        aa[:, J[f"{side}_hip"], 0] = aa[:, J[f"{side}_hip"], 0] - 0.6 * bump
        aa[:, J[f"{side}_knee"], 0] = aa[:, J[f"{side}_knee"], 0] + 1.1 * bump
    return Motion(R.axis_angle_to_matrix(aa), np.zeros((len(t), 3)), FPS, meta={"source": "marching"})


STEPS = [("left", 1.0, 1.6), ("right", 2.4, 3.0), ("left", 3.8, 4.4), ("right", 5.2, 5.8)]


def test_step_detector_finds_known_lift_offs():
    m = marching(STEPS, 7.0)
    contact = foot_contacts(m.rotations, m.root_translation, FPS)
    left, right = lift_offs(contact, FPS)
    # a lift-off is dated where the foot passes the lift height: within the bump's rising half
    assert len(left) == 2 and len(right) == 2
    for got, starts in ((left, [1.0, 3.8]), (right, [2.4, 5.2])):
        assert np.all(got > np.array(starts)) and np.all(got < np.array(starts) + 0.3)
    assert contact[:20].all()                       # standing still at the start: both feet down
    assert contact.any(axis=1).all()                # never both feet in the air


def test_step_detector_hysteresis_ignores_small_and_short_lifts():
    # a 1.5 cm wobble and a 60 ms flick are not steps
    m = marching([("left", 1.0, 2.0)], 3.0, height=0.08)
    assert not any(len(x) for x in lift_offs(foot_contacts(m.rotations, None, FPS), FPS))
    m = marching([("right", 1.0, 1.06)], 3.0)
    assert not any(len(x) for x in lift_offs(foot_contacts(m.rotations, None, FPS), FPS))


def test_step_f_measure_counts_matches_within_tolerance():
    ref = [np.array([1.0, 2.0]), np.array([3.0])]
    est = [np.array([1.1, 5.0]), np.array([3.3])]
    f = step_f_measure(ref, est, tolerance_s=0.12)
    assert f["precision"] == pytest.approx(1 / 3) and f["recall"] == pytest.approx(1 / 3)
    assert f["ratio"] == pytest.approx(1.0)


def _rect(cx: float, cy: float) -> np.ndarray:
    return np.array([[cx - 0.05, cy - 0.03], [cx + 0.07, cy - 0.03], [cx + 0.07, cy + 0.03], [cx - 0.05, cy + 0.03]])


def test_zmp_stays_inside_the_support_on_a_known_step_sequence():
    left, right = _rect(0.01, 0.045), _rect(0.01, -0.045)
    both = convex_hull_2d(np.concatenate([left, right]))
    # 0.4 s double support, 0.4 s on the left, 0.4 s double, 0.4 s on the right, ...
    period = 80

    def support(k: int) -> np.ndarray:
        ph = k % period
        return left if 20 <= ph < 40 else right if 60 <= ph < 80 else both

    margin = 0.01
    planner = ComPlanner(0.2, 0.04, margin_m=margin)
    worst = np.inf
    ys = []
    for k in range(4 * period):
        plan = planner.step([support(k + 2 * (i + 1)) for i in range(15)], 0.02)
        assert not plan.relaxed
        worst = min(worst, inside_margin_m(plan.zmp, convex_hull_2d(support(k + 1))))
        ys.append(plan.com[1])
    assert worst > margin - 2e-3                    # within the margin, up to the plan's one-step discretisation
    ys = np.array(ys)
    assert ys.max() > 0.015 and ys.min() < -0.015   # the weight goes over each stance foot
    assert np.abs(ys).max() < 0.06                  # and no further than the feet


@pytest.mark.slow
def test_a_short_dance_in_dance_mode_stays_up_and_lifts_its_feet():
    r = play(marching(STEPS, 7.0), mode="dance")
    assert r["falls"] == 0 and r["self_collisions"] == 0
    assert r["limit_violations"] == 0 and r["velocity_violations"] == 0 and r["bus_errors"] == 0
    lifted = len(r["robot_lift_offs_s"]["left"]) + len(r["robot_lift_offs_s"]["right"])
    assert lifted >= 3
    assert r["steps"]["f"] >= 0.6
    assert r["dance_plan"]["steps_planned"] >= 3 and r["dance_plan"]["imu_feedback"]


@pytest.mark.slow
def test_a_dance_with_no_steps_keeps_both_feet_down():
    r = play(synthetic_dance(6.0, seed=1), mode="dance")
    assert r["falls"] == 0 and r["max_tilt_deg"] < 10
    assert r["dance_plan"]["steps_planned"] == 0
    assert not r["robot_lift_offs_s"]["left"] and not r["robot_lift_offs_s"]["right"]


@pytest.mark.slow
def test_an_impossible_dance_is_clamped_and_does_not_fall():
    rng = np.random.default_rng(3)
    n = int(5 * FPS)
    rot = R.axis_angle_to_matrix(rng.normal(0.0, 2.0, (n, 24, 3)))      # huge, jerky rotations
    root = np.zeros((n, 3))
    root[::10, 1] = 1.0                                                  # 1 m jumps
    r = play(Motion(rot, root, FPS, meta={"source": "impossible"}), mode="dance")
    assert r["falls"] == 0
    assert r["limit_violations"] == 0 and r["velocity_violations"] == 0
    assert r["clamped"]["limit"] > 0 and r["clamped"]["velocity"] > 0


def test_the_ax12_profile_dances_open_loop_and_says_so():
    from robot.dance import DanceSettings
    from robot.profile import load_profile
    from robot.retarget import Retargeter

    rt = Retargeter(load_profile("bioloid_ax12"), "dance")
    assert not rt.dance.has_imu
    assert rt.dance.margin_m == DanceSettings().margin_open_loop_m > DanceSettings().margin_m
    a = rt.retarget(np.tile(np.eye(3), (24, 1, 1)), np.zeros(3), [])
    assert np.all(np.isfinite(a))
    assert math.isclose(rt.control_rate_hz, load_profile("bioloid_ax12").control_rate_hz)


def _swing_paths(dance_module, motion: Motion) -> tuple[np.ndarray, int]:
    """The planned foot positions per tick ``(T, 2, 3)`` of ``motion`` run through the dance
    controller of ``dance_module`` with no look-ahead, and how many touchdowns were re-planned
    while the foot was in the air."""
    from robot.profile import load_profile
    from robot.retarget import Retargeter
    from sim.play import resample

    rt = Retargeter(load_profile("op3"), "dance")
    dc = dance_module.DanceController(rt.profile, rt.control_rate_hz, rt._leg_scale)
    replanned = 0
    plan_land = dc._plan_land

    def counting(foot: int, onset: int) -> None:
        nonlocal replanned
        airborne = [st for st in dc.steps if st.foot == foot and st.lift_k < dc.k < st.land_k and not st.land_known]
        plan_land(foot, onset)
        replanned += len(airborne)

    dc._plan_land = counting
    rest = dict(zip(rt.profile.joint_names, rt.profile.rest_pose_rad()))
    feet = []
    for rot in resample(motion, rt.control_rate_hz, None):
        dc.step(rot, np.zeros(3), None, rest)
        feet.append([dc.wb.frame(f)[:3, 3] for f in ("l_foot", "r_foot")])
    return np.array(feet), replanned


def test_a_touchdown_replanned_mid_swing_does_not_make_the_foot_jump():
    # Without a look-ahead a long human swing's touchdown is seen while the robot's foot is in the
    # air: the swing must re-time smoothly (a jump of the swing foot kicked the robot over). The
    # same swings re-timed by restarting the progress peak at 16 m/s^2; unchanged ones at 9.2.
    import robot.dance as dance

    m = marching([("left", 1.0, 2.0), ("right", 3.0, 3.9)], 5.0)
    feet, replanned = _swing_paths(dance, m)
    assert replanned == 2
    acc = np.linalg.norm(np.diff(feet[25:], 2, axis=0), axis=2) * 50.0 ** 2
    assert acc.max() < 12.5
    assert (feet[:, :, 2].max(axis=0) - feet[0, :, 2] > 0.014).all()     # both feet were lifted


def test_a_touchdown_seen_mid_swing_comes_earlier_never_later():
    # Once the foot is in the air the centre of mass is on its way to the planned touchdown: a
    # later one (a long human swing seen late) left it beside the stance foot, and the robot
    # tipped over the foot it then landed on (DANCE_R_2, DANCE_W_3). Before the lift-off a later
    # touchdown is still taken.
    from robot.dance import DanceController, RobotStep
    from robot.profile import load_profile

    dc = DanceController(load_profile("op3"), 50.0, 0.5)
    dc.k = 20
    dc._rel = {20: dc._human_rest_rel.copy()}
    late_air, early_air = RobotStep(0, 15, 30, np.zeros(3), np.zeros(3)), RobotStep(1, 14, 29, np.zeros(3), np.zeros(3))
    dc.steps = [late_air]
    dc._plan_land(0, 40)
    assert late_air.land_k == 30 and late_air.land_known          # kept, not moved to 40
    dc.steps = [early_air]
    dc._plan_land(1, 25)
    assert early_air.land_k == 25                                   # earlier is taken
    waiting = RobotStep(0, 30, 45, np.zeros(3), np.zeros(3))
    dc.steps = [waiting]
    dc._plan_land(0, 52)
    assert waiting.land_k == 52                                     # not lifted yet: later is taken


def test_a_new_landing_place_keeps_the_swing_foot_where_it_is():
    from robot.dance import DanceController, RobotStep
    from robot.profile import load_profile

    dc = DanceController(load_profile("op3"), 50.0, 0.5)
    st = RobotStep(0, 10, 25, np.zeros(3), np.array([0.0, 0.0, 0.0]))
    for k in range(10, 17):
        before = dc._swing_pose(st, k).copy()
    dc._move_landing(st, np.array([0.02, 0.01, 0.0]))
    assert np.allclose(dc._swing_shape(st, st.u), before)          # no jump at the change
    path = np.array([dc._swing_pose(st, k) for k in range(17, 26)])
    assert np.allclose(path[-1], [0.02, 0.01, 0.0])                # lands at the new place
    assert np.abs(np.diff(path, axis=0)).max() < 0.004              # and gets there smoothly


@pytest.mark.parametrize("tilt_deg, kept", [(2.0, True), (4.0, False)])
def test_no_step_begins_while_the_torso_is_tilted(tilt_deg, kept):
    # A robot rocking onto one foot's edge must not lift the other foot: past hold_tilt_rad
    # (3 degrees) of tilt error the steps not yet begun are dropped; a swing under way goes on.
    from robot.dance import DanceController, RobotStep
    from robot.imu import ImuReading
    from robot.profile import load_profile

    dc = DanceController(load_profile("op3"), 50.0, 0.5, has_imu=True)
    dc.k = 20
    waiting = RobotStep(0, 30, 45, np.zeros(3), np.zeros(3))
    swinging = RobotStep(1, 15, 35, np.zeros(3), np.zeros(3))
    dc.steps = [waiting, swinging]
    planned_roll = math.atan2(*dc.wb.frame("torso")[2, 1:3])
    imu = ImuReading(gyro_rad_s=np.zeros(3), accel_m_s2=np.array([0.0, 0.0, 9.81]),
                     rpy_rad=np.array([planned_roll + math.radians(tilt_deg), 0.0, 0.0]), time_s=0.4)
    dc._guard(imu)
    assert (waiting in dc.steps) is kept
    assert swinging in dc.steps and swinging.land_k == 35        # under the 7-degree guard: untouched


def test_dance_is_the_default_mode_everywhere():
    import inspect

    from mdot_live.commands.perform import ROBOT_MODE
    from robot.retarget import DEFAULT_MODE, Retargeter
    from robot.sink import RobotSink
    from sim.sink import SimSink

    assert ROBOT_MODE == DEFAULT_MODE == "dance"
    for f in (Retargeter.__init__, RobotSink.__init__, SimSink.__init__, play):
        assert inspect.signature(f).parameters["mode"].default == DEFAULT_MODE


def test_skipped_ticks_move_the_plan_on_and_land_the_steps_they_jump_over():
    # A pose the sink had no time for is a control tick missed: the plan must stay on the
    # stream's time, and a touchdown inside the gap must still put the foot down where planned.
    from robot.dance import DanceController, RobotStep
    from robot.profile import load_profile
    from robot.retarget import Retargeter
    from sim.play import resample

    prof = load_profile("op3")
    rt = Retargeter(prof, "dance")
    rest = dict(zip(prof.joint_names, prof.rest_pose_rad()))
    frames = resample(marching([], 2.0), rt.control_rate_hz, None)
    dc = DanceController(prof, rt.control_rate_hz, rt._leg_scale)
    for rot in frames[:10]:
        dc.step(rot, np.zeros(3), None, rest)
    target = dc.feet["l_foot"] + np.array([0.01, 0.005, 0.0])
    dc.steps = [RobotStep(0, 11, 20, dc.feet["l_foot"].copy(), target)]
    for rot in frames[10:19]:
        dc.step(rot, np.zeros(3), None, rest)
    dc.step(frames[21], np.zeros(3), None, rest, ticks=3)           # ticks 19 and 20 were skipped
    assert dc.k == 22                                              # on the stream's tick count
    assert np.allclose(dc.feet["l_foot"], target) and not dc.steps  # the touchdown at 20 happened
    assert np.allclose(dc.wb.frame("l_foot")[:3, 3], target, atol=2e-3)
    dc.step(frames[22], np.zeros(3), None, rest, ticks=1000)       # a long stall: bounded catch-up
    assert dc.k == 23 + 4


def test_the_robot_sink_counts_the_ticks_between_poses():
    from sim.sink import SimSink

    seen = []
    with SimSink("op3", mode="dance", control_rate_hz=50.0) as sink:
        step = sink.retargeter.dance.step

        def spy(*a, **k):
            seen.append(a[5] if len(a) > 5 else k.get("ticks", 1))
            return step(*a, **k)

        sink.retargeter.dance.step = spy
        rot = np.tile(np.eye(3), (24, 1, 1))
        for t in (0.0, 0.02, 0.04, 0.10, 0.12):
            sink.send(rot, np.zeros(3), t)
    assert seen == [1, 1, 1, 3, 1]
