"""IK: FK(IK(x)) on synthetic motions with known rotations, side detection, and one real sequence."""

from __future__ import annotations

import numpy as np
import pytest

from mdot_live.core import rotations as R
from mdot_live.core.errors import DataError
from mdot_live.core.skeleton import JOINT_INDEX as J, forward_kinematics
from training.data import ik

T = 40


def _hinge(angle_rad: np.ndarray, axis) -> np.ndarray:
    return R.axis_angle_to_matrix(np.asarray(axis, float)[None] * angle_rad[:, None])


def _swing(rng, n: int, rest_dir: np.ndarray, max_deg: float) -> np.ndarray:
    """Random rotations without twist about ``rest_dir`` (as the IK's aiming produces)."""
    d = rest_dir / np.linalg.norm(rest_dir)
    perp = np.cross(d, rng.normal(size=(n, 3)))
    perp /= np.linalg.norm(perp, axis=-1, keepdims=True)
    return R.axis_angle_to_matrix(perp * np.radians(rng.uniform(0, max_deg, size=(n, 1))))


def _smooth(rng, n: int, *shape: int) -> np.ndarray:
    """A smooth random signal ``(n, *shape)`` in about [-1, 1] (three harmonics over the clip)."""
    t = np.linspace(0, 1, n)[:, None]
    size = int(np.prod(shape)) if shape else 1
    out = sum(rng.normal(size=size) * np.sin(2 * np.pi * (k + 1) * t + rng.uniform(0, 2 * np.pi, size)) / (k + 1)
              for k in range(3))
    return (out / 1.5).reshape(n, *shape)


def model_pose(rng, n: int = T, spine_deg: float = 0.0):
    """A smooth random motion inside the IK's model: hinged knees/elbows, twist-only wrists,
    swing-only neck (the IK keeps hinge axes continuous in time, as real motion is)."""
    from mdot_live.core.skeleton import rest_offsets

    off = rest_offsets()
    rot = np.broadcast_to(np.eye(3), (n, 24, 3, 3)).copy()
    yaw = R.axis_angle_to_matrix(np.array([0.0, 1.0, 0.0]) * np.pi * _smooth(rng, n, 1))
    rot[:, 0] = yaw @ R.axis_angle_to_matrix(0.25 * _smooth(rng, n, 3))  # upright dancers
    if spine_deg:
        q = R.axis_angle_to_matrix(np.radians(spine_deg) * _smooth(rng, n, 3) / 3)
        for j in ("spine1", "spine2", "spine3"):
            rot[:, J[j]] = q
    for side in ("left", "right"):
        rot[:, J[f"{side}_hip"]] = R.axis_angle_to_matrix(0.35 * _smooth(rng, n, 3))
        rot[:, J[f"{side}_knee"]] = _hinge(np.radians(45 + 25 * np.clip(_smooth(rng, n), -1, 1)), [1, 0, 0])
        rot[:, J[f"{side}_ankle"]] = R.axis_angle_to_matrix(0.3 * _smooth(rng, n, 3))
        rot[:, J[f"{side}_shoulder"]] = R.axis_angle_to_matrix(0.8 * _smooth(rng, n, 3))
        elbow = np.radians(75 + 55 * np.clip(_smooth(rng, n), -1, 1))
        rot[:, J[f"{side}_elbow"]] = _hinge(elbow, [0, -1 if side == "left" else 1, 0])
        twist = _smooth(rng, n)
        twist -= np.arctan2(np.sin(twist).mean(), np.cos(twist).mean())  # zero circular mean
        axis = off[J[f"{side}_wrist"]] / np.linalg.norm(off[J[f"{side}_wrist"]])
        rot[:, J[f"{side}_wrist"]] = R.axis_angle_to_matrix(axis[None] * twist[:, None])
    rot[:, J["neck"]] = _swing(rng, n, off[J["head"]], 40)
    trans = rng.normal(size=(n, 3)) * [1.0, 0.05, 1.0] + [0, 0.95, 0]
    return rot, trans


MODEL_EXACT = ("pelvis", "spine1", "spine2", "spine3", "neck", "left_collar", "right_collar", "head",
               "left_foot", "right_foot", "left_hand", "right_hand")


