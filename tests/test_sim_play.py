"""Dances through retarget -> driver -> virtual bus -> pybullet, the detectors, and safety."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest

from mdot_live.cli import main
from mdot_live.core.errors import BusError, DataError
from mdot_live.export.npz import save_npz
from robot.profile import load_profile
from robot.tables import HW_OVERLOAD, Reg
from sim.play import load_dance, play, resample, synthetic_dance
from sim.simulator import Simulator
from sim.sink import SimSink


def test_stable_mode_dance_is_tracked_without_falls_or_collisions():
    r = play(synthetic_dance(5.0, seed=0), mode="stable")
    assert r["seconds"] == pytest.approx(5.0)
    assert r["falls"] == 0 and r["self_collisions"] == 0
    assert r["limit_violations"] == 0 and r["velocity_violations"] == 0 and r["bus_errors"] == 0
    assert r["tracking_rms_deg"] < 3.0
    assert set(r["direction_error_deg"]) == {"upper_arm", "forearm", "thigh", "shank"}
    assert set(r["leg_error_seen_deg"]) == set(r["leg_floor_upright_deg"]) == {"thigh", "shank"}


def test_bioloid_profile_plays():
    r = play(synthetic_dance(2.0, seed=1), profile="bioloid_ax12", mode="upper")
    assert r["profile"] == "bioloid_ax12" and r["falls"] == 0 and r["tracking_rms_deg"] < 3.0


def test_cli_play_writes_report_and_gif(tmp_path):
    dance = save_npz(tmp_path / "d.npz", synthetic_dance(3.0, seed=2))
    rep, gif = tmp_path / "r.json", tmp_path / "v.gif"
    assert main(["sim", "play", str(dance), "--seconds", "1.2", "--video", str(gif), "--beside",
                 "--report", str(rep), "--mode", "upper"]) == 0
    report = json.loads(rep.read_text())
    for key in ("falls", "seconds", "tracking_rms_deg", "limit_violations", "velocity_violations",
                "self_collisions", "bus_errors"):
        assert key in report
    import imageio.v2 as imageio

    frames = imageio.mimread(gif)
    assert len(frames) >= 25 and frames[0].shape[:2] == (360, 960)     # robot 640 x 360 | SMPL figure


def test_prepared_cache_format_and_bad_files(tmp_path):
    m = synthetic_dance(1.0, fps=25.0)
    p = tmp_path / "DANCE_W_1.npz"
    np.savez(p, rotations=m.rotations, root_translation=m.root_translation, fps=25, style="waltz")
    back = load_dance(p)
    assert back.num_frames == 25 and back.meta["style"] == "waltz"
    assert resample(back, 50.0).shape == (50, 24, 3, 3)
    with pytest.raises(DataError, match="nope.npz"):
        load_dance(tmp_path / "nope.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(DataError, match=r"junk.npz: not an .npz file \(not a zip archive\)$"):
        load_dance(tmp_path / "junk.npz")
    np.savez(tmp_path / "half.npz", rotations=m.rotations)
    with pytest.raises(DataError, match="half.npz: missing key.s. root_translation, fps"):
        load_dance(tmp_path / "half.npz")
    rot = m.rotations.copy()
    rot[10, 5] = np.nan                                  # as load_npz refuses for AIST++ files
    np.savez(tmp_path / "nan.npz", rotations=rot, root_translation=m.root_translation, fps=25)
    with pytest.raises(DataError, match="nan.npz: contains NaN"):
        load_dance(tmp_path / "nan.npz")


def test_self_collision_and_fall_detectors_fire():
    prof = load_profile("op3")
    sim = Simulator(prof, fixed_base=True)
    goal = prof.rest_pose_rad()
    goal[prof.index("l_sho_roll")] = math.radians(-30)     # inward: beyond the profile, inside the URDF
    sim.goal = goal
    for k in range(1, 40):
        sim.step_until(k * 0.02, 0.02)
    assert sim.metrics.self_collisions >= 1
    assert any("torso" in pair for pair in sim.metrics.collision_pairs)
    sim.close()
    sim = Simulator(prof)
    goal = prof.rest_pose_rad()
    for j in ("l_hip_pitch", "r_hip_pitch"):
        goal[prof.index(j)] = math.radians(-90)
    sim.goal = goal
    for k in range(1, 100):
        sim.step_until(k * 0.02, 0.02)
    assert sim.metrics.falls >= 1
    sim.close()


def test_hardware_error_mid_dance_stops_safely():
    poses = resample(synthetic_dance(3.0, seed=3), 50.0)
    sink = SimSink("op3", mode="stable")
    with pytest.raises(BusError, match=r"hardware error on servo l_knee \(ID 14\)"):
        with sink:
            for k, rot in enumerate(poses):
                if k == 40:
                    sink.bus.servo(14).inject_hardware_error(HW_OVERLOAD)
                sink.send(rot, None, k / 50.0)
    assert not any(s.torque_on for s in sink.bus.servos)


def test_ctrl_c_eases_to_rest_then_torque_off():
    poses = resample(synthetic_dance(2.0, seed=4), 50.0)
    sink = SimSink("op3", mode="upper")
    with pytest.raises(KeyboardInterrupt):
        with sink:
            for k, rot in enumerate(poses):
                if k == 30:
                    raise KeyboardInterrupt
                sink.send(rot, None, k / 50.0)
    prof = sink.profile
    goals = prof.to_rad([sink.bus.servo(i).get(Reg.GOAL_POSITION) for i in prof.ids])
    np.testing.assert_allclose(goals, prof.rest_pose_rad(), atol=2e-3)
    assert not any(s.torque_on for s in sink.bus.servos)


def test_unmodified_driver_over_a_pty_tracks_the_simulator():
    """`mdot sim-bus --pybullet` in its own process; the driver streams in real time to its pty."""
    from robot.dynamixel import DynamixelDriver
    from robot.sink import RobotSink

    proc = subprocess.Popen([sys.executable, "-m", "mdot_live.cli", "sim-bus", "--profile", "op3", "--pybullet",
                             "--seconds", "60"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/")
        poses = resample(synthetic_dance(4.0, seed=5), 50.0)
        errors = []
        prof = load_profile("op3")
        with RobotSink(prof, driver=DynamixelDriver(prof, port=path, retries=5)) as sink:
            d, prev, t0 = sink.driver, None, time.monotonic()
            for k, rot in enumerate(poses):
                cmd = sink.send(rot, None, k / 50.0)
                if d._tick % (2 * d.state_every) == 0 and prev is not None:   # ticks that read positions
                    errors.append(d.state.position_rad - prev)   # simulated, one tick after the command
                prev = cmd
                time.sleep(max(0.0, t0 + (k + 1) / 50.0 - time.monotonic()))
        rms = math.degrees(math.sqrt(np.mean(np.square(errors))))
        assert len(errors) >= 15 and rms < 3.0, rms
    finally:
        proc.terminate()
        proc.wait(timeout=10)
