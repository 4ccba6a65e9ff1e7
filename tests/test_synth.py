"""Demo music synthesis: the beats are where it says they are."""

from __future__ import annotations

import librosa
import mir_eval
import numpy as np
import pytest

from mdot_live.audio.synth import beat_grid, click_track, synth_music
from mdot_live.core.errors import ConfigError


def test_beat_grid_constant_and_tempo_map():
    b = beat_grid(120.0, duration_s=3.0)
    np.testing.assert_allclose(b, np.arange(0, 3.0, 0.5))
    m = beat_grid([(0.0, 60.0), (2.0, 120.0)], duration_s=4.0)
    np.testing.assert_allclose(m, [0.0, 1.0, 2.0, 2.5, 3.0, 3.5])
    with pytest.raises(ConfigError, match="tempo must be positive"):
        beat_grid(0.0, duration_s=1.0)


@pytest.mark.parametrize("bpm,meter", [(75.0, 3), (120.0, 4), (170.0, 4)])
def test_synth_music_beats_match_librosa(bpm, meter):
    music = synth_music(bpm=bpm, meter=meter, duration_s=16.0, sr=22050, seed=1)
    assert music.y.dtype == np.float32 and len(music.y) == 16 * 22050
    assert np.max(np.abs(music.y)) <= 0.95 + 1e-6
    np.testing.assert_allclose(np.diff(music.beat_times_s), 60.0 / bpm, atol=1e-9)
    np.testing.assert_allclose(music.downbeat_times_s, music.beat_times_s[::meter])
    _, est = librosa.beat.beat_track(y=music.y, sr=music.sr, units="time", start_bpm=bpm)
    f = mir_eval.beat.f_measure(mir_eval.beat.trim_beats(music.beat_times_s), mir_eval.beat.trim_beats(est))
    assert f > 0.9


@pytest.mark.parametrize("meter", [3, 4])
def test_kick_on_downbeats(meter):
    """Low-band energy just after a downbeat exceeds that after the other beats of the bar."""
    sr = 24000
    music = synth_music(bpm=100.0, meter=meter, duration_s=12.0, sr=sr, seed=2)
    spec = np.abs(librosa.stft(music.y, n_fft=1024, hop_length=256, center=False))
    low = spec[librosa.fft_frequencies(sr=sr, n_fft=1024) < 90].sum(axis=0)
    def energy(t):
        k = int(t * sr / 256)
        return low[k : k + 6].sum()
    down = [energy(t) for t in music.downbeat_times_s[:-1]]
    others = [energy(t) for i, t in enumerate(music.beat_times_s[:-4]) if i % meter == 1]
    assert np.median(down) > 1.3 * np.median(others)


def test_synth_is_deterministic_and_rejects_bad_meter():
    a = synth_music(bpm=90.0, duration_s=3.0, seed=5)
    b = synth_music(bpm=90.0, duration_s=3.0, seed=5)
    np.testing.assert_array_equal(a.y, b.y)
    assert not np.array_equal(a.y, synth_music(bpm=90.0, duration_s=3.0, seed=6).y)
    with pytest.raises(ConfigError, match="meter"):
        synth_music(meter=5)


def test_click_track_clicks_at_the_beats():
    sr = 24000
    beats = np.array([0.25, 0.75, 1.5])
    y = click_track(beat_times_s=beats, duration_s=2.0, sr=sr, downbeat_times_s=beats[:1])
    assert y.shape == (2 * sr,)
    env = np.abs(y)
    starts = np.flatnonzero(env > 0.05)
    onsets = [starts[0]] + [s for p, s in zip(starts[:-1], starts[1:]) if s - p > sr // 10]
    np.testing.assert_allclose(np.array(onsets) / sr, beats, atol=1e-3)
    # the downbeat click is an octave up: more zero crossings in its first 20 ms
    def crossings(t):
        seg = y[int(t * sr) : int(t * sr) + 480]
        return np.sum(np.diff(np.sign(seg)) != 0)
    assert crossings(0.25) > 1.6 * crossings(0.75)
