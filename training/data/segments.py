"""Per-beat training segments: each inter-beat interval resampled to 10 poses (paper, section 3.4).

Interval ``i`` is ``[b_i, b_{i+1})`` of the prepared sequence's ``beats_s``; its poses are taken at
``b_i + k (b_{i+1} - b_i) / 10``, ``k = 0..9``, by slerp (rotations) and linear interpolation
(root translation, absolute metres) between the neighbouring frames, and its music is
:func:`mdot_live.audio.features.beat_features` of the same interval (the same function the live path
uses). Intervals that run past the motion's last frame are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mdot_live.audio.features import beat_features
from training.data.prepare import PreparedSequence
from training.data.retime import resample_motion_at

__all__ = ["FRAMES_PER_BEAT", "BeatSegments", "beat_segments"]

FRAMES_PER_BEAT = 10


@dataclass
class BeatSegments:
    """Beat segments of one sequence: ``rotations (N,10,24,3,3)``, ``root_translation (N,10,3)``,
    ``music (N,10,dim)`` (zeros when ``has_music`` is False), ``duration_s (N,)``."""

    rotations: np.ndarray
    root_translation: np.ndarray
    music: np.ndarray
    duration_s: np.ndarray
    style: str
    name: str
    has_music: bool

    def __len__(self) -> int:
        return self.rotations.shape[0]


def beat_segments(seq: PreparedSequence, *, frames_per_beat: int = FRAMES_PER_BEAT,
                  music_dim: int | None = None) -> BeatSegments:
    """Split a prepared sequence into its inter-beat intervals, 10 poses each.

    Parameters
    ----------
    seq : PreparedSequence
    frames_per_beat : int
    music_dim : int, optional
        Width of the zero music block of a motion-only sequence (its ``music_features`` width,
        which is kept even with zero rows, when omitted).
    """
    beats = np.asarray(seq.beats_s, dtype=np.float64)
    last_s = (seq.num_frames - 1) / seq.fps
    beats = beats[(beats >= 0) & (beats <= last_s)]
    dim = seq.music_features.shape[1] if music_dim is None else music_dim
    if beats.size < 2:
        empty = np.zeros((0, frames_per_beat))
        return BeatSegments(np.zeros((0, frames_per_beat, 24, 3, 3), np.float32),
                            np.zeros((0, frames_per_beat, 3), np.float32),
                            np.zeros((0, frames_per_beat, dim), np.float32), empty[:, 0], seq.style, seq.name,
                            seq.has_audio and len(seq.music_features) > 0)
    frac = np.arange(frames_per_beat) / frames_per_beat
    times = beats[:-1, None] + np.diff(beats)[:, None] * frac  # (N, 10) seconds
    rot, trans = resample_motion_at(seq.rotations, seq.root_translation, times.reshape(-1) * seq.fps)
    n = len(beats) - 1
    has_music = bool(seq.has_audio and len(seq.music_features) > 0)
    if has_music:
        music = beat_features(seq.music_features, feature_fps=seq.feature_fps, beat_times_s=beats,
                              frames_per_beat=frames_per_beat)
    else:
        music = np.zeros((n, frames_per_beat, dim), np.float32)
    return BeatSegments(rotations=rot.reshape(n, frames_per_beat, 24, 3, 3),
                        root_translation=trans.reshape(n, frames_per_beat, 3), music=music.astype(np.float32),
                        duration_s=np.diff(beats), style=seq.style, name=seq.name, has_music=has_music)
