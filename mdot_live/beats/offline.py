"""Offline beats: librosa's whole-song tracker, for training segments and offline dancing.

The live path never uses it; its gap to the online tracker is measured (docs/beats.md).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from mdot_live.audio.features import load_audio
from mdot_live.core.errors import AudioError
from mdot_live.core.paths import cache_dir

__all__ = ["offline_beats"]


def offline_beats(
    *, y: np.ndarray | None = None, sr: int | None = None, path: str | Path | None = None
) -> np.ndarray:
    """Beat times from librosa's offline tracker (dynamic programming over the whole song).

    Parameters
    ----------
    y : np.ndarray, shape (n_samples,), optional
        Mono audio; when omitted, ``path`` is decoded at 22050 Hz.
    sr : int, optional
        Sample rate of ``y`` in Hz (required with ``y``).
    path : str or Path, optional
        The audio file. When given, the result is cached under ``cache_dir("beats")``, keyed by
        the file's content hash and librosa's version.

    Returns
    -------
    beat_times_s : np.ndarray, shape (n_beats,), float64
    """
    import librosa

    if y is None and path is None:
        raise AudioError("offline_beats needs y and sr, or path: no audio given")
    if y is not None and sr is None:
        raise AudioError("offline_beats: sr is required with y")
    cache_file = None
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise AudioError(f"audio file not found: {path}")
        h = hashlib.sha1(path.read_bytes())
        h.update(json.dumps({"librosa": librosa.__version__, "sr": sr, "given_y": y is not None}).encode())
        if y is not None:
            h.update(np.ascontiguousarray(y, dtype=np.float32).tobytes())
        cache_file = cache_dir("beats") / f"{h.hexdigest()}.npy"
        if cache_file.is_file():
            try:
                return np.load(cache_file)
            except (OSError, ValueError):
                pass  # a damaged cache entry is recomputed and overwritten
        if y is None:
            sr = 22050
            y = load_audio(path, sr=sr)
    _, beats = librosa.beat.beat_track(y=np.asarray(y, dtype=np.float32), sr=sr, units="time")
    beats = np.asarray(beats, dtype=np.float64)
    if cache_file is not None:
        tmp = cache_file.with_suffix(".tmp.npy")
        np.save(tmp, beats)
        tmp.replace(cache_file)
    return beats
