"""Synthetic beat segments in the format of :func:`training.data.segments.beat_segments`, for fast tests."""

from __future__ import annotations

import numpy as np

from mdot_live.core import rotations as R
from training.data.segments import BeatSegments

STYLE_AMPLITUDE = {"waltz": 0.3, "tango": 0.5, "cha-cha": 0.7, "rumba": 0.4}


def synthetic_segments(n_sequences: int = 4, n_beats: int = 24, music_dim: int = 53, seed: int = 0,
                       styles=("waltz", "rumba"), motion_only: int = 0) -> list[BeatSegments]:
    """Sequences whose joints swing once per beat (amplitude by style) while the music pulses.

    The swing's phase restarts on each beat and slows there, so real windows have accents on beats.
    """
    rng = np.random.default_rng(seed)
    out = []
    for q in range(n_sequences + motion_only):
        style = styles[q % len(styles)]
        amp = STYLE_AMPLITUDE[style]
        axes = rng.normal(size=(24, 3))
        axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
        phase = np.arange(10) / 10.0
        swing = amp * np.sin(np.pi * phase) ** 2  # zero velocity at the beat
        aa = swing[None, :, None, None] * axes[None, None] * (1 + 0.1 * rng.normal(size=(n_beats, 1, 24, 1)))
        rot = R.axis_angle_to_matrix(aa).astype(np.float32)
        heading = np.cumsum(np.full(n_beats * 10, 0.01)).reshape(n_beats, 10)
        yaw = R.axis_angle_to_matrix(np.stack([np.zeros_like(heading), heading, np.zeros_like(heading)], -1))
        rot[:, :, 0] = yaw @ rot[:, :, 0]
        trans = np.zeros((n_beats, 10, 3), np.float32)
        trans[..., 1] = 0.9
        trans[..., 0] = np.linspace(0, 0.02 * n_beats, n_beats * 10).reshape(n_beats, 10)
        has_music = q < n_sequences
        music = np.zeros((n_beats, 10, music_dim), np.float32)
        if has_music:
            music = (rng.normal(size=(n_beats, 10, music_dim)) * 0.1 + amp).astype(np.float32)
            music[:, 0, -1] += 3.0  # an onset at every beat
        out.append(BeatSegments(rotations=rot, root_translation=trans, music=music,
                                duration_s=np.full(n_beats, 0.5 + 0.1 * (q % 3)), style=style,
                                name=f"SYN_{style}_{q}", has_music=has_music))
    return out
