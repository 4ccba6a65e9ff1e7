"""Play a dance through retarget -> driver -> virtual bus -> pybullet, and measure it.

:func:`play` takes a recorded or generated dance (AIST++-style ``.npz``, a prepared-cache
``.npz`` with ``rotations``/``root_translation``/``fps``, or a :class:`~mdot_live.core.motion.Motion`),
resamples it to the control rate (slerp), streams it through :class:`sim.sink.SimSink` and
returns the report: ``falls``, ``seconds``, ``tracking_rms_deg``, ``limit_violations``,
``velocity_violations``, ``self_collisions``, ``bus_errors`` (plus per-minute rates, the
colliding link pairs, the human-robot direction errors, the legs' as seen and the floor an upright
torso puts under the first: :func:`robot.retarget.leg_errors_seen_deg`). :func:`synthetic_dance` builds
test dances (arm waves, knee bends, torso sway) from known rotations.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mdot_live.core import rotations as R
from mdot_live.core.errors import ConfigError, DataError
from mdot_live.core.motion import Motion
from mdot_live.export.npz import motion_from_aist, read_npz
from mdot_live.core.skeleton import JOINT_INDEX, NUM_JOINTS
from robot.retarget import DEFAULT_MODE, PREVIEW_S


def load_dance(path: str | Path) -> Motion:
    """A dance file: prepared cache (``rotations`` key) or AIST++ keys (``smpl_poses``)."""
    path = Path(path)
    data = read_npz(path, "dance")
    if "rotations" not in data:
        return _playable(motion_from_aist(data, path), path)
    missing = [k for k in ("root_translation", "fps") if k not in data]
    if missing:
        raise DataError(f"{path}: missing key(s) {', '.join(missing)} (a prepared sequence has rotations, "
                        "root_translation, fps)")
    if not (np.isfinite(data["rotations"]).all() and np.isfinite(data["root_translation"]).all()):
        raise DataError(f"{path}: contains NaN or infinite values")
    try:
        fps = float(data["fps"])
        motion = Motion(data["rotations"], data["root_translation"], fps,
                        meta={"source": str(path), "style": str(data["style"]) if "style" in data else ""})
    except (TypeError, ValueError) as exc:
        raise DataError(f"{path}: not a prepared sequence ({exc})") from exc
    return _playable(motion, path)


def _playable(motion: Motion, path: Path) -> Motion:
    """The motion, when it has frames to play at a real frame rate (DataError naming the file)."""
    if motion.num_frames == 0:
        raise DataError(f"{path}: the dance has no frames")
    if not (math.isfinite(motion.fps) and motion.fps > 0):
        raise DataError(f"{path}: frame rate {motion.fps} is not a positive number")
    return motion


def resample(motion: Motion, rate_hz: float, duration_s: float | None = None) -> np.ndarray:
    """Rotations ``(N, 24, 3, 3)`` at ``rate_hz`` by slerp between the motion's frames."""
    total = motion.duration_s if duration_s is None else min(duration_s, motion.duration_s)
    n = max(1, int(total * rate_hz))
    f = np.arange(n) / rate_hz * motion.fps
    i0 = np.clip(np.floor(f).astype(int), 0, motion.num_frames - 1)
    i1 = np.clip(i0 + 1, 0, motion.num_frames - 1)
    t = (f - i0)[:, None, None]
    rot = motion.rotations.astype(np.float64)
    out = R.slerp_matrix(rot[i0], rot[i1], np.broadcast_to(t, (n, NUM_JOINTS, 1))[..., 0])
    return out