@pytest.mark.parametrize("left_is_chain_a", [False, True])
def test_fk_of_ik_reproduces_the_motion(rng, left_is_chain_a):
    """FK(IK(points of FK(x))) == FK(x): every joint the points observe, exactly."""
    rot, trans = model_pose(rng)
    pts = ik.synthesize_points(rot, trans, left_is_chain_a=left_is_chain_a)
    fit = ik.fit_points(pts)
    assert fit.point_map.left_is_chain_a == left_is_chain_a
    assert fit.scale == pytest.approx(1.0, abs=1e-9)
    pos, _ = forward_kinematics(rot, trans)
    observed = sorted(ik.observed_joints(pts / 100.0, fit.point_map))
    assert np.abs(fit.positions_m[:, observed] - pos[:, observed]).max() < 1e-5
    assert np.allclose(fit.root_translation, trans, atol=1e-5)
    assert fit.bone_error_max_deg < 1e-3 and fit.mpjpe_cm < 1e-3
    # Rotations the points fix completely come back exactly; hinge joints carry the same bend
    # (their twist split between hip/knee or shoulder/elbow follows the IK's bend-plane convention).
    err = np.degrees(R.geodesic(fit.rotations.astype(np.float64), rot))
    for name in MODEL_EXACT:
        assert err[:, J[name]].max() < 1e-2, name
    for side in ("left", "right"):
        for joint in ("knee", "elbow"):
            true_bend = np.degrees(np.arccos(np.clip((np.trace(rot[:, J[f"{side}_{joint}"]], axis1=1, axis2=2) - 1) / 2, -1, 1)))
            fit_bend = np.degrees(np.arccos(np.clip((np.trace(fit.rotations[:, J[f"{side}_{joint}"]].astype(float), axis1=1, axis2=2) - 1) / 2, -1, 1)))
            assert np.abs(fit_bend - true_bend).max() < 12.0, f"{side}_{joint}"


def test_ik_bones_match_observed_directions_for_any_pose(rng):
    """Outside the model (bent spine, random scale, noisy points) every observed limb bone still matches."""
    rot, trans = model_pose(rng, spine_deg=40.0)
    pts = ik.synthesize_points(rot, trans) * 1.07 + rng.normal(scale=1.0, size=(T, 23, 3))  # cm noise
    fit = ik.fit_points(pts)
    limb = [v for k, v in fit.bone_errors_deg.items() if k.startswith(("left_", "right_"))]
    assert max(v.max() for v in limb) < 1e-3
    assert fit.scale == pytest.approx(1.07, abs=0.02)
    assert fit.mpjpe_cm < 4.0
    assert np.isfinite(fit.rotations).all()
    det = np.linalg.det(fit.rotations.astype(np.float64))
    assert np.allclose(det, 1.0, atol=1e-4)


def test_ik_is_invariant_to_yaw_and_travel(rng):
    rot, trans = model_pose(rng)
    pts = ik.synthesize_points(rot, trans)
    yaw = R.axis_angle_to_matrix(np.array([0.0, 1.3, 0.0]))
    moved = pts @ yaw.T + np.array([250.0, 0.0, -400.0])
    a, b = ik.fit_points(pts), ik.fit_points(moved)
    assert np.allclose(a.rotations[:, 1:], b.rotations[:, 1:], atol=1e-4)
    assert np.allclose(yaw @ a.rotations[:, 0].astype(np.float64), b.rotations[:, 0], atol=1e-4)


