"""pybullet simulation of the robot, driven by the virtual bus's goal registers.

- The URDF on a plane, fixed-base or free-standing, 240 Hz physics (pybullet DIRECT unless
  ``gui``).
- Servo model per joint: the goal from the bus's Goal Position register is followed by a
  trajectory limited to the servo's speed (Profile Velocity / Moving Speed, at most the model's
  no-load speed; 0 means that speed), tracked by pybullet's position motor with servo-like gains and the
  model's stall torque. Torque off makes the joint limp (a little friction).
- After each step the present position, velocity, current (or load) and temperature go back
  into the servos' control tables, so whatever reads the bus sees the simulated robot.
- When the bus has an IMU device (the OP3's OpenCR), every physics step writes the torso's gyro,
  accelerometer and roll/pitch/yaw into it (:mod:`sim.imu`).
- Measurements: falls (torso tilt over 45 degrees or the torso below 60 % of its standing
  height; the robot is stood up again after each), self-collisions (contacts between links that
  are not neighbours, where neighbours are links joined directly or through links without a
  collision shape), goals outside limits or stepping faster than the velocity limit (as the
  servos received them), and tracking error (goal against simulated position).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pybullet as pb

from mdot_live.core.errors import ConfigError
from robot.kinematics import RobotKinematics
from robot.profile import RobotProfile
from robot.tables import AX_SPEED_UNIT_DPS, XM_VELOCITY_UNIT_DPS, Reg
from sim.imu import TorsoImu, rotation_from_quat_xyzw

STALL_TORQUE_NM = {"XM430-W350": 4.1, "AX-12A": 1.5}
FOOT_LINKS = ("l_foot", "r_foot")
"""The foot links, left then right (the order of ``snapshot()``'s per-foot arrays)."""
CONTACT_DISTANCE_M = 0.001
"""A foot touches the ground when a contact point with the plane is closer than this."""
FALL_TILT_DEG = 45.0
FALL_HEIGHT_FRACTION = 0.6


def disconnect(client: int | None) -> None:
    """Close a pybullet client (None or already gone: nothing to do); returns None for the caller's
    handle."""
    if client is not None:
        try:
            pb.disconnect(physicsClientId=client)
        except pb.error:
            pass
    return None


@dataclass
class SimMetrics:
    """Counters of one simulated run (see the module docstring for the definitions)."""

    seconds: float = 0.0
    falls: int = 0
    self_collisions: int = 0
    collision_pairs: dict = field(default_factory=dict)
    limit_violations: int = 0
    velocity_violations: int = 0
    max_tilt_deg: float = 0.0
    tracking_sq_sum: float = 0.0
    tracking_n: int = 0

    @property
    def tracking_rms_deg(self) -> float:
        return math.degrees(math.sqrt(self.tracking_sq_sum / self.tracking_n)) if self.tracking_n else float("nan")


class Simulator:
    """The robot of ``profile`` in pybullet, wired to ``bus`` (a VirtualBus) when given."""

    def __init__(self, profile: RobotProfile, bus=None, *, fixed_base: bool = False, gui: bool = False,
                 physics_hz: float = 240.0, initial_angles_rad: np.ndarray | None = None,
                 position_gain: float = 0.6, velocity_gain: float = 1.0):
        self.profile = profile
        self.bus = bus
        self.fixed_base = fixed_base
        self.dt = 1.0 / physics_hz
        self.position_gain = position_gain
        self.velocity_gain = velocity_gain
        if gui:
            import os

            if not os.environ.get("DISPLAY"):
                raise ConfigError("pybullet GUI asked for, but no display ($DISPLAY is not set)")
        self.client = pb.connect(pb.GUI if gui else pb.DIRECT)
        c = self.client
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setTimeStep(self.dt, physicsClientId=c)
        pb.setPhysicsEngineParameter(numSolverIterations=50, physicsClientId=c)
        plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
        self.plane = pb.createMultiBody(0, plane, physicsClientId=c)
        pb.changeDynamics(self.plane, -1, lateralFriction=1.0, physicsClientId=c)
        self.kin = RobotKinematics(profile.urdf_path)
        flags = pb.URDF_USE_SELF_COLLISION | pb.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT | pb.URDF_USE_INERTIA_FROM_FILE
        self.robot = pb.loadURDF(str(profile.urdf_path), [0, 0, 1], useFixedBase=fixed_base, flags=flags,
                                 physicsClientId=c)
        self.joint_index: dict[str, int] = {}
        self.link_index: dict[str, int] = {self.kin.root: -1}
        for i in range(pb.getNumJoints(self.robot, physicsClientId=c)):
            info = pb.getJointInfo(self.robot, i, physicsClientId=c)
            self.joint_index[info[1].decode()] = i
            self.link_index[info[12].decode()] = i
        for i in range(-1, pb.getNumJoints(self.robot, physicsClientId=c)):
            pb.changeDynamics(self.robot, i, lateralFriction=1.0, physicsClientId=c)
        missing = [j for j in profile.joint_names if j not in self.joint_index]
        if missing:
            raise ConfigError(f"{profile.urdf_path}: no joint(s) {missing} for profile {profile.name}")
        self.all_joints = list(self.joint_index)
        self._prof_idx = [self.joint_index[j] for j in profile.joint_names]
        self._other_idx = [self.joint_index[j] for j in self.all_joints if j not in set(profile.joint_names)]
        self.max_force = np.array([STALL_TORQUE_NM.get(s.model.name, 2.0) for s in profile.servos])
        self.model_max_rad_s = np.radians([s.model.max_speed_dps for s in profile.servos])
        self.vmax = profile.velocity_limit_rad_s
        self._adjacent = self._neighbour_pairs()
        self._contacts_now: set = set()
        self.metrics = SimMetrics()
        self.time_s = 0.0
        self._fallen = False
        a0 = profile.rest_pose_rad() if initial_angles_rad is None else np.asarray(initial_angles_rad, float)
        self.goal = a0.copy()
        self.traj = a0.copy()
        self.torque = np.ones(profile.num_servos, bool) if bus is None else np.zeros(profile.num_servos, bool)
        self._last_bus_goal: np.ndarray | None = None
        self._bus_generation = -1
        self._pin_id = None
        self.hold_when_limp = True   # all torque off: the robot hangs on its stand, as on a bench
        self.imu = None              # TorsoImu feeding the bus's IMU device (the OP3's OpenCR), if any
        if bus is not None and getattr(bus, "imu", None) is not None:
            inertial = pb.getDynamicsInfo(self.robot, -1, physicsClientId=c)[4]
            self.imu = TorsoImu(9.81, rotation_from_quat_xyzw(inertial))
        self.stand(a0)
        self.frame_hook = None   # called as frame_hook(sim) at every control-rate sample
        self._pushes: list[list] = []   # [force (3,) N, physics steps left] each, see apply_push
        self._snap = None               # link masses and sole geometry, read once by snapshot()

    # -- setup -------------------------------------------------------------------------------
    def _neighbour_pairs(self) -> set:
        """Link pairs joined directly or through links without a collision shape."""
        def collider_parent(link: str) -> str | None:
            j = self.kin.parent_joint(link)
            while j is not None:
                if self.kin.links[j.parent].has_collision:
                    return j.parent
                j = self.kin.parent_joint(j.parent)
            return None

        pairs = set()
        for name, link in self.kin.links.items():
            if link.has_collision:
                par = collider_parent(name)
                if par is not None:
                    pairs.add(frozenset((self.link_index[name], self.link_index[par])))
        return pairs

    def stand(self, angles_rad: np.ndarray) -> None:
        """Place the robot standing on the plane (feet down) at ``angles_rad``, at rest."""
        c = self.client
        angles = dict(zip(self.profile.joint_names, map(float, angles_rad)))
        frames = self.kin.forward(angles)
        low = min(self.kin.sole_corners(frames, f)[:, 2].min() for f in ("l_foot", "r_foot"))
        z = -low + (0.0 if self.fixed_base else 0.0005)
        com = np.array(pb.getDynamicsInfo(self.robot, -1, physicsClientId=c)[3])  # base pose = its inertial frame
        pb.resetBasePositionAndOrientation(self.robot, (np.array([0, 0, z]) + com).tolist(), [0, 0, 0, 1],
                                           physicsClientId=c)
        pb.resetBaseVelocity(self.robot, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        for name, idx in self.joint_index.items():
            pb.resetJointState(self.robot, idx, angles.get(name, 0.0), 0.0, physicsClientId=c)
        self.stand_height = z + com[2]
        self.traj = np.asarray(angles_rad, float).copy()
        self._apply_motors()
        if self.imu is not None:
            self.imu.reset()          # placed anew: no acceleration from the jump

    def _pin(self, on: bool) -> None:
        """Hold the torso where it is (a robot on its stand) or let it go."""
        if self.fixed_base or on == (self._pin_id is not None):
            return
        c = self.client
        if on:
            pos, orn = pb.getBasePositionAndOrientation(self.robot, physicsClientId=c)
            self._pin_id = pb.createConstraint(self.robot, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], [0, 0, 0], pos,
                                               childFrameOrientation=orn, physicsClientId=c)
        else:
            pb.removeConstraint(self._pin_id, physicsClientId=c)
            self._pin_id = None

    # -- the servo side --------------------------------------------------------------------------
    def _read_bus(self) -> None:
        """Goals, torque and speed limits from the servos' control tables."""
        if self.bus is None or self.bus.generation == self._bus_generation:
            return
        with self.bus.lock:
            self._bus_generation = self.bus.generation
            ticks, speed, torque = [], [], []
            for s in self.profile.servos:
                vs = self.bus.servo(s.id)
                if vs is None:
                    ticks.append(None)
                    speed.append(0)
                    torque.append(False)
                    continue
                ticks.append(vs.get(Reg.GOAL_POSITION))
                torque.append(vs.torque_on)
                speed.append(vs.get(Reg.PROFILE_VELOCITY) * XM_VELOCITY_UNIT_DPS if s.model.protocol == 2.0
                             else vs.get(Reg.MOVING_SPEED) * AX_SPEED_UNIT_DPS)
        for i, (s, t) in enumerate(zip(self.profile.servos, ticks)):
            if t is not None:
                self.goal[i] = s.to_rad(t)
        self.torque = np.array(torque)
        self._pin(self.hold_when_limp and not self.torque.any())
        sp = np.radians(np.array(speed, float))
        self.vmax = np.where(sp > 0, np.minimum(sp, self.model_max_rad_s), self.model_max_rad_s)

    def _write_bus(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> None:
        if self.bus is None:
            return
        with self.bus.lock:
            for i, s in enumerate(self.profile.servos):
                vs = self.bus.servo(s.id)
                if vs is None:
                    continue
                vs.set(Reg.PRESENT_POSITION, s.to_ticks(q[i]))
                if s.model.protocol == 2.0:
                    vs.set(Reg.PRESENT_VELOCITY, round(math.degrees(qd[i]) / XM_VELOCITY_UNIT_DPS))
                    vs.set(Reg.PRESENT_CURRENT, round(tau[i] / self.max_force[i] * 2300 / 2.69))
                    vs.set(Reg.MOVING, int(abs(qd[i]) > 0.02))
                else:
                    load = min(1023, round(abs(tau[i]) / self.max_force[i] * 1023))
                    vs.set(Reg.PRESENT_LOAD, load | (0x400 if tau[i] < 0 else 0))
                    vs.set(Reg.PRESENT_SPEED, min(1023, round(abs(math.degrees(qd[i])) / AX_SPEED_UNIT_DPS)))
                    vs.set(Reg.MOVING, int(abs(qd[i]) > 0.02))

    def _apply_motors(self) -> None:
        c = self.client
        on = self.torque
        idx_on = [j for j, o in zip(self._prof_idx, on) if o]
        if idx_on:
            sel = np.flatnonzero(on)
            pb.setJointMotorControlArray(
                self.robot, idx_on, pb.POSITION_CONTROL, targetPositions=self.traj[sel].tolist(),
                forces=self.max_force[sel].tolist(), positionGains=[self.position_gain] * len(sel),
                velocityGains=[self.velocity_gain] * len(sel), physicsClientId=c)
        idx_off = [j for j, o in zip(self._prof_idx, on) if not o]
        if idx_off:
            pb.setJointMotorControlArray(self.robot, idx_off, pb.VELOCITY_CONTROL, targetVelocities=[0.0] * len(idx_off),
                                         forces=[0.05] * len(idx_off), physicsClientId=c)
        if self._other_idx:
            pb.setJointMotorControlArray(self.robot, self._other_idx, pb.POSITION_CONTROL,
                                         targetPositions=[0.0] * len(self._other_idx),
                                         forces=[2.0] * len(self._other_idx), physicsClientId=c)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        st = pb.getJointStates(self.robot, self._prof_idx, physicsClientId=self.client)
        return (np.array([s[0] for s in st]), np.array([s[1] for s in st]), np.array([s[3] for s in st]))

    def step(self) -> None:
        """One physics step: trajectory toward the goal at the speed limit, motors, physics."""
        step = self.vmax * self.dt
        self.traj = self.traj + np.clip(self.goal - self.traj, -step, step)
        self._apply_motors()
        if self._pushes:
            self._apply_pushes()
        pb.stepSimulation(physicsClientId=self.client)
        self.time_s += self.dt
        if self.imu is not None:
            self._feed_imu()

    def _feed_imu(self) -> None:
        """The torso's gyro, accelerometer and orientation into the bus's IMU device (every step)."""
        c = self.client
        _, orn = pb.getBasePositionAndOrientation(self.robot, physicsClientId=c)
        lin, ang = pb.getBaseVelocity(self.robot, physicsClientId=c)
        gyro, acc, rpy = self.imu.update(self.time_s, orn, lin, ang)
        dev = self.bus.imu
        if dev is not None:
            with self.bus.lock:
                dev.set_imu(gyro, acc, rpy)

    # -- control-rate bookkeeping -------------------------------------------------------------
    def sample(self, control_dt_s: float) -> None:
        """Once per control tick: check the goals received, contacts, falls; write presents."""
        q, qd, tau = self.joint_state()
        self._write_bus(q, qd, tau)
        m = self.metrics
        tol = 1e-3 + 2 * math.pi / 4096
        goal = self.goal.copy()
        if np.any(self.torque):
            on = self.torque
            m.limit_violations += int(np.sum(on & ((goal < self.profile.lower_rad - tol) | (goal > self.profile.upper_rad + tol))))
            if self._last_bus_goal is not None:
                m.velocity_violations += int(np.sum(on & (np.abs(goal - self._last_bus_goal) >
                                                          self.profile.velocity_limit_rad_s * control_dt_s + tol)))
        self._last_bus_goal = goal
        self._check_contacts()
        self._check_fall()
        m.seconds = self.time_s
        if self.frame_hook is not None:
            self.frame_hook(self)

    def record_tracking(self, commanded_rad: np.ndarray) -> None:
        """Add the error between a commanded pose and the simulated joints to the RMS."""
        q, _, _ = self.joint_state()
        err = np.asarray(commanded_rad) - q
        self.metrics.tracking_sq_sum += float(np.sum(err ** 2))
        self.metrics.tracking_n += err.size

    def step_until(self, t_s: float, control_dt_s: float) -> None:
        """Read the bus, step physics up to ``t_s``, then sample (in-process use)."""
        self._read_bus()
        while self.time_s + 0.5 * self.dt < t_s:
            self.step()
        self.sample(control_dt_s)

    def run_realtime(self, wall_s: float, control_dt_s: float = 0.02) -> None:
        """At most one physics step toward wall-clock ``wall_s`` (the first call sets the origin).

        Called from the pty server's loop between packets, so a reply never waits for a burst of
        physics; if the loop falls more than 0.25 s behind, simulated time skips ahead.
        """
        if not hasattr(self, "_wall0"):
            self._wall0 = wall_s - self.time_s
            self._next_sample = self.time_s + control_dt_s
        if wall_s - self._wall0 - self.time_s > 0.25:
            self._wall0 = wall_s - self.time_s
        if self.time_s + self.dt > wall_s - self._wall0:
            return
        self._read_bus()
        self.step()
        if self.time_s >= self._next_sample:
            self.sample(control_dt_s)
            self._next_sample += control_dt_s
        else:
            q, qd, tau = self.joint_state()
            self._write_bus(q, qd, tau)

    def _check_contacts(self) -> None:
        pts = pb.getContactPoints(self.robot, self.robot, physicsClientId=self.client)
        now = set()
        for p in pts:
            pair = frozenset((p[3], p[4]))
            if len(pair) == 2 and pair not in self._adjacent and p[8] < 0.0005:
                now.add(pair)
        for pair in now - self._contacts_now:
            self.metrics.self_collisions += 1
            names = tuple(sorted(k for k, v in self.link_index.items() if v in pair))
            self.metrics.collision_pairs[names] = self.metrics.collision_pairs.get(names, 0) + 1
        self._contacts_now = now

    def torso_pose(self) -> tuple[np.ndarray, float]:
        pos, orn = pb.getBasePositionAndOrientation(self.robot, physicsClientId=self.client)
        rot = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, rot[2, 2]))))
        return np.array(pos), tilt

    def _check_fall(self) -> None:
        if self.fixed_base:
            return
        pos, tilt = self.torso_pose()
        self.metrics.max_tilt_deg = max(self.metrics.max_tilt_deg, tilt)
        fallen = tilt > FALL_TILT_DEG or pos[2] < FALL_HEIGHT_FRACTION * self.stand_height
        if fallen and not self._fallen:
            self.metrics.falls += 1
            self.stand(self.goal)     # stand it up again so the rest of the dance still counts
            fallen = False
        self._fallen = fallen

    # -- whole-body state and pushes ---------------------------------------------------------
    def _snapshot_geometry(self) -> dict:
        """Link masses, the torso's inertial offset and each sole's centre (read from pybullet once)."""
        c, body = self.client, self.robot
        links = list(range(pb.getNumJoints(body, physicsClientId=c)))
        masses = np.array([pb.getDynamicsInfo(body, i, physicsClientId=c)[0] for i in [-1] + links])
        base = pb.getDynamicsInfo(body, -1, physicsClientId=c)
        soles = []
        for name in FOOT_LINKS:
            i = self.link_index.get(name)
            boxes = [] if i is None else [s for s in pb.getCollisionShapeData(body, i, physicsClientId=c)
                                          if s[2] == pb.GEOM_BOX]
            if len(boxes) != 1:
                raise ConfigError(f"{self.profile.urdf_path}: link {name} needs exactly one box collision shape "
                                  f"(its sole), found {len(boxes)}")
            size, local_pos, local_orn = boxes[0][3], boxes[0][5], boxes[0][6]
            rot = np.array(pb.getMatrixFromQuaternion(local_orn)).reshape(3, 3)
            # the bottom face's centre, in the link's centre-of-mass frame (where pybullet puts the shape)
            soles.append((i, np.asarray(local_pos) + rot @ np.array([0.0, 0.0, -size[2] / 2])))
        return {"links": links, "masses": masses, "total_mass": float(masses.sum()),
                "base_inertial_pos": np.asarray(base[3], float), "base_inertial_orn": base[4], "soles": soles}

    def snapshot(self) -> dict:
        """The whole body now, world frame (z up, metres); cheap enough for every control tick.

        Returns
        -------
        dict
            ``torso_pos`` (3,): origin of the torso link's URDF frame (its centre of mass is the
            URDF's inertial offset from it); ``torso_quat_xyzw`` (4,): the torso's orientation;
            ``sole_centers`` (2, 3): centre of the bottom face of each foot's collision box, left
            then right (:data:`FOOT_LINKS`); ``foot_contact`` (2,) bool: the foot touches the ground
            plane (a contact point closer than :data:`CONTACT_DISTANCE_M` after the last physics
            step); ``com`` (3,): whole-body centre of mass (link masses and centres of mass from pybullet).
        """
        if self._snap is None:
            self._snap = self._snapshot_geometry()
        g, c, body = self._snap, self.client, self.robot
        base_pos, base_orn = pb.getBasePositionAndOrientation(body, physicsClientId=c)
        inv_pos, inv_orn = pb.invertTransform(g["base_inertial_pos"].tolist(), g["base_inertial_orn"])
        torso_pos, torso_orn = pb.multiplyTransforms(base_pos, base_orn, inv_pos, inv_orn)
        states = pb.getLinkStates(body, g["links"], computeForwardKinematics=True, physicsClientId=c)
        coms = np.array([base_pos] + [s[0] for s in states])
        soles = np.empty((2, 3))
        contact = np.zeros(2, bool)
        for k, (i, local) in enumerate(g["soles"]):
            st = states[i]
            soles[k] = np.asarray(st[0]) + np.array(pb.getMatrixFromQuaternion(st[1])).reshape(3, 3) @ local
            pts = pb.getContactPoints(body, self.plane, linkIndexA=i, physicsClientId=c)
            contact[k] = any(p[8] < CONTACT_DISTANCE_M for p in pts)
        return {"torso_pos": np.array(torso_pos), "torso_quat_xyzw": np.array(torso_orn), "sole_centers": soles,
                "foot_contact": contact, "com": g["masses"] @ coms / g["total_mass"]}

    def apply_push(self, impulse_ns, duration_s: float = 0.1) -> None:
        """Push the torso: a constant world-frame force ``impulse / duration`` at its centre of mass.

        Parameters
        ----------
        impulse_ns : array-like, shape (3,)
            The impulse in N s, world frame (a horizontal push has z = 0).
        duration_s : float
            Over how long; the force acts in the next ``round(duration_s * physics_hz)`` (at least
            one) physics steps of :meth:`step`, scaled so that exactly ``impulse_ns`` is delivered.
            Pushes that overlap add up.
        """
        impulse = np.asarray(impulse_ns, float)
        if impulse.shape != (3,) or not np.isfinite(impulse).all():
            raise ConfigError(f"push impulse must be 3 finite numbers (N s), got {impulse_ns!r}")
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise ConfigError(f"push duration must be above 0 s, got {duration_s!r}")
        steps = max(1, round(duration_s / self.dt))
        self._pushes.append([impulse / (steps * self.dt), steps])

    def _apply_pushes(self) -> None:
        """The pushes' force for this physics step (pybullet clears external forces after each step)."""
        force = sum(p[0] for p in self._pushes)
        com, _ = pb.getBasePositionAndOrientation(self.robot, physicsClientId=self.client)
        pb.applyExternalForce(self.robot, -1, force.tolist(), com, pb.WORLD_FRAME, physicsClientId=self.client)
        for p in self._pushes:
            p[1] -= 1
        self._pushes = [p for p in self._pushes if p[1] > 0]

    # -- output ------------------------------------------------------------------------------
    def close(self) -> None:
        self.client = disconnect(self.client)
