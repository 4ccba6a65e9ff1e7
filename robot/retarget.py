"""SMPL local rotations -> joint angles of a robot profile (the driver's write path clips them).

Method
1. Forward kinematics of the SMPL pose gives each segment's global rotation; a fixed change of
   basis takes SMPL's frame (x left, y up, z forward) to the robot's (x forward, y left, z up).
2. Calibration: each segment's rotation is composed with the rotation that takes the robot's
   zero-pose bone direction to SMPL's rest-pose bone direction (arms: down -> sideways), so the
   SMPL rest pose maps to arms held out and an arms-down human to the robot's zero pose.
3. Each joint's rotation relative to its parent is decomposed along the robot's own axes:
   shoulder ``Ry(pitch) Rx(roll) Rz(twist)`` (the twist, about the bone, is dropped), elbow and
   knee by the bone's direction in the robot's (actual) parent link, hip ``Rz Rx Ry``, ankle
   ``Ry Rx``, head ``Rz Ry``. Mirroring and servo signs live in the profile.
4. Legs by mode. ``dance`` (the default): the whole body with steps and dynamic balance
   (:mod:`robot.dance`). ``stable``: both feet stay planted; the torso may squat (from the human knee
   bend), sway and lean (from the pelvis over the feet and the chest tilt), each bounded, then
   scaled down until the whole-body centre of mass (URDF masses) is inside the feet's support
   polygon with ``margin_m``; leg angles come from closed-form leg IK. ``full``: each leg takes the
   human hip and knee angles (no adduction past straight down) and the ankles keep the feet level
   under an upright torso. ``upper``: a fixed stance. Root translation is not executed.
5. Smoothing: a non-finite angle is held at the last output, then a two-tap average (0.5 tick of
   lag) smooths. The output is not clipped here: the driver's write path
   (:meth:`robot.dynamixel.DynamixelDriver.safe_goal`) is the one place where angles are clipped
   to the profile limits and each step to the velocity limit at the control rate.
"""

from __future__ import annotations

import math

import numpy as np

from mdot_live.core import rotations as R
from mdot_live.core.skeleton import JOINT_INDEX, forward_kinematics, rest_offsets
from robot.kinematics import (RobotKinematics, bounded_follow, convex_hull_2d, heading_rad, inside_margin_m, leg_ik,
                              rot_x, rot_y, rot_z)
from robot.profile import RobotProfile

MODES = ("dance", "stable", "upper", "full")
DEFAULT_MODE = "dance"
"""The mode of ``mdot sim play``, ``mdot perform`` and the sinks when none is named: the whole body
dances, with steps (``stable`` and ``upper`` are the cautious ones)."""
PREVIEW_S = 0.5
"""How far ahead ``dance`` mode sees the dance, seconds (about a beat): ``mdot sim play
--preview-s``'s default and the look-ahead ``mdot perform --robot-mode dance`` asks for."""


def look_ahead_s(mode: str, preview_s: float | None = None) -> float:
    """The look-ahead a robot sink in ``mode`` asks for, seconds: ``preview_s`` (default
    :data:`PREVIEW_S`) in ``dance`` mode; 0 in the others, which do not use one."""
    return float(PREVIEW_S if preview_s is None else preview_s) if mode == "dance" else 0.0

# SMPL (x left, y up, z forward) -> robot (x forward, y left, z up): v_robot = C @ v_smpl.
C = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
DOWN = np.array([0.0, 0.0, -1.0])
J = JOINT_INDEX
SIDES = {"l": "left", "r": "right"}
SEGMENT_CHILD = {"shoulder": "elbow", "elbow": "wrist", "hip": "knee", "knee": "ankle"}

THIGH_M = 0.11
SHANK_M = 0.11
HIP_OFFSET = {"l": np.array([0.0, 0.04, -0.1185]), "r": np.array([0.0, -0.04, -0.1185])}

