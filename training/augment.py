"""Audio augmentation for the beat and style training: tempo, pitch, reverb, microphone, noise, gain.

:func:`augment` applies a random draw of six effects, in the order a recording meets them:

1. tempo change (``librosa.effects.time_stretch``; beat times scale by ``1 / rate``),
2. pitch shift (``librosa.effects.pitch_shift``, semitones; length and beats unchanged),

   both through librosa's phase vocoder with a short window (``stft_window_s``, 25 ms: 512 samples
   at 22.05 or 24 kHz). The vocoder smears a transient over about its window, so librosa's default
   2048 samples moves clicks by up to 50 ms; 512 keeps them within about 10 ms, at the price of
   some phasiness in the bass,
3. room reverb (``scipy.signal.fftconvolve`` with a synthetic impulse response: a unit direct path
   and an exponentially decaying noise tail of a drawn RT60 and direct-to-reverberant ratio, scaled
   to unit energy; the output keeps the input's length),
4. a laptop-microphone band-pass (``scipy.signal.butter`` + ``sosfilt``, causal, drawn edges),
5. additive white or pink noise at a drawn SNR (against the signal as it is at that point),
6. gain (dB).

If the result peaks above 1 it is scaled down to peak 1 (recorded as ``params["peak_scale"]``).
The draw comes from ``np.random.default_rng(seed)``, and every effect's choice and values are drawn
whether or not it is applied, so one seed gives bit-identical audio, beats and ``params``, and
changing one effect's probability does not change the others' draws.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass

import numpy as np

from mdot_live.core.errors import AudioError, ConfigError

__all__ = ["EFFECTS", "AugmentConfig", "augment", "augment_fingerprint", "augment_seed", "pink_noise",
           "room_impulse_response"]

EFFECTS = ("tempo", "pitch", "reverb", "bandpass", "noise", "gain")
"""The effects in the order they are drawn and applied."""


@dataclass(frozen=True)
class AugmentConfig:
    """Each effect's probability and the range (low, high) its value is drawn from, uniformly.

    ``tempo_rate`` > 1 speeds the music up. ``pink_prob`` is the chance that the noise is pink rather
    than white. ``AugmentConfig.off()`` applies nothing; ``dataclasses.replace`` turns effects on.
    """

    p_tempo: float = 0.5
    tempo_rate: tuple[float, float] = (0.85, 1.15)
    p_pitch: float = 0.3
    pitch_semitones: tuple[float, float] = (-2.0, 2.0)
    stft_window_s: float = 0.025
    p_reverb: float = 0.3
    reverb_rt60_s: tuple[float, float] = (0.2, 0.8)
    reverb_drr_db: tuple[float, float] = (0.0, 10.0)
    p_bandpass: float = 0.5
    bandpass_low_hz: tuple[float, float] = (100.0, 250.0)
    bandpass_high_hz: tuple[float, float] = (6000.0, 8000.0)
    bandpass_order: int = 4
    p_noise: float = 0.5
    noise_snr_db: tuple[float, float] = (10.0, 40.0)
    pink_prob: float = 0.5
    p_gain: float = 0.8
    gain_db: tuple[float, float] = (-12.0, 6.0)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name.startswith("p_") or f.name == "pink_prob":
                if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                    raise ConfigError(f"AugmentConfig.{f.name} must be a probability in [0, 1], got {v!r}")
            elif isinstance(v, tuple) and (len(v) != 2 or not all(np.isfinite(x) for x in v) or v[0] > v[1]):
                raise ConfigError(f"AugmentConfig.{f.name} must be a finite (low, high) with low <= high, got {v!r}")
        if self.tempo_rate[0] <= 0:
            raise ConfigError(f"AugmentConfig.tempo_rate must be positive, got {self.tempo_rate}")
        if self.reverb_rt60_s[0] <= 0:
            raise ConfigError(f"AugmentConfig.reverb_rt60_s must be positive, got {self.reverb_rt60_s}")
        if self.bandpass_low_hz[0] <= 0 or self.bandpass_low_hz[1] >= self.bandpass_high_hz[0]:
            raise ConfigError(
                f"AugmentConfig band-pass edges must satisfy 0 < low < high, got {self.bandpass_low_hz} "
                f"and {self.bandpass_high_hz}")
        if not (isinstance(self.stft_window_s, (int, float)) and 0.001 <= self.stft_window_s <= 1.0):
            raise ConfigError(f"AugmentConfig.stft_window_s must be in [0.001, 1] s, got {self.stft_window_s!r}")
        if not isinstance(self.bandpass_order, int) or self.bandpass_order < 1:
            raise ConfigError(f"AugmentConfig.bandpass_order must be a whole number >= 1, got {self.bandpass_order!r}")

    @classmethod
    def off(cls, **changes) -> AugmentConfig:
        """Every probability 0 (the identity), with ``changes`` applied (e.g. ``p_gain=1.0``)."""
        base = cls(**{f"p_{e}": 0.0 for e in EFFECTS})
        return dataclasses.replace(base, **changes)


def augment_seed(name: str, copy: int) -> int:
    """Seed of augmented copy ``copy`` of item ``name`` (:func:`augment`): fixed by the two, distinct per copy."""
    return int.from_bytes(hashlib.sha1(f"augment|{name}|{copy}".encode()).digest()[:8], "little")


def augment_fingerprint(config: AugmentConfig | None = None) -> str:
    """Short hash of an :class:`AugmentConfig` (default ``AugmentConfig()``), for cache keys."""
    cfg = AugmentConfig() if config is None else config
    return hashlib.sha1(json.dumps(dataclasses.asdict(cfg), sort_keys=True).encode()).hexdigest()[:12]


def pink_noise(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` samples of pink (1/f power) noise with unit RMS: white noise shaped in the FFT domain."""
    if n <= 0:
        return np.zeros(0)
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.arange(spec.size, dtype=np.float64)
    f[0] = 1.0                                                # no DC boost: the bin is zeroed below
    spec /= np.sqrt(f)
    spec[0] = 0.0
    x = np.fft.irfft(spec, n)
    rms = np.sqrt(np.mean(x ** 2))
    return x / rms if rms > 0 else x


