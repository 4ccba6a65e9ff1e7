"""The live style recogniser: its decision within 8 s and its hysteresis on synthetic waltz and tango
rhythms (a model fitted here, and the shipped meter-first one), the bar-periodicity meter features,
its weights file's errors, and the performance's note on how the style was decided."""

from __future__ import annotations

import numpy as np
import pytest

from mdot_live.audio.features import FeatureConfig, extract_features
from mdot_live.audio.synth import synth_music
from mdot_live.beats.meter import METER_FEATURES, meter_features
from mdot_live.beats.style_recogniser import (
    DEFAULT_STYLE_MODEL,
    FEATURES,
    StyleModel,
    StyleRecogniser,
    fold_tempo,
    style_features,
)
from mdot_live.beats.tracker import OnlineBeatTracker
from mdot_live.core.errors import CheckpointError, DataError

CFG = FeatureConfig()
STYLES = ("waltz", "tango", "cha-cha", "rumba")


def _frames(bpm: float, meter: int, seconds: float, seed: int = 0) -> np.ndarray:
    m = synth_music(bpm=bpm, meter=meter, duration_s=seconds, sr=CFG.sr, seed=seed)
    return extract_features(y=m.y, sr=CFG.sr, config=CFG)[0]


@pytest.fixture(scope="module")
def music():
    return {"waltz": _frames(87.0, 3, 40.0), "tango": _frames(128.0, 4, 40.0, seed=1)}


def _synthetic_model(music) -> StyleModel:
    """A model fitted here on features of the synthetic rhythms (waltz vs tango; cha-cha and rumba never win)."""
    xs = {}
    for style, frames in music.items():
        tr = OnlineBeatTracker(CFG)
        rows = []
        for i in range(0, len(frames), 25):
            tr.push(frames[i:i + 25])
            if i >= 150:
                rows.append(style_features(frames[max(0, i + 25 - 400):i + 25], fps=CFG.fps, feature_config=CFG,
                                           tempo_bpm=tr.tempo_bpm, meter_evidence=tr.meter_evidence))
        xs[style] = np.array(rows)
    allx = np.concatenate(list(xs.values()))
    mean, scale = allx.mean(axis=0), allx.std(axis=0) + 1e-3
    mu = {s: (x.mean(axis=0) - mean) / scale for s, x in xs.items()}
    d = mu["waltz"] - mu["tango"]
    w = 4.0 * d / (np.linalg.norm(d) + 1e-9) ** 2  # logit difference 4 between the two class means
    coef = np.array([w, -w, np.zeros_like(w), np.zeros_like(w)])
    mid = 0.5 * (mu["waltz"] + mu["tango"])
    intercept = np.array([-w @ mid, w @ mid, -8.0, -8.0])
    return StyleModel(styles=STYLES, mean=mean, scale=scale, coef=coef, intercept=intercept)


def _listen(rec: StyleRecogniser, frames: np.ndarray, tracker=None) -> None:
    tracker = tracker or OnlineBeatTracker(CFG)
    for i in range(0, len(frames), 10):
        tracker.push(frames[i:i + 10])
        rec.update(frames[i:i + 10], tracker)
    return tracker


@pytest.mark.parametrize("style", ["waltz", "tango"])
def test_decides_the_style_within_8_s(music, style):
    rec = StyleRecogniser(_synthetic_model(music))
    _listen(rec, music[style][: 10 * 50])
    d = rec.decisions[0]
    assert d.style == style and d.recognised == style
    assert d.time_s <= 8.0
    assert d.note.startswith("style recognised from the music (p=")


def test_unsure_decides_at_8_s_with_a_stated_fallback(music):
    flat = StyleModel(styles=STYLES, mean=np.zeros(len(FEATURES)), scale=np.ones(len(FEATURES)),
                      coef=np.zeros((4, len(FEATURES))), intercept=np.zeros(4))
    rec = StyleRecogniser(flat, fallback="rule")
    _listen(rec, music["tango"][: 10 * 50])
    d = rec.decisions[0]
    assert d.recognised == "unsure" and 7.5 <= d.time_s <= 8.0
    assert d.style in STYLES and "fallback" in d.note and d.note.startswith("unsure after 8 s")


