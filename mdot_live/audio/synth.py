"""Built-in demo music with known beats: drums, bass and chords at a chosen tempo and meter.

Used by the live demo when no song is given and by the beat-tracker tests, which need audio whose
beat and downbeat times are known exactly.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from mdot_live.core.errors import ConfigError

__all__ = ["DEMO_DEFAULT_STYLE", "DEMO_MUSIC", "demo_music", "SynthMusic", "beat_grid", "click_track", "synth_music"]

# A minor-key loop, one chord per bar: Am, F, C, G (root frequencies in Hz, then the triad's ratios).
_CHORD_ROOTS_HZ = (110.0, 87.31, 130.81, 98.0)
_MINOR = (1.0, 1.1892, 1.4983)
_MAJOR = (1.0, 1.2599, 1.4983)
_CHORD_QUALITIES = (_MINOR, _MAJOR, _MAJOR, _MAJOR)


class SynthMusic(NamedTuple):
    """A synthesised piece and its ground truth.

    Attributes
    ----------
    y : np.ndarray, shape (n_samples,), float32
        Mono audio in [-1, 1].
    sr : int
        Sample rate in Hz.
    beat_times_s : np.ndarray, shape (n_beats,)
        Onset time of every beat, in seconds.
    downbeat_times_s : np.ndarray, shape (n_bars,)
        The first beat of every bar, in seconds.
    """

    y: np.ndarray
    sr: int
    beat_times_s: np.ndarray
    downbeat_times_s: np.ndarray


def beat_grid(bpm: float | Sequence[tuple[float, float]], *, duration_s: float, start_s: float = 0.0) -> np.ndarray:
    """Beat times for a constant tempo or a piecewise-constant tempo map.

    Parameters
    ----------
    bpm : float or sequence of (time_s, bpm)
        A tempo, or tempo changes: each pair sets the tempo from ``time_s`` on (the first pair's
        time is ignored). A change takes effect at the first beat at or after its time.
    duration_s : float
        Beats strictly before this time are returned.
    start_s : float
        Time of the first beat.

    Returns
    -------
    beat_times_s : np.ndarray, shape (n_beats,)
    """
    changes = [(0.0, float(bpm))] if np.isscalar(bpm) else [(float(t), float(b)) for t, b in bpm]
    if not changes or any(b <= 0 for _, b in changes):
        raise ConfigError(f"tempo must be positive, got {bpm!r}")
    beats = []
    t = float(start_s)
    while t < duration_s:
        beats.append(t)
        current = [b for (ct, b) in changes[1:] if ct <= t + 1e-9]
        period = 60.0 / (current[-1] if current else changes[0][1])
        t += period
    return np.asarray(beats)


def _decay(n: int, sr: int, tau_s: float) -> np.ndarray:
    return np.exp(-np.arange(n) / (tau_s * sr))


def _add(y: np.ndarray, at: int, sound: np.ndarray) -> None:
    end = min(len(y), at + len(sound))
    if at < end:
        y[at:end] += sound[: end - at]


def _kick(sr: int, rng: np.random.Generator) -> np.ndarray:
    n = int(0.25 * sr)
    t = np.arange(n) / sr
    freq = 45.0 + 85.0 * np.exp(-t / 0.03)
    phase = 2 * np.pi * np.cumsum(freq) / sr
    click = np.zeros(n)
    click[: int(0.002 * sr)] = rng.standard_normal(int(0.002 * sr)) * 0.3
    return np.sin(phase) * _decay(n, sr, 0.08) + click


def _snare(sr: int, rng: np.random.Generator) -> np.ndarray:
    n = int(0.2 * sr)
    noise = rng.standard_normal(n)
    noise = noise - np.concatenate([[0.0], noise[:-1]]) * 0.6  # tilt towards the highs
    tone = np.sin(2 * np.pi * 185.0 * np.arange(n) / sr)
    return (0.45 * noise * _decay(n, sr, 0.05) + 0.5 * tone * _decay(n, sr, 0.03)) * 0.9


def _hat(sr: int, rng: np.random.Generator) -> np.ndarray:
    n = int(0.05 * sr)
    noise = rng.standard_normal(n)
    noise = np.diff(noise, prepend=0.0)  # high-pass
    return 0.12 * noise * _decay(n, sr, 0.012)


def _tone(freq_hz: float, n: int, sr: int, harmonics: Sequence[float]) -> np.ndarray:
    t = np.arange(n) / sr
    return sum(a * np.sin(2 * np.pi * freq_hz * (k + 1) * t) for k, a in enumerate(harmonics))


def synth_music(
    *,
    bpm: float | Sequence[tuple[float, float]] = 120.0,
    meter: int = 4,
    duration_s: float = 20.0,
    sr: int = 24000,
    seed: int = 0,
    start_s: float = 0.0,
) -> SynthMusic:
    """A drum, bass and chord loop with known beats.

    Drums: kick on every downbeat (and on beat 3 in 4/4), snare on the back beats (2 and 4 in 4/4;
    2 and 3, softer, in 3/4), hi-hats on every eighth note. Bass: the chord root on every beat.
    Chords: one sustained triad per bar (Am, F, C, G).

    Parameters
    ----------
    bpm : float or sequence of (time_s, bpm)
        Tempo in beats per minute, or a tempo map (see :func:`beat_grid`).
    meter : int
        Beats per bar, 3 or 4.
    duration_s : float
        Length in seconds.
    sr : int
        Sample rate in Hz.
    seed : int
        Seed of the noise in the drums and of small velocity variations.
    start_s : float
        Time of the first beat (silence before it).

    Returns
    -------
    SynthMusic
    """
    if meter not in (3, 4):
        raise ConfigError(f"meter must be 3 or 4, got {meter}")
    if duration_s <= 0 or sr <= 0:
        raise ConfigError(f"duration_s and sr must be positive, got duration_s={duration_s}, sr={sr}")
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * sr))
    beats = beat_grid(bpm, duration_s=duration_s, start_s=start_s)
    downbeats = beats[::meter]
    drums = np.zeros(n)
    bass = np.zeros(n)
    chords = np.zeros(n)
    kick, snare, hat = _kick(sr, rng), _snare(sr, rng), _hat(sr, rng)
    periods = np.diff(np.append(beats, beats[-1] + (beats[-1] - beats[-2] if len(beats) > 1 else 0.5)))
    for i, (b, period) in enumerate(zip(beats, periods)):
        pos = i % meter
        bar = i // meter
        at = int(round(b * sr))
        vel = 1.0 + 0.05 * rng.standard_normal()
        if pos == 0 or (meter == 4 and pos == 2):
            _add(drums, at, vel * kick * (1.0 if pos == 0 else 0.8))
        if meter == 4 and pos in (1, 3):
            _add(drums, at, vel * snare)
        if meter == 3 and pos in (1, 2):
            _add(drums, at, vel * snare * 0.55)
        _add(drums, at, hat * 1.3)
        _add(drums, int(round((b + period / 2) * sr)), hat * 0.6)
        root = _CHORD_ROOTS_HZ[bar % 4]
        note_n = int(0.9 * period * sr)
        env = np.minimum(1.0, np.arange(note_n) / (0.005 * sr)) * _decay(note_n, sr, 0.35 * period)
        _add(bass, at, 0.35 * env * _tone(root / 2, note_n, sr, (1.0, 0.5, 0.25)))
        if pos == 0:
            bar_n = int(meter * period * sr)
            attack = np.minimum(1.0, np.arange(bar_n) / (0.02 * sr))
            release = np.minimum(1.0, (bar_n - np.arange(bar_n)) / (0.05 * sr))
            triad = sum(_tone(2 * root * r, bar_n, sr, (1.0, 0.3)) for r in _CHORD_QUALITIES[bar % 4])
            _add(chords, at, 0.07 * attack * release * triad)
    y = 0.55 * drums + bass + chords
    peak = float(np.max(np.abs(y))) if n else 0.0
    if peak > 0.95:
        y *= 0.95 / peak
    return SynthMusic(y.astype(np.float32), sr, beats, downbeats)


def click_track(
    *,
    beat_times_s: np.ndarray,
    duration_s: float,
    sr: int,
    downbeat_times_s: np.ndarray | None = None,
    click_hz: float = 1000.0,
) -> np.ndarray:
    """Short sine clicks at the given times (an octave higher on downbeats).

    Parameters
    ----------
    beat_times_s : np.ndarray, shape (n_beats,)
        Click times in seconds.
    duration_s : float
        Length of the result in seconds.
    sr : int
        Sample rate in Hz.
    downbeat_times_s : np.ndarray, optional
        Beats (matched within 1 ms) that get the higher click.
    click_hz : float
        Pitch of the ordinary click.

    Returns
    -------
    y : np.ndarray, shape (round(duration_s * sr),), float32
    """
    y = np.zeros(int(round(duration_s * sr)))
    n = int(0.03 * sr)
    env = _decay(n, sr, 0.006)
    t = np.arange(n) / sr
    down = np.asarray([] if downbeat_times_s is None else downbeat_times_s, dtype=np.float64)
    for b in np.asarray(beat_times_s, dtype=np.float64):
        accent = down.size > 0 and np.min(np.abs(down - b)) < 1e-3
        f = 2 * click_hz if accent else click_hz
        _add(y, int(round(b * sr)), 0.8 * env * np.sin(2 * np.pi * f * t))
    return y.astype(np.float32)


#: The built-in demo pieces: meter and tempo (BPM) per style, typical of each dance.
DEMO_MUSIC = {"waltz": (3, 87.0), "tango": (4, 128.0), "cha-cha": (4, 120.0), "rumba": (4, 104.0)}
DEMO_DEFAULT_STYLE = "cha-cha"


def demo_music(style: str, *, duration_s: float, tempo_bpm: float | None, sr: int, seed: int = 0):
    """The built-in demo piece for a style: ``(SynthMusic, style)`` (auto: the default style)."""
    style = DEMO_DEFAULT_STYLE if style == "auto" else style
    meter, bpm = DEMO_MUSIC[style]
    music = synth_music(bpm=bpm if tempo_bpm is None else tempo_bpm, meter=meter, duration_s=duration_s, sr=sr,
                        seed=seed, start_s=0.5)
    return music, style
