"""Bring an offline beat track to its dance style's beat level (quarter notes, not eighths).

librosa's offline tracker counts some waltzes at eighth notes (docs/data.md: 8 of the 28 waltz
songs). A dance generated on such beats runs at twice the tempo it was trained for, so data
preparation, ``mdot generate`` and the benchmarks bring every track to its style's level with the
style's median beat interval as the hint (stored in checkpoints as
``metadata["style_stats"][style]["beat_interval_s"]``; ``Generator.beat_interval_hint_s`` reads it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mdot_live.core.errors import DataError

__all__ = ["BEAT_OVERHANG_S", "fit_beats_to_song", "fix_beat_level", "read_beat_times"]


def read_beat_times(path: str | Path) -> np.ndarray:
    """Beat times (s) from a text file: the first number of each line; blank and ``#`` lines skipped.

    Reads ``mdot beats --out`` files (``time_s emitted_s confidence``) and beat annotations
    (``time_s<TAB>beat_in_bar``, as in the GTZAN and ballroom sets) alike.

    Raises
    ------
    DataError
        Naming the file when it is missing, a line does not start with a number, or the times are
        not increasing.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"beat file not found: {path}")
    times = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        try:
            times.append(float(line.split()[0]))
        except ValueError as exc:
            raise DataError(f"{path}, line {n}: not a beat line ('time_s ...'): {line[:40]!r}") from exc
    beats = np.asarray(times, dtype=np.float64)
    if np.any(np.diff(beats) <= 0) or not np.isfinite(beats).all():
        raise DataError(f"{path}: beat times must be finite and increasing")
    return beats


def fix_beat_level(beats_s: np.ndarray, *, start_s: float, end_s: float, hint_s: float, onset: np.ndarray,
                   onset_fps: float) -> tuple[np.ndarray, dict | None]:
    """Bring a beat track tracked at twice or half its style's tempo to the style's level.

    Twice (median interval within a quarter octave of ``hint_s / 2``): every other beat is kept,
    the parity with the larger summed onset strength at its beats (a music-only choice). Half:
    a beat is inserted halfway between neighbours. Otherwise the beats are returned unchanged.

    Parameters
    ----------
    beats_s : np.ndarray, shape (n,)
        Beat times, seconds.
    start_s, end_s : float
        The span whose median interval decides the level.
    hint_s : float
        The style's median beat interval, seconds.
    onset : np.ndarray, shape (frames,)
        Onset strength per feature frame (chooses which half of a doubled track to keep).
    onset_fps : float
        Frame rate of ``onset``.

    Returns
    -------
    beats_s : np.ndarray
        The beats at the style's level.
    fix : dict or None
        ``{"from_interval_s", "action": "halved" | "doubled", ...}``, or None when nothing changed.
    """
    inside = beats_s[(beats_s >= start_s) & (beats_s <= end_s)]
    if inside.size < 4:
        return beats_s, None
    ibi = float(np.median(np.diff(inside)))
    level = np.log2(ibi / hint_s)
    if abs(level + 1) < 0.25:
        idx = np.clip(np.round(beats_s * onset_fps).astype(int) - 1, 0, len(onset) - 1)
        strength = [float(onset[idx[p::2]].sum()) for p in (0, 1)]
        parity = int(np.argmax(strength))
        return beats_s[parity::2], {"from_interval_s": ibi, "action": "halved", "kept_parity": parity}
    if abs(level - 1) < 0.25:
        mids = 0.5 * (beats_s[:-1] + beats_s[1:])
        return np.sort(np.concatenate([beats_s, mids])), {"from_interval_s": ibi, "action": "doubled"}
    return beats_s, None


BEAT_OVERHANG_S = 0.5
"""How far past a song's end given beats may reach (a tracker's last, predicted beat) before it is an error."""


def fit_beats_to_song(beats_s, *, song_s: float, what: str = "the song") -> tuple[np.ndarray, list[str]]:
    """Given beat times checked against the song they are for: ``(beats, notes)``.

    Beats up to :data:`BEAT_OVERHANG_S` past the end are dropped (a tracker's predicted beat);
    further ones are an error (a beat file of another, longer song); a track that ends before
    the song does is danced to its last beat, and ``notes`` says so in one line.

    Raises
    ------
    DataError
        Beats beyond the song's end, or fewer than two within it.
    """
    beats = np.sort(np.asarray(beats_s, dtype=np.float64).reshape(-1))
    notes: list[str] = []
    if beats.size and beats[-1] > song_s + BEAT_OVERHANG_S:
        late = int(np.sum(beats > song_s + BEAT_OVERHANG_S))
        raise DataError(f"the beats run to {beats[-1]:.1f} s but {what} lasts {song_s:.1f} s ({late} beat(s) past "
                        "its end): a beat file of another song?")
    beats = beats[beats <= song_s]
    if beats.size < 2:
        raise DataError(f"{beats.size} given beat(s) fall within {what} ({song_s:.1f} s); a dance needs at least two")
    if beats.size >= 2 and song_s - beats[-1] > 2.0 * float(np.median(np.diff(beats))):
        notes.append(f"the beats end at {beats[-1]:.1f} s, the song at {song_s:.1f} s: dancing to the last beat")
    return beats, notes
