"""Pieces of the style recogniser's training: the GTZAN meter versions and the meter stage's weights."""

from __future__ import annotations

import numpy as np
import pytest

from mdot_live.beats.meter import METER_FEATURES
from mdot_live.beats.style_recogniser import FEATURES
from training import style_data as sd
from training import train_style as ts


def test_meter_versions_cut_one_beat_a_bar_and_splice_the_control():
    sr, period = 1000, 0.5
    t = 0.25 + period * np.arange(32)  # 8 bars of 4/4
    beats = np.stack([t, 1 + np.arange(32) % 4], axis=1)
    y = np.zeros(int(17 * sr), dtype=np.float32)
    for k, b in enumerate(t):
        y[int(b * sr)] = 1.0 + (k % 4 == 0)  # a click on each beat, louder on the downbeat
    v = sd.meter_versions(y, sr, beats, cut_beat=3)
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
    v, b0, m, spread = ts._lda2(D, y == "waltz", song, 0.3)
    z = (X - X.mean(0)) / (X.std(0) + 1e-6)
    assert z @ w + b == pytest.approx(((D - m) / spread) @ v + b0)
    assert np.mean((z @ w + b > 0) == (y == "waltz")) > 0.5


def _filed(tmp_path, names=("A", "B", "C"), copies=2) -> dict:
    """Examples as build_examples files them: each song's windows (2 of the original, then 2 of each copy),
    items the song's audio file (its bytes stand for the recording) or a copy of it."""
    from training.folds import copy_item

    out = {}
    for n in names:
        audio = tmp_path / f"{n}.mp3"
        audio.write_bytes(f"music {n}".encode())
        items = [str(audio)] * 2 + [copy_item(audio, k) for k in range(copies) for _ in range(2)]
        out[n] = [{"x": np.zeros((3, len(FEATURES))), "item": it} for it in items]
    return out


def test_a_songs_augmented_copies_never_train_a_fold_that_scores_it(tmp_path):
    from mdot_live.core.errors import DataError

    examples = _filed(tmp_path)
    sd.check_split(examples, ["A"], ["B", "C"])  # each copy filed under its own song: fine
    examples["B"].append(examples["A"][-1])  # a copy of A filed under B ...
    with pytest.raises(DataError, match=r"A\.mp3@fx1.*folds 0 and 1|folds 0 and 1.*A\.mp3@fx1"):
        sd.check_split(examples, ["A"], ["B", "C"])  # ... the outer fold scoring A refuses it
    styles = {"A": "waltz", "B": "rumba", "C": "waltz"}
    with pytest.raises(DataError, match="folds 0 and 1"):
        ts.choose_meter_first(examples, styles, ["A", "B", "C"], meter=None)  # so does the inner CV
    with pytest.raises(DataError, match="folds 0 and 1"):
        ts.choose_hyper(examples, styles, ["A", "B", "C"])
    songs = [sd.Song(n, styles[n], tmp_path / f"{n}.mp3", 0.0, 60.0) for n in "ABC"]
    with pytest.raises(DataError, match="folds 0 and 1"):
        ts.cross_validate(songs, examples, config=None, verbose=False, meter=None)


def test_augmented_examples_are_filed_under_their_song_and_fixed_by_the_seed(tmp_path, monkeypatch):
    import soundfile as sf

    from mdot_live.audio.features import FeatureConfig
    from mdot_live.audio.synth import synth_music

    config = FeatureConfig()
    music = synth_music(bpm=104.0, meter=4, duration_s=9.0, sr=config.sr, seed=3)
    sf.write(tmp_path / "song.wav", music.y, config.sr)
    song = sd.Song("DANCE_R_99", "rumba", tmp_path / "song.wav", 0.0, 9.0)
    song.frames = sd.cached_frames(song.audio, 0.0, sd.loaded_s(song), config)
    first = sd.build_examples([song], config, n_augment=2)[song.name]
    assert [ex["item"] for ex in first] == [str(song.audio), f"{song.audio}@fx0", f"{song.audio}@fx1"]
    monkeypatch.setenv("MDOT_CACHE", str(tmp_path / "fresh_cache"))  # recomputed, not read back
    again = sd.build_examples([song], config, n_augment=2)[song.name]
    for a, b in zip(first, again):
        assert np.array_equal(a["x"], b["x"])  # bit for bit
    x = [ex["x"] for ex in first]
    assert not np.array_equal(x[0], x[1]) and not np.array_equal(x[1], x[2])  # the copies are new examples
    assert np.array_equal(sd.copy_frames(song, config, 1), sd.copy_frames(song, config, 1))
