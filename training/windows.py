"""Training windows: ``beats_per_sample`` consecutive beats of one sequence with their causal context,
batched in the heading frame of the pose they start from, and the per-style statistics a checkpoint keeps."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch

from mdot_live.core.errors import DataError
from mdot_live.core.paths import project_file
from mdot_live.dance.model import heading_frame, yaw_matrix
from training.config import STYLES, TrainConfig

__all__ = ["WindowData", "build_window_data", "canonicalize", "load_segments", "music_stats", "seed_pose_bank",
           "style_stats", "window_batch"]


@dataclass
class WindowData:
    """All training beats concatenated, with the window starts that may be drawn.

    ``gen_starts``: global beat indices that can start a generated window (sequences with music,
    beat >= 1, K beats available); ``data_starts[style_id]``: starts of real windows (every sequence).
    """

    rotations: torch.Tensor        # (Nb, 10, 24, 3, 3)
    root_translation: torch.Tensor  # (Nb, 10, 3)
    music: torch.Tensor             # (Nb, 10, dim), raw
    duration_s: torch.Tensor        # (Nb,)
    beat_index: torch.Tensor        # (Nb,) index of the beat within its sequence
    style_id: torch.Tensor          # (Nb,)
    gen_starts: np.ndarray
    data_starts: dict[int, np.ndarray]
    names: list[str]
    styles: list[str]
    beats_per_sample: int
    context_beats: int

    @property
    def music_dim(self) -> int:
        return self.music.shape[-1]


def build_window_data(segments: Sequence, *, beats_per_sample: int, context_beats: int,
                      styles: Sequence[str] = STYLES) -> WindowData:
    """Windows over ``segments`` (:class:`training.data.segments.BeatSegments` or anything with its fields)."""
    k = beats_per_sample
    rots, trans, music, dur, idx, sid = [], [], [], [], [], []
    gen_starts, data_starts = [], {i: [] for i in range(len(styles))}
    offset = 0
    dims = {s.music.shape[-1] for s in segments if len(s)}
    if len(dims) != 1:
        raise DataError(f"beat segments disagree on the music feature width: {sorted(dims)}")
    for seg in segments:
        n = len(seg)
        if seg.style not in styles:
            raise DataError(f"{seg.name}: unknown style {seg.style!r}")
        if n < k + 1:
            continue
        s_id = list(styles).index(seg.style)
        rots.append(torch.as_tensor(seg.rotations, dtype=torch.float32))
        trans.append(torch.as_tensor(seg.root_translation, dtype=torch.float32))
        music.append(torch.as_tensor(seg.music, dtype=torch.float32))
        dur.append(torch.as_tensor(seg.duration_s, dtype=torch.float32))
        idx.append(torch.arange(n))
        sid.append(torch.full((n,), s_id))
        starts = offset + np.arange(1, n - k + 1)
        data_starts[s_id].extend(starts.tolist())
        if seg.has_music:
            gen_starts.extend(starts.tolist())
        offset += n
    if not gen_starts:
        raise DataError(f"no training window of {k} beats with music in {len(segments)} sequences")
    return WindowData(
        rotations=torch.cat(rots), root_translation=torch.cat(trans), music=torch.cat(music),
        duration_s=torch.cat(dur), beat_index=torch.cat(idx), style_id=torch.cat(sid),
        gen_starts=np.asarray(gen_starts), data_starts={s: np.asarray(v) for s, v in data_starts.items() if v},
        names=[s.name for s in segments], styles=list(styles), beats_per_sample=k, context_beats=context_beats)


def canonicalize(seed_rot: torch.Tensor, seed_trans: torch.Tensor, rot: torch.Tensor, trans: torch.Tensor):
    """Express windows in the heading frame of their start pose (yaw and floor position removed).

    ``seed_rot (B, 24, 3, 3)``, ``seed_trans (B, 3)``, ``rot (B, T, 24, 3, 3)``, ``trans (B, T, 3)``.
    """
    cos, sin = heading_frame(seed_rot[:, 0])
    inv = yaw_matrix(cos, sin).transpose(-1, -2)  # world -> canonical
    origin = seed_trans * seed_trans.new_tensor([1.0, 0.0, 1.0])
    seed_rot = torch.cat([(inv @ seed_rot[:, 0]).unsqueeze(1), seed_rot[:, 1:]], 1)
    seed_trans = seed_trans - origin
    rot = torch.cat([(inv.unsqueeze(1) @ rot[:, :, 0]).unsqueeze(2), rot[:, :, 1:]], 2)
    trans = (inv.unsqueeze(1) @ (trans - origin.unsqueeze(1)).unsqueeze(-1)).squeeze(-1)
    return seed_rot, seed_trans, rot, trans


def window_batch(data: WindowData, starts: np.ndarray) -> dict[str, torch.Tensor]:
    """Generator inputs and paired real windows (canonical) for window starts ``(B,)``."""
    k, h = data.beats_per_sample, data.context_beats
    g = torch.as_tensor(starts, dtype=torch.long)
    beats = g[:, None] + torch.arange(k)  # generated beats
    seed_rot = data.rotations[g - 1, -1]
    seed_trans = data.root_translation[g - 1, -1]
    rot = data.rotations[beats].flatten(1, 2)
    trans = data.root_translation[beats].flatten(1, 2)
    seed_rot, seed_trans, rot, trans = canonicalize(seed_rot, seed_trans, rot, trans)
    out = {"music": data.music[beats - 1], "duration_s": data.duration_s[beats], "style": data.style_id[g],
           "seed_rotations": seed_rot, "seed_translation": seed_trans, "rotations": rot, "root_translation": trans}
    # warm-up: beats j = g - n .. g - 1 of the same sequence with j >= 1 (beat index), left-aligned
    n_ctx = torch.clamp(data.beat_index[g] - 1, min=0, max=h)
    c = torch.arange(h)
    ctx_beats = (g[:, None] - n_ctx[:, None] + c).clamp(min=1)
    valid = c[None] < n_ctx[:, None]
    ctx_beats = torch.where(valid, ctx_beats, g[:, None])
    out["context_music"] = data.music[ctx_beats - 1] * valid[..., None, None]
    out["context_duration_s"] = torch.where(valid, data.duration_s[ctx_beats], torch.ones(()))
    out["context_lengths"] = n_ctx
    return out


def music_stats(data: WindowData) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and std (floored) of the raw music features over the beats that have music."""
    has = data.music.abs().flatten(1).sum(1) > 0
    rows = data.music[has].reshape(-1, data.music_dim).double()
    return rows.mean(0).float(), rows.std(0).clamp_min(1e-3).float()