def test_one_contrary_stretch_does_not_flip_it_a_long_one_revises_once(music):
    model = _synthetic_model(music)
    w, t = music["waltz"], music["tango"]
    # waltz, then 3 s of tango (shorter than the 6 s hold), then waltz: no revision
    rec = StyleRecogniser(model)
    tr = _listen(rec, w[: 20 * 50])
    tr = _listen(rec, t[10 * 50: 13 * 50], tr)
    _listen(rec, w[20 * 50: 36 * 50], tr)
    assert [d.style for d in rec.decisions] == ["waltz"]
    # waltz, then 25 s of tango: one revision to tango; back to waltz: no second one
    rec = StyleRecogniser(model)
    tr = _listen(rec, w[: 15 * 50])
    tr = _listen(rec, t[5 * 50: 30 * 50], tr)
    _listen(rec, w[15 * 50: 40 * 50], tr)
    assert [d.style for d in rec.decisions] == ["waltz", "tango"]
    assert rec.decisions[1].revision and rec.revised and "revised" in rec.decisions[1].note


def test_shipped_weights_load():
    model = StyleModel.load()
    assert set(model.styles) == set(STYLES) and DEFAULT_STYLE_MODEL.stat().st_size < 8000
    assert model.meter_first and model.meter_style == "waltz"


@pytest.mark.parametrize("style", ["waltz", "tango"])
def test_shipped_model_hears_the_meter_of_synthetic_rhythms(music, style):
    rec = StyleRecogniser()
    _listen(rec, music[style][: 10 * 50])
    d = rec.decisions[0]
    assert d.time_s <= 8.0
    assert (d.style == "waltz") == (style == "waltz")
    p = np.array(list(rec.probs.values()))
    assert abs(p.sum() - 1.0) < 1e-9 and np.all(p >= 0)


def _bars(meter: int, period: float, seconds: float = 8.0, seed: int = 0) -> np.ndarray:
    """Feature frames whose every column repeats with the bar: one vector on the downbeat, another on
    the other beats, a stronger onset on the downbeat, a little noise."""
    rng = np.random.default_rng(seed)
    n = int(seconds * CFG.fps)
    f = 0.05 * rng.standard_normal((n, CFG.dim))
    down, other = rng.standard_normal(CFG.dim), rng.standard_normal(CFG.dim)
    for k, s in enumerate(np.arange(3.0, n, period)):
        i, e = int(round(s)), min(n, int(round(s + period)))
        f[i:e] += down if k % meter == 0 else other
        f[i:i + 2, CFG.onset_column] += 4.0 if k % meter == 0 else 2.0
    return f


@pytest.mark.parametrize("period", [25.0, 34.5, 40.0])
def test_meter_features_are_positive_for_3_beat_bars_negative_for_4(period):
    three = meter_features(_bars(3, period), period_frames=1.01 * period, feature_config=CFG)  # a tempo 1 % off
    four = meter_features(_bars(4, period, seed=1), period_frames=0.99 * period, feature_config=CFG)
    assert three.shape == four.shape == (len(METER_FEATURES),)
    assert np.all(three > 0.2) and np.all(four < -0.2)
    short = meter_features(_bars(3, period, seconds=1.0), period_frames=period, feature_config=CFG)
    assert np.all(np.isfinite(short))  # too short for bars: finite (zeros), no error


def test_fold_tempo_brings_octave_errors_into_the_ballroom_range():
    assert fold_tempo(172.0) == 86.0 and fold_tempo(60.0) == 120.0 and fold_tempo(128.0) == 128.0
    assert fold_tempo(140.0) == 70.0 and fold_tempo(35.0) == 70.0
    with pytest.raises(DataError):
        fold_tempo(0.0)
    with pytest.raises(DataError):
        meter_features(_bars(3, 30.0), period_frames=0.5, feature_config=CFG)


