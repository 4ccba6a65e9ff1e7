"""Play a dance through retarget -> driver -> virtual bus -> pybullet, and measure it.

:func:`play` takes a recorded or generated dance (AIST++-style ``.npz``, a prepared-cache
``.npz`` with ``rotations``/``root_translation``/``fps``, or a :class:`~mdot_live.motion.Motion`),
resamples it to the control rate (slerp), streams it through :class:`sim.sink.SimSink` and
returns the report: ``falls``, ``seconds``, ``tracking_rms_deg``, ``limit_violations``,
``velocity_violations``, ``self_collisions``, ``bus_errors`` (plus per-minute rates, the
colliding link pairs, and the human-robot direction errors). :func:`synthetic_dance` builds
test dances (arm waves, knee bends, torso sway) from known rotations.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mdot_live import rotations as R
from mdot_live.errors import DataError
from mdot_live.motion import Motion, motion_from_aist, read_npz
from mdot_live.skeleton import JOINT_INDEX, NUM_JOINTS


def load_dance(path: str | Path) -> Motion:
    """A dance file: prepared cache (``rotations`` key) or AIST++ keys (``smpl_poses``)."""
    path = Path(path)
    data = read_npz(path, "dance")
    if "rotations" not in data:
        return motion_from_aist(data, path)
    missing = [k for k in ("root_translation", "fps") if k not in data]
    if missing:
        raise DataError(f"{path}: missing key(s) {', '.join(missing)} (a prepared sequence has rotations, "
                        "root_translation, fps)")
    if not (np.isfinite(data["rotations"]).all() and np.isfinite(data["root_translation"]).all()):
        raise DataError(f"{path}: contains NaN or infinite values")
    return Motion(data["rotations"], data["root_translation"], float(data["fps"]),
                  meta={"source": str(path), "style": str(data["style"]) if "style" in data else ""})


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


def play(dance: str | Path | Motion, *, profile="op3", mode: str = "stable", video: str | Path | None = None,
         gui: bool = False, beside: bool = False, fixed_base: bool = False, duration_s: float | None = None,
         faults=None, control_rate_hz: float | None = None, fidelity_every: int = 5) -> dict:
    """Play ``dance`` in the simulator and return the report (see the module docstring)."""
    from robot.retarget import direction_errors_deg
    from sim.sink import SimSink

    motion = dance if isinstance(dance, Motion) else load_dance(dance)
    sink = SimSink(profile, mode=mode, gui=gui, video=video, beside=beside, fixed_base=fixed_base,
                   faults=faults, control_rate_hz=control_rate_hz)
    rate = sink.retargeter.control_rate_hz
    poses = resample(motion, rate, duration_s)
    fid: dict[str, list[float]] = {}
    scales = []
    with sink:
        for k, rot in enumerate(poses):
            cmd = sink.send(rot, None, k / rate)
            scales.append(sink.retargeter.last_balance_scale)
            if fidelity_every and k % fidelity_every == 0:
                for seg, e in direction_errors_deg(sink.retargeter, rot, cmd).items():
                    fid.setdefault(seg, []).append(e)
        m = sink.sim.metrics
        seconds = len(poses) / rate
        counters = sink.driver.counters
        bus_errors = counters.errors + sink.bus.bad_packets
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
        "balance_scale_mean": float(np.mean(scales)) if scales else math.nan,
    }
