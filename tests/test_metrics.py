"""Evaluation metrics on hand-made motions and feature sets with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import linalg

from mdot_live.core.errors import DataError
from mdot_live.core.motion import Motion
from mdot_live.core.skeleton import JOINT_INDEX, NUM_JOINTS, forward_kinematics
from training.evaluation import metrics as M

FPS = 25.0
PERIOD_FRAMES = 20  # one beat every 0.8 s (75 BPM)


def rest_positions(t: int) -> np.ndarray:
    rot = np.broadcast_to(np.eye(3), (t, NUM_JOINTS, 3, 3)).copy()
    pos, _ = forward_kinematics(rot, np.tile([0.0, 0.95, 0.0], (t, 1)))
    return pos


def pulsed_positions(n_beats: int = 30, shift_frames: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """All joints travel along x with speed c (1 - cos(2 pi (t - shift) / P)): zero speed, a strict
    minimum of the mean joint speed, exactly at each beat ``k P + shift``."""
    t = n_beats * PERIOD_FRAMES + 1
    frames = np.arange(t, dtype=np.float64)
    period_s = PERIOD_FRAMES / FPS
    ts = (frames - shift_frames) / FPS
    x = 0.5 * (ts - np.sin(2 * np.pi * ts / period_s) * period_s / (2 * np.pi))
    pos = rest_positions(t)
    pos[..., 0] += x[:, None]
    beats_s = np.arange(n_beats + 1) * period_s
    return pos, beats_s


def test_dance_beats_on_the_music_beats_score_one():
    pos, beats = pulsed_positions()
    db = M.dance_beats(pos, FPS)
    assert len(db) == len(beats) - 2  # interior beats; the ends are not local minima
    np.testing.assert_allclose(db, beats[1:-1], atol=1e-9)
    bm = M.beat_matching(db, beats)
    assert bm.ratio == 1.0 and bm.total == len(db)
    assert M.beat_align_score(db, beats) == pytest.approx(1.0)


def test_beat_matching_window_is_two_frames():
    beats = np.array([1.0, 2.0, 3.0])
    assert M.beat_matching(np.array([1.0 + 2 / FPS]), beats).ratio == 1.0
    assert M.beat_matching(np.array([1.0 + 3 / FPS]), beats).ratio == 0.0
    assert np.isnan(M.beat_matching(np.array([]), beats).ratio)


def test_nearest_distance_any_shape_and_order(rng):
    ref = rng.permutation(np.array([0.5, 1.0, 2.0, 4.0]))
    times = np.array([[0.0, 0.7, 0.8], [1.5, 3.1, 9.0]])
    want = np.array([[0.5, 0.2, 0.2], [0.5, 0.9, 5.0]])
    assert np.allclose(M.nearest_distance(times, ref), want, atol=1e-12)
    brute = np.abs(times[..., None] - ref).min(axis=-1)
    assert np.array_equal(M.nearest_distance(times, ref), brute)
    assert np.all(np.isinf(M.nearest_distance(times, np.array([]))))


def test_half_beat_shift_scores_no_better_than_chance():
    pos, beats = pulsed_positions(shift_frames=PERIOD_FRAMES / 2)
    db = M.dance_beats(pos, FPS)
    bm = M.beat_matching(db, beats)
    chance = M.beat_matching_chance(db, beats, n_phases=50)
    assert bm.ratio == 0.0
    # a uniform random phase lands within +-0.08 s of a dance beat with probability 0.16 / 0.8
    assert chance.ratio == pytest.approx(0.2, abs=0.03)
    assert M.beat_align_score(db, beats) < 0.01


def test_random_dance_beats_score_at_chance(rng):
    _, beats = pulsed_positions(n_beats=200)
    db = np.sort(rng.uniform(beats[0], beats[-1], 400))
    bm = M.beat_matching(db, beats)
    chance = M.beat_matching_chance(db, beats)
    assert chance.ratio == pytest.approx(0.2, abs=0.04)
    assert bm.ratio == pytest.approx(chance.ratio, abs=0.05)


def test_chance_is_deterministic_and_keeps_tempo_changes():
    beats = np.cumsum(np.r_[0.0, np.linspace(0.5, 0.7, 40)])
    db = beats[5:30] + 0.01
    a = M.beat_matching_chance(db, beats, seed=3)
    b = M.beat_matching_chance(db, beats, seed=3)
    assert a == b and a.ratio < 0.5
    with pytest.raises(DataError):
        M.beat_matching_chance(db, beats[:1])


def test_motion_beats_through_forward_kinematics_and_resampling():
    pos, beats = pulsed_positions(n_beats=10)
    t = pos.shape[0]
    rot = np.broadcast_to(np.eye(3), (t, NUM_JOINTS, 3, 3))
    motion = Motion(rot, pos[:, 0], FPS)
    np.testing.assert_allclose(M.dance_beats(M.joint_positions(motion), FPS), beats[1:-1], atol=1e-6)
    # the same motion at 50 fps comes back to 25 fps with the same frames
    fine = np.arange(2 * t - 1) / 2.0
    trans50 = np.stack([np.interp(fine, np.arange(t), pos[:, 0, k]) for k in range(3)], -1)
    m50 = Motion(np.broadcast_to(np.eye(3), (2 * t - 1, NUM_JOINTS, 3, 3)), trans50, 2 * FPS)
    back = M.resample_motion(m50, FPS)
    assert back.num_frames == t
    np.testing.assert_allclose(back.root_translation, motion.root_translation, atol=1e-5)


def test_smoothed_beats_for_beat_align_survive_jitter(rng):
    pos, beats = pulsed_positions()
    noisy = pos + rng.normal(0, 0.002, pos.shape)
    raw = M.dance_beats(noisy, FPS)
    smooth = M.dance_beats(noisy, FPS, smooth_s=M.BEAT_ALIGN_SMOOTH_S)
    assert len(raw) > len(smooth)
    assert M.beat_align_score(smooth, beats) > 0.8


def reference_fid(a, b):
    mu = a.mean(0) - b.mean(0)
    ca, cb = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    s = linalg.sqrtm(ca @ cb).real
    return mu @ mu + np.trace(ca + cb - 2 * s)


def test_frechet_distance_known_cases(rng):
    a = rng.normal(size=(500, 6))
    assert M.frechet_distance(a, a) == pytest.approx(0.0, abs=1e-8)
    shift = np.array([1.0, -2.0, 0.5, 0, 0, 3.0])
    assert M.frechet_distance(a, a + shift) == pytest.approx(shift @ shift, rel=1e-9)
    # isotropic covariances I and 4 I: Tr(I + 4I - 2 * 2I) = d
    z = rng.normal(size=(4000, 6))
    z = (z - z.mean(0)) @ np.linalg.inv(np.linalg.cholesky(np.cov(z, rowvar=False))).T
    assert M.frechet_distance(z, 2 * z) == pytest.approx(6.0, rel=1e-6)
    b = rng.normal(size=(300, 6)) @ rng.normal(size=(6, 6)) + 1.0
    assert M.frechet_distance(a, b) == pytest.approx(reference_fid(a, b), rel=1e-6)
    # fewer samples than dimensions: singular covariances stay finite
    assert np.isfinite(M.frechet_distance(a[:4], b[:3]))
    with pytest.raises(ValueError):
        M.frechet_distance(a[:, :3], b)


def test_standardize_uses_the_reference_statistics(rng):
    ref = rng.normal(3.0, 2.0, size=(1000, 4))
    ref[:, 3] = 7.0
    other = ref + 2.0
    r, o = M.standardize(ref, other)
    np.testing.assert_allclose(r[:, :3].mean(0), 0, atol=1e-9)
    np.testing.assert_allclose(r[:, :3].std(0), 1, atol=1e-9)
    np.testing.assert_allclose(o[:, :3].mean(0), 2.0 / ref[:, :3].std(0), atol=1e-9)
    np.testing.assert_allclose(o[:, 3], 2.0)


def test_mean_pairwise_distance_known_cases():
    same = np.tile([1.0, 2.0, 3.0], (20, 1))
    assert M.mean_pairwise_distance(same) == 0.0
    tri = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 4.0]])
    assert M.mean_pairwise_distance(tri) == pytest.approx((3 + 4 + 5) / 3)
    with pytest.raises(ValueError):
        M.mean_pairwise_distance(same[:1])


def test_kinetic_features_of_constant_velocity():
    t = 60
    pos = rest_positions(t)
    pos[..., 0] += 1.2 * np.arange(t)[:, None] / FPS
    pos[..., 1] += 0.4 * np.arange(t)[:, None] / FPS
    k = M.kinetic_features(pos, FPS).reshape(NUM_JOINTS, 3)
    np.testing.assert_allclose(k[:, 0], 0.5 * 1.2 ** 2, rtol=1e-9)
    np.testing.assert_allclose(k[:, 1], 0.5 * 0.4 ** 2, rtol=1e-9)
    np.testing.assert_allclose(k[:, 2], 0.0, atol=1e-9)


def test_geometric_features_of_rest_pose_and_raised_hand():
    pos = rest_positions(50)
    g = M.geometric_features(pos, FPS)
    assert g.shape == (len(M.GEOMETRIC_FEATURE_NAMES),)
    names = dict(zip(M.GEOMETRIC_FEATURE_NAMES, g))
    for k in ("l_hand_above_head", "l_knee_bent", "r_elbow_bent", "turning", "l_hand_fast", "lean_forward"):
        assert names[k] == 0.0, k
    assert names["hands_apart"] == 1.0  # T-pose: hands 1.55 m apart
    pos[25:, JOINT_INDEX["left_hand"], 1] = pos[0, JOINT_INDEX["head"], 1] + 0.3
    names = dict(zip(M.GEOMETRIC_FEATURE_NAMES, M.geometric_features(pos, FPS)))
    assert names["l_hand_above_head"] == pytest.approx(0.5)
    assert names["r_hand_above_head"] == 0.0


def test_foot_skating_static_and_sliding():
    pos = rest_positions(100)
    still = M.foot_skating(pos, FPS)
    assert still.contact_ratio == 1.0 and still.contact_speed_mps == pytest.approx(0.0, abs=1e-9)
    assert still.skating_ratio == 0.0
    slide = pos.copy()
    slide[..., 2] += 1.0 * np.arange(100)[:, None] / FPS  # whole body glides forward at 1 m/s
    s = M.foot_skating(slide, FPS)
    assert s.contact_speed_mps == pytest.approx(1.0, rel=1e-6) and s.skating_ratio == 1.0
    # a foot lifted 20 cm is not in contact
    lifted = pos.copy()
    lifted[:, [JOINT_INDEX["left_ankle"], JOINT_INDEX["left_foot"]], 1] += 0.2
    assert M.foot_skating(lifted, FPS).contact_ratio == pytest.approx(0.5)


def test_pfc_known_answer():
    pos = rest_positions(400)
    assert M.pfc_score(pos, FPS) == pytest.approx(0.0, abs=1e-12)
    amp, omega = 0.1, 2 * np.pi * 0.5
    ts = np.arange(400) / FPS  # 16 s = 8 periods
    sway = pos.copy()
    sway[..., 0] += amp * np.sin(omega * ts)[:, None]
    expected = (amp * omega / 30.0) ** 2 * 2 / (3 * np.pi) * 1e4  # mean |sin| cos^2 = 2 / (3 pi)
    assert M.pfc_score(sway, FPS) == pytest.approx(expected, rel=0.03)
    # the same sway with the feet planted: no penalty
    planted = sway.copy()
    for j in (*M.LEFT_FOOT, *M.RIGHT_FOOT):
        planted[:, j] = pos[:, j]
    assert M.pfc_score(planted, FPS) == pytest.approx(0.0, abs=1e-12)


def test_speed_accel_percentiles_constant_speed():
    pos = rest_positions(80)
    pos[..., 2] += 0.7 * np.arange(80)[:, None] / FPS
    speed, accel = M.speed_accel_percentiles([pos, pos], FPS)
    assert speed.shape == (3, NUM_JOINTS)
    np.testing.assert_allclose(speed, 0.7, rtol=1e-9)
    np.testing.assert_allclose(accel, 0.0, atol=1e-9)


def test_bad_shapes_raise_data_error():
    with pytest.raises(DataError):
        M.mean_joint_speed(np.zeros((2, 24, 3)))
    with pytest.raises(DataError):
        M.kinetic_features(np.zeros((10, 24)))