def room_impulse_response(sr: int, rt60_s: float, drr_db: float, rng: np.random.Generator) -> np.ndarray:
    """A synthetic room: a unit direct path and a noise tail decaying 60 dB in ``rt60_s`` seconds.

    The tail's energy is ``drr_db`` below the direct path's; the response is scaled to unit energy,
    so the reverberant signal keeps roughly the dry one's loudness.
    """
    n = max(2, int(np.rint(rt60_s * sr)))
    t = np.arange(n) / sr
    tail = rng.standard_normal(n) * np.exp(-np.log(1000.0) * t / rt60_s)
    tail[0] = 0.0
    tail *= np.sqrt(10.0 ** (-drr_db / 10.0) / np.sum(tail ** 2))
    tail[0] = 1.0
    return tail / np.sqrt(np.sum(tail ** 2))


def _check_input(y, sr) -> np.ndarray:
    if isinstance(sr, bool) or not isinstance(sr, (int, np.integer)) or sr <= 0:
        raise AudioError(f"sample rate must be a positive whole number of Hz, got {sr!r}")
    x = np.asarray(y)
    if x.ndim != 1:
        raise AudioError(f"augment takes mono audio of shape (n,), got shape {x.shape}")
    if not np.issubdtype(x.dtype, np.floating) and not np.issubdtype(x.dtype, np.integer):
        raise AudioError(f"audio must be numeric, got dtype {x.dtype}")
    x = x.astype(np.float64)
    if not np.all(np.isfinite(x)):
        raise AudioError(f"audio holds NaN or infinite samples (first at {int(np.argmax(~np.isfinite(x)))})")
    return x


def _draw(rng: np.random.Generator, cfg: AugmentConfig) -> dict:
    """Every effect's (apply?, values), in a fixed order and count of draws."""
    d = {}
    d["tempo"] = (rng.random() < cfg.p_tempo, {"rate": rng.uniform(*cfg.tempo_rate)})
    d["pitch"] = (rng.random() < cfg.p_pitch, {"semitones": rng.uniform(*cfg.pitch_semitones)})
    d["reverb"] = (rng.random() < cfg.p_reverb, {"rt60_s": rng.uniform(*cfg.reverb_rt60_s),
                                                 "drr_db": rng.uniform(*cfg.reverb_drr_db),
                                                 "_seed": int(rng.integers(2 ** 63))})
    d["bandpass"] = (rng.random() < cfg.p_bandpass, {"low_hz": rng.uniform(*cfg.bandpass_low_hz),
                                                     "high_hz": rng.uniform(*cfg.bandpass_high_hz)})
    d["noise"] = (rng.random() < cfg.p_noise, {"snr_db": rng.uniform(*cfg.noise_snr_db),
                                               "color": "pink" if rng.random() < cfg.pink_prob else "white",
                                               "_seed": int(rng.integers(2 ** 63))})
    d["gain"] = (rng.random() < cfg.p_gain, {"db": rng.uniform(*cfg.gain_db)})
    return d


