"""Pieces of the style recogniser's training: the GTZAN meter versions and the meter stage's weights."""

from __future__ import annotations

import numpy as np
import pytest

from mdot_live.beats.meter import METER_FEATURES
from mdot_live.beats.style_recogniser import FEATURES
from training import train_style as ts


def test_meter_versions_cut_one_beat_a_bar_and_splice_the_control():
    sr, period = 1000, 0.5
    t = 0.25 + period * np.arange(32)  # 8 bars of 4/4
    beats = np.stack([t, 1 + np.arange(32) % 4], axis=1)
    y = np.zeros(int(17 * sr), dtype=np.float32)
    for k, b in enumerate(t):
        y[int(b * sr)] = 1.0 + (k % 4 == 0)  # a click on each beat, louder on the downbeat
    v = ts.meter_versions(y, sr, beats, cut_beat=3)
    assert len(v["cut3"]) == pytest.approx(len(y) - 8 * period * sr, abs=8 * 10 + 2)  # one beat a bar (less fades)
    clicks = np.flatnonzero(v["cut3"] > 0.5)
    gaps = np.diff(clicks) / sr
    assert np.allclose(gaps, period, atol=0.02)  # still on the beat grid
    down = np.flatnonzero(v["cut3"] > 1.5)
    assert np.allclose(np.diff(down) / sr, 3 * period, atol=0.03)  # downbeats every 3 beats: 3/4
    assert len(v["ctrl4"]) == pytest.approx(len(y) - 2 * 4 * period * sr, abs=2 * 10 + 2)  # bars 3 and 6 cut out
    down = np.flatnonzero(v["ctrl4"] > 1.5)
    assert np.allclose(np.diff(down) / sr, 4 * period, atol=0.03)  # still 4/4


def test_meter_stage_weights_reproduce_the_two_class_lda():
    rng = np.random.default_rng(0)
    n, f = 120, len(FEATURES)
    X = rng.standard_normal((n, f)) * (1 + rng.random(f)) + rng.standard_normal(f)
    y = np.array(["waltz" if i % 3 else "rumba" for i in range(n)])
    X[y == "waltz", FEATURES.index("mfcc_3v4")] += 1.5
    song = np.array([f"s{i % 12}" for i in range(n)])
    mi = [FEATURES.index(m) for m in METER_FEATURES]
    meter = ts.MeterScore(mean=X[:, mi].mean(0), scale=X[:, mi].std(0), coef=rng.standard_normal(len(mi)), intercept=0.2)
    cols = ("meter_score", ts.FOLDED)
    w, b = ts.fit_meter_stage(X, y, song, meter=meter, cols=cols, shrink=0.3)
    D = np.stack([((X[:, mi] - meter.mean) / meter.scale) @ meter.coef + meter.intercept,
                  X[:, FEATURES.index(ts.FOLDED)]], axis=1)
    v, b0, m, sd = ts._lda2(D, y == "waltz", song, 0.3)
    z = (X - X.mean(0)) / (X.std(0) + 1e-6)
    assert z @ w + b == pytest.approx(((D - m) / sd) @ v + b0)
    assert np.mean((z @ w + b > 0) == (y == "waltz")) > 0.5
