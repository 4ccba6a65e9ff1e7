"""Audio augmentation (training/augment.py): determinism, beats under tempo change, each effect measured."""

from __future__ import annotations

import dataclasses

import librosa
import numpy as np
import pytest

from mdot_live.audio.synth import click_track
from mdot_live.core.errors import AudioError, ConfigError
from training.augment import AugmentConfig, augment, pink_noise

SR = 16000


def _tone(freq_hz: float, seconds: float = 1.0, amp: float = 0.1, sr: int = SR) -> np.ndarray:
    t = np.arange(int(seconds * sr)) / sr
    return (amp * np.sin(2 * np.pi * freq_hz * t)).astype(np.float32)


def _db(x: np.ndarray) -> float:
    return 10 * np.log10(np.mean(np.asarray(x, dtype=np.float64) ** 2))


def _music(seconds: float = 2.0, sr: int = SR) -> tuple[np.ndarray, np.ndarray]:
    beats = np.arange(0.25, seconds, 0.5)
    rng = np.random.default_rng(3)
    y = click_track(beat_times_s=beats, duration_s=seconds, sr=sr) + _tone(220.0, seconds, 0.2, sr)
    return (y + 0.01 * rng.standard_normal(y.size)).astype(np.float32), beats


def test_same_seed_bit_identical_other_seed_different():
    y, beats = _music()
    cfg = dataclasses.replace(AugmentConfig(), **{f"p_{e}": 1.0 for e in ("tempo", "pitch", "reverb", "bandpass",
                                                                              "noise", "gain")})
    a = augment(y, SR, seed=11, beats_s=beats, config=cfg)
    b = augment(y, SR, seed=11, beats_s=beats, config=cfg)
    assert a[0].dtype == np.float32 and a[0].tobytes() == b[0].tobytes()
    assert np.array_equal(a[1], b[1]) and a[2] == b[2]
    assert a[2]["applied"] == ["tempo", "pitch", "reverb", "bandpass", "noise", "gain"]
    c = augment(y, SR, seed=12, beats_s=beats, config=cfg)
    assert c[2] != a[2] and (c[0].size != a[0].size or not np.array_equal(c[0], a[0]))
    # turning one effect off leaves the other effects' draws as they were
    d = augment(y, SR, seed=11, beats_s=beats, config=dataclasses.replace(cfg, p_pitch=0.0))
    assert "pitch" not in d[2] and all(d[2][e] == a[2][e] for e in ("tempo", "reverb", "bandpass", "noise", "gain"))


def test_default_draws_are_sane():
    y, beats = _music(1.0)
    seen = set()
    for seed in range(12):
        out, b, params = augment(y, SR, seed=seed, beats_s=beats)
        seen.update(params["applied"])
        assert out.dtype == np.float32 and np.all(np.isfinite(out)) and np.max(np.abs(out)) <= 1.0
        rate = params["tempo"]["rate"] if "tempo" in params else 1.0
        assert out.size == int(np.rint(y.size / rate))
        np.testing.assert_allclose(b, beats / rate)
    assert seen == {"tempo", "pitch", "reverb", "bandpass", "noise", "gain"}
    out, b, params = augment(y, SR, seed=0, config=AugmentConfig.off())
    assert b is None and params["applied"] == [] and np.array_equal(out, y)


@pytest.mark.parametrize("rate", [0.85, 1.2])
def test_tempo_change_moves_the_clicks_to_the_returned_beats(rate):
    sr = 22050
    beats = np.arange(0.25, 3.0, 0.5)
    y = click_track(beat_times_s=beats, duration_s=3.0, sr=sr)
    cfg = AugmentConfig.off(p_tempo=1.0, tempo_rate=(rate, rate))
    out, got, params = augment(y, sr, seed=0, beats_s=beats, config=cfg)
    assert params["tempo"]["rate"] == rate and out.size == int(np.rint(y.size / rate))
    np.testing.assert_allclose(got, beats / rate)
    onsets = librosa.onset.onset_detect(y=out, sr=sr, units="time", hop_length=128)
    assert len(onsets) == len(beats)
    err = np.array([np.min(np.abs(onsets - b)) for b in got])
    assert np.max(err) < 0.030, err
    moved = np.array([np.min(np.abs(onsets - b)) for b in beats[1:]])
    assert np.median(moved) > 0.05                            # the clicks really moved


def test_pitch_shift_keeps_length_and_clicks():
    sr = 22050
    beats = np.arange(0.25, 2.0, 0.5)
    y = click_track(beat_times_s=beats, duration_s=2.0, sr=sr)
    out, got, params = augment(y, sr, seed=0, beats_s=beats, config=AugmentConfig.off(p_pitch=1.0,
                                                                                          pitch_semitones=(2.0, 2.0)))
    assert out.size == y.size and np.array_equal(got, beats) and params["pitch"]["semitones"] == 2.0
    onsets = librosa.onset.onset_detect(y=out, sr=sr, units="time", hop_length=128)
    assert max(np.min(np.abs(onsets - b)) for b in beats) < 0.030


def test_gain_measured_on_the_output():
    y = _tone(440.0)
    for seed in range(3):
        out, _, params = augment(y, SR, seed=seed, config=AugmentConfig.off(p_gain=1.0, gain_db=(-12.0, 6.0)))
        assert abs((_db(out) - _db(y)) - params["gain"]["db"]) < 1.0
        assert params["peak_scale"] is None