def test_meter_first_probabilities_and_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    f = len(FEATURES)
    model = StyleModel(styles=STYLES, mean=rng.standard_normal(f), scale=np.ones(f) + rng.random(f),
                       coef=rng.standard_normal((4, f)), intercept=rng.standard_normal(4),
                       meter_coef=rng.standard_normal(f), meter_intercept=0.3, info="test")
    x = rng.standard_normal(f)
    p = model.probabilities(x)
    z = (x - model.mean) / model.scale
    assert p[0] == pytest.approx(1 / (1 + np.exp(-(model.meter_coef @ z + 0.3))))
    s = model.coef[1:] @ z + model.intercept[1:]
    assert p[1:] == pytest.approx((1 - p[0]) * np.exp(s) / np.exp(s).sum())
    path = tmp_path / "m.npz"
    model.save(path)
    back = StyleModel.load(path)
    assert back.meter_first and back.info == "test" and back.probabilities(x) == pytest.approx(p)
    plain = StyleModel(styles=STYLES, mean=model.mean, scale=model.scale, coef=model.coef, intercept=model.intercept)
    plain.save(path)
    assert not StyleModel.load(path).meter_first


@pytest.mark.parametrize("damage", ["missing", "half", "garbage", "other_features", "meter_shape"])
def test_bad_weights_file_is_named(tmp_path, damage):
    path = tmp_path / "style.npz"
    data = DEFAULT_STYLE_MODEL.read_bytes()
    if damage == "half":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        path.write_bytes(bytes(range(256)) * 4)
    elif damage == "other_features":
        with np.load(DEFAULT_STYLE_MODEL) as z:
            d = {k: z[k] for k in z.files}
        d["features"] = np.array(["tempo"])
        np.savez(path, **d)
    elif damage == "meter_shape":
        with np.load(DEFAULT_STYLE_MODEL) as z:
            d = {k: z[k] for k in z.files}
        d["meter_coef"] = d["meter_coef"][:3]
        np.savez(path, **d)
    with pytest.raises(CheckpointError) as info:
        StyleModel.load(path)
    assert str(path) in str(info.value)


class _Tracker:
    meter, tempo_bpm, meter_evidence = None, 128.0, 0.0


def test_performance_says_how_the_style_was_decided(music, monkeypatch):
    from mdot_live.live.performance import Performance, PerformanceConfig

    model = _synthetic_model(music)

    class Gen:
        styles = list(STYLES)
        feature_config = CFG

        def start_pose(self, style, seed=0):
            return np.tile(np.eye(3), (24, 1, 1)), np.zeros(3)

    class Src:
        sr, name, realtime, start_wall_s = CFG.sr, "test", False, None

    import mdot_live.beats.style_recogniser as sr
    monkeypatch.setattr(sr.StyleModel, "load", classmethod(lambda cls, path=None: model))
    perf = Performance(Src(), Gen(), [], config=PerformanceConfig())
    tracker = OnlineBeatTracker(CFG)
    perf.tracker = tracker
    style = None
    frames = music["tango"][: 10 * 50]
    for i in range(0, len(frames), 50):  # as Performance._process feeds them, block by block
        tracker.push(frames[i:i + 50])
        perf.recogniser.update(frames[i:i + 50], tracker)
        style = perf._choose_style() or style
    assert style == "tango"
    assert perf.style_note.startswith("style recognised from the music (p=") and perf.style_note.endswith("(auto)")
    given = Performance(Src(), Gen(), [], config=PerformanceConfig(style="waltz"))
    assert given._choose_style() == "waltz" and given.style_note == "style given"
    hinted = Performance(Src(), Gen(), [], config=PerformanceConfig(), style_hint="rumba")
    assert hinted._choose_style() == "rumba" and hinted.recogniser is None
