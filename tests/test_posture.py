"""Keeping generated beats upright and near the floor (mdot_live.dance.posture) and its use in Generator."""

from __future__ import annotations

import numpy as np
import pytest

from mdot_live.core import rotations as R
from mdot_live.dance.posture import StylePosture, foot_height_m, root_tilt_deg, stabilise_beat
from mdot_live.core.skeleton import rest_offsets

K = 10


def _beat(tilt_deg: float, height_m: float = 1.0, seed: int = 0):
    """K poses: small random joint bends, the pelvis tilted ``tilt_deg`` about x at the end (linearly)."""
    rng = np.random.default_rng(seed)
    rot = R.axis_angle_to_matrix(rng.normal(scale=0.1, size=(K, 24, 3)))
    tilt = np.radians(np.linspace(0.0, tilt_deg, K))
    rot[:, 0] = R.axis_angle_to_matrix(np.stack([tilt, 0 * tilt, 0 * tilt], -1))
    trans = np.zeros((K, 3))
    trans[:, 1] = height_m
    return rot.astype(np.float32), trans.astype(np.float32)


def test_poses_leaning_beyond_the_limit_are_turned_back_onto_it():
    rot, trans = _beat(tilt_deg=180.0)  # ends upside down
    posture = StylePosture(foot_height_m=0.0, root_tilt_max_deg=30.0)
    out_r, out_t, _ = stabilise_beat(rot, trans, posture, grounding=0.0)
    tilt_in = np.linspace(0.0, 180.0, K)
    np.testing.assert_allclose(root_tilt_deg(out_r[:, 0]), np.minimum(tilt_in, 30.0), atol=0.01)
    turned = np.degrees(R.geodesic(out_r[:, 0].astype(np.float64), rot[:, 0].astype(np.float64)))
    np.testing.assert_allclose(turned, np.maximum(tilt_in - 30.0, 0.0), atol=0.05)  # the shortest turn
    np.testing.assert_allclose(out_r[:, 1:], rot[:, 1:])  # only the pelvis turns
    np.testing.assert_array_equal(out_t, trans)


def test_poses_inside_the_limits_are_left_alone_without_grounding():
    rot, trans = _beat(tilt_deg=20.0)
    out_r, out_t, _ = stabilise_beat(rot, trans, StylePosture(0.0, 30.0), grounding=0.0)
    np.testing.assert_allclose(out_r, rot, atol=1e-7)
    np.testing.assert_array_equal(out_t, trans)


def test_grounding_moves_the_mean_foot_height_by_its_share():
    rot, trans = _beat(tilt_deg=0.0, height_m=1.5)
    before = foot_height_m(rot.astype(np.float64), trans.astype(np.float64), rest_offsets())
    floor = 0.1
    _, out_t, _ = stabilise_beat(rot, trans, StylePosture(floor, 30.0), grounding=0.5)
    after = foot_height_m(rot.astype(np.float64), out_t.astype(np.float64), rest_offsets())
    shift = 0.5 * (floor - before.mean())
    np.testing.assert_allclose(after - before, shift * np.arange(1, K + 1) / K, atol=1e-5)
    np.testing.assert_array_equal(out_t[:, [0, 2]], trans[:, [0, 2]])


def test_generator_keeps_a_long_dance_upright_and_off_the_ceiling(tmp_path):
    """A deliberately unstable random model drifts away; with the posture facts it stays in range."""
    import torch

    from mdot_live.dance.checkpoint import checkpoint_from_model, save_checkpoint
    from mdot_live.dance.generator import Generator
    from test_checkpoint import small_checkpoint

    ckpt, model = small_checkpoint(seed=3)
    with torch.no_grad():
        model.out.weight.mul_(10.0)
        model.out.weight[24 * 6:] = 0.0
        model.out.bias[24 * 6 + 1] = 0.005  # the pelvis climbs 5 cm a beat
    seeds = {s: (p["rotations"], p["root_translation"]) for s, p in ckpt.normalization["seed_poses"].items()}
    stats = {s: {"beat_interval_s": 0.5, "foot_height_m": 0.05, "root_tilt_p99_deg": 35.0} for s in ckpt.styles}
    paths = {}
    for name, meta in (("plain", {}), ("stable", {"style_stats": stats})):
        paths[name] = save_checkpoint(tmp_path / f"{name}.pt", checkpoint_from_model(
            model, feature_config=ckpt.feature_config, styles=ckpt.styles, seed_poses=seeds, metadata=meta))
    rng = np.random.default_rng(0)
    music, dur = rng.normal(size=(60, 10, 53)).astype(np.float32), np.full(60, 0.5)
    tilt, feet = {}, {}
    for name, path in paths.items():
        gen = Generator.load(path)
        rot, trans = gen.generate_beats(music, dur, "waltz", seed=0)
        rot, trans = rot.reshape(-1, 24, 3, 3).astype(np.float64), trans.reshape(-1, 3).astype(np.float64)
        tilt[name] = root_tilt_deg(rot[:, 0])
        feet[name] = foot_height_m(rot, trans, gen.rest_offsets)
    last = slice(-10 * 20, None)  # the last 20 beats
    assert tilt["plain"].max() > 60.0 and feet["plain"][last].mean() > 2.0  # the model drifts
    assert tilt["stable"].max() < 35.0 + 1e-3
    assert abs(feet["stable"][last].mean() - 0.05) < 0.25  # steady climb, proportional pull: 0.15 m short
