"""Meter (3 or 4 beats a bar): the tracker's guess and downbeat (:class:`MeterGuess`), and graded
bar-periodicity evidence from a few seconds of feature frames (:func:`meter_features`).

:func:`meter_features` needs only the beat period: it compares how well the music repeats after 3
beats and after 4 (frame-level autocorrelation of onset strength, band energies and their flux,
chroma and timbre), and how much of the per-beat variation of timbre, chroma, accent and bass the
position in a 3-beat or 4-beat bar explains (beyond chance). Each is "3/4 minus 4/4": positive
for triple metre. They were chosen on GTZAN excerpts and their 3/4 versions cut one beat a bar
(``training/train_style.py``), not on the dance songs.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from mdot_live.core.errors import DataError

__all__ = ["METER_FEATURES", "MeterGuess", "meter_features"]

METER_FEATURES = ("onset_3v4", "low_3v4", "band_flux_3v4", "band_energy_3v4", "chroma_3v4", "mfcc_3v4",
                  "beat_mfcc_3v4", "beat_chroma_3v4", "beat_accent_3v4", "beat_low_3v4")
"""The graded 3/4-minus-4/4 evidence :func:`meter_features` returns, in order."""
N_BANDS = 8  # cepstrally smoothed mel bands behind the band features (the lowest two: "low")


class MeterGuess:
    """Meter (3 or 4) and downbeat phase from beat-synchronous accents and harmonic change.

    Each beat contributes the chroma of the interval that starts on it and its activation peak
    (accent); a chord change at a beat, and less surely a strong accent, point to a downbeat. Among meters
    3 and 4 and their phases, the one whose "downbeats" stand out most from the other beats wins.
    """

    def __init__(self, memory_beats: int = 48, accent_weight: float = 0.25) -> None:
        self.memory = memory_beats
        self.accent_weight = accent_weight
        self.reset()

    def reset(self) -> None:
        self.accent: list[float] = []
        self.chroma: list[np.ndarray | None] = []
        self.count = 0
        self.meter: int | None = None
        self.phase = 0
        #: best downbeat contrast of meter 3 minus that of meter 4 at the last beat (0 until 13 beats):
        #: the graded evidence behind :attr:`meter`, read by the style recogniser.
        self.evidence = 0.0

    def add_beat(self, accent: float, previous_interval_chroma: np.ndarray | None) -> None:
        """Beat number ``count`` has passed; the chroma is that of the interval it closed."""
        self.accent.append(accent)
        self.chroma.append(None)
        if previous_interval_chroma is not None and len(self.chroma) >= 2:
            c = previous_interval_chroma
            self.chroma[-2] = c / (np.linalg.norm(c) + 1e-9)
        self.accent = self.accent[-self.memory :]
        self.chroma = self.chroma[-self.memory :]
        self.count += 1
        if len(self.accent) < 13:
            return
        acc = np.asarray(self.accent[:-1])
        chg = np.zeros(len(acc))
        for j in range(1, len(acc)):
            a, b = self.chroma[j], self.chroma[j - 1]
            if a is not None and b is not None:
                chg[j] = 1.0 - float(a @ b)
        acc = (acc - acc.mean()) / (acc.std() + 1e-9)
        chg = (chg - chg.mean()) / (chg.std() + 1e-9)
        score = chg + self.accent_weight * acc  # harmonic change is the surer downbeat cue
        idx = np.arange(self.count - len(self.accent), self.count - 1)
        best = (-np.inf, None, 0)
        per_meter = {3: -np.inf, 4: -np.inf}
        for m in (3, 4):
            usable = len(score) - len(score) % m
            sc, ix = score[-usable:], idx[-usable:]
            for ph in range(m):
                on = (ix % m) == ph
                contrast = sc[on].mean() - sc[~on].mean()
                per_meter[m] = max(per_meter[m], contrast)
                if contrast > best[0]:
                    best = (contrast, m, ph)
        self.evidence = float(per_meter[3] - per_meter[4])
        if best[0] > 0.5:
            self.meter, self.phase = best[1], best[2]

    def beat_in_bar(self, beat_index: int) -> int | None:
        if self.meter is None:
            return None
        return (beat_index - self.phase) % self.meter + 1


@lru_cache(maxsize=4)
def _band_map(feature_config) -> np.ndarray:
    """(n_mfcc, N_BANDS + 1): MFCC -> the mean smoothed log mel (dB) of each band, then of the bass."""
    from mdot_live.audio.features import mfcc_basis

    basis = mfcc_basis(feature_config)
    edges = np.linspace(0, basis.shape[1], N_BANDS + 1).astype(int)
    cols = [basis[:, a:b].mean(axis=1) for a, b in zip(edges[:-1], edges[1:])]
    return np.stack(cols + [basis[:, :6].mean(axis=1)], axis=1)  # bass: the lowest 6 mel bands, < ~270 Hz


def _refine_period(o: np.ndarray, period: float, rel: float = 0.04) -> float:
    """The beat period refined to the onset autocorrelation's peak within +-``rel`` of it (parabolic)."""
    o = o - o.mean()
    n = len(o)
    lags = np.arange(max(2, int(np.floor(period * (1 - rel)))), int(np.ceil(period * (1 + rel))) + 1)
    lags = lags[lags < n - 20]
    if len(lags) < 3:
        return float(period)
    r = np.array([o[L:] @ o[:-L] / (n - L) for L in lags])
    i = int(np.argmax(r))
    if 0 < i < len(r) - 1:
        d = r[i - 1] - 2 * r[i] + r[i + 1]
        return float(lags[i] + (0.5 * (r[i - 1] - r[i + 1]) / d if d < 0 else 0.0))
    return float(lags[i])