@pytest.mark.parametrize("color", ["white", "pink"])
def test_noise_snr_measured_on_the_output(color):
    y = _tone(440.0)
    cfg = AugmentConfig.off(p_noise=1.0, noise_snr_db=(5.0, 30.0), pink_prob=1.0 if color == "pink" else 0.0)
    for seed in range(3):
        out, _, params = augment(y, SR, seed=seed, config=cfg)
        assert params["noise"]["color"] == color
        snr = _db(y) - _db(out.astype(np.float64) - y)
        assert abs(snr - params["noise"]["snr_db"]) < 1.0
    silent, _, params = augment(np.zeros(SR, np.float32), SR, seed=0, config=cfg)
    assert params["noise"] == {"skipped": "silent"} and not silent.any()


def test_pink_noise_falls_with_frequency():
    x = pink_noise(SR, np.random.default_rng(0))
    spec = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(x.size, 1 / SR)
    low, high = spec[(f > 50) & (f < 200)].mean(), spec[(f > 3000) & (f < 6000)].mean()
    assert 10 * np.log10(low / high) > 10 and abs(np.sqrt(np.mean(x ** 2)) - 1) < 1e-9


def test_bandpass_removes_hum_and_keeps_speech_band():
    cfg = AugmentConfig.off(p_bandpass=1.0, bandpass_low_hz=(150.0, 150.0), bandpass_high_hz=(7000.0, 7000.0))
    hum, _, params = augment(_tone(50.0), SR, seed=0, config=cfg)
    kept, _, _ = augment(_tone(1000.0), SR, seed=0, config=cfg)
    half = SR // 2                                             # after the filter has settled
    assert _db(_tone(50.0)[half:]) - _db(hum[half:]) > 30
    assert abs(_db(_tone(1000.0)[half:]) - _db(kept[half:])) < 1.0
    assert params["bandpass"] == {"low_hz": 150.0, "high_hz": 7000.0, "order": 4}
    # at a low sample rate the high edge is held below Nyquist
    _, _, p8 = augment(_tone(300.0, sr=8000), 8000, seed=0, config=cfg)
    assert p8["bandpass"]["high_hz"] < 4000


def _rt60(x: np.ndarray, sr: int) -> float:
    """Schroeder backward integration, the slope between -5 and -25 dB, extrapolated to 60 dB."""
    edc = np.cumsum(x[::-1].astype(np.float64) ** 2)[::-1]
    edc_db = 10 * np.log10(edc / edc[0])
    i5, i25 = np.argmax(edc_db < -5), np.argmax(edc_db < -25)
    return 3.0 * (i25 - i5) / sr


def test_reverb_lengthens_the_decay_of_an_impulse():
    y = np.zeros(int(1.5 * SR), np.float32)
    at = int(0.1 * SR)
    y[at] = 0.5
    cfg = AugmentConfig.off(p_reverb=1.0, reverb_rt60_s=(0.3, 0.6), reverb_drr_db=(0.0, 0.0))
    out, _, params = augment(y, SR, seed=4, config=cfg)
    assert out.size == y.size and np.max(np.abs(out[:at])) < 1e-9  # causal (FFT round-off), same length
    rt60 = params["reverb"]["rt60_s"]
    tail = out[at + 1:]
    assert np.sum(tail ** 2) / np.sum(out ** 2) > 0.3          # the dry impulse has no tail at all
    assert abs(_rt60(tail, SR) - rt60) < 0.2 * rt60
    assert np.max(np.abs(out[at + int(0.05 * SR):])) > 1e-3 and abs(out[at]) > 0.1


def test_loud_results_are_peak_normalised():
    y = _tone(440.0, amp=0.9)
    out, _, params = augment(y, SR, seed=0, config=AugmentConfig.off(p_gain=1.0, gain_db=(6.0, 6.0)))
    assert np.max(np.abs(out)) <= 1.0 and params["peak_scale"] is not None
    np.testing.assert_allclose(out, y * 10 ** (6 / 20) * params["peak_scale"], atol=1e-6)


def test_bad_inputs_and_config_are_refused():
    with pytest.raises(AudioError, match="mono"):
        augment(np.zeros((2, 100)), SR, seed=0)
    with pytest.raises(AudioError, match="NaN"):
        augment(np.array([0.0, np.nan]), SR, seed=0)
    with pytest.raises(AudioError, match="sample rate"):
        augment(np.zeros(10), 0, seed=0)
    with pytest.raises(ConfigError, match="p_gain"):
        AugmentConfig(p_gain=1.5)
    with pytest.raises(ConfigError, match="tempo_rate"):
        AugmentConfig(tempo_rate=(1.2, 0.9))
    with pytest.raises(ConfigError, match="band-pass"):
        AugmentConfig(bandpass_low_hz=(100.0, 9000.0))


def test_augmented_copies_have_fixed_distinct_seeds():
    """train_beat_net / train_style --augment K: copy k of an item always gets the same seed, and copies differ."""
    from training.augment import augment_fingerprint, augment_seed

    seeds = [augment_seed("blues.00000", k) for k in range(3)] + [augment_seed("DANCE_W_1", 0)]
    assert seeds == [augment_seed("blues.00000", k) for k in range(3)] + [augment_seed("DANCE_W_1", 0)]
    assert len(set(seeds)) == 4
    assert augment_fingerprint() == augment_fingerprint() and len(augment_fingerprint()) == 12