def test_detect_sides_refuses_ambiguous_geometry(rng):
    rot, trans = model_pose(rng)
    pts = ik.synthesize_points(rot, trans)
    half = pts.copy()
    sw = [(ik.CHAIN_A[k], ik.CHAIN_B[k]) for k in ("hip", "knee", "ankle", "heel", "toe")]
    for a, b in sw:
        half[: T // 2, [a, b]] = half[: T // 2, [b, a]]
    with pytest.raises(DataError, match="left from right"):
        ik.detect_sides(half, name="DANCE_X")


def test_fit_rejects_bad_input():
    with pytest.raises(DataError, match="shape"):
        ik.fit_points(np.zeros((5, 22, 3)))
    bad = np.zeros((5, 23, 3))
    bad[2, 3, 1] = np.nan
    with pytest.raises(DataError, match="NaN"):
        ik.fit_points(bad)


def test_canonical_lengths_reproduce_the_measurements():
    means = {"thigh": 0.48, "shin": 0.33, "foot": 0.17, "upper_arm": 0.3, "forearm": 0.25, "hip_width": 0.21,
             "shoulder_width": 0.29, "trunk": 0.45, "head": 0.18}
    from mdot_live.core.skeleton import offsets_from_lengths

    off = offsets_from_lengths(ik.canonical_lengths_from_measurements(means))
    pos, _ = forward_kinematics(np.broadcast_to(np.eye(3), (1, 24, 3, 3)).copy(), offsets=off)
    pts = ik.synthesize_points(np.broadcast_to(np.eye(3), (1, 24, 3, 3)).copy(), np.zeros((1, 3)), offsets=off)
    seg = ik.measure_segments(pts / 100.0, ik.detect_sides(pts))
    for k, v in means.items():
        assert seg[k].mean() == pytest.approx(v, abs=1e-9), k


def test_real_sequence_fit(dance_dataset):
    from training.data.dataset import load_sequence

    seq = load_sequence(dance_dataset / "DANCE_W_22")
    fit = ik.fit_points(seq.points_cm[:250], name=seq.name)
    assert not fit.point_map.left_is_chain_a and fit.point_map.vote > 0.95  # chain B (12-21) is the left
    limb = [v for k, v in fit.bone_errors_deg.items() if k.startswith(("left_", "right_"))]
    assert np.mean([v.mean() for v in limb]) < 1.0
    assert fit.mpjpe_cm < 4.0


def test_hinge_axes_stay_continuous_on_latin_legs(dance_dataset):
    """Rumba's straight and hyperextended knees once flipped the hips by half turns (49 jumps of
    more than 45 deg in one frame over these 700 frames' legs); now a handful remain."""
    from training.data.dataset import load_sequence

    fit = ik.fit_points(load_sequence(dance_dataset / "DANCE_R_5").points_cm[:700])
    step = np.degrees(R.geodesic(fit.rotations[1:].astype(np.float64), fit.rotations[:-1].astype(np.float64)))
    legs = [J[f"{s}_{j}"] for s in ("left", "right") for j in ("hip", "knee", "ankle")]
    assert (step[:, legs] > 45).sum() <= 8


def test_main_prints_the_lengths_of_a_dataset(tmp_path, capsys):
    """``python -m training.data.ik DATA_DIR`` on two rest-pose sequences of a known skeleton prints
    the bone lengths that skeleton was built from."""
    from mdot_live.core.skeleton import offsets_from_lengths
    from training.data.dataset import write_sequence

    means = {"thigh": 0.48, "shin": 0.33, "foot": 0.17, "upper_arm": 0.3, "forearm": 0.25, "hip_width": 0.21,
             "shoulder_width": 0.29, "trunk": 0.45, "head": 0.18}
    lengths = ik.canonical_lengths_from_measurements(means)
    rest = np.broadcast_to(np.eye(3), (6, 24, 3, 3)).copy()
    pts = ik.synthesize_points(rest, np.tile([0.0, 0.95, 0.0], (6, 1)), offsets=offsets_from_lengths(lengths))
    for name in ("DANCE_W_1", "DANCE_R_2"):
        write_sequence(tmp_path / name, pts)
    assert ik.main([str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("segment means (m): {") and "'thigh': 0.48" in out[0]
    printed = out[1].removeprefix("CANONICAL_BONE_LENGTHS_M = np.array([").removesuffix("])")
    assert np.allclose([float(x) for x in printed.split(", ")], lengths, atol=1e-4)


def test_main_help_and_one_error_line(tmp_path):
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "training.data.ik", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.startswith("usage: python -m training.data.ik [-h] data")
    out = subprocess.run([sys.executable, "-m", "training.data.ik", str(tmp_path / "none")], capture_output=True, text=True)
    assert out.returncode == 1
    assert out.stderr.strip() == f"python -m training.data.ik: error: {tmp_path / 'none'}: dataset folder not found"