def augment(
    y: np.ndarray,
    sr: int,
    *,
    seed: int,
    beats_s: np.ndarray | None = None,
    config: AugmentConfig | None = None,
) -> tuple[np.ndarray, np.ndarray | None, dict]:
    """One random augmentation of mono audio (and its beat times).

    Parameters
    ----------
    y : np.ndarray, shape (n,)
        Mono audio, any float or integer dtype (treated as samples in [-1, 1]).
    sr : int
        Sample rate in Hz.
    seed : int
        Seed of ``np.random.default_rng``; the same seed, audio and config give bit-identical results.
    beats_s : np.ndarray, optional
        Beat times in seconds; returned moved with the tempo change (``beats_s / rate``).
    config : AugmentConfig, optional
        Probabilities and ranges; ``AugmentConfig()`` by default.

    Returns
    -------
    y_aug : np.ndarray, float32
        The augmented audio, ``round(n / rate)`` samples after a tempo change (else ``n``), peak <= 1.
    beats_aug_s : np.ndarray (float64) or None
        The beat times in the augmented audio (None when ``beats_s`` is None).
    params : dict
        ``seed``, ``applied`` (the effects applied, in order), one entry per applied effect with its
        drawn values (``tempo: {rate}``, ``pitch: {semitones}``, ``reverb: {rt60_s, drr_db}``,
        ``bandpass: {low_hz, high_hz, order}``, ``noise: {snr_db, color}``, ``gain: {db}``), and
        ``peak_scale`` (the factor of the final peak normalisation, or None when none was needed).
        Noise on silent audio is skipped (``noise: {"skipped": "silent"}``, not in ``applied``).
    """
    import librosa
    from scipy import signal

    cfg = AugmentConfig() if config is None else config
    x = _check_input(y, sr)
    beats = None if beats_s is None else np.asarray(beats_s, dtype=np.float64).copy()
    if beats is not None and (beats.ndim != 1 or not np.all(np.isfinite(beats))):
        raise AudioError(f"beats_s must be a 1-D array of finite times, got shape {beats.shape}")
    draws = _draw(np.random.default_rng(seed), cfg)
    params: dict = {"seed": int(seed), "applied": []}

    def applied(name: str, values: dict) -> None:
        params["applied"].append(name)
        params[name] = {k: (float(v) if isinstance(v, (float, np.floating)) else v)
                        for k, v in values.items() if not k.startswith("_")}

    n_fft = 2 ** max(4, int(np.rint(np.log2(cfg.stft_window_s * sr))))
    stft = {"n_fft": n_fft, "hop_length": n_fft // 4}
    on, v = draws["tempo"]
    if on and x.size > 0:
        x = librosa.effects.time_stretch(x, rate=v["rate"], **stft)
        if beats is not None:
            beats = beats / v["rate"]
        applied("tempo", v)
    on, v = draws["pitch"]
    if on and x.size > 0:
        x = librosa.effects.pitch_shift(x, sr=sr, n_steps=v["semitones"], **stft)
        applied("pitch", v)
    on, v = draws["reverb"]
    if on and x.size > 0:
        ir = room_impulse_response(sr, v["rt60_s"], v["drr_db"], np.random.default_rng(v["_seed"]))
        x = signal.fftconvolve(x, ir)[: x.size]
        applied("reverb", v)
    on, v = draws["bandpass"]
    if on and x.size > 0:
        nyq = 0.5 * sr
        high = min(v["high_hz"], 0.95 * nyq)
        low = min(v["low_hz"], 0.5 * high)
        sos = signal.butter(cfg.bandpass_order, [low, high], btype="bandpass", fs=sr, output="sos")
        x = signal.sosfilt(sos, x)
        applied("bandpass", {"low_hz": low, "high_hz": high, "order": cfg.bandpass_order})
    on, v = draws["noise"]
    if on and x.size > 0:
        power = float(np.mean(x ** 2))
        if power > 0:
            nrng = np.random.default_rng(v["_seed"])
            noise = pink_noise(x.size, nrng) if v["color"] == "pink" else nrng.standard_normal(x.size)
            noise *= np.sqrt(power * 10.0 ** (-v["snr_db"] / 10.0) / np.mean(noise ** 2))
            x = x + noise
            applied("noise", v)
        else:
            params["noise"] = {"skipped": "silent"}
    on, v = draws["gain"]
    if on:
        x = x * 10.0 ** (v["db"] / 20.0)
        applied("gain", v)
    peak = float(np.max(np.abs(x))) if x.size else 0.0
    params["peak_scale"] = None
    if peak > 1.0:
        params["peak_scale"] = 1.0 / peak
        x = x / peak
    return x.astype(np.float32), beats, params