def style_stats(data: WindowData) -> dict[str, dict[str, float]]:
    """Per style, facts of its training poses that the runtime uses (:class:`mdot_live.dance.generator.Generator`).

    ``beat_interval_s``: median beat interval (the beat-level hint of ``mdot generate``);
    ``foot_height_m``: median height of the lowest ankle or toe joint (the data's floor is not at 0);
    ``root_tilt_p99_deg``: 99th percentile of the pelvis tilt from upright (the posture limit).
    """
    from mdot_live.dance.posture import foot_height_m, root_tilt_deg

    out = {}
    for s_id, style in enumerate(data.styles):
        mask = data.style_id == s_id
        if not bool(mask.any()):
            continue
        rot = data.rotations[mask].flatten(0, 1).double().numpy()
        trans = data.root_translation[mask].flatten(0, 1).double().numpy()
        out[style] = {"beat_interval_s": float(np.median(data.duration_s[mask].numpy())),
                      "foot_height_m": float(np.median(foot_height_m(rot, trans))),
                      "root_tilt_p99_deg": float(np.percentile(root_tilt_deg(rot[:, 0]), 99))}
    return out


def seed_pose_bank(data: WindowData, per_style: int = 32, seed: int = 0) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    """Start poses per style (canonical, drawn from real window starts) for ``Generator.init``."""
    rng = np.random.default_rng(seed)
    bank = {}
    for s_id, style in enumerate(data.styles):
        starts = data.data_starts.get(s_id)
        if starts is None:  # a style without data still needs a start pose: borrow every style's
            starts = np.concatenate(list(data.data_starts.values()))
        pick = rng.choice(starts, size=min(per_style, len(starts)), replace=False)
        b = window_batch(data, pick)
        bank[style] = (b["seed_rotations"], b["seed_translation"])
    return bank


def load_segments(cfg: TrainConfig) -> list:
    """Beat segments of the split's training sequences from the prepared cache."""
    from training.evaluation.sequences import load_split
    from training.data.prepare import load_prepared
    from training.data.segments import beat_segments

    split_path = project_file(cfg.split)
    split = load_split(split_path)
    seqs = [s for s in load_prepared(cfg.cache) if s.name not in split["test"]
            and (not split["train"] or s.name in split["train"])]
    if not seqs:
        raise DataError(f"no training sequences in {cfg.cache or 'the prepared cache'} for split {split_path}")
    return [beat_segments(s) for s in seqs]
