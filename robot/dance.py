"""The ``dance`` retargeting mode: the whole body follows the dance, with steps, balanced.

Per control tick (:meth:`DanceController.step`):

1. **Steps from the dance.** The SMPL poses of this tick and of the look-ahead (the poses the
   generator has already announced) go through :class:`robot.steps.StepDetector` once each, in
   order. A human lift-off becomes a robot step (foot, lift-off tick, touchdown tick, landing
   place) when the other foot stands, the last touchdown is at least ``double_support_s`` ago
   and there is time to move the weight first: the robot's lift-off is at least ``shift_s``
   after the tick that first sees it, so on a short look-ahead the robot lifts a little late
   rather than falling. The swing lasts as the human's (``min_swing_s``..``max_swing_s``); a
   touchdown the dance shows only once the robot's foot is in the air may come earlier than
   planned, never later (the centre of mass is already on its way to the planned touchdown: a
   later one left it beside the stance foot with no time to stop it); the foot lands near where it lifted (stepping in place), displaced by the human's own foot
   placement relative to the pelvis, scaled by the leg-length ratio and bounded
   (``max_step_m``), never toward the other foot.
2. **Balance.** The step plan gives a support polygon for each coming tick (both soles in double
   support, the stance sole in single support); :class:`robot.balance.ComPlanner` plans the
   centre of mass so that the zero-moment point stays inside them with a margin. So the weight
   moves over the stance foot before each lift-off, and back after each touchdown.
3. **Feedback.** With an IMU reading (the OP3's sub-controller), the torso's tilt error (the
   measured roll and pitch against the model's) and its measured rate add an ankle strategy
   (stance ankles pitch and roll against it) and a hip strategy (hip pitch, stance hip roll),
   PD gains ``ankle_gains``/``hip_gains``; the swing foot's ankle takes the whole tilt out so
   the foot meets the real floor flat; in double support the feet's plane tilts by a share
   ``floor_gain`` of the error, so the foot that rose reaches down to the floor and the robot
   is pushed back onto both feet. No step begins while the tilt error is past
   ``hold_tilt_rad`` (a robot already rocking onto one foot's edge does not lift the other foot;
   the plan then keeps the weight between the feet). Past ``guard_tilt_rad`` of tilt error the controller
   stops stepping: a swinging foot comes down, planned steps are dropped, and no step starts
   for ``guard_calm_s``. Nor does a step start on motion no dancer makes (a foot or the root
   faster than ``max_human_speed_m_s``); the legs and torso hold the stance through it. The legs' shape and the torso follow the human within
   speed and acceleration bounds. Without an IMU the mode runs open loop with a larger ZMP margin
   (``margin_open_loop_m``), and says so (``has_imu``, reported by ``mdot sim play``).
4. **Whole body.** :class:`robot.whole_body.WholeBody` (placo) places the feet (the swing foot
   on a raised, smooth path), the CoM and the torso (the human's lean and turn within
   ``max_lean_rad``/``max_turn_rad``), with the arms, head and the legs' shape from the human.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mdot_live.core.skeleton import JOINT_INDEX, forward_kinematics
from robot.balance import ComPlanner
from robot.kinematics import RobotKinematics, bounded_follow, convex_hull_2d, heading_rad, rot_x, rot_y, rot_z
from robot.profile import RobotProfile
from robot.steps import StepDetector, StepThresholds
from robot.whole_body import FEET, WholeBody

J = JOINT_INDEX
# SMPL (x left, y up, z forward) -> robot (x forward, y left, z up)
C = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
HUMAN_FEET = ("left_ankle", "right_ankle")
MAX_CATCH_UP_TICKS = 5
"""The most control ticks one :meth:`DanceController.step` moves the plan on by (poses skipped)."""


@dataclass(frozen=True)
class DanceSettings:
    """Tunable settings of the dance mode (seconds, metres, radians)."""

    shift_s: float = 0.3
    double_support_s: float = 0.24
    min_swing_s: float = 0.16
    max_swing_s: float = 0.5
    default_swing_s: float = 0.3
    clearance_m: float = 0.015
    max_step_m: tuple[float, float] = (0.02, 0.01)
    margin_m: float = 0.022
    margin_open_loop_m: float = 0.026
    max_lean_rad: float = math.radians(4.0)
    max_turn_rad: float = math.radians(20.0)
    leg_speed_rad_s: float = math.radians(180.0)
    leg_accel_rad_s2: float = math.radians(1500.0)
    torso_speed_rad_s: float = math.radians(60.0)
    torso_accel_rad_s2: float = math.radians(400.0)
    planner_dt_ticks: int = 2
    horizon_s: float = 0.6
    ankle_gains: tuple[float, float] = (0.5, 0.05)
    hip_gains: tuple[float, float] = (0.3, 0.02)
    max_human_speed_m_s: float = 5.0
    floor_gain: float = 0.5
    hold_tilt_rad: float = math.radians(3.0)
    guard_tilt_rad: float = math.radians(7.0)
    guard_land_s: float = 0.1
    guard_calm_s: float = 1.0
    thresholds: StepThresholds = field(default_factory=StepThresholds)


@dataclass
class RobotStep:
    """One planned step of the robot (ticks are the controller's own count).

    In the air the foot follows its progress ``u`` (0 at lift-off, 1 at touchdown), advanced
    each tick at the rate that reaches 1 at ``land_k``: a touchdown re-planned mid-swing changes
    the rate, not the foot's place. ``offset`` carries the difference a new landing place makes
    at the progress it came at (``offset_blend``) and fades out by touchdown, so the foot never
    jumps (a jump of the swing foot is a kick to the whole body).
    """

    foot: int
    lift_k: int
    land_k: int
    start: np.ndarray
    target: np.ndarray
    land_known: bool = False
    u: float = 0.0
    u_k: int = -1
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    offset_blend: float = 0.0


@dataclass
class DanceStatus:
    """What the last tick did, for reports and tests."""

    contact_plan: tuple[bool, bool] = (True, True)
    zmp: np.ndarray = field(default_factory=lambda: np.zeros(2))
    com: np.ndarray = field(default_factory=lambda: np.zeros(2))
    relaxed: bool = False
    steps: int = 0
    skipped: int = 0
    guarded: int = 0
    imu: bool = False


def _min_jerk(u: float) -> float:
    """Minimum-jerk blend 0 -> 1 over ``u`` in [0, 1] (zero speed and acceleration at both ends)."""
    return u * u * u * (10 - 15 * u + 6 * u * u)


class DanceController:
    """Whole-body dancing with steps and dynamic balance (see the module docstring).

    Parameters
    ----------
    profile : RobotProfile
    control_rate_hz : float
    leg_scale : float
        Robot leg length over the human's (scales foot placement and heights).
    settings : DanceSettings, optional
    has_imu : bool
        Whether IMU readings will come (sets the ZMP margin: open loop gets the larger one).
    """

    def __init__(self, profile: RobotProfile, control_rate_hz: float, leg_scale: float, *,
                 settings: DanceSettings | None = None, has_imu: bool = False):
        self.profile = profile
        self.s = settings or DanceSettings()
        self.rate_hz = float(control_rate_hz)
        self.dt_s = 1.0 / self.rate_hz
        self.leg_scale = float(leg_scale)
        self.has_imu = has_imu
        self.wb = WholeBody(profile, self.dt_s)
        kin = RobotKinematics(profile.urdf_path)
        foot = kin.links["l_foot"]
        half = foot.box_size[:2] / 2
        o = foot.box_origin
        self._sole_local = np.array([[o[0] - half[0], o[1] - half[1]], [o[0] - half[0], o[1] + half[1]],
                                     [o[0] + half[0], o[1] + half[1]], [o[0] + half[0], o[1] - half[1]]])
        self._sole_offset = np.array([o[0], o[1], o[2] - foot.box_size[2] / 2])
        rest_pos, _ = forward_kinematics(np.tile(np.eye(3), (24, 1, 1)))
        rest = rest_pos @ C.T
        self._human_rest_rel = np.array([rest[J[n]] - rest[J["pelvis"]] for n in HUMAN_FEET])
        self.margin_m = self.s.margin_m if has_imu else self.s.margin_open_loop_m
        self._leg_names = [n for n in profile.joint_names if "hip" in n or "knee" in n or "ank" in n]
        n_leg = len(self._leg_names)
        self._posture_speed = np.r_[np.full(n_leg, self.s.leg_speed_rad_s), np.full(3, self.s.torso_speed_rad_s)]
        self._posture_accel = np.r_[np.full(n_leg, self.s.leg_accel_rad_s2), np.full(3, self.s.torso_accel_rad_s2)]
        self.reset(profile.rest_pose_rad())

    # -- state ---------------------------------------------------------------------------------
    def reset(self, angles_rad: np.ndarray) -> None:
        """Stand at ``angles_rad`` (profile order) with both feet flat on the floor."""
        angles = dict(zip(self.profile.joint_names, map(float, angles_rad)))
        self.wb.reset(angles, {"l_foot": np.eye(4)})
        # put the soles on z = 0 with the feet's midpoint at the origin, feet flat
        poses = {f: self.wb.frame(f) for f in FEET}
        mid = 0.5 * (poses["l_foot"][:3, 3] + poses["r_foot"][:3, 3])
        for f in FEET:
            poses[f][:3, :3] = np.eye(3)
            poses[f][:3, 3] -= mid
            poses[f][2, 3] = -self._sole_offset[2]
        self.wb.reset(angles, {"l_foot": poses["l_foot"]})
        self.home = {f: poses[f][:3, 3].copy() for f in FEET}
        self.feet = {f: poses[f][:3, 3].copy() for f in FEET}
        com = self.wb.com()
        self.com_height_m = float(com[2])
        self.planner = ComPlanner(self.com_height_m, self.dt_s * self.s.planner_dt_ticks, margin_m=self.margin_m)
        self.planner.reset(com[:2])
        self.detector = StepDetector(self.rate_hz, self.s.thresholds)
        self.k = 0
        self._seen = -1
        self._rel: dict[int, np.ndarray] = {}
        self._torso_rel: dict[int, np.ndarray] = {}
        self._hulls: dict = {}
        self.steps: list[RobotStep] = []
        self.status = DanceStatus()
        self._rest_legs = np.array([angles.get(n, 0.0) for n in self._leg_names])
        self._posture = np.r_[self._rest_legs, np.zeros(3)]
        self._posture_v = np.zeros_like(self._posture)
        self._last_land_k = -10 ** 9
        self._calm_until = -10 ** 9
        self._implausible_until = -10 ** 9
        self._last_root: np.ndarray | None = None

    # -- the human's steps -----------------------------------------------------------------------
    def _observe(self, index: int, rotations: np.ndarray, root: np.ndarray | None) -> None:
        pos, glob = forward_kinematics(np.asarray(rotations, np.float64))
        world = pos + (np.zeros(3) if root is None else np.asarray(root, float))
        self.detector.update(world)
        jump = 0.0 if self._last_root is None or root is None else float(np.linalg.norm(np.asarray(root) - self._last_root))
        self._last_root = None if root is None else np.asarray(root, float)
        if jump * self.rate_hz > self.s.max_human_speed_m_s or self.detector.speed.max() > self.s.max_human_speed_m_s:
            # no dancer moves like this: no steps on it (the body still follows, within its bounds)
            self._implausible_until = index + int(round(self.s.guard_calm_s * self.rate_hz))
        rp = pos @ C.T
        h = rot_z(heading_rad(C @ glob[J["pelvis"]] @ C.T))
        self._rel[index] = np.array([h.T @ (rp[J[n]] - rp[J["pelvis"]]) for n in HUMAN_FEET])
        self._torso_rel[index] = h.T @ (C @ glob[J["spine3"]] @ C.T)
        for foot, ago in self.detector.changes:
            onset = index - ago
            if not self.detector.contact[foot]:
                self._plan_lift(foot, onset)
            else:
                self._plan_land(foot, onset)

    def _active(self, foot: int, k: int) -> RobotStep | None:
        for st in self.steps:
            if st.foot == foot and st.lift_k <= k < st.land_k:
                return st
        return None

    def _plan_lift(self, foot: int, onset: int) -> None:
        s = self.s
        lift = max(onset, self.k + int(round(s.shift_s * self.rate_hz)))
        gap = s.double_support_s * self.rate_hz
        if (lift < self._last_land_k + gap or lift < self._calm_until or onset <= self._implausible_until
                or any(st.land_k + gap > lift for st in self.steps)):
            self.status.skipped += 1
            return
        f = FEET[foot]
        land = lift + int(round(s.default_swing_s * self.rate_hz))
        self.steps.append(RobotStep(foot, lift, land, self.home[f].copy(), self._landing(foot, land)))
        self.status.steps += 1

    def _plan_land(self, foot: int, onset: int) -> None:
        s = self.s
        for st in self.steps:
            if st.foot == foot and not st.land_known and st.land_k > self.k:
                lo = st.lift_k + int(round(s.min_swing_s * self.rate_hz))
                hi = st.lift_k + int(round(s.max_swing_s * self.rate_hz))
                later = [o.lift_k for o in self.steps if o is not st and o.lift_k > st.lift_k]
                if later:                                   # never both feet up
                    hi = min(hi, min(later) - int(round(s.double_support_s * self.rate_hz)))
                if self.k >= st.lift_k:                     # in the air: the CoM is on its way to the
                    hi = min(hi, st.land_k)                 # planned touchdown, so never later than it
                st.land_k = max(self.k + 1, min(max(onset, lo), hi))
                self._move_landing(st, self._landing(foot, st.land_k))
                st.land_known = True

    def _landing(self, foot: int, k: int) -> np.ndarray:
        """Where the robot's foot lands: home, displaced by the human's placement (bounded)."""
        f = FEET[foot]
        rel = self._rel.get(k, self._rel[max(self._rel)])
        d = self.leg_scale * (rel[foot] - self._human_rest_rel[foot])
        mx, my = self.s.max_step_m
        dy = d[1] if foot == 0 else -d[1]                     # outward positive
        out = self.home[f].copy()
        out[0] += float(np.clip(d[0], -mx, mx))
        out[1] += float(np.clip(dy, 0.0, my)) * (1 if foot == 0 else -1)
        return out

    # -- the robot's plan ------------------------------------------------------------------------
    def _contact_at(self, k: int) -> tuple[bool, bool]:
        return tuple(self._active(i, k) is None for i in range(2))

    def _feet_at(self, k: int) -> dict[str, np.ndarray]:
        out = {}
        for i, f in enumerate(FEET):
            pos = self.feet[f]
            for st in self.steps:
                if st.foot == i and st.land_k <= k:
                    pos = st.target
            out[f] = pos
        return out

    def _support(self, k: int) -> np.ndarray:
        """Support polygon at tick ``k`` (clockwise), from the plan; cached, as it changes only
        at lift-offs and touchdowns."""
        contact = self._contact_at(k)
        feet = self._feet_at(k)
        key = (contact, *(tuple(np.round(feet[f][:2], 5)) for f in FEET))
        hull = self._hulls.get(key)
        if hull is None:
            pts = [feet[f][:2] + self._sole_local for i, f in enumerate(FEET) if contact[i]]
            hull = convex_hull_2d(np.concatenate(pts))[::-1].copy()      # counter-clockwise -> clockwise
            if len(self._hulls) > 64:
                self._hulls.clear()
            self._hulls[key] = hull
        return hull

    def _swing_pose(self, st: RobotStep, k: int) -> np.ndarray:
        """The swing foot's position at tick ``k`` (its progress advanced to ``k`` first)."""
        if st.u_k < st.lift_k:
            st.u, st.u_k = 0.0, st.lift_k
        while st.u_k < k:
            st.u += (1.0 - st.u) / max(1, st.land_k - st.u_k)
            st.u_k += 1
        return self._swing_shape(st, st.u)

    def _swing_base(self, st: RobotStep, u: float) -> np.ndarray:
        """The swing from ``start`` to ``target`` at progress ``u``, without the carried offset."""
        p = st.start + _min_jerk(u) * (st.target - st.start)
        p[2] += self.s.clearance_m * 16.0 * u * u * (1.0 - u) ** 2   # lifts and lands at zero speed
        return p

    def _swing_shape(self, st: RobotStep, u: float) -> np.ndarray:
        p = self._swing_base(st, u)
        if st.offset_blend < 1.0:
            p += st.offset * (1.0 - _min_jerk(u)) / (1.0 - st.offset_blend)
        return p

    def _move_landing(self, st: RobotStep, target: np.ndarray) -> None:
        """Land ``st`` at ``target`` instead; a foot in the air keeps its place (see RobotStep).
        Past 90 % of the way the landing place is kept: the rest of the swing is too short to
        move the foot smoothly."""
        if st.u_k < st.lift_k:                     # not in the air yet
            st.target = np.asarray(target, float).copy()
            return
        blend = _min_jerk(st.u)
        if blend > 0.9:
            return
        here = self._swing_shape(st, st.u)
        st.target = np.asarray(target, float).copy()
        st.offset, st.offset_blend = here - self._swing_base(st, st.u), blend

    # -- one tick --------------------------------------------------------------------------------
    def step(self, rotations: np.ndarray, root_translation: np.ndarray | None,
             preview: list[tuple[np.ndarray, np.ndarray | None]] | None,
             human: dict[str, float], imu=None, ticks: int = 1) -> dict[str, float]:
        """Joint angles (rad, by name) for this tick.

        ``preview`` holds the coming ticks' ``(rotations, root_translation)`` (the look-ahead;
        none or empty: the plan sees only the present), ``human`` the retargeted human angles
        (arms, head, legs' shape), ``imu`` the latest :class:`robot.imu.ImuReading` or None.
        ``ticks``: control ticks since the previous call (more than 1 when the sink had no time
        for a pose): the plan moves on by as many, so it stays on the music's and the floor's
        time (the lift-offs and touchdowns it jumped over still happen); a gap longer than
        ``MAX_CATCH_UP_TICKS`` moves it on by that many (the pendulum's plan is not extrapolated).
        """
        ticks = min(max(1, int(ticks)), MAX_CATCH_UP_TICKS)
        self.k += ticks - 1
        k, since = self.k, self.k - ticks
        frames = [(rotations, root_translation)] + list(preview or [])
        for j, (rot, root) in enumerate(frames):
            if k + j > self._seen:
                self._observe(k + j, rot, root)
                self._seen = k + j
        if imu is not None:
            self._guard(imu)
        # a step whose lift-off tick arrives starts its swing from where the foot is
        for st in self.steps:
            f = FEET[st.foot]
            if since < st.lift_k <= k:
                st.start = self.feet[f].copy()
            if since < st.land_k <= k:
                self.feet[f] = st.target.copy()
                self._last_land_k = st.land_k
        self.steps = [st for st in self.steps if st.land_k >= k]
        # balance over the look-ahead
        ahead = max(1, int(round(self.s.horizon_s * self.rate_hz / self.s.planner_dt_ticks)))
        supports = [self._support(k + (i + 1) * self.s.planner_dt_ticks) for i in range(ahead)]
        plan = self.planner.step(supports, self.dt_s * ticks)
        # feet now
        poses = {}
        for i, f in enumerate(FEET):
            st = self._active(i, k)
            T = np.eye(4)
            T[:3, 3] = self._swing_pose(st, k) if st is not None else self.feet[f]
            poses[f] = T
        if imu is not None and self.s.floor_gain > 0.0 and all(self._contact_at(k)):
            self._tilt_feet(poses, imu)
        # the legs' shape and the torso follow the human within speed and acceleration bounds,
        # so a jerky or impossible dance cannot throw the body about
        if k <= self._implausible_until:          # hold the stance while the dance is implausible
            target = np.r_[self._rest_legs, np.zeros(3)]
        else:
            target = np.concatenate([[human.get(n, 0.0) for n in self._leg_names], self._torso_angles(k)])
        self._posture, self._posture_v = bounded_follow(self._posture, self._posture_v, target,
                                                         self._posture_speed, self._posture_accel,
                                                         self.dt_s * ticks)
        hint = dict(human)
        hint.update(zip(self._leg_names, map(float, self._posture[:-3])))
        turn, lean, roll = self._posture[-3:]
        angles = self.wb.solve(poses, plan.com, rot_z(turn) @ rot_y(lean) @ rot_x(roll), hint)
        if imu is not None:
            angles = self._feedback(angles, imu)
        self.status = DanceStatus(self._contact_at(k), plan.zmp, plan.com, plan.relaxed,
                                  self.status.steps, self.status.skipped, self.status.guarded, imu is not None)
        self.k += 1
        for old in [i for i in self._rel if i < k - 1]:
            del self._rel[old]
            del self._torso_rel[old]
        return angles

    def _torso_angles(self, k: int) -> np.ndarray:
        """The human chest's (turn, lean, roll) relative to the pelvis heading at tick ``k``, bounded."""
        rel = self._torso_rel[k]
        up = rel @ np.array([0.0, 0.0, 1.0])
        lean = float(np.clip(math.atan2(up[0], up[2]), -self.s.max_lean_rad, self.s.max_lean_rad))
        roll = float(np.clip(math.atan2(-up[1], up[2]), -self.s.max_lean_rad, self.s.max_lean_rad))
        turn = float(np.clip(heading_rad(rel), -self.s.max_turn_rad, self.s.max_turn_rad))
        return np.array([turn, lean, roll])

    def _tilt_error(self, imu) -> tuple[float, float]:
        """Measured minus planned torso (roll, pitch), rad."""
        planned = self.wb.frame("torso")[:3, :3]
        roll = float(imu.rpy_rad[0]) - math.atan2(planned[2, 1], planned[2, 2])
        pitch = float(imu.rpy_rad[1]) - math.asin(max(-1.0, min(1.0, -planned[2, 0])))
        return roll, pitch

    def _tilt_feet(self, poses: dict[str, np.ndarray], imu) -> None:
        """In double support, tilt the feet's plane by the torso's tilt error (share
        ``floor_gain``): the foot on the side that rose is reached down to the floor and the other
        drawn up, so a robot rocking onto one foot's edge is pushed back onto both."""
        roll, pitch = self._tilt_error(imu)
        mid = 0.5 * (poses["l_foot"][:3, 3] + poses["r_foot"][:3, 3])
        g = self.s.floor_gain
        for T in poses.values():
            rel = T[:3, 3] - mid
            T[2, 3] += g * (rel[0] * math.tan(pitch) - rel[1] * math.tan(roll))

    def _guard(self, imu) -> None:
        """Stop stepping while the torso is off its plan: past ``hold_tilt_rad`` of tilt error
        the steps not yet begun are dropped; past ``guard_tilt_rad`` a swinging foot also comes
        down where it is within ``guard_land_s``, and no new step starts for ``guard_calm_s``."""
        roll, pitch = self._tilt_error(imu)
        tilt = math.hypot(roll, pitch)
        k = self.k
        if tilt >= min(self.s.hold_tilt_rad, self.s.guard_tilt_rad):
            waiting = [st for st in self.steps if st.lift_k >= k]
            self.status.skipped += len(waiting)
            self.steps = [st for st in self.steps if st.lift_k < k]
        if tilt < self.s.guard_tilt_rad:
            return
        soon = k + max(1, int(round(self.s.guard_land_s * self.rate_hz)))
        for st in self.steps:                      # those left are in the air
            if st.land_k > soon:                   # down within guard_land_s, where it is
                here = self._swing_pose(st, k)
                st.land_k, st.land_known = soon, True
                self._move_landing(st, np.array([here[0], here[1], st.start[2]]))
        self._calm_until = k + int(round(self.s.guard_calm_s * self.rate_hz))
        self.status.guarded += 1

    def _feedback(self, angles: dict[str, float], imu) -> dict[str, float]:
        """Ankle and hip strategies against the torso's tilt error (measured minus planned roll
        and pitch) and its measured rate (PD).

        With a stance foot flat, raising its ankle pitch (roll) tilts the body back (to the
        left), and raising a hip pitch (a stance hip roll) tilts the torso back (to the left)
        over the thigh: so a forward (rightward) tilt or rate raises them. The swing foot's ankle
        takes out the whole tilt error, so the foot meets the real floor flat."""
        roll, pitch = self._tilt_error(imu)
        wx, wy = float(imu.gyro_rad_s[0]), float(imu.gyro_rad_s[1])
        kpa, kda = self.s.ankle_gains
        kph, kdh = self.s.hip_gains
        contact = self._contact_at(self.k)
        out = dict(angles)
        for i, side in enumerate("lr"):
            if not contact[i]:                   # the swing foot lands flat on the real floor
                out[f"{side}_ank_pitch"] = out.get(f"{side}_ank_pitch", 0.0) - pitch
                out[f"{side}_ank_roll"] = out.get(f"{side}_ank_roll", 0.0) - roll
            else:
                out[f"{side}_ank_pitch"] = out.get(f"{side}_ank_pitch", 0.0) + kpa * pitch + kda * wy
                out[f"{side}_ank_roll"] = out.get(f"{side}_ank_roll", 0.0) + kpa * roll + kda * wx
                out[f"{side}_hip_roll"] = out.get(f"{side}_hip_roll", 0.0) + kph * roll + kdh * wx
            out[f"{side}_hip_pitch"] = out.get(f"{side}_hip_pitch", 0.0) + kph * pitch + kdh * wy
        return out
