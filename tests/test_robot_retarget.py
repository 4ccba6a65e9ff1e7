"""Retargeting: known poses, smoothing without a clip (the driver clips), balance, leg IK."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mdot_live.core import rotations as R
from robot.kinematics import RobotKinematics, leg_ik, rot_x, rot_y, rot_z
from robot.profile import load_profile
from robot.retarget import BASE_KNEE_RAD, Retargeter, direction_errors_deg, leg_errors_seen_deg

OP3 = load_profile("op3")
AX = load_profile("bioloid_ax12")


def _pose(**aa):
    from mdot_live.core.skeleton import JOINT_INDEX

    rot = np.tile(np.eye(3), (24, 1, 1))
    for name, v in aa.items():
        rot[JOINT_INDEX[name]] = R.axis_angle_to_matrix(np.asarray(v, float))
    return rot


ARMS_DOWN = dict(left_shoulder=[0, 0, -math.pi / 2], right_shoulder=[0, 0, math.pi / 2])


def test_arms_down_is_the_zero_pose_and_arms_out_is_roll():
    rt = Retargeter(OP3, "upper")
    a = rt.human_angles(_pose(**ARMS_DOWN))
    for side in "lr":
        assert abs(math.degrees(a[f"{side}_sho_roll"])) < 4 and abs(math.degrees(a[f"{side}_el"])) < 8
    rt.reset()
    out = rt.human_angles(_pose())                                     # SMPL rest: T-pose
    assert math.degrees(out["l_sho_roll"]) > 75 and math.degrees(out["r_sho_roll"]) < -75


def test_arm_forward_is_shoulder_pitch_and_elbow_bend_is_elbow():
    rt = Retargeter(OP3, "upper")
    # left arm down, then raised 90 deg forward (about SMPL x), elbow bent 90 deg forward
    fwd = R.matrix_to_axis_angle(R.axis_angle_to_matrix(np.array([-math.pi / 2, 0, 0]))
                                 @ R.axis_angle_to_matrix(np.array([0, 0, -math.pi / 2])))
    a = rt.human_angles(_pose(left_shoulder=fwd, right_shoulder=ARMS_DOWN["right_shoulder"],
                              right_elbow=[0, math.pi / 2, 0]))
    assert math.degrees(a["l_sho_pitch"]) == pytest.approx(-90, abs=10)
    assert math.degrees(a["r_el"]) == pytest.approx(-90, abs=10)


def test_leg_ik_is_exact():
    kin = RobotKinematics(OP3.urdf_path)
    rng = np.random.default_rng(0)
    names = ["l_hip_yaw", "l_hip_roll", "l_hip_pitch", "l_knee", "l_ank_pitch", "l_ank_roll"]
    for _ in range(20):
        q = dict(zip(names, rng.uniform([-.3, -.3, -.8, .1, -.5, -.3], [.3, .3, .2, 1.5, .5, .3])))
        rt = rot_y(rng.uniform(-.2, .2)) @ rot_x(rng.uniform(-.1, .1))
        f = kin.forward(q, rng.normal(0, .02, 3), rt)
        sol = leg_ik(f["l_hip_roll_link"][0], rt, f["l_ankle_link"][0], f["l_foot"][1], 0.11, 0.11)
        np.testing.assert_allclose(sol, [q[n] for n in names], atol=1e-7)


def test_stable_mode_keeps_feet_planted_and_com_inside():
    rt = Retargeter(OP3, "stable")
    kin = rt.kin
    zero = kin.forward({})
    rng = np.random.default_rng(1)
    for _ in range(10):
        rot = R.axis_angle_to_matrix(rng.normal(0, 0.5, (24, 3)))
        ang = rt.human_angles(rot)
        assert rt.last_com_margin_m >= rt.margin_m - 1e-6 or rt.last_balance_scale == 0.0
        knee, dx, dy, lean, roll = rt._stance                       # the filtered stance in use
        k = rt.last_balance_scale
        drop = 0.22 * (1 - math.cos(knee / 2))
        f = kin.forward(ang, np.array([k * dx, k * dy, -drop]), rot_y(k * lean) @ rot_x(k * roll))
        for s in "lr":
            np.testing.assert_allclose(f[f"{s}_foot"][0], zero[f"{s}_foot"][0], atol=1e-6)
            np.testing.assert_allclose(f[f"{s}_foot"][1], np.eye(3), atol=1e-6)


def test_upper_mode_holds_a_fixed_stance():
    rt = Retargeter(OP3, "upper")
    rng = np.random.default_rng(2)
    legs = [j for j in OP3.joint_names if "hip" in j or "knee" in j or "ank" in j]
    first = None
    for _ in range(5):
        a = rt.human_angles(R.axis_angle_to_matrix(rng.normal(0, 0.6, (24, 3))))
        v = [a[j] for j in legs]
        first = v if first is None else first
        np.testing.assert_allclose(v, first)
    assert a["l_knee"] == pytest.approx(BASE_KNEE_RAD)


def test_retarget_smooths_and_holds_and_leaves_the_clip_to_the_driver():
    """The two-tap average of the human's angles, not clipped (the driver's write path clips:
    tests/test_robot_driver.py); non-finite angles are held at the last output."""
    rt, human = Retargeter(AX, "full"), Retargeter(AX, "full")
    rng = np.random.default_rng(4)
    prev, outside = None, 0
    for _ in range(6):
        rot = R.axis_angle_to_matrix(rng.normal(0, 3.0, (24, 3)))
        want = human.to_vector(human.human_angles(rot))
        a = rt.retarget(rot)
        np.testing.assert_array_equal(a, want if prev is None else 0.5 * (want + prev))
        outside += int(np.count_nonzero((a < AX.lower_rad) | (a > AX.upper_rad)))
        prev = want
    assert outside > 0                                               # not clipped here
    assert rt.out_of_limits > 0 and rt.non_finite == 0
    rt.reset(a)
    rt.human_angles = lambda rot: dict.fromkeys(AX.joint_names, math.nan)
    np.testing.assert_array_equal(rt.retarget(rot), a)               # held where it was
    assert rt.non_finite == AX.num_servos


def test_unknown_mode_is_refused():
    with pytest.raises(ValueError, match="dance, stable, upper, full"):
        Retargeter(OP3, "dance-wildly")


def test_legs_as_seen_and_the_upright_floor_follow_the_pelvis_pitch():
    """A dancer whose pelvis pitches forward while the legs stay where they are (hips turned
    back): the legs as seen do not change, but an upright robot's pelvis-frame error cannot drop
    below the pitch; a robot torso pitched forward is seen with its legs pitched."""
    rt = Retargeter(OP3, "full")
    zero = np.zeros(len(OP3.joint_names))
    pitch = math.radians(12.0)
    rest, tilted = _pose(), _pose(pelvis=[pitch, 0, 0], left_hip=[-pitch, 0, 0], right_hip=[-pitch, 0, 0])
    upright = leg_errors_seen_deg(rt, rest, zero, np.eye(3))
    pitched_dancer = leg_errors_seen_deg(rt, tilted, zero, np.eye(3))
    assert upright["upright_thigh"] == pytest.approx(0.0, abs=1e-6)
    assert pitched_dancer["upright_thigh"] == pytest.approx(12.0, abs=0.5)
    assert pitched_dancer["thigh"] == pytest.approx(upright["thigh"], abs=1e-6)
    # the robot's heading does not matter, its torso's pitch does
    turned = leg_errors_seen_deg(rt, rest, zero, rot_z(1.0))
    assert turned["thigh"] == pytest.approx(upright["thigh"], abs=1e-6)
    leaning = [leg_errors_seen_deg(rt, rest, zero, rot_y(p)) for p in (pitch, -pitch)]
    for seg in ("thigh", "shank"):
        assert max(e[seg] for e in leaning) > upright[seg] + 6.0


def test_direction_errors_are_small_for_reachable_poses():
    rt = Retargeter(OP3, "full")
    rot = _pose(**ARMS_DOWN, left_elbow=[0, -0.8, 0], left_knee=[0.6, 0, 0], right_hip=[-0.4, 0, 0])
    angles = rt.to_vector(rt.human_angles(rot))
    err = direction_errors_deg(rt, rot, np.clip(angles, OP3.lower_rad, OP3.upper_rad))
    assert max(err.values()) < 10, err
