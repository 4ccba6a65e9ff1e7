"""Re-timing: the warp moves accents onto beats, stays monotone and within its rate bounds."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from mdot_live.core import rotations as R
from training.data.retime import fit_warp, resample_motion_at


def _matched(times, beats, tol=2 / 25):
    d = np.abs(times[:, None] - beats[None, :]).min(axis=1)
    return float(np.mean(d <= tol + 1e-9))


def test_constant_offset_is_removed(rng):
    beats = np.arange(0.0, 40.0, 0.6)
    accents = beats[5:-5] + 0.27 + rng.normal(scale=0.01, size=beats[5:-5].size)
    assert _matched(accents, beats) < 0.1
    w = fit_warp(accents, beats, start_s=1.0, end_s=38.0)
    assert _matched(w(accents), beats) > 0.95
    r = w.rates()
    assert r.min() >= 0.9 - 1e-9 and r.max() <= 1.1 + 1e-9
    assert np.median(w.warped_s - w.raw_s) == pytest.approx(-0.27, abs=0.03)


def test_tempo_drift_is_followed_within_the_rate_bound(rng):
    beats = np.arange(0.0, 60.0, 0.5)
    accents = 3.0 + np.arange(100) * 0.5 * 1.03 + rng.normal(scale=0.01, size=100)  # 3 % slow dancer
    w = fit_warp(accents, beats, start_s=2.0, end_s=accents[-1] + 1.0, max_shift_s=2.0)
    assert _matched(w(accents), beats) > 0.9
    assert np.mean(w.rates()) == pytest.approx(1 / 1.03, abs=0.01)


def test_no_beats_or_no_accents_gives_identity():
    for a, b in ((np.array([1.0, 2.0]), np.zeros(0)), (np.zeros(0), np.array([1.0, 2.0]))):
        w = fit_warp(a, b, start_s=0.0, end_s=5.0)
        assert np.allclose(w.warped_s, w.raw_s)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), dev=st.sampled_from([0.05, 0.1]))
def test_warp_is_monotone_smooth_and_bounded_for_any_events(seed, dev):
    rng = np.random.default_rng(seed)
    beats = np.cumsum(rng.uniform(0.3, 0.9, size=60))
    accents = np.sort(rng.uniform(0, beats[-1], size=80))
    w = fit_warp(accents, beats, start_s=0.0, end_s=float(beats[-1]), max_rate_dev=dev)
    r = w.rates()
    assert r.min() >= 1 - dev - 1e-9 and r.max() <= 1 + dev + 1e-9
    assert np.all(np.diff(w.warped_s) > 0)
    t = np.linspace(0, beats[-1], 50)
    assert np.allclose(w.inverse(w(t)), t, atol=1e-6)
    assert np.abs(np.diff(r)).max() < 0.05  # smoothed slope: no jumps from bound to bound


def test_resample_motion_at_fractional_frames(rng):
    rot = R.axis_angle_to_matrix(rng.normal(size=(5, 24, 3)) * 0.5).astype(np.float32)
    trans = rng.normal(size=(5, 3)).astype(np.float32)
    r, t = resample_motion_at(rot, trans, np.array([0.0, 2.0, 2.5, 10.0]))
    assert np.allclose(r[0], rot[0], atol=1e-6) and np.allclose(r[1], rot[2], atol=1e-6)
    assert np.allclose(r[3], rot[4], atol=1e-6)  # clipped to the last frame
    mid = R.slerp_matrix(rot[2].astype(float), rot[3].astype(float), 0.5)
    assert np.allclose(r[2], mid, atol=1e-5)
    assert np.allclose(t[2], 0.5 * (trans[2] + trans[3]), atol=1e-6)
