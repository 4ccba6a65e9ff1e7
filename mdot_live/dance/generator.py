"""A trained MDOT-Net generator, ready to dance: checkpoint loading, streaming and offline generation.

The live path calls :meth:`Generator.init` once and :meth:`Generator.step` once per beat with the
features of the interval that just ended (contracts.md); :meth:`Generator.generate` runs the same
steps over a whole song and time-warps the beats onto a fixed frame rate.

Noise is a function of ``(seed, beat index)``, so a state can be stepped again from any point and
streaming gives the same poses as :meth:`Generator.generate` for the same inputs and seed.

Each generated beat is kept upright and near its style's floor (:mod:`mdot_live.dance.posture`) before it
is returned, and the model goes on from the corrected pose.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from mdot_live.core import rotations as R
from mdot_live.dance.checkpoint import Checkpoint, load_checkpoint
from mdot_live.core.errors import CheckpointError, ConfigError, DataError
from mdot_live.dance.model import MDOTGenerator, ModelConfig, ModelState
from mdot_live.core.motion import Motion
from mdot_live.core.paths import ASSET_DIR
from mdot_live.core.skeleton import forward_kinematics
from mdot_live.dance.posture import DEFAULT_GROUNDING, StylePosture, stabilise_beat

__all__ = ["DEFAULT_CHECKPOINT", "GeneratedBeat", "GeneratorState", "Generator", "retime_beats"]

log = logging.getLogger(__name__)

DEFAULT_CHECKPOINT = ASSET_DIR / "mdot_default.pt"
"""The shipped checkpoint (trained on the training split of the Tang et al. dataset)."""


@dataclass
class GeneratedBeat:
    """The poses of one coming inter-beat interval: ``rotations (10, 24, 3, 3)``, ``root_translation (10, 3)`` m,
    and their joint positions ``(10, 24, 3)`` m (computed once, here; the scheduler reads them)."""

    rotations: np.ndarray
    root_translation: np.ndarray
    positions: np.ndarray | None = None


@dataclass(frozen=True)
class GeneratorState:
    """Where a streaming dance stands: the model state, the style id, the seed and the beat count."""

    model: ModelState
    style_id: int
    seed: int
    beats: int = 0


def _noise(seed: int, beat: int, dim: int) -> torch.Tensor:
    gen = torch.Generator().manual_seed((int(seed) * 1_000_003 + int(beat)) % (2**63 - 1))
    return torch.randn(1, dim, generator=gen)


class Generator:
    """An MDOT-Net generator with its normalisation, style list, feature config and seed poses."""

    def __init__(self, ckpt: Checkpoint, *, source: str = "<memory>", grounding: float = DEFAULT_GROUNDING) -> None:
        from mdot_live.audio.features import FeatureConfig

        if not 0.0 <= grounding <= 1.0:
            raise ConfigError(f"grounding must be between 0 and 1, got {grounding}")
        self.source = source
        try:
            self.feature_config = FeatureConfig.from_dict(dict(ckpt.feature_config))
        except (TypeError, ValueError) as exc:
            raise CheckpointError(f"{source}: incompatible feature config ({exc})") from exc
        self.config = ModelConfig.from_dict(dict(ckpt.model_config))
        if self.feature_config.dim != self.config.music_dim:
            raise CheckpointError(f"{source}: the feature config gives {self.feature_config.dim} features per frame, "
                                  f"the model expects {self.config.music_dim}")
        self.model = MDOTGenerator(self.config)
        try:
            self.model.load_state_dict(ckpt.weights)
        except RuntimeError as exc:
            raise CheckpointError(f"{source}: weights do not fit the model ({exc})") from exc
        self.model.music_mean.copy_(ckpt.normalization["music_mean"].float())
        self.model.music_std.copy_(ckpt.normalization["music_std"].float())
        self.model.eval()
        self.styles: list[str] = list(ckpt.styles)
        self.seed_poses = {s: (p["rotations"].float(), p["root_translation"].float())
                           for s, p in ckpt.normalization["seed_poses"].items()}
        self.rest_offsets = ckpt.rest_offsets.double().numpy()
        self.metadata = dict(ckpt.metadata)
        self.frames_per_beat = self.config.frames_per_beat
        self.grounding = float(grounding)
        self.style_stats: dict[str, dict] = dict(self.metadata.get("style_stats") or {})
        self.posture = {s: StylePosture(float(v["foot_height_m"]), float(v["root_tilt_p99_deg"]))
                        for s, v in self.style_stats.items()}
        """Per style: the floor and tilt limit that keep long dances upright (empty: no stabilising)."""
        if not self.posture:
            log.warning("%s stores no per-style posture facts (metadata['style_stats']); dances are not kept "
                        "upright or on the floor (stamp it: python -m training.stamp)", source)

    @classmethod
    def load(cls, path: str | Path | None = None, *, grounding: float = DEFAULT_GROUNDING) -> "Generator":
        """Load a checkpoint (``None``: the shipped one); :class:`CheckpointError` if missing or bad."""
        path = Path(path) if path is not None else DEFAULT_CHECKPOINT
        return cls(load_checkpoint(path), source=str(path), grounding=grounding)

    def beat_interval_hint_s(self, style: str) -> float | None:
        """The style's median beat interval in the training data (None for checkpoints without it)."""
        self._style_id(style)
        value = self.style_stats.get(style, {}).get("beat_interval_s")
        return None if value is None else float(value)

    # ------------------------------------------------------------------ streaming
    def _style_id(self, style: str) -> int:
        if style not in self.styles:
            raise ConfigError(f"unknown style {style!r}; {self.source} knows {', '.join(self.styles)}")
        return self.styles.index(style)

    def start_pose(self, style: str, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
        """The pose a dance of ``style`` and ``seed`` starts from: rotations (24, 3, 3), root (3,)."""
        rot, trans = self.seed_poses[style]
        k = int(np.random.default_rng(int(seed)).integers(rot.shape[0]))
        return rot[k], trans[k]

    def init(self, style: str, seed: int = 0) -> GeneratorState:
        """A fresh dance in ``style``; ``seed`` picks the start pose and every beat's noise."""
        sid = self._style_id(style)
        rot, trans = self.start_pose(style, seed)
        model_state = self.model.init_state(rot[None].clone(), trans[None].clone())
        return GeneratorState(model=model_state, style_id=sid, seed=int(seed), beats=0)

    def restyle(self, state: GeneratorState, style: str) -> GeneratorState:
        """The same dance going on in ``style`` (the live style recogniser's decision after a provisional
        start, or its one revision): pose, beat count and seed are kept, only the style id changes."""
        return replace(state, style_id=self._style_id(style))

    def step(self, state: GeneratorState, music: np.ndarray, interval_s: float) -> tuple[GeneratedBeat, GeneratorState]:
        """The 10 poses of the coming interval from the features of the interval that just ended.

        Parameters
        ----------
        state : GeneratorState
        music : np.ndarray, shape (10, dim)
            :func:`mdot_live.audio.features.beat_features` of the interval that just ended (raw, not
            normalised).
        interval_s : float
            Predicted duration of the coming interval, seconds.
        """
        music = np.asarray(music, dtype=np.float32)
        want = (self.frames_per_beat, self.config.music_dim)
        if music.shape != want:
            raise DataError(f"beat music features must have shape {want}, got {music.shape}")
        if not np.isfinite(music).all():
            raise DataError("beat music features contain NaN or infinite values")
        if not (np.isfinite(interval_s) and interval_s > 0):
            raise DataError(f"interval_s must be a positive number of seconds, got {interval_s}")
        with torch.inference_mode():
            rot, trans, model_state = self.model.step(
                state.model, torch.from_numpy(music).unsqueeze(0), torch.tensor([float(interval_s)]),
                _noise(state.seed, state.beats, self.config.noise_dim), torch.tensor([state.style_id]))
        rot_np, trans_np = rot[0].numpy().astype(np.float32), trans[0].numpy().astype(np.float32)
        posture = self.posture.get(self.styles[state.style_id])
        if posture is not None:
            rot_np, trans_np, positions = stabilise_beat(rot_np, trans_np, posture, grounding=self.grounding,
                                                         offsets=self.rest_offsets)
            model_state = replace(model_state, rotations=torch.from_numpy(rot_np[-1:].copy()),
                                  root_translation=torch.from_numpy(trans_np[-1:].copy()))
        else:
            positions, _ = forward_kinematics(rot_np.astype(np.float64), trans_np.astype(np.float64), self.rest_offsets)
        beat = GeneratedBeat(rotations=rot_np, root_translation=trans_np, positions=positions)
        return beat, GeneratorState(model=model_state, style_id=state.style_id, seed=state.seed,
                                    beats=state.beats + 1)

    # ------------------------------------------------------------------ offline
    def generate_beats(self, music_segments: np.ndarray, durations: np.ndarray, style: str,
                       seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Key poses of every interval: ``(N, 10, 24, 3, 3)`` and ``(N, 10, 3)``.

        Interval ``i`` is generated from the music of interval ``i - 1`` (causal, as live); the first
        interval gets the training mean of the features (zero after normalisation).
        """
        music_segments = np.asarray(music_segments, dtype=np.float32)
        durations = np.asarray(durations, dtype=np.float64).reshape(-1)
        n = music_segments.shape[0]
        if music_segments.ndim != 3 or durations.shape != (n,):
            raise DataError(f"music segments (N, 10, dim) and durations (N,) disagree: {music_segments.shape} "
                            f"vs {durations.shape}")
        state = self.init(style, seed)
        first = self.model.music_mean.numpy()[None].repeat(self.frames_per_beat, 0)
        rots, transes = [], []
        for i in range(n):
            beat, state = self.step(state, music_segments[i - 1] if i > 0 else first, float(durations[i]))
            rots.append(beat.rotations)
            transes.append(beat.root_translation)
        if n == 0:
            return np.zeros((0, self.frames_per_beat, 24, 3, 3), np.float32), np.zeros((0, self.frames_per_beat, 3), np.float32)
        return np.stack(rots), np.stack(transes)

    def generate(self, music_segments: np.ndarray, durations: np.ndarray, style: str, seed: int = 0, *,
                 start_s: float = 0.0, fps: float = 25.0) -> Motion:
        """A whole dance: beat ``i`` spans ``[start_s + sum(durations[:i]), ... + durations[i])``.

        Parameters
        ----------
        music_segments : np.ndarray, shape (N, 10, dim)
            Features of each inter-beat interval (:func:`mdot_live.audio.features.beat_features`).
        durations : np.ndarray, shape (N,)
            Interval durations in seconds.
        style : str
        seed : int
        start_s : float
            Time of the first beat; the start pose is held before it.
        fps : float
            Output frame rate.

        Returns
        -------
        Motion
            Frames from time 0 to the last beat, key poses time-warped by slerp.
        """
        rot, trans = self.generate_beats(music_segments, durations, style, seed)
        start_rot, start_trans = self.start_pose(style, seed)
        beat_times = start_s + np.concatenate([[0.0], np.cumsum(durations)])
        out_r, out_t = retime_beats(rot, trans, beat_times, fps=fps, first_rotations=start_rot.numpy(),
                                    first_translation=start_trans.numpy())
        return Motion(out_r, out_t, fps, meta={"style": style, "seed": int(seed), "checkpoint": self.source})


def retime_beats(rotations: np.ndarray, root_translation: np.ndarray, beat_times_s: np.ndarray, *, fps: float,
                 first_rotations: np.ndarray, first_translation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Key poses per beat -> frames at ``fps`` on the real clock (slerp and linear interpolation).

    Key pose ``k`` of beat ``i`` sits at ``b_i + k / K (b_{i+1} - b_i)``; before the first beat the
    start pose is held (and blended into the first key pose over the first key interval).

    Parameters
    ----------
    rotations : np.ndarray, shape (N, K, 24, 3, 3)
    root_translation : np.ndarray, shape (N, K, 3)
    beat_times_s : np.ndarray, shape (N + 1,)
    fps : float
    first_rotations, first_translation : np.ndarray, shape (24, 3, 3) and (3,)
        The pose the dance starts from (the pose before key pose 0 of beat 0).

    Returns
    -------
    rotations (T, 24, 3, 3), root_translation (T, 3) with ``T = floor(b_N * fps) + 1``
    """
    n, k = rotations.shape[:2]
    beat_times_s = np.asarray(beat_times_s, dtype=np.float64)
    if n == 0:
        return first_rotations[None].astype(np.float32), first_translation[None].astype(np.float32)
    key_t = (beat_times_s[:-1, None] + np.diff(beat_times_s)[:, None] * np.arange(k) / k).reshape(-1)
    key_t = np.concatenate([[key_t[0] - np.diff(beat_times_s)[0] / k], key_t])
    key_r = np.concatenate([first_rotations[None], rotations.reshape(-1, 24, 3, 3)]).astype(np.float64)
    key_p = np.concatenate([first_translation[None], root_translation.reshape(-1, 3)]).astype(np.float64)
    times = np.arange(int(np.floor(key_t[-1] * fps)) + 1) / fps
    idx = np.clip(np.searchsorted(key_t, times, side="right") - 1, 0, len(key_t) - 2)
    frac = np.clip((times - key_t[idx]) / (key_t[idx + 1] - key_t[idx]), 0.0, 1.0)
    out_r = R.slerp_matrix(key_r[idx], key_r[idx + 1], np.broadcast_to(frac[:, None], (len(times), 24)))
    out_t = key_p[idx] + (key_p[idx + 1] - key_p[idx]) * frac[:, None]
    return out_r.astype(np.float32), out_t.astype(np.float32)
