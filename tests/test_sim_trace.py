"""Simulator snapshots, pushes, per-tick traces (``mdot sim play --trace``) and lift-off times."""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest

from mdot_live.cli import main
from mdot_live.core.errors import ConfigError
from mdot_live.export.npz import save_npz
from robot.profile import load_profile
from sim.play import play, synthetic_dance
from sim.simulator import Simulator
from sim.sink import SimSink
from sim.trace import TRACE_KEYS, lift_offs_s, load_trace


@pytest.fixture(scope="module")
def op3():
    return load_profile("op3")


def standing(profile, seconds: float = 0.5) -> Simulator:
    sim = Simulator(profile)
    for k in range(1, int(seconds * 50) + 1):
        sim.step_until(k * 0.02, 0.02)
    return sim


def test_snapshot_of_the_standing_robot(op3):
    sim = Simulator(op3)
    assert not sim.snapshot()["foot_contact"].any()      # placed 0.5 mm above the plane, not stepped yet
    for k in range(1, 26):
        sim.step_until(k * 0.02, 0.02)
    s = sim.snapshot()
    assert s["torso_pos"].shape == (3,) and s["torso_quat_xyzw"].shape == (4,) and s["com"].shape == (3,)
    assert s["sole_centers"].shape == (2, 3) and s["foot_contact"].dtype == bool
    assert s["foot_contact"].all()
    tilt = math.degrees(2 * math.acos(min(1.0, abs(s["torso_quat_xyzw"][3]))))
    assert tilt < 2.0
    left, right = s["sole_centers"]
    assert abs(left[2]) < 2e-3 and abs(right[2]) < 2e-3          # soles on the ground
    assert left[1] > 0.02 and right[1] < -0.02                   # left is +y
    assert right[1] < s["com"][1] < left[1]                      # the centre of mass between the soles ...
    assert abs(s["com"][0] - (left[0] + right[0]) / 2) < 0.03    # ... over them (the feet are 0.12 m long)
    assert 0.1 < s["com"][2] < s["torso_pos"][2]
    # the same numbers from the URDF's own kinematics at the simulated joints
    q = dict(zip(op3.joint_names, sim.joint_state()[0]))
    rot = np.array(pb.getMatrixFromQuaternion(s["torso_quat_xyzw"].tolist())).reshape(3, 3)
    frames = sim.kin.forward(q, base_pos=s["torso_pos"], base_rot=rot)
    np.testing.assert_allclose(s["com"], sim.kin.center_of_mass(frames), atol=1e-4)
    np.testing.assert_allclose(left, sim.kin.sole_corners(frames, "l_foot").mean(axis=0), atol=1e-4)
    np.testing.assert_allclose(right, sim.kin.sole_corners(frames, "r_foot").mean(axis=0), atol=1e-4)
    sim.close()


@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (0.0, -1.0, 0.0)])
def test_a_push_moves_the_torso_its_way(op3, direction):
    sim = standing(op3)
    start = sim.snapshot()["torso_pos"]
    d = np.array(direction)
    sim.apply_push(0.8 * d, 0.1)
    along = []
    for k in range(26, 36):                        # the 0.2 s after the push began (then it rocks back)
        sim.step_until(k * 0.02, 0.02)
        along.append((sim.snapshot()["torso_pos"] - start) @ d)
    assert max(along) > 0.01 and min(along) > -0.001, along
    assert not sim._pushes                        # all of it delivered within its 0.1 s
    sim.close()


def test_push_arguments_are_checked(op3):
    sim = Simulator(op3)
    with pytest.raises(ConfigError, match="3 finite numbers"):
        sim.apply_push([1.0, 0.0])
    with pytest.raises(ConfigError, match="above 0 s"):
        sim.apply_push([1.0, 0.0, 0.0], 0.0)
    sim.close()
    with pytest.raises(ConfigError, match="push must be"):
        play(synthetic_dance(0.2), push=(0.1, [1.0, 2.0]))