def synthetic_dance(duration_s: float = 8.0, fps: float = 25.0, *, seed: int = 0,
                    energy: float = 1.0) -> Motion:
    """Arm waves, elbow bends, knee bends, torso sway and head turns (SMPL local rotations).

    Deterministic for a ``seed``; ``energy`` scales every amplitude.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(int(duration_s * fps)) / fps
    ph = rng.uniform(0, 2 * np.pi, 8)
    hz = rng.uniform(0.4, 1.0, 8)
    aa = np.zeros((len(t), NUM_JOINTS, 3))
    j = JOINT_INDEX
    wave = lambda k, amp: energy * amp * np.sin(2 * np.pi * hz[k] * t + ph[k])  # noqa: E731
    # arms: down from the T-pose, then raised sideways and swung forward
    aa[:, j["left_shoulder"], 2] = -np.pi / 2 + wave(0, 0.7) + 0.4 * energy
    aa[:, j["right_shoulder"], 2] = np.pi / 2 - wave(1, 0.7) - 0.4 * energy
    aa[:, j["left_shoulder"], 1] = wave(2, 0.5)
    aa[:, j["right_shoulder"], 1] = wave(3, 0.5)
    aa[:, j["left_elbow"], 1] = -(0.6 + wave(4, 0.5))
    aa[:, j["right_elbow"], 1] = 0.6 + wave(5, 0.5)
    # knees and hips: a bounce
    bend = energy * 0.3 * (1 + np.sin(2 * np.pi * hz[6] * t + ph[6]))
    for s in ("left", "right"):
        aa[:, j[f"{s}_hip"], 0] = -bend / 2
        aa[:, j[f"{s}_knee"], 0] = bend
        aa[:, j[f"{s}_ankle"], 0] = -bend / 2
    # torso sway and head
    aa[:, j["pelvis"], 2] = wave(7, 0.08)
    aa[:, j["spine2"], 2] = -wave(7, 0.1)
    aa[:, j["spine3"], 0] = wave(6, 0.08)
    aa[:, j["head"], 1] = wave(2, 0.4)
    rot = R.axis_angle_to_matrix(aa)
    return Motion(rot, np.zeros((len(t), 3)), fps, meta={"source": f"synthetic(seed={seed})"})


def resample_translation(motion: Motion, rate_hz: float, n: int) -> np.ndarray:
    """Root translation ``(n, 3)`` at ``rate_hz`` (linear between the motion's frames)."""
    f = np.arange(n) / rate_hz * motion.fps
    frames = np.arange(motion.num_frames)
    return np.stack([np.interp(f, frames, motion.root_translation[:, i]) for i in range(3)], axis=1)


def play(dance: str | Path | Motion, *, profile="op3", mode: str = DEFAULT_MODE, video: str | Path | None = None,
         gui: bool = False, beside: bool = False, fixed_base: bool = False, duration_s: float | None = None,
         faults=None, control_rate_hz: float | None = None, fidelity_every: int = 5,
         trace: str | Path | None = None, push=None, preview_s: float = PREVIEW_S) -> dict:
    """Play ``dance`` in the simulator and return the report (see the module docstring).

    ``trace``: write the per-tick trace there (``.npz``, :mod:`sim.trace`; also when Ctrl-C or an
    error ends the run, with the ticks played). ``push``: ``(time_s, impulse_ns)`` or a list of
    them: :meth:`~sim.simulator.Simulator.apply_push` (0.1 s) at the first tick at or after
    ``time_s`` of the dance. The report adds ``robot_lift_offs_s``: ``{"left": [...], "right":
    [...]}``, the times a foot's contact flag went off and stayed off for at least 0.1 s.
    ``preview_s``: how far ahead the retargeting sees the dance (:data:`robot.retarget.PREVIEW_S`;
    a live performance asks for the same and gets as much of it as the generator's announced
    beats reach; ``dance`` mode plans its steps and balance over it). In ``dance`` mode the report adds ``human_lift_offs_s`` (from the SMPL
    feet, :mod:`robot.steps`), ``steps`` (the lift-offs' F-measure at +-0.12 s) and
    ``dance_plan`` (steps planned and skipped, relaxed balance plans, IK failures).
    """
    from robot.retarget import direction_errors_deg
    from sim.sink import SimSink
    from sim.trace import lift_offs_s

    motion = dance if isinstance(dance, Motion) else load_dance(dance)
    pushes = _pushes(push)
    sink = SimSink(profile, mode=mode, gui=gui, video=video, beside=beside, fixed_base=fixed_base,
                   faults=faults, control_rate_hz=control_rate_hz, trace=trace or True)
    rate = sink.retargeter.control_rate_hz
    poses = resample(motion, rate, duration_s)
    root = resample_translation(motion, rate, len(poses))
    ahead = max(0, int(round(preview_s * rate)))
    fid: dict[str, list[float]] = {}
    scales = []
    with sink:
        for k, rot in enumerate(poses):
            while pushes and pushes[0][0] <= k / rate + 1e-9:
                sink.sim.apply_push(pushes.pop(0)[1])
            preview = list(zip(poses[k + 1:k + 1 + ahead], root[k + 1:k + 1 + ahead]))
            cmd = sink.send(rot, root[k], k / rate, preview)
            scales.append(sink.retargeter.last_balance_scale)
            if fidelity_every and k % fidelity_every == 0:
                for seg, e in direction_errors_deg(sink.retargeter, rot, cmd).items():
                    fid.setdefault(seg, []).append(e)
        m = sink.sim.metrics
        seconds = len(poses) / rate
        counters = sink.driver.counters
        bus_errors = counters.errors + sink.bus.bad_packets
        # joint-ticks: the human's angle outside the limits or not finite (the retargeter counts,
        # and holds the non-finite), the step cut by the driver's write path (the one clip)
        clamped = {"limit": sink.retargeter.out_of_limits, "velocity": counters.clamped_velocity,
                   "non_finite": sink.retargeter.non_finite}
    rows = sink.trace.arrays()
    seen = _leg_errors_seen(sink.retargeter, rows, fidelity_every)
    lift_offs = {side: lift_offs_s(rows["time_s"], rows["foot_contact"][:, i])
                 for i, side in enumerate(("left", "right"))}
    minutes = seconds / 60.0
    return {
        "dance": str(motion.meta.get("source", "")),
        "profile": sink.profile.name,
        "mode": mode,
        "seconds": round(seconds, 3),
        "falls": m.falls,
        "falls_per_min": m.falls / minutes,
        "self_collisions": m.self_collisions,
        "self_collisions_per_min": m.self_collisions / minutes,
        "collision_pairs": {" / ".join(k): v for k, v in m.collision_pairs.items()},
        "max_tilt_deg": m.max_tilt_deg,
        "tracking_rms_deg": m.tracking_rms_deg,
        "limit_violations": m.limit_violations,
        "velocity_violations": m.velocity_violations,
        "bus_errors": bus_errors,
        "direction_error_deg": {k: float(np.mean(v)) for k, v in fid.items()},
        "leg_error_seen_deg": {k: v for k, v in seen.items() if not k.startswith("upright")},
        "leg_floor_upright_deg": {k[len("upright_"):]: v for k, v in seen.items() if k.startswith("upright")},
        "balance_scale_mean": float(np.mean(scales)) if scales else math.nan,
        "robot_lift_offs_s": lift_offs,
        "clamped": clamped,
        **_dance_report(sink.retargeter, poses, root, rate, lift_offs),
    }


def _leg_errors_seen(retargeter, rows: dict, every: int) -> dict[str, float]:
    """:func:`robot.retarget.leg_errors_seen_deg` on every ``every``-th tick of the trace (the
    measured torso orientation and joint angles), averaged; empty when ``every`` is 0."""
    from robot.retarget import leg_errors_seen_deg
    from sim.imu import rotation_from_quat_xyzw

    out: dict[str, list[float]] = {}
    for k in range(0, len(rows["time_s"]), every) if every else ():
        e = leg_errors_seen_deg(retargeter, rows["smpl_rotations"][k], rows["measured_rad"][k],
                                rotation_from_quat_xyzw(rows["torso_quat_xyzw"][k]))
        for name, v in e.items():
            out.setdefault(name, []).append(v)
    return {k: float(np.mean(v)) for k, v in out.items()}


def _dance_report(retargeter, poses: np.ndarray, root: np.ndarray, rate: float, robot_lift_offs: dict) -> dict:
    """``dance`` mode's additions to the report: the human's lift-offs, the F-measure of the
    robot's against them, and what the step plan and the balance planner did."""
    from robot.steps import foot_contacts, lift_offs, step_f_measure

    dance = retargeter.dance
    if dance is None:
        return {}
    human = lift_offs(foot_contacts(poses, root, rate), rate)
    robot = [np.asarray(robot_lift_offs["left"]), np.asarray(robot_lift_offs["right"])]
    return {
        "human_lift_offs_s": {"left": human[0].round(3).tolist(), "right": human[1].round(3).tolist()},
        "steps": step_f_measure(human, robot),
        "dance_plan": {"steps_planned": dance.status.steps, "steps_skipped": dance.status.skipped,
                       "relaxed_plans": dance.planner.relaxed_count, "ik_failures": dance.wb.failures,
                       "imu_feedback": dance.has_imu},
    }


def _pushes(push) -> list[tuple[float, np.ndarray]]:
    """``play``'s ``push`` as a time-ordered list of ``(time_s, impulse (3,))``."""
    if push is None:
        return []
    items = [push] if len(push) == 2 and isinstance(push[0], (int, float, np.number)) else list(push)
    out = []
    for item in items:
        try:
            t, imp = float(item[0]), np.asarray(item[1], float)
        except (TypeError, ValueError, IndexError) as exc:
            raise ConfigError(f"push must be (time_s, impulse_ns (3,)) or a list of them, got {item!r}") from exc
        if not math.isfinite(t) or imp.shape != (3,) or not np.isfinite(imp).all():
            raise ConfigError(f"push must be (time_s, impulse_ns (3,)) with finite numbers, got {item!r}")
        out.append((t, imp))
    return sorted(out, key=lambda p: p[0])


def random_dance(seed: int, duration_s: float = 30.0, fps: float = 25.0) -> Motion:
    """A seeded random smooth dance: every axis-angle component of all 24 SMPL local rotations
    (the pelvis included) is a slow sine, no root translation.

    Component ``c`` of joint ``j`` is ``a sin(2 pi f t + phi)`` with amplitude ``a`` uniform in
    5..50 degrees, frequency ``f`` uniform in 0.1..0.5 Hz and phase ``phi`` uniform in 0..2 pi,
    each drawn independently from ``numpy.random.default_rng(seed)``.

    Parameters
    ----------
    seed : int
        The same seed gives the same dance.
    duration_s : float
        Length in seconds (``int(duration_s * fps)`` frames).
    fps : float
        Frame rate (frames per second).

    Returns
    -------
    Motion
        Rotations ``(T, 24, 3, 3)``, zero root translation ``(T, 3)``; ``meta["source"]`` names
        the seed, ``meta["amplitude_rad"]``, ``meta["frequency_hz"]`` and ``meta["phase_rad"]``
        ``(24, 3)`` hold the draws.
    """
    rng = np.random.default_rng(seed)
    amp = np.radians(rng.uniform(5.0, 50.0, (NUM_JOINTS, 3)))
    hz = rng.uniform(0.1, 0.5, (NUM_JOINTS, 3))
    phase = rng.uniform(0.0, 2 * np.pi, (NUM_JOINTS, 3))
    t = np.arange(int(duration_s * fps)) / fps
    aa = amp * np.sin(2 * np.pi * hz * t[:, None, None] + phase)
    return Motion(R.axis_angle_to_matrix(aa), np.zeros((len(t), 3)), fps,
                  meta={"source": f"random(seed={seed})", "style": "random", "amplitude_rad": amp,
                        "frequency_hz": hz, "phase_rad": phase})
