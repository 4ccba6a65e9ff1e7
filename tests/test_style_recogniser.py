"""The live style recogniser: its decision within 8 s and its hysteresis on synthetic waltz and tango
rhythms, its weights file's errors, and the performance's note on how the style was decided."""

from __future__ import annotations

import numpy as np
import pytest

from mdot_live.audio.features import FeatureConfig, extract_features
from mdot_live.audio.synth import synth_music
from mdot_live.beats.style_recogniser import (DEFAULT_STYLE_MODEL, FEATURES, StyleModel, StyleRecogniser,
                                              style_features)
from mdot_live.beats.tracker import OnlineBeatTracker
from mdot_live.core.errors import CheckpointError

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


@pytest.mark.parametrize("damage", ["missing", "half", "garbage", "other_features"])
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