def _ac_3v4(x: np.ndarray, period: float, rel: float = 0.02) -> float:
    """Normalised autocorrelation of ``x`` (n,) or (n, d) (means removed, columns pooled) at 3 periods
    minus that at 4, each the best lag within +-``rel`` of it (at least +-1 frame); a lag the window
    is too short for reads 0."""
    x = x[:, None] if x.ndim == 1 else x
    x = x - x.mean(axis=0)
    n = len(x)
    energy = np.concatenate([[0.0], np.cumsum(np.einsum("ij,ij->i", x, x))])
    out = []
    for lag in (3 * period, 4 * period):
        w = max(1, int(np.ceil(rel * lag)))
        best = None
        for L in range(int(np.floor(lag)) - w + 1, int(np.ceil(lag)) + w):
            if 1 <= L < n - 8:
                num = float(np.einsum("ij,ij->", x[L:], x[:-L]))
                r = num / np.sqrt((energy[n] - energy[L]) * energy[n - L] + 1e-12)
                best = r if best is None else max(best, r)
        out.append(0.0 if best is None else best)
    return out[0] - out[1]


def _eta(v: np.ndarray, m: int) -> float:
    """Share of the variance of the beat sequence ``v`` (n,) or (n, d) explained by the position in
    an ``m``-beat bar, less its chance value (m - 1) / (n - 1); 0 for fewer than 2 bars."""
    v = v[:, None] if v.ndim == 1 else v
    n = len(v)
    if n < 2 * m:
        return 0.0
    v = v - v.mean(axis=0)
    g = np.arange(n) % m
    between = sum(float(np.sum(v[g == j].mean(axis=0) ** 2)) * int(np.sum(g == j)) for j in range(m))
    return between / (float(np.sum(v * v)) + 1e-12) - (m - 1) / (n - 1)


def meter_features(frames: np.ndarray, *, period_frames: float, feature_config) -> np.ndarray:
    """The :data:`METER_FEATURES` of a window of feature frames, given the beat period in frames.

    ``frames``: rows of :class:`~mdot_live.audio.features.StreamingFeatures` (a few seconds; the
    style recogniser passes its last 8 s). A window shorter than two beats gives zeros. Cost: about
    2 ms for 8 s of frames.
    """
    if not period_frames > 1.0:
        raise DataError(f"meter_features needs a beat period above 1 frame, got {period_frames}")
    c = feature_config
    frames = np.asarray(frames, dtype=np.float64)
    onset = frames[:, c.onset_column]
    if len(onset) < 2 * period_frames + 2:
        return np.zeros(len(METER_FEATURES))
    T = _refine_period(onset, float(period_frames))
    bands = frames[:, :c.n_mfcc] @ _band_map(c)  # small: a big BLAS product here costs threads
    energy, bass = bands[:, :N_BANDS], bands[:, N_BANDS]
    flux = np.maximum(0.0, np.diff(energy, axis=0, prepend=energy[:1]))
    low = energy[:, :2].mean(axis=1)
    chroma = frames[:, 2 * c.n_mfcc: 2 * c.n_mfcc + c.n_chroma]
    timbre = frames[:, 1:c.n_mfcc]
    out = [_ac_3v4(x, T) for x in (onset, low, flux, energy, chroma, timbre)]
    # beat-synchronous: beats on the comb of period T that best fits the (smoothed) onset strength
    sm = np.convolve(onset, [0.25, 0.5, 0.25], mode="same")
    phases = np.arange(0.0, T, 0.5)
    ks = np.arange(int((len(sm) - 1) / T) + 1) * T
    pos = phases[:, None] + ks[None, :]
    ok = pos < len(sm) - 1
    fit = np.where(ok, np.interp(np.where(ok, pos, 0.0), np.arange(len(sm)), sm), 0.0).sum(1) / ok.sum(1)
    starts = np.arange(phases[int(np.argmax(fit))], len(onset) - T, T)
    if len(starts) < 4:
        return np.array(out + [0.0] * 4, dtype=np.float64)
    a = np.round(starts).astype(int)
    e = np.round(starts + T).astype(int)
    half = max(1, int(round(T / 8)))
    padded = np.concatenate([np.full(half, -np.inf), onset, np.full(half, -np.inf)])
    accent = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1).max(axis=1)[a]
    per_beat = np.concatenate([timbre, chroma, bass[:, None]], axis=1)
    cs = np.concatenate([np.zeros((1, per_beat.shape[1])), np.cumsum(per_beat, axis=0)])
    means = (cs[e] - cs[a]) / (e - a)[:, None]
    nt, nc = timbre.shape[1], chroma.shape[1]
    for v in (means[:, :nt], means[:, nt:nt + nc], accent, means[:, -1]):
        out.append(_eta(v, 3) - _eta(v, 4))
    return np.array(out, dtype=np.float64)