def test_trace_keys_shapes_and_a_lateral_push_lifting_the_far_foot(tmp_path):
    path = tmp_path / "trace.npz"
    r = play(synthetic_dance(2.0, seed=0, energy=0.0), mode="stable", trace=path, push=(0.5, [0.0, 1.0, 0.0]),
             fidelity_every=0)
    tr = load_trace(path)
    assert set(TRACE_KEYS) <= set(tr)
    t, j = 100, 20
    shapes = {"time_s": (t,), "commanded_rad": (t, j), "measured_rad": (t, j), "joint_names": (j,),
              "torso_pos": (t, 3), "torso_quat_xyzw": (t, 4), "sole_centers": (t, 2, 3), "foot_contact": (t, 2),
              "com": (t, 3), "smpl_rotations": (t, 24, 3, 3)}
    for key, shape in shapes.items():
        assert tr[key].shape == shape, key
    assert tr["foot_contact"].dtype == bool and tr["time_s"].dtype == np.float64
    assert tr["measured_rad"].dtype == np.float64 and tr["joint_names"].dtype.kind == "U"
    assert list(tr["joint_names"]) == load_profile("op3").joint_names
    np.testing.assert_allclose(tr["time_s"], np.arange(t) / 50.0)
    assert tr["fps"] == tr["control_rate_hz"] == 50.0 and tr["mode"] == "stable" and tr["profile"] == "op3"
    assert tr["foot_contact"][5:25].all()     # standing until the push (the first ticks settle from the rest pose)
    assert np.abs(tr["measured_rad"] - tr["commanded_rad"]).max() < math.radians(5)
    # pushed towards its left (+y), the robot rocks onto its left foot: the right one lifts first
    assert r["robot_lift_offs_s"]["right"] and 0.5 < r["robot_lift_offs_s"]["right"][0] < 0.7
    assert not any(0.5 < s < r["robot_lift_offs_s"]["right"][0] for s in r["robot_lift_offs_s"]["left"])
    assert tr["torso_pos"][25:40, 1].max() > tr["torso_pos"][24, 1] + 0.01


def test_standing_dance_has_no_lift_off():
    r = play(synthetic_dance(1.0, seed=0, energy=0.3), mode="stable", fidelity_every=0)
    assert r["robot_lift_offs_s"] == {"left": [], "right": []}


def test_lift_offs_need_a_tenth_of_a_second_off():
    t = np.arange(40) * 0.02
    c = np.ones(40, bool)
    c[5:8] = False              # 0.06 s: a skim, not a lift-off
    c[10:16] = False            # 0.12 s
    c[35:] = False              # open at the end, 5 rows = 0.10 s with the last row's own
    assert lift_offs_s(t, c) == pytest.approx([0.2, 0.7])
    c[:3] = False               # off from the start: the foot was never down there
    assert lift_offs_s(t, c) == pytest.approx([0.2, 0.7])
    assert lift_offs_s(t, c, min_off_s=0.05) == pytest.approx([0.1, 0.2, 0.7])


def test_ctrl_c_still_writes_the_ticks_played_atomically(tmp_path, monkeypatch):
    path = tmp_path / "trace.npz"
    send = SimSink.send

    def interrupted(self, *args, **kwargs):
        if len(self.trace) == 30:
            raise KeyboardInterrupt
        return send(self, *args, **kwargs)

    monkeypatch.setattr(SimSink, "send", interrupted)
    with pytest.raises(KeyboardInterrupt):
        play(synthetic_dance(2.0), mode="upper", trace=path, fidelity_every=0)
    tr = load_trace(path)
    assert tr["time_s"].shape == (30,) and tr["commanded_rad"].shape == (30, 20)
    assert [p.name for p in tmp_path.iterdir()] == ["trace.npz"]      # no temporary file left


def test_a_failed_write_leaves_the_old_file_and_no_part(tmp_path, monkeypatch):
    path = tmp_path / "trace.npz"
    play(synthetic_dance(0.3), mode="upper", trace=path, fidelity_every=0)
    before = path.read_bytes()

    def crash(fh, **arrays):
        fh.write(b"PK half a zip")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez", crash)
    with pytest.raises(Exception, match="cannot write the trace .*trace.npz: .*No space left"):
        play(synthetic_dance(0.3), mode="upper", trace=path, fidelity_every=0)
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["trace.npz"]


def test_cli_play_trace(tmp_path):
    dance = save_npz(tmp_path / "d.npz", synthetic_dance(1.0, seed=2))
    trace = tmp_path / "out" / "t.npz"
    assert main(["sim", "play", str(dance), "--mode", "upper", "--trace", str(trace)]) == 0
    assert load_trace(trace)["time_s"].shape == (50,)
    assert main(["sim", "play", str(dance), "--trace", str(tmp_path / "t.json")]) != 0
