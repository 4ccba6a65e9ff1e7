"""Causal music features: streaming == whole-file, causality, shapes, beat segments, audio errors."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from mdot_live.core.errors import AudioError, ConfigError, DataError
from mdot_live.audio.features import FeatureConfig, StreamingFeatures, beat_features, extract_features, frame_times_s, load_audio
from mdot_live.beats.offline import offline_beats

BLOCK_SIZES = [64, 256, 1000, 4096]


def _synthetic_music(rng: np.random.Generator, duration_s: float, sr: int) -> np.ndarray:
    """Chords, a click on every beat at 120 BPM and a little noise."""
    t = np.arange(int(duration_s * sr)) / sr
    y = 0.2 * np.sin(2 * np.pi * 220.0 * t) + 0.1 * np.sin(2 * np.pi * 277.2 * t * (1 + 0.01 * np.sin(t)))
    for b in np.arange(0.0, duration_s, 0.5):
        i = int(b * sr)
        n = min(600, len(y) - i)
        y[i : i + n] += 0.8 * np.exp(-np.arange(n) / 80.0) * rng.standard_normal(n)
    y += 0.01 * rng.standard_normal(len(y))
    return y.astype(np.float32)


def _stream(y: np.ndarray, block: int, config: FeatureConfig) -> np.ndarray:
    s = StreamingFeatures(config)
    out = [s.push(y[i : i + block]) for i in range(0, len(y), block)]
    return np.concatenate(out)


@pytest.mark.parametrize("block", BLOCK_SIZES)
def test_streaming_equals_whole_file_synthetic(rng, block):
    config = FeatureConfig()
    y = _synthetic_music(rng, 6.0, config.sr)
    whole, times = extract_features(y=y, sr=config.sr, config=config)
    assert whole.shape == (len(y) // config.hop_length, config.dim) == (300, 53)
    assert whole.dtype == np.float32
    np.testing.assert_allclose(times, (np.arange(300) + 1) / 50.0)
    np.testing.assert_allclose(_stream(y, block, config), whole, atol=1e-4, rtol=0)


@pytest.fixture(scope="module")
def real_song(dance_dataset):
    song = sorted(dance_dataset.glob("DANCE_*/audio.mp3"))[0]
    return load_audio(song, sr=FeatureConfig().sr, offset_s=20.0, duration_s=12.0)


@pytest.mark.parametrize("block", BLOCK_SIZES)
def test_streaming_equals_whole_file_real_music(real_song, block):
    config = FeatureConfig()
    whole, _ = extract_features(y=real_song, sr=config.sr, config=config)
    assert np.all(np.isfinite(whole))
    assert whole[:, : config.n_mfcc].std(axis=0).min() > 0  # real content, not a constant
    np.testing.assert_allclose(_stream(real_song, block, config), whole, atol=1e-4, rtol=0)


def test_features_are_causal(rng):
    """Changing the future never changes a past frame."""
    config = FeatureConfig()
    y = _synthetic_music(rng, 4.0, config.sr)
    a, _ = extract_features(y=y, sr=config.sr, config=config)
    cut = 2 * config.sr + 123
    y2 = y.copy()
    y2[cut:] = rng.standard_normal(len(y) - cut).astype(np.float32)
    b, _ = extract_features(y=y2, sr=config.sr, config=config)
    done = cut // config.hop_length  # frames whose window ends at or before the cut
    np.testing.assert_array_equal(a[:done], b[:done])
    assert not np.allclose(a[done:], b[done:])


def test_onset_strength_peaks_on_clicks(rng):
    config = FeatureConfig()
    y = np.zeros(4 * config.sr, dtype=np.float32)
    clicks_s = np.arange(0.5, 4.0, 0.5)
    for c in clicks_s:
        i = int(c * config.sr)
        y[i : i + 240] += rng.standard_normal(240).astype(np.float32)
    frames, times = extract_features(y=y, sr=config.sr, config=config)
    onset = frames[:, config.onset_column]
    peaks = times[np.argsort(onset)[-len(clicks_s) :]]
    # Each click shows in the first frame whose window reaches it (within one hop + lag).
    for c in clicks_s:
        assert np.min(np.abs(peaks - c)) <= (config.onset_lag + 1) / config.fps


def test_resampling_and_silence():
    config = FeatureConfig()
    y = np.zeros(44100, dtype=np.float32)
    frames, times = extract_features(y=y, sr=44100, config=config)
    assert frames.shape == (50, config.dim)
    assert np.all(frames[:, config.onset_column] == 0)
    assert np.all(frames[:, 2 * config.n_mfcc : 2 * config.n_mfcc + config.n_chroma] == 0)


def test_chroma_finds_the_pitch_class():
    config = FeatureConfig()
    t = np.arange(config.sr) / config.sr
    y = (0.5 * np.sin(2 * np.pi * 440.0 * t)).astype(np.float32)  # A4
    frames, _ = extract_features(y=y, sr=config.sr, config=config)
    chroma = frames[10:, 2 * config.n_mfcc : 2 * config.n_mfcc + 12]
    assert np.all(np.argmax(chroma, axis=1) == 9)  # librosa's chroma starts at C
    np.testing.assert_allclose(chroma.max(axis=1), 1.0, atol=1e-6)


def test_config_round_trip_and_dim():
    c = FeatureConfig()
    assert c.dim == 53 and c.fps == 50.0 and 50 % 25 == 0
    assert FeatureConfig.from_dict(c.to_dict()) == c
    with pytest.raises(ConfigError, match="unknown"):
        FeatureConfig.from_dict({**c.to_dict(), "nope": 1})


def test_beat_features_average_the_held_frames():
    fps = 50.0
    frames = np.arange(100, dtype=np.float32)[:, None] * np.ones((1, 3), dtype=np.float32)
    beats = np.array([0.5, 1.0, 1.3])
    seg = beat_features(frames, feature_fps=fps, beat_times_s=beats)
    assert seg.shape == (2, 10, 3)
    # Frame k holds value k on [(k+1)/fps, (k+2)/fps): at t the held value is floor(t*fps) - 1.
    held = lambda t: np.floor(t * fps) - 1  # noqa: E731
    fine = np.linspace(0.5, 0.55, 2001)[:-1]
    assert seg[0, 0, 0] == pytest.approx(held(fine).mean(), abs=1e-2)
    assert np.all(np.diff(seg[:, :, 0].reshape(-1)) >= 0)
    # causality: the last row of an interval never uses frames stamped at or after its end beat
    later = frames.copy()
    later[int(1.3 * fps) - 1 :] = 1e6
    np.testing.assert_array_equal(beat_features(later, feature_fps=fps, beat_times_s=beats), seg)
    with pytest.raises(DataError, match="beat_times_s must be strictly increasing"):
        beat_features(frames, feature_fps=fps, beat_times_s=np.array([1.0, 0.5]))


def test_load_audio_errors(tmp_path):
    with pytest.raises(AudioError, match="missing.wav"):
        load_audio(tmp_path / "missing.wav", sr=24000)
    bad = tmp_path / "garbage.mp3"
    bad.write_bytes(b"this is not audio" * 10)
    with pytest.raises(AudioError, match="garbage.mp3"):
        load_audio(bad, sr=24000)
    empty = tmp_path / "empty.wav"
    sf.write(empty, np.zeros(0, dtype=np.float32), 24000)
    with pytest.raises(AudioError, match="empty.wav"):
        load_audio(empty, sr=24000)


def test_load_audio_resamples_and_mixes(tmp_path):
    stereo = np.stack([np.ones(44100), -np.ones(44100) * 0.5], axis=1).astype(np.float32) * 0.1
    path = tmp_path / "s.wav"
    sf.write(path, stereo, 44100)
    y = load_audio(path, sr=24000)
    assert y.dtype == np.float32 and abs(len(y) - 24000) <= 1
    assert np.median(y) == pytest.approx(0.025, abs=1e-3)


def test_offline_beats_are_cached(tmp_path, monkeypatch, rng):
    import librosa

    sr = 22050
    y = np.zeros(8 * sr, dtype=np.float32)
    for b in np.arange(0.5, 8.0, 0.5):
        i = int(b * sr)
        y[i : i + 300] += rng.standard_normal(300).astype(np.float32)
    path = tmp_path / "clicks.wav"
    sf.write(path, y, sr)
    beats = offline_beats(path=path)
    assert np.median(np.diff(beats)) == pytest.approx(0.5, abs=0.03)
    calls = []

    def counting(**kw):
        calls.append(1)
        return 120.0, beats

    monkeypatch.setattr(librosa.beat, "beat_track", counting)
    np.testing.assert_array_equal(offline_beats(path=path), beats)  # served from the cache
    assert not calls
    offline_beats(y=y, sr=sr)
    assert calls == [1]  # no cache without a path


def test_frame_times():
    c = FeatureConfig()
    np.testing.assert_allclose(frame_times_s(3, config=c), [0.02, 0.04, 0.06])