# Stable-mode bounds.
BASE_KNEE_RAD = math.radians(20.0)
MAX_EXTRA_KNEE_RAD = math.radians(30.0)
MAX_SWAY_M = 0.010
MAX_SHIFT_X_M = 0.006
MAX_LEAN_RAD = math.radians(4.0)
MAX_ROLL_RAD = math.radians(3.0)
# How fast the stance (knee, dx, dy, lean, roll) may change: speed per second and acceleration
# per second squared. Slow enough that the coupled leg joints never meet their velocity limits
# (which would tilt the feet), and the acceleration bound keeps the inertial shift of the zero
# moment point (about z_com * a / g) to a centimetre or two, so the feet do not rock.
STANCE_SPEED = np.array([math.radians(90.0), 0.06, 0.06, math.radians(30.0), math.radians(20.0)])
STANCE_ACCEL = np.array([math.radians(600.0), 0.2, 0.2, math.radians(200.0), math.radians(150.0)])


def _decompose_yxz(q: np.ndarray) -> tuple[float, float]:
    """``(a, b)`` with ``q = Ry(a) Rx(b) Rz(.)``."""
    b = math.asin(max(-1.0, min(1.0, -q[1, 2])))
    a = math.atan2(q[0, 2], q[2, 2])
    return a, b


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class Retargeter:
    """Stateful retargeting at a fixed control rate (see the module docstring for the method).

    Parameters
    ----------
    profile : RobotProfile
    mode : {"dance", "stable", "upper", "full"}
        ``dance`` (default, :data:`DEFAULT_MODE`): whole body with steps and dynamic balance
        (:mod:`robot.dance`); ``stable``: feet planted; ``upper``: fixed stance; ``full``: the
        human's legs open loop (for a fixed base only).
    control_rate_hz : float, optional
        Rate at which :meth:`retarget` is called (the profile's when omitted): the stance's and
        the dance controller's time step (the driver, built at the same rate, bounds the speed).
    margin_m : float
        Minimum distance of the centre of mass inside the support polygon (stable mode).
    """

    def __init__(self, profile: RobotProfile, mode: str = DEFAULT_MODE, control_rate_hz: float | None = None,
                 *, margin_m: float = 0.015, has_imu: bool = False):
        if mode not in MODES:
            raise ValueError(f"unknown retargeting mode {mode!r}; expected one of {', '.join(MODES)}")
        self.profile = profile
        self.mode = mode
        self.control_rate_hz = float(control_rate_hz or profile.control_rate_hz)
        self.margin_m = margin_m
        self.kin = RobotKinematics(profile.urdf_path)
        self.lower = profile.lower_rad
        self.upper = profile.upper_rad
        off = rest_offsets()
        self._cal = {}
        for side in "lr":
            s = SIDES[side]
            for seg, child in SEGMENT_CHILD.items():
                d = C @ off[J[f"{s}_{child}"]]
                self._cal[f"{side}_{seg}"] = R.rotation_between(DOWN, d / np.linalg.norm(d))
        human_leg = np.linalg.norm(off[J["left_knee"]]) + np.linalg.norm(off[J["left_ankle"]])
        self._leg_scale = (THIGH_M + SHANK_M) / human_leg
        zero = self.kin.forward({})
        self._ankle0 = {s: zero[f"{s}_ankle_link"][0] for s in "lr"}
        self._hull = convex_hull_2d(np.concatenate([self.kin.sole_corners(zero, f"{s}_foot")[:, :2] for s in "lr"]))
        self._present = set(profile.joint_names)
        self.dance = None
        if mode == "dance":
            from robot.dance import DanceController

            self.dance = DanceController(profile, self.control_rate_hz, self._leg_scale, has_imu=has_imu)
        self.reset()

    def reset(self, angles_rad: np.ndarray | None = None) -> None:
        """Forget the filter state; until the first output, non-finite angles are held at
        ``angles_rad`` (the profile's rest pose when omitted)."""
        self._prev_raw: np.ndarray | None = None
        self._out = self.profile.rest_pose_rad() if angles_rad is None else np.asarray(angles_rad, float).copy()
        self._prev_pitch = {"l": 0.0, "r": 0.0}
        self._stance: np.ndarray | None = None
        self._stance_v = np.zeros(5)
        self.last_balance_scale = 1.0
        self.last_com_margin_m = float("nan")
        self.non_finite = 0      # joint-ticks whose human angle was not finite and was held (see retarget)
        self.out_of_limits = 0   # joint-ticks whose human angle was outside the limits (counted, not clipped)
        if self.dance is not None:
            self.dance.reset(self._out)

    # -- the human side ------------------------------------------------------------------------
    def _segments(self, rotations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pos, glob = forward_kinematics(np.asarray(rotations, dtype=np.float64))
        return np.einsum("ij,kj->ki", C, pos), np.einsum("ij,kjl,ml->kim", C, glob, C)

    def _heading(self, g: np.ndarray) -> np.ndarray:
        return rot_z(heading_rad(g[J["pelvis"]]))

    def human_angles(self, rotations: np.ndarray) -> dict[str, float]:
        """Unfiltered, unclamped joint angles (rad) for one SMPL pose ``(24, 3, 3)``."""
        pos, g = self._segments(rotations)
        chest, pelvis = g[J["spine3"]], g[J["pelvis"]]
        out: dict[str, float] = {}
        for side in "lr":
            s = SIDES[side]
            q = chest.T @ g[J[f"{s}_shoulder"]] @ self._cal[f"{side}_shoulder"]
            pitch, roll = _decompose_yxz(q)
            w = min(1.0, math.cos(roll) / 0.25)       # near the singularity the pitch is noise
            pitch = _wrap(self._prev_pitch[side] + w * _wrap(pitch - self._prev_pitch[side]))
            upper = chest @ rot_y(pitch) @ rot_x(roll)
            d = upper.T @ g[J[f"{s}_elbow"]] @ self._cal[f"{side}_elbow"] @ DOWN
            elbow = math.atan2(-d[0], -d[2])
            u_h = q @ DOWN                                                   # chest frame
            f_h = chest.T @ g[J[f"{s}_elbow"]] @ self._cal[f"{side}_elbow"] @ DOWN
            pitch, roll, elbow = self._fit_arm(side, np.array([pitch, roll, elbow]), u_h, f_h)
            self._prev_pitch[side] = pitch
            out[f"{side}_sho_pitch"], out[f"{side}_sho_roll"], out[f"{side}_el"] = pitch, roll, elbow
        q = chest.T @ g[J["head"]]
        out["head_pan"] = math.atan2(q[1, 0], q[0, 0])
        out["head_tilt"] = math.asin(max(-1.0, min(1.0, -q[2, 0])))
        if self.mode in ("full", "dance"):
            out.update(self._legs_full(g, pelvis))
        else:
            out.update(self._legs_stable(pos, g, out))
        return out

    def _fit_arm(self, side: str, x: np.ndarray, u_h: np.ndarray, f_h: np.ndarray, iters: int = 6) -> tuple:
        """Refine (pitch, roll, elbow) so the robot's upper arm and forearm directions best match
        the human's (least squares), within the joint limits (projected Gauss-Newton)."""
        names = (f"{side}_sho_pitch", f"{side}_sho_roll", f"{side}_el")
        lim = np.array([self._limits(n) for n in names])
        x = np.clip(x, lim[:, 0], lim[:, 1])
        target = np.concatenate([u_h, f_h])

        def dirs_and_jacobian(v) -> tuple[np.ndarray, np.ndarray]:
            """Upper-arm and forearm directions ``(6,)`` for ``Ry(a) Rx(b)`` and elbow ``t``, and
            their analytic Jacobian ``(6, 3)``."""
            a, b, t = v
            ca, sa, cb, sb, ct, st = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(t), math.sin(t)
            v1 = (-st, ct * sb, -ct * cb)                        # Rx(b) (-sin t, 0, -cos t)
            out = np.array([-sa * cb, sb, -ca * cb,
                            ca * v1[0] + sa * v1[2], v1[1], -sa * v1[0] + ca * v1[2]])
            jac = np.array([
                [-ca * cb, sa * sb, 0.0],
                [0.0, cb, 0.0],
                [sa * cb, ca * sb, 0.0],
                [-sa * v1[0] + ca * v1[2], sa * ct * sb, -ca * ct + sa * st * cb],
                [0.0, ct * cb, -st * sb],
                [-ca * v1[0] - sa * v1[2], ca * ct * sb, sa * ct + ca * st * cb],
            ])
            return out, jac

        for _ in range(iters):
            d, jac = dirs_and_jacobian(x)
            r = d - target
            step = np.linalg.solve(jac.T @ jac + 1e-3 * np.eye(3), -jac.T @ r)
            x = np.clip(x + step, lim[:, 0], lim[:, 1])
        return float(x[0]), float(x[1]), float(x[2])

    def _legs_full(self, g: np.ndarray, pelvis: np.ndarray) -> dict[str, float]:
        out = {}
        for side in "lr":
            s = SIDES[side]
            m = pelvis.T @ g[J[f"{s}_hip"]] @ self._cal[f"{side}_hip"]
            roll = math.asin(max(-1.0, min(1.0, m[2, 1])))
            pitch = math.atan2(-m[2, 0], m[2, 2])
            yaw = math.atan2(-m[0, 1], m[1, 1])
            thigh = pelvis @ rot_z(yaw) @ rot_x(roll) @ rot_y(pitch)
            d = thigh.T @ g[J[f"{s}_knee"]] @ self._cal[f"{side}_knee"] @ DOWN
            knee = math.atan2(-d[0], -d[2])
            # legs never adduct past straight down, so they cannot cross
            roll = max(roll, 0.0) if side == "l" else min(roll, 0.0)
            # feet level under an upright torso: the ankle undoes the leg's pitch and roll
            foot = rot_z(yaw) @ rot_x(roll) @ rot_y(pitch + knee)
            ap, ar = _decompose_yxz(foot.T @ rot_z(yaw))
            out.update({f"{side}_hip_yaw": yaw, f"{side}_hip_roll": roll, f"{side}_hip_pitch": pitch,
                        f"{side}_knee": knee, f"{side}_ank_pitch": ap, f"{side}_ank_roll": ar})
        return out

    def _stance_params(self, pos: np.ndarray, g: np.ndarray) -> tuple[float, float, float, float, float]:
        """Squat knee angle, forward and lateral torso shift (m), lean and roll (rad)."""
        flex = []
        for s in ("left", "right"):
            a = g[J[f"{s}_hip"]] @ self._cal[f"{s[0]}_hip"] @ DOWN
            b = g[J[f"{s}_knee"]] @ self._cal[f"{s[0]}_knee"] @ DOWN
            flex.append(math.acos(max(-1.0, min(1.0, float(a @ b)))))
        knee = BASE_KNEE_RAD + min(MAX_EXTRA_KNEE_RAD, float(np.mean(flex)))
        h = self._heading(g)
        rel = h.T @ (pos[J["pelvis"]] - 0.5 * (pos[J["left_ankle"]] + pos[J["right_ankle"]]))
        dx = float(np.clip(rel[0] * self._leg_scale, -MAX_SHIFT_X_M, MAX_SHIFT_X_M))
        dy = float(np.clip(rel[1] * self._leg_scale, -MAX_SWAY_M, MAX_SWAY_M))
        up = h.T @ g[J["spine3"]] @ np.array([0.0, 0.0, 1.0])
        lean = float(np.clip(math.atan2(up[0], up[2]), -MAX_LEAN_RAD, MAX_LEAN_RAD))
        roll = float(np.clip(math.atan2(-up[1], up[2]), -MAX_ROLL_RAD, MAX_ROLL_RAD))
        return knee, dx, dy, lean, roll

    def stance_angles(self, knee: float, dx: float, dy: float, lean: float, roll: float) -> dict[str, float]:
        """Leg angles holding both feet at their zero-pose place for a torso pose."""
        a = knee / 2.0
        drop = (THIGH_M + SHANK_M) * (1.0 - math.cos(a))
        rt = rot_y(lean) @ rot_x(roll)
        base = np.array([dx, dy, -drop])
        out = {}
        for side in "lr":
            q = leg_ik(base + rt @ HIP_OFFSET[side], rt, self._ankle0[side], np.eye(3), THIGH_M, SHANK_M)
            for name, v in zip(("hip_yaw", "hip_roll", "hip_pitch", "knee", "ank_pitch", "ank_roll"), q):
                out[f"{side}_{name}"] = float(v)
        return out

    def com_margin_m(self, angles: dict[str, float], dx: float = 0.0, dy: float = 0.0,
                     lean: float = 0.0, roll: float = 0.0, knee: float = 0.0) -> float:
        """How far inside the support polygon the centre of mass lies (feet planted)."""
        drop = (THIGH_M + SHANK_M) * (1.0 - math.cos(knee / 2.0))
        frames = self.kin.forward(angles, np.array([dx, dy, -drop]), rot_y(lean) @ rot_x(roll))
        return inside_margin_m(self.kin.center_of_mass(frames)[:2], self._hull)

    def _legs_stable(self, pos: np.ndarray, g: np.ndarray, arms: dict[str, float]) -> dict[str, float]:
        if self.mode == "upper":
            legs = self.stance_angles(BASE_KNEE_RAD, 0.0, 0.0, 0.0, 0.0)
            self.last_com_margin_m = self.com_margin_m({**arms, **legs}, knee=BASE_KNEE_RAD)
            return legs
        want = np.array(self._stance_params(pos, g))
        if self._stance is None:
            self._stance = np.array([BASE_KNEE_RAD, 0.0, 0.0, 0.0, 0.0])
        self._stance, self._stance_v = bounded_follow(self._stance, self._stance_v, want,
                                                       STANCE_SPEED, STANCE_ACCEL, 1.0 / self.control_rate_hz)
        knee, dx, dy, lean, roll = map(float, self._stance)
        arms = {k: float(np.clip(v, *self._limits(k))) for k, v in arms.items()}

        def margin(k: float) -> tuple[float, dict]:
            legs = self.stance_angles(knee, k * dx, k * dy, k * lean, k * roll)
            return self.com_margin_m({**arms, **legs}, k * dx, k * dy, k * lean, k * roll, knee), legs

        m, legs = margin(1.0)
        k = 1.0
        if m < self.margin_m:
            lo, hi = 0.0, 1.0
            for _ in range(6):
                mid = 0.5 * (lo + hi)
                if margin(mid)[0] >= self.margin_m:
                    lo = mid
                else:
                    hi = mid
            k = lo
            m, legs = margin(k)
        self.last_balance_scale = k
        self.last_com_margin_m = m
        return legs

    def _limits(self, joint: str) -> tuple[float, float]:
        if joint in self._present:
            i = self.profile.index(joint)
            return self.lower[i], self.upper[i]
        return -math.pi, math.pi

    # -- the robot side ------------------------------------------------------------------------
    def to_vector(self, angles: dict[str, float]) -> np.ndarray:
        """Profile-ordered vector of ``angles`` (joints not given: the rest pose)."""
        rest = self.profile.rest_pose_rad()
        return np.array([angles.get(j, rest[i]) for i, j in enumerate(self.profile.joint_names)])

    def retarget(self, rotations: np.ndarray, root_translation: np.ndarray | None = None,
                 preview: list | None = None, imu=None, ticks: int = 1) -> np.ndarray:
        """Joint angles (rad, profile order) for one SMPL pose ``(24, 3, 3)``, smoothed, not clipped.

        Consecutive calls are one control tick apart (``ticks`` apart when poses were skipped:
        dance mode's plan moves on by as many). A non-finite angle is held at the last
        output (``non_finite`` counts those joint-ticks; ``out_of_limits`` those where the
        human's angle was outside the limits), then the two-tap average smooths. The result may
        leave ``[lower, upper]`` or step faster than the velocity limit: the driver's
        write path (:meth:`robot.dynamixel.DynamixelDriver.safe_goal`) clips both and counts
        them (``counters.clamped_limit``, ``counters.clamped_velocity``). In ``dance`` mode
        ``root_translation`` (SMPL, m) and ``preview`` (the coming ticks' ``(rotations,
        root_translation)``, the look-ahead) feed the step plan, and ``imu`` (an
        :class:`robot.imu.ImuReading`) the balance feedback; the other modes ignore them.
        """
        human = self.human_angles(rotations)
        wanted = self.to_vector(human)
        finite = np.isfinite(wanted)
        self.non_finite += int(np.count_nonzero(~finite))
        with np.errstate(invalid="ignore"):
            self.out_of_limits += int(np.count_nonzero((wanted < self.lower) | (wanted > self.upper)))
        raw = wanted
        if self.dance is not None:
            raw = self.to_vector(self.dance.step(rotations, root_translation, preview, human, imu, ticks))
            finite = np.isfinite(raw)
        raw = np.where(finite, raw, self._out)
        smooth = raw if self._prev_raw is None else 0.5 * (raw + self._prev_raw)
        self._prev_raw = raw
        self._out = smooth
        return smooth.copy()


def direction_errors_deg(retargeter: Retargeter, rotations: np.ndarray, angles_rad: np.ndarray) -> dict[str, float]:
    """Angle (deg) between human and robot directions of upper arm, forearm, thigh and shank.

    Human directions are taken in the chest frame (arms) or the pelvis frame (legs); the robot's
    in its torso frame, from the URDF with ``angles_rad`` (profile order). Mean over both sides.
    """
    pos, g = retargeter._segments(rotations)
    frames = retargeter.kin.forward(dict(zip(retargeter.profile.joint_names, map(float, angles_rad))))
    chest, pelvis = g[J["spine3"]], g[J["pelvis"]]
    out: dict[str, list[float]] = {"upper_arm": [], "forearm": [], "thigh": [], "shank": []}
    pairs = {"upper_arm": ("shoulder", "upper_arm", chest), "forearm": ("elbow", "forearm", chest),
             "thigh": ("hip", "thigh", pelvis), "shank": ("knee", "shank", pelvis)}
    for side in "lr":
        s = SIDES[side]
        for seg, (smpl, link, parent) in pairs.items():
            h = parent.T @ g[J[f"{s}_{smpl}"]] @ retargeter._cal[f"{side}_{smpl}"] @ DOWN
            r = frames[f"{side}_{link}"][1] @ DOWN
            out[seg].append(math.degrees(math.acos(max(-1.0, min(1.0, float(h @ r))))))
    return {k: float(np.mean(v)) for k, v in out.items()}


def leg_errors_seen_deg(retargeter: Retargeter, rotations: np.ndarray, angles_rad: np.ndarray,
                        torso_rot: np.ndarray) -> dict[str, float]:
    """Thigh and shank direction errors (deg) as an onlooker sees them, and the floor under
    :func:`direction_errors_deg`'s leg errors for a robot whose torso stays upright.

    ``thigh``/``shank``: each body's legs in its own heading frame (gravity up, x its forward
    direction on the floor): the human's pelvis heading, the robot's torso heading from
    ``torso_rot`` (torso to world, e.g. measured in the simulator), legs from ``angles_rad``
    (profile order). ``upright_thigh``/``upright_shank``: the pelvis-frame error that a robot
    with an upright torso and legs exactly as the dancer's are seen would still have. The
    dancer's pelvis pitches (13-20 degrees forward in the dataset, while the chest leans back)
    where the robot's one-piece torso has no joint, so a pelvis-frame leg error below it needs
    the robot's torso pitched like the dancer's pelvis. Means over both sides.
    """
    _, g = retargeter._segments(rotations)
    frames = retargeter.kin.forward(dict(zip(retargeter.profile.joint_names, map(float, angles_rad))))
    torso_rot = np.asarray(torso_rot, float)
    pelvis = g[J["pelvis"]]
    human_h, robot_h = rot_z(heading_rad(pelvis)), rot_z(heading_rad(torso_rot))
    out: dict[str, list[float]] = {"thigh": [], "shank": [], "upright_thigh": [], "upright_shank": []}

    def angle(a: np.ndarray, b: np.ndarray) -> float:
        return math.degrees(math.acos(max(-1.0, min(1.0, float(a @ b)))))

    for side in "lr":
        s = SIDES[side]
        for seg, smpl in (("thigh", "hip"), ("shank", "knee")):
            w = g[J[f"{s}_{smpl}"]] @ retargeter._cal[f"{side}_{smpl}"] @ DOWN
            r = robot_h.T @ torso_rot @ frames[f"{side}_{seg}"][1] @ DOWN
            out[seg].append(angle(human_h.T @ w, r))
            out[f"upright_{seg}"].append(angle(pelvis.T @ w, human_h.T @ w))
    return {k: float(np.mean(v)) for k, v in out.items()}
