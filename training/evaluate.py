"""The evaluation pipeline: ground truth and generators on the test split, and on new music.

Every figure is computed here from motions (``training.metrics``) and written by
:func:`write_report` as ``results.json`` (method -> metric -> style), ``results.md`` (the paper's
Tables 2-4 with the paper's own numbers beside ours, plus the field's standard metrics), bar
charts per metric and a strip of poses at 1 s intervals per method.

Protocol (stated in ``results.md`` too):

- Test split from ``configs/split.yaml``; each test sequence with music gives one ground-truth
  dance and, per generator, ``n_seeds`` dances generated from its music with its style (a style
  with no test song is generated on every test song and marked so).
- Generated motion: frame 0 sits on the first beat of the first segment; music beats are taken on
  that clock. Everything is evaluated at 25 fps.
- FID, FID_k, FID_g: clips of 100-250 frames (lengths 100, 125, ..., 250), drawn style by style,
  against the same number of clips of the real dances of the training split (the data
  distribution); ``n_fid_trials`` draws give mean and standard deviation.
- Diversity: 20 clips of the same length from different music (different songs or
  non-overlapping windows), mean pairwise distance of classifier features; multimodality: 5 dances
  (seeds) of one style for the same music window; both averaged over 20 trials (paper 5.5).
"""

from __future__ import annotations

import json
import math
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from mdot_live.errors import DataError
from mdot_live.motion import Motion
from training import metrics as M
from training.style_classifier import CLIP_FRAMES, STYLES, StyleClassifier

__all__ = [
    "Dance",
    "EvalConfig",
    "EvalSequence",
    "PAPER",
    "evaluate",
    "generate_dances",
    "ground_truth_dances",
    "write_report",
]

CLIP_LENGTHS = tuple(range(CLIP_FRAMES[0], CLIP_FRAMES[1] + 1, 25))


@dataclass(frozen=True)
class EvalConfig:
    """Sizes of the evaluation (defaults: the paper's 20 / 5 / 20 trials)."""

    n_seeds: int = 5
    n_fid_clips: int = 60          # clips per style per FID trial
    n_fid_trials: int = 10
    n_diversity: int = 20
    n_multimodality: int = 5
    n_trials: int = 20
    chance_phases: int = 20
    seed: int = 0
    strip_seconds: int = 8


@dataclass
class EvalSequence:
    """One piece of music to evaluate on, with its ground-truth dance when it has one.

    ``beats_s`` and the ground truth share one clock (ground truth frame 0 at 0 s). The generator
    gets ``music`` ``(N, 10, dim)`` and ``durations_s`` ``(N,)`` of the intervals starting at
    ``beats_s[first_beat]``; its frame 0 sits there.
    """

    name: str
    style: str | None
    beats_s: np.ndarray
    music: np.ndarray
    durations_s: np.ndarray
    first_beat: int = 0
    motion: Motion | None = None
    annotated_beats_s: np.ndarray | None = None  # human beat annotation, when the song has one

    @property
    def start_s(self) -> float:
        return float(self.beats_s[self.first_beat])


@dataclass
class Dance:
    """One dance to score: joint positions ``(T, 24, 3)`` at 25 fps and the music beats on its clock."""

    method: str
    sequence: str
    style: str
    seed: int
    positions: np.ndarray
    beats_s: np.ndarray | None
    cross_style: bool = False
    offset_s: float = 0.0  # time of frame 0 on the sequence's music clock
    motion: Motion | None = None  # kept for seed 0 (pose strips)
    annotated_beats_s: np.ndarray | None = None  # on the dance's clock


    @property
    def num_frames(self) -> int:
        return self.positions.shape[0]


# --------------------------------------------------------------------------- dances

def ground_truth_dances(sequences: Iterable[EvalSequence], method: str) -> list[Dance]:
    """The ground-truth dance of every sequence that has one (music beats on its own clock)."""
    return [Dance(method, s.name, s.style, 0, M.joint_positions(s.motion), np.asarray(s.beats_s, float),
                  motion=M.resample_motion(s.motion))
            for s in sequences if s.motion is not None and s.style is not None]


CALIBRATIONS: tuple[tuple[str, str, float], ...] = (
    ("calibration: ground truth at 0.5x speed", "speed", 0.5),
    ("calibration: ground truth, limb motion x0.5", "amplitude", 0.5),
)
"""Rows of ``mdot eval --calibration``: (name, kind, factor) of :func:`calibration_dances`."""


def calibration_dances(dances: Sequence[Dance], kind: str, factor: float, method: str) -> list[Dance]:
    """The ground truth changed in one known way, to show what each metric sees of it.

    ``speed``: each dance played at ``factor`` times its speed (joint positions interpolated
    linearly; its music beats stretched with it, so the beat metrics stay on its clock).
    ``amplitude``: each joint's motion relative to the pelvis scaled by ``factor`` about the dance's
    own mean pose (the root's path unchanged): a dance that moves its limbs less.
    """
    if kind not in ("speed", "amplitude"):
        raise ValueError(f"unknown calibration {kind!r}; expected 'speed' or 'amplitude'")
    if not (factor > 0 if kind == "speed" else factor >= 0):
        raise ValueError(f"{kind} calibration factor out of range: {factor}")
    out = []
    for d in dances:
        p = d.positions
        if kind == "speed":
            t = np.arange(0.0, d.num_frames - 1, factor)
            i = np.floor(t).astype(int)
            w = (t - i)[:, None, None]
            pos = (1.0 - w) * p[i] + w * p[np.minimum(i + 1, d.num_frames - 1)]
            beats = None if d.beats_s is None else np.asarray(d.beats_s) / factor
        else:
            rel = p - p[:, :1]
            mean = rel.mean(0, keepdims=True)
            pos, beats = p[:, :1] + mean + factor * (rel - mean), d.beats_s
        out.append(Dance(method, d.sequence, d.style, d.seed, pos, beats, d.cross_style, d.offset_s))
    return out


def generate_dances(generate: Callable[..., Motion], styles: Sequence[str], sequences: Sequence[EvalSequence],
                    method: str, n_seeds: int, *, all_styles: bool = False) -> list[Dance]:
    """``n_seeds`` dances per sequence from ``generate(music, durations, style, seed) -> Motion``.

    Each sequence is danced in its own style; a style of ``styles`` that no sequence has is danced
    on every sequence (``cross_style``: ``n_seeds`` dances on the first, one on each other). With
    ``all_styles`` (new music, no style of its own) song ``i`` is danced in ``styles[i % n]``.
    """
    own = {s.style for s in sequences if s.style is not None}
    jobs = []
    for i, seq in enumerate(sequences):
        if seq.style is not None and seq.style in styles and not all_styles:
            jobs.append((seq, seq.style, False, n_seeds))
        for st in styles:
            if all_styles:
                if st == styles[i % len(styles)]:
                    jobs.append((seq, st, False, n_seeds))
            elif st not in own and st != seq.style:
                # a style with no test song: all seeds on the first song (multimodality), one on the others
                jobs.append((seq, st, True, n_seeds if i == 0 else 1))
    out = []
    for seq, style, cross, seeds in jobs:
        if len(seq.durations_s) < 2:
            continue
        beats = np.asarray(seq.beats_s, float)[seq.first_beat:] - seq.start_s
        for seed in range(seeds):
            motion = generate(seq.music, seq.durations_s, style, seed)
            motion = M.resample_motion(motion)
            ann = None if seq.annotated_beats_s is None else np.asarray(seq.annotated_beats_s, float) - seq.start_s
            out.append(Dance(method, seq.name, style, seed, M.joint_positions(motion), beats, cross, seq.start_s,
                             motion if seed == 0 else None, ann))
    return out


# --------------------------------------------------------------------------- per-metric helpers

def _styles_of(dances: Sequence[Dance]) -> list[str]:
    present = {d.style for d in dances}
    return [s for s in STYLES if s in present] + sorted(present - set(STYLES))


def _beat_metrics(dances: Sequence[Dance], cfg: EvalConfig) -> dict[str, dict[str, float]]:
    res: dict[str, dict[str, float]] = {k: {} for k in (
        "beat_matching", "beat_matching_chance", "beat_matching_minus_chance", "beat_align_score",
        "dance_beats")}
    groups: dict[str, list[Dance]] = {s: [d for d in dances if d.style == s] for s in _styles_of(dances)}
    groups["all"] = [d for d in dances if not d.cross_style]
    for style, ds in groups.items():
        bm, ch = M.BeatMatch(0, 0), M.BeatMatch(0, 0)
        ba_sum, ba_n = 0.0, 0
        for d in ds:
            if d.beats_s is None or len(d.beats_s) < 2:
                continue
            db = M.dance_beats(d.positions)
            bm = bm + M.beat_matching(db, d.beats_s)
            ch = ch + M.beat_matching_chance(db, d.beats_s, n_phases=cfg.chance_phases, seed=cfg.seed)
            db_s = M.dance_beats(d.positions, smooth_s=M.BEAT_ALIGN_SMOOTH_S)
            if len(db_s):
                ba_sum += M.beat_align_score(db_s, d.beats_s) * len(db_s)
                ba_n += len(db_s)
        if bm.total == 0:
            continue
        res["beat_matching"][style] = bm.ratio
        res["beat_matching_chance"][style] = ch.ratio
        res["beat_matching_minus_chance"][style] = bm.ratio - ch.ratio
        res["beat_align_score"][style] = ba_sum / ba_n if ba_n else float("nan")
        res["dance_beats"][style] = float(bm.total)
        ann = [d for d in ds if d.annotated_beats_s is not None and len(d.annotated_beats_s) >= 2]
        if ann:
            am, ac = M.BeatMatch(0, 0), M.BeatMatch(0, 0)
            for d in ann:
                db = M.dance_beats(d.positions)
                am = am + M.beat_matching(db, d.annotated_beats_s)
                ac = ac + M.beat_matching_chance(db, d.annotated_beats_s, n_phases=cfg.chance_phases, seed=cfg.seed)
            res.setdefault("beat_matching_annotated", {})[style] = am.ratio
            res.setdefault("beat_matching_annotated_chance", {})[style] = ac.ratio
    return res


def _sample_clip(rng: np.random.Generator, dance: Dance, length: int) -> np.ndarray:
    start = int(rng.integers(0, dance.num_frames - length + 1))
    return dance.positions[start:start + length]


def _clip_pool(dances: Sequence[Dance], style: str, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """``n`` random clips of ``style`` (random dance, length from CLIP_LENGTHS, random start)."""
    ds = [d for d in dances if d.style == style and d.num_frames >= CLIP_LENGTHS[0]]
    if not ds:
        return []
    clips = []
    for _ in range(n):
        length = int(rng.choice(CLIP_LENGTHS))
        fit = [d for d in ds if d.num_frames >= length] or ds
        d = fit[rng.integers(len(fit))]
        length = min(length, d.num_frames)
        clips.append(_sample_clip(rng, d, length))
    return clips


@dataclass
class _Features:
    """Classifier, kinetic and geometric features of a clip pool, by style."""

    deep: dict[str, np.ndarray] = field(default_factory=dict)
    kinetic: dict[str, np.ndarray] = field(default_factory=dict)
    geometric: dict[str, np.ndarray] = field(default_factory=dict)


def table_rng(cfg: EvalConfig, table: str) -> np.random.Generator:
    """The random draws of one method's row (clips, FID subsets, diversity and multimodality trials).

    Every row of a table starts from the same seed: a method's figures do not depend on which other
    methods are in the report or their order, and methods with the same dances per song (every
    generator: ``n_seeds`` per test song) are scored on the same clip windows (common random numbers,
    so their differences are not clip luck).
    """
    return np.random.default_rng([cfg.seed, zlib.crc32(table.encode())])


def _pool_features(dances: Sequence[Dance], styles: Sequence[str], n: int, rng: np.random.Generator,
                   classifier: StyleClassifier) -> _Features:
    f = _Features()
    for st in styles:
        clips = _clip_pool(dances, st, n, rng)
        if len(clips) < 2:
            continue
        f.deep[st] = classifier.embed(clips)
        f.kinetic[st] = np.stack([M.kinetic_features(c) for c in clips])
        f.geometric[st] = np.stack([M.geometric_features(c) for c in clips])
    return f


def _fid_metrics(gen: _Features, ref: _Features, cfg: EvalConfig, rng: np.random.Generator,
                 pooled_styles: Sequence[str] | None = None) -> dict[str, dict[str, float]]:
    """FID, FID_k, FID_g per style and over ``pooled_styles`` (default: every common style), and the
    style-wise FID ``fid_style_mean``: the mean of the per-style FIDs of those styles."""
    res: dict[str, dict[str, float]] = {}
    common = [s for s in gen.deep if s in ref.deep]
    pooled = [s for s in common if pooled_styles is None or s in pooled_styles]
    for name, g_all, r_all, standardise in (("fid", gen.deep, ref.deep, False),
                                            ("fid_k", gen.kinetic, ref.kinetic, True),
                                            ("fid_g", gen.geometric, ref.geometric, True)):
        res[name], res[name + "_std"] = {}, {}
        per_trial: dict[str, list[float]] = {s: [] for s in [*common, "all"]}
        for _ in range(cfg.n_fid_trials):
            gs, rs = [], []
            for s in common:
                k = min(cfg.n_fid_clips, len(g_all[s]), len(r_all[s]))
                g = g_all[s][rng.choice(len(g_all[s]), k, replace=False)]
                r = r_all[s][rng.choice(len(r_all[s]), k, replace=False)]
                if s in pooled:
                    gs.append(g)
                    rs.append(r)
                if standardise:
                    r, g = M.standardize(r, g)
                per_trial[s].append(M.frechet_distance(r, g))
            if gs:
                r, g = np.concatenate(rs), np.concatenate(gs)
                if standardise:
                    r, g = M.standardize(r, g)
                per_trial["all"].append(M.frechet_distance(r, g))
        for s, vals in per_trial.items():
            if vals:
                res[name][s] = float(np.mean(vals))
                res[name + "_std"][s] = float(np.std(vals))
    styled = [res["fid"][s] for s in pooled if s in res["fid"]]
    if styled:  # the selection's criterion: every style counts once, whatever the pooled mixture does
        res["fid_style_mean"] = {"all": float(np.mean(styled))}
    return res


def reference_features(reference: Sequence[Dance], classifier: StyleClassifier, cfg: EvalConfig,
                       rng: np.random.Generator) -> _Features:
    """Features of a pool of ``2 * cfg.n_fid_clips`` clips per style of the data (FID's reference side)."""
    styles = [s for s in STYLES if any(d.style == s for d in reference)]
    return _pool_features(reference, styles, 2 * cfg.n_fid_clips, rng, classifier)


def fid_scores(dances: Sequence[Dance], ref_feats: _Features, classifier: StyleClassifier, cfg: EvalConfig,
               rng: np.random.Generator) -> dict[str, dict[str, float]]:
    """FID, FID_k and FID_g of ``dances`` against :func:`reference_features`: per style, and pooled
    over the styles the dances have music of their own in (cross-style dances count per style only)."""
    feats = _pool_features(dances, _styles_of(dances), 2 * cfg.n_fid_clips, rng, classifier)
    own_styles = {d.style for d in dances if not d.cross_style}
    return _fid_metrics(feats, ref_feats, cfg, rng, pooled_styles=own_styles)


def _windows(dances: Sequence[Dance], length: int) -> dict[str, int]:
    """Frames available per sequence (the shortest dance of that sequence) for windows of ``length``."""
    avail: dict[str, int] = {}
    for d in dances:
        avail[d.sequence] = min(avail.get(d.sequence, d.num_frames), d.num_frames)
    return {k: v for k, v in avail.items() if v >= length}


def _diversity_trials(dances: Sequence[Dance], classifier: StyleClassifier, cfg: EvalConfig,
                      rng: np.random.Generator) -> list[float]:
    """Paper 5.5 diversity: per trial, ``n_diversity`` clips from different music (distinct songs,
    or non-overlapping windows of a song), one random dance each."""
    vals = []
    by_seq: dict[str, list[Dance]] = {}
    for d in dances:
        by_seq.setdefault(d.sequence, []).append(d)
    for _ in range(cfg.n_trials):
        length = int(rng.choice(CLIP_LENGTHS))
        slots = [(name, k) for name, n in _windows(dances, length).items() for k in range(n // length)]
        if len(slots) < 2:
            continue
        pick = rng.choice(len(slots), min(cfg.n_diversity, len(slots)), replace=False)
        clips = []
        for i in pick:
            name, k = slots[i]
            d = by_seq[name][rng.integers(len(by_seq[name]))]
            clips.append(d.positions[k * length:(k + 1) * length])
        vals.append(M.mean_pairwise_distance(classifier.embed(clips)))
    return vals


def _multimodality_trials(dances: Sequence[Dance], classifier: StyleClassifier, cfg: EvalConfig,
                          rng: np.random.Generator) -> list[float]:
    """Paper 5.5 multimodality: per trial, one music window and ``n_multimodality`` dances (seeds)."""
    groups: dict[str, list[Dance]] = {}
    for d in dances:
        groups.setdefault(d.sequence, []).append(d)
    groups = {k: v for k, v in groups.items() if len({d.seed for d in v}) >= 2}
    if not groups:
        return []
    vals = []
    names = sorted(groups)
    for _ in range(cfg.n_trials):
        length = int(rng.choice(CLIP_LENGTHS))
        ok = [n for n in names if min(d.num_frames for d in groups[n]) >= length]
        if not ok:
            continue
        ds = groups[ok[rng.integers(len(ok))]][: cfg.n_multimodality]
        n_frames = min(d.num_frames for d in ds)
        start = int(rng.integers(0, n_frames - length + 1))
        vals.append(M.mean_pairwise_distance(classifier.embed([d.positions[start:start + length] for d in ds])))
    return vals


def spread_metrics(dances: Sequence[Dance], classifier: StyleClassifier, cfg: EvalConfig,
                    rng: np.random.Generator, *, multimodal: bool) -> dict[str, dict[str, float]]:
    res: dict[str, dict[str, float]] = {"diversity": {}, "diversity_std": {}}
    if multimodal:
        res.update({"multimodality": {}, "multimodality_std": {}})
    groups = {s: [d for d in dances if d.style == s] for s in _styles_of(dances)}
    own = [d for d in dances if not d.cross_style]
    div = _diversity_trials([d for d in own if d.seed == 0], classifier, cfg, rng)
    if div:
        res["diversity"]["all"], res["diversity_std"]["all"] = float(np.mean(div)), float(np.std(div))
    for style, ds in groups.items():
        if multimodal:
            mm = _multimodality_trials(ds, classifier, cfg, rng)
            if mm:
                res["multimodality"][style] = float(np.mean(mm))
                res["multimodality_std"][style] = float(np.std(mm))
    if multimodal and res["multimodality"]:
        res["multimodality"]["all"] = float(np.mean(list(res["multimodality"].values())))
    return res


def _physical_metrics(dances: Sequence[Dance], data_speed: np.ndarray | None,
                      data_accel: np.ndarray | None) -> dict[str, dict[str, object]]:
    res: dict[str, dict[str, object]] = {k: {} for k in (
        "foot_skating_mps", "foot_skating_ratio", "pfc", "speed_p50_mps", "speed_p95_mps", "speed_p99_mps",
        "accel_p95_mps2", "accel_p99_mps2", "speed_p95_vs_data", "accel_p95_vs_data",
        "speed_p95_per_joint_mps", "accel_p95_per_joint_mps2")}
    groups = {s: [d for d in dances if d.style == s] for s in _styles_of(dances)}
    groups["all"] = [d for d in dances if not d.cross_style]
    for style, ds in groups.items():
        if not ds:
            continue
        skates = [M.foot_skating(d.positions) for d in ds]
        speeds = [s.contact_speed_mps for s in skates if not math.isnan(s.contact_speed_mps)]
        ratios = [s.skating_ratio for s in skates if not math.isnan(s.skating_ratio)]
        res["foot_skating_mps"][style] = float(np.mean(speeds)) if speeds else float("nan")
        res["foot_skating_ratio"][style] = float(np.mean(ratios)) if ratios else float("nan")
        res["pfc"][style] = float(np.mean([M.pfc_score(d.positions) for d in ds]))
        sp, ac = M.speed_accel_percentiles([d.positions for d in ds], q=(50.0, 95.0, 99.0))
        res["speed_p50_mps"][style] = float(sp[0].mean())
        res["speed_p95_mps"][style] = float(sp[1].mean())
        res["speed_p99_mps"][style] = float(sp[2].mean())
        res["accel_p95_mps2"][style] = float(ac[1].mean())
        res["accel_p99_mps2"][style] = float(ac[2].mean())
        res["speed_p95_per_joint_mps"][style] = [round(float(x), 4) for x in sp[1]]
        res["accel_p95_per_joint_mps2"][style] = [round(float(x), 4) for x in ac[1]]
        if style == "all" and data_speed is not None:
            res["speed_p95_vs_data"][style] = float(np.mean(sp[1] / np.maximum(data_speed, 1e-9)))
            res["accel_p95_vs_data"][style] = float(np.mean(ac[1] / np.maximum(data_accel, 1e-9)))
    return res


# --------------------------------------------------------------------------- the whole evaluation

@dataclass
class EvalResult:
    """Figures (method -> metric -> style -> value), the dances behind them, and provenance."""

    results: dict[str, dict[str, dict[str, object]]]
    dances: dict[str, list[Dance]]
    info: dict
    new_music: dict[str, dict[str, dict[str, object]]] = field(default_factory=dict)
    new_music_dances: dict[str, list[Dance]] = field(default_factory=dict)


def evaluate(*, reference: Sequence[Dance], ground_truth: dict[str, list[Dance]],
             generators: dict[str, tuple[Callable[..., Motion], Sequence[str]]],
             test_sequences: Sequence[EvalSequence], classifier: StyleClassifier,
             new_music: Sequence[EvalSequence] = (), cfg: EvalConfig = EvalConfig(),
             log: Callable[[str], None] = print) -> EvalResult:
    """Score ground-truth dances and every generator on the test music (and on new music).

    Parameters
    ----------
    reference : the real dances of the training split (the data distribution for FID).
    ground_truth : method name -> ground-truth dances of the test split (e.g. raw and re-timed).
    generators : method name -> (``generate(music, durations, style, seed) -> Motion``, styles), or
        (generate, styles, sequences) to dance on other inputs than ``test_sequences`` (controls).
    test_sequences : test music with ground truth; ``new_music``: music without dances.
    """
    t0 = time.time()
    rng = np.random.default_rng(cfg.seed)
    styles = [s for s in STYLES if any(d.style == s for d in reference)]
    ref_feats = reference_features(reference, classifier, cfg, rng)
    data_speed, data_accel = M.speed_accel_percentiles([d.positions for d in reference], q=(95.0,))
    data_speed, data_accel = data_speed[0], data_accel[0]
    all_dances: dict[str, list[Dance]] = dict(ground_truth)
    for name, spec in generators.items():
        tg = time.time()
        gen, gen_styles = spec[0], spec[1]
        seqs = spec[2] if len(spec) > 2 else test_sequences
        all_dances[name] = generate_dances(gen, gen_styles, seqs, name, cfg.n_seeds)
        log(f"  generated {len(all_dances[name])} dances for {name} in {time.time() - tg:.1f} s")
    results: dict[str, dict[str, dict[str, object]]] = {}
    ref_self = reference_features(reference, classifier, cfg, rng)
    for name, dances in [("Ground truth (train split)", list(reference)), *all_dances.items()]:
        tm = time.time()
        is_gen = name in generators
        row_rng = table_rng(cfg, "test")
        res: dict[str, dict[str, object]] = {}
        if name != "Ground truth (train split)":
            res.update(_beat_metrics(dances, cfg))
        if name == "Ground truth (train split)":
            res.update(_fid_metrics(ref_self, ref_feats, cfg, row_rng, pooled_styles=styles))
        else:
            res.update(fid_scores(dances, ref_feats, classifier, cfg, row_rng))
        if name != "Ground truth (train split)":
            res.update(spread_metrics(dances, classifier, cfg, row_rng, multimodal=is_gen))
        res.update(_physical_metrics(dances, data_speed, data_accel))
        results[name] = {k: v for k, v in res.items() if v}
        log(f"  scored {name} in {time.time() - tm:.1f} s")
    out = EvalResult(results, all_dances, {"wall_s": 0.0})
    if new_music:
        for name, spec in generators.items():
            if len(spec) > 2:
                continue  # controls are defined on the test songs only
            dances = generate_dances(spec[0], spec[1], new_music, name, cfg.n_seeds, all_styles=True)
            res = _beat_metrics(dances, cfg)
            res.update(spread_metrics(dances, classifier, cfg, table_rng(cfg, "new music"), multimodal=True))
            out.new_music[name] = {k: v for k, v in res.items() if v}
            out.new_music_dances[name] = dances
            log(f"  new music: {name} ({len(dances)} dances)")
    out.info["wall_s"] = round(time.time() - t0, 1)
    return out


# --------------------------------------------------------------------------- the report

PAPER_ROWS = ("Ground Truth", "Tang et al. (2018) [27]", "Ren et al. (2020) [23]", "Huang et al. (2021) [14]",
              "Ablation: WGAN", "Ablation: Remove GW", "MDOT-Net (Ours)")
PAPER: dict[str, dict[str, object]] = {
    # Table 2: FID (AGCN features), mean +- std
    "fid": {"Tang et al. (2018) [27]": (105.5, 17.2), "Ren et al. (2020) [23]": (67.0, 9.3),
            "Huang et al. (2021) [14]": (43.4, 7.5), "Ablation: WGAN": (49.3, 5.2),
            "Ablation: Remove GW": (32.4, 4.8), "MDOT-Net (Ours)": (25.6, 3.3)},
    # Table 3: diversity; multimodality rumba, cha-cha, tango, waltz, average
    "diversity": {"Ground Truth": 63.5, "Tang et al. (2018) [27]": 18.2, "Ren et al. (2020) [23]": 35.4,
                  "Huang et al. (2021) [14]": 34.7, "Ablation: WGAN": 41.5, "Ablation: Remove GW": 58.7,
                  "MDOT-Net (Ours)": 60.1},
    "multimodality": {"Tang et al. (2018) [27]": (13.2, 16.7, 14.8, 10.7, 13.9),
                      "Ren et al. (2020) [23]": (32.1, 30.5, 27.4, 25.9, 29.0),
                      "Huang et al. (2021) [14]": (28.9, 28.5, 31.9, 34.4, 30.9),
                      "Ablation: WGAN": (38.9, 46.5, 33.5, 35.4, 38.6),
                      "Ablation: Remove GW": (52.3, 55.4, 46.8, 50.7, 51.3),
                      "MDOT-Net (Ours)": (55.6, 59.7, 49.4, 48.8, 53.4)},
    # Table 4: beat matching (%), rumba, cha-cha, tango, waltz
    "beat_matching": {"Ground Truth": (65.1, 68.4, 62.4, 72.3), "Tang et al. (2018) [27]": (13.7, 11.2, 14.2, 16.9),
                      "Ren et al. (2020) [23]": (44.7, 40.2, 39.9, 50.7),
                      "Huang et al. (2021) [14]": (52.3, 46.5, 52.6, 58.2),
                      "Ablation: WGAN": (49.8, 49.4, 55.7, 58.8), "Ablation: Remove GW": (54.3, 60.2, 60.5, 64.3),
                      "MDOT-Net (Ours)": (63.2, 65.4, 64.7, 73.1)},
}
"""The paper's own numbers (MDOT-Net, Tables 2-4), shown beside ours for reference only."""
TABLE_STYLES = ("rumba", "cha-cha", "tango", "waltz")  # the paper's column order

BAR_METRICS = ("beat_matching", "beat_matching_minus_chance", "beat_align_score", "fid", "fid_k", "fid_g",
               "diversity", "multimodality", "pfc", "foot_skating_mps")


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return None if not np.isfinite(x) else round(float(x), 6)
    if isinstance(x, np.integer):
        return int(x)
    return x


def _fmt(v, digits: int = 1, scale: float = 1.0) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    return f"{v * scale:.{digits}f}"


def _get(res: dict, metric: str, style: str = "all"):
    return res.get(metric, {}).get(style)


def _bar_charts(results: dict, out_dir: Path, prefix: str = "") -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    methods = list(results)
    for metric in BAR_METRICS:
        cols = [s for s in (*TABLE_STYLES, "all") if any(_get(results[m], metric, s) is not None for m in methods)]
        have = [m for m in methods if any(_get(results[m], metric, s) is not None for s in cols)]
        if not cols or not have:
            continue
        fig, ax = plt.subplots(figsize=(4.0 + 1.3 * len(cols), 3.6), dpi=110)
        width = 0.8 / len(have)
        for i, m in enumerate(have):
            vals = [_get(results[m], metric, s) for s in cols]
            errs = [_get(results[m], metric + "_std", s) for s in cols]
            ys = [np.nan if v is None else v for v in vals]
            es = None if all(e is None for e in errs) else [0 if e is None else e for e in errs]
            ax.bar(np.arange(len(cols)) + (i - (len(have) - 1) / 2) * width, ys, width, yerr=es, label=m,
                   capsize=2 if es else 0)
        if metric == "beat_matching":
            for j, s in enumerate(cols):
                ch = [_get(results[m], "beat_matching_chance", s) for m in have]
                ch = [c for c in ch if c is not None]
                if ch:
                    ax.hlines(np.mean(ch), j - 0.45, j + 0.45, colors="k", linestyles="dashed", lw=1)
        ax.set_xticks(np.arange(len(cols)), cols)
        ax.set_title(f"{prefix}{metric}" + (" (dashed: chance)" if metric == "beat_matching" else ""))
        ax.axhline(0, color="k", lw=0.5)
        ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        fig.tight_layout()
        path = out_dir / f"{prefix}bar_{metric}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths


def _strip_dances(ev: EvalResult, sequences: Sequence[EvalSequence]) -> tuple[str, list[tuple[str, np.ndarray]]]:
    """Seed-0 dance of every method on one test song (tango first, as the paper's Fig. 4)."""
    names = {d.sequence for ds in ev.dances.values() for d in ds}
    pick = None
    for style in ("tango", "waltz", "rumba", "cha-cha"):
        cands = [s for s in sequences if s.style == style and s.name in names]
        if cands:
            pick = cands[0].name
            break
    rows = []
    for method, ds in ev.dances.items():
        d = next((d for d in ds if d.sequence == pick and d.seed == 0 and not d.cross_style), None)
        if d is not None:
            rows.append((method, d))
    return pick, rows


def write_strip(ev: EvalResult, sequences: Sequence[EvalSequence], out_dir: Path, seconds: int = 8) -> Path | None:
    """``strip.png``: every method's dance on the same test song, poses at 1 s intervals from the
    same music time (the paper's Fig. 4), drawn by :func:`mdot_live.render.render_strip`."""
    from mdot_live.render import render_strip

    pick, rows = _strip_dances(ev, sequences)
    rows = [(m, d) for m, d in rows if d.motion is not None]
    if not rows:
        return None
    start_s = max(d.offset_s for _, d in rows)
    motions, titles = [], []
    for method, d in rows:
        k = int(round((start_s - d.offset_s) * d.motion.fps))
        n = int(seconds * d.motion.fps) + 1
        if k + 1 >= d.motion.num_frames:
            continue
        motions.append(Motion(d.motion.rotations[k:k + n], d.motion.root_translation[k:k + n], d.motion.fps))
        titles.append(f"{method} ({pick}, from {start_s:.1f} s)")
    return render_strip(out_dir / "strip.png", motions, titles, interval_s=1.0, max_poses=seconds)


def _beat_cell(res: dict, style: str) -> str:
    bm, ch = _get(res, "beat_matching", style), _get(res, "beat_matching_chance", style)
    if bm is None:
        return "–"
    return f"{bm * 100:.1f} / {ch * 100:.1f}"


def _markdown(ev: EvalResult, paper_rows: dict[str, str], header: str) -> str:
    R = ev.results
    L = [header, ""]
    gens = [m for m in R if not m.startswith("Ground truth") and "beat_matching" in R[m]]
    if gens:
        L += ["## The figure that matters: beat matching minus chance on music the generator never saw", "",
              "Percentage points, all styles pooled (test songs: the held-out split; new music: songs with no dance).",
              "", "| Method | test songs: ours / chance | minus chance | new music: ours / chance | minus chance |",
              "|---|---|---|---|---|"]
        for m in gens:
            nm = ev.new_music.get(m, {})
            L.append(f"| {m} | {_beat_cell(R[m], 'all')} | {_fmt(_get(R[m], 'beat_matching_minus_chance'), 1, 100)} | "
                     f"{_beat_cell(nm, 'all') if nm else '–'} | "
                     f"{_fmt(_get(nm, 'beat_matching_minus_chance'), 1, 100) if nm else '–'} |")
        L.append("")
    # Table 2
    L += ["## Table 2: FID (style-classifier features)", "",
          "Lower is better. Ours: mean ± std over trials; per-style FID on that style's clips only; "
          "style-wise: the mean of the per-style FIDs of the styles with test songs (the selection's criterion).", "",
          "| Method | FID | style-wise | rumba | cha-cha | tango | waltz | paper row | paper FID |",
          "|---|---|---|---|---|---|---|---|---|"]
    for m, res in R.items():
        row = paper_rows.get(m, "")
        pf = PAPER["fid"].get(row)
        L.append(f"| {m} | {_fmt(_get(res, 'fid'))} ± {_fmt(_get(res, 'fid_std'))} | {_fmt(_get(res, 'fid_style_mean'))} | "
                 + " | ".join(_fmt(_get(res, 'fid', s)) for s in TABLE_STYLES)
                 + f" | {row or '–'} | {f'{pf[0]} ± {pf[1]}' if pf else '–'} |")
    # Table 3
    L += ["", "## Table 3: diversity and multimodality (mean pairwise classifier-feature distance)", "",
          "Higher is more varied. Paper's numbers in brackets (AGCN features: the scales differ).", "",
          "| Method | Diversity | MM rumba | MM cha-cha | MM tango | MM waltz | MM average |", "|---|---|---|---|---|---|---|"]
    for m, res in R.items():
        if "diversity" not in res:
            continue
        row = paper_rows.get(m, "")
        pd, pm = PAPER["diversity"].get(row), PAPER["multimodality"].get(row)
        cells = [f"{_fmt(_get(res, 'diversity'), 2)}" + (f" [{pd}]" if pd else "")]
        for i, s in enumerate((*TABLE_STYLES, "all")):
            cells.append(_fmt(_get(res, "multimodality", s), 2) + (f" [{pm[i]}]" if pm else ""))
        L.append(f"| {m} | " + " | ".join(cells) + " |")
    # Table 4
    L += ["", "## Table 4: beat matching (%), ours / chance level", "",
          "Paper 5.6: speed minima within ±2 frames (25 fps) of a music beat, over all dance beats. "
          "Chance: the same dances against the music beats moved by a random fraction of their interval. "
          "Paper's numbers in brackets.", "",
          "| Method | rumba | cha-cha | tango | waltz | all | all minus chance |", "|---|---|---|---|---|---|---|"]
    for m, res in R.items():
        if "beat_matching" not in res:
            continue
        pb = PAPER["beat_matching"].get(paper_rows.get(m, ""))
        cells = [_beat_cell(res, s) + (f" [{pb[i]}]" if pb else "") for i, s in enumerate(TABLE_STYLES)]
        cells.append(_beat_cell(res, "all"))
        cells.append(_fmt(_get(res, "beat_matching_minus_chance"), 1, 100))
        L.append(f"| {m} | " + " | ".join(cells) + " |")
    # Standard metrics
    L += ["", "## The field's standard metrics", "",
          "FID_k / FID_g: AIST++-style kinetic (72-d) and geometric (32-d) clip features, each dimension "
          "standardised by the training-split data's mean and std. Beat Align Score: Bailando form, "
          f"sigma = {M.BEAT_ALIGN_SIGMA_S:.2f} s ({M.BEAT_ALIGN_SIGMA_S * M.EVAL_FPS:.2f} frames at 25 fps), "
          f"dance beats from the speed smoothed by a {M.BEAT_ALIGN_SMOOTH_S:.3f} s Gaussian. PFC: EDGE's form "
          "(lower is better). Foot skating: horizontal speed of a foot within 5 cm of the local floor. "
          "Speed/accel p95 vs data: mean over joints of the method's 95th percentile over the data's.", "",
          "| Method | FID_k | FID_g | Beat Align | PFC | skate m/s | skate ratio | speed p95 vs data | accel p95 vs data |",
          "|---|---|---|---|---|---|---|---|---|"]
    for m, res in R.items():
        L.append(f"| {m} | {_fmt(_get(res, 'fid_k'))} ± {_fmt(_get(res, 'fid_k_std'))} | "
                 f"{_fmt(_get(res, 'fid_g'))} ± {_fmt(_get(res, 'fid_g_std'))} | {_fmt(_get(res, 'beat_align_score'), 3)} | "
                 f"{_fmt(_get(res, 'pfc'), 2)} | {_fmt(_get(res, 'foot_skating_mps'), 3)} | "
                 f"{_fmt(_get(res, 'foot_skating_ratio'), 3)} | {_fmt(_get(res, 'speed_p95_vs_data'), 2)} | "
                 f"{_fmt(_get(res, 'accel_p95_vs_data'), 2)} |")
    if ev.new_music:
        L += ["", f"## New music ({len(ev.info.get('new_music', [])) or 'songs'} songs with no dance; song i danced "
              f"in style i mod 4, {ev.info.get('seeds', '')} seeds each)", "",
              "Beat matching % / chance per style (of the dance), then all styles.", "",
              "| Method | rumba | cha-cha | tango | waltz | all | minus chance | vs annotated beats / chance | Beat Align | Diversity | MM average |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
        for m, res in ev.new_music.items():
            ann = _get(res, "beat_matching_annotated")
            ann_cell = (f"{ann * 100:.1f} / {_get(res, 'beat_matching_annotated_chance') * 100:.1f}"
                        if ann is not None else "–")
            L.append(f"| {m} | " + " | ".join(_beat_cell(res, st) for st in (*TABLE_STYLES, "all"))
                     + f" | {_fmt(_get(res, 'beat_matching_minus_chance'), 1, 100)} | {ann_cell} | "
                     f"{_fmt(_get(res, 'beat_align_score'), 3)} | {_fmt(_get(res, 'diversity'), 2)} | "
                     f"{_fmt(_get(res, 'multimodality'), 2)} |")
    return "\n".join(L) + "\n"


def write_report(ev: EvalResult, out_dir: str | Path, *, sequences: Sequence[EvalSequence],
                 paper_rows: dict[str, str] | None = None, header: str = "# Evaluation results",
                 notes: str = "") -> dict[str, Path]:
    """Write ``results.json``, ``results.md``, ``bar_*.png`` and ``strip.png`` under ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paper_rows = paper_rows or {}
    blob = {"results": ev.results, "new_music": ev.new_music, "info": ev.info, "paper_rows": paper_rows}
    (out / "results.json").write_text(json.dumps(_jsonable(blob), indent=1))
    paths = {"json": out / "results.json"}
    charts = _bar_charts(ev.results, out)
    if ev.new_music:
        charts += _bar_charts(ev.new_music, out, prefix="new_music_")
    strip = write_strip(ev, sequences, out)
    md = _markdown(ev, paper_rows, header)
    md += "\n## Plots\n\n" + "\n".join(f"![{p.stem}]({p.name})" for p in charts)
    if strip is not None:
        md += f"\n\n![poses at 1 s intervals]({strip.name})\n"
    if notes:
        md += "\n" + notes.rstrip() + "\n"
    (out / "results.md").write_text(md)
    paths["md"] = out / "results.md"
    if strip is not None:
        paths["strip"] = strip
    for c in charts:
        paths[c.stem] = c
    return paths


# --------------------------------------------------------------------------- inputs from the project's data

PAPER_ROW_BY_KEY = (("lstm", "Tang et al. (2018) [27]"), ("wgan", "Ablation: WGAN"), ("no_gw", "Ablation: Remove GW"),
                    ("nogw", "Ablation: Remove GW"), ("mdot", "MDOT-Net (Ours)"))


def paper_row_for(label: str) -> str:
    """The paper's row a method corresponds to, from its label or config name ('' if none)."""
    low = label.lower().replace("-", "_").replace(" ", "_")
    if low.startswith("ground_truth"):
        return "Ground Truth" if "train" not in low else ""
    for key, row in PAPER_ROW_BY_KEY:
        if key in low:
            return row
    return ""


def load_split(split_path: str | Path | None = None) -> dict[str, set[str]]:
    """``{"train": names, "test": names}`` from the split YAML (default ``configs/split.yaml``).

    Accepted layouts: ``train:``/``test:`` each a list of sequence names or a mapping style -> list;
    or a mapping style -> {train: [...], test: [...]}.
    """
    import yaml

    from mdot_live.paths import CONFIG_DIR

    path = Path(split_path) if split_path is not None else CONFIG_DIR / "split.yaml"
    if not path.is_file():
        raise DataError(f"{path}: no train/test split file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise DataError(f"{path}: not valid YAML ({exc})") from exc
    out: dict[str, set[str]] = {"train": set(), "test": set()}

    def names(v) -> set[str]:
        if isinstance(v, dict):
            return {str(x) for vv in v.values() for x in (vv or [])}
        return {str(x) for x in (v or [])}

    if isinstance(data, dict) and "test" in data:
        out["test"] = names(data["test"])
        out["train"] = names(data.get("train"))
    elif isinstance(data, dict):
        for v in data.values():
            if isinstance(v, dict):
                out["test"] |= names(v.get("test"))
                out["train"] |= names(v.get("train"))
    if not out["test"]:
        raise DataError(f"{path}: no test sequences found (expected a 'test:' list)")
    return out


def load_split_sequences(cache: str | Path, split_path: str | Path | None = None) -> tuple[list, list]:
    """The prepared sequences of the cache, as (train, test) by the split (train = the rest if
    the split names no train list)."""
    from training.prepare import load_prepared

    seqs = load_prepared(cache)
    if not seqs:
        raise DataError(f"{cache}: no prepared sequences (run: mdot data prepare --data DIR --cache {cache})")
    split = load_split(split_path)
    test = [s for s in seqs if s.name in split["test"]]
    train = [s for s in seqs if s.name not in split["test"] and (not split["train"] or s.name in split["train"])]
    missing = split["test"] - {s.name for s in seqs}
    if missing:
        print(f"warning: test sequences not in {cache}: {', '.join(sorted(missing))}")
    return train, test


def sequence_motion(seq) -> Motion:
    """The ground-truth Motion of a prepared sequence."""
    return Motion(seq.rotations, seq.root_translation, float(seq.fps), meta={"name": seq.name})


def sequence_positions(seq) -> np.ndarray:
    """Global joint positions ``(T, 24, 3)`` at 25 fps of a prepared sequence."""
    return M.joint_positions(sequence_motion(seq))


def _first_beat(beats_s: np.ndarray, durations_s: np.ndarray) -> int:
    """Index of the beat the first segment starts on (segments are consecutive inter-beat intervals)."""
    gaps = np.diff(np.asarray(beats_s, float))
    n = len(durations_s)
    best, err = 0, np.inf
    for k in range(0, len(gaps) - n + 1):
        e = float(np.max(np.abs(gaps[k:k + n] - durations_s))) if n else 0.0
        if e < err:
            best, err = k, e
    if n and err > 0.02:
        raise DataError(f"segments do not match the sequence's beats (max gap error {err:.3f} s)")
    return best


def eval_sequence(seq) -> EvalSequence:
    """A prepared sequence as an :class:`EvalSequence` (music segments from ``beat_segments``)."""
    from training.segments import beat_segments

    segs = beat_segments(seq)
    beats = np.asarray(seq.beats_s, float)
    durations = np.asarray(segs.duration_s, float)
    return EvalSequence(seq.name, seq.style, beats, np.asarray(segs.music, np.float32), durations,
                        _first_beat(beats, durations), sequence_motion(seq))


def music_sequence(path: str | Path, feature_config) -> EvalSequence:
    """A song with no dance: features, offline beats and per-beat segments, as for training."""
    from mdot_live.features import beat_features, extract_features, load_audio, offline_beats

    y = load_audio(path, sr=feature_config.sr)
    frames, _ = extract_features(y=y, sr=feature_config.sr, config=feature_config)
    beats = np.asarray(offline_beats(y=y, sr=feature_config.sr), float)
    if len(beats) < 3:
        raise DataError(f"{path}: fewer than three beats found; cannot evaluate on it")
    music = beat_features(frames, feature_fps=feature_config.sr / feature_config.hop_length, beat_times_s=beats)
    return EvalSequence(Path(path).stem, None, beats, music, np.diff(beats), 0, None, read_beat_annotation(path))


def read_beat_annotation(audio_path: str | Path) -> np.ndarray | None:
    """Beat times (s) from ``<song>.beats`` beside the audio (first column per line), if present."""
    from mdot_live.beat_level import read_beat_times

    path = Path(audio_path).with_suffix(".beats")
    return read_beat_times(path) if path.is_file() else None


def swapped_music(sequences: Sequence[EvalSequence]) -> list[EvalSequence]:
    """Control inputs: each song keeps its beats and durations but gets the per-beat music features
    of the next song (cyclically; tiled or cut to its number of beats). A generator whose beat
    matching does not drop here puts its accents on the beat from the beat timing alone."""
    out = []
    for i, seq in enumerate(sequences):
        other = sequences[(i + 1) % len(sequences)].music
        reps = int(np.ceil(len(seq.music) / max(len(other), 1)))
        music = np.concatenate([other] * reps)[: len(seq.music)]
        out.append(EvalSequence(seq.name, seq.style, seq.beats_s, music, seq.durations_s, seq.first_beat, seq.motion))
    return out


def default_cache(data_dir: str | Path) -> Path:
    """The prepared cache ``mdot data prepare`` writes for ``data_dir`` by default."""
    from mdot_live.paths import cache_dir

    return cache_dir("prepared")


PROTOCOL_NOTES = f"""## Protocol

- All metrics at 25 fps on global joint positions from forward kinematics of the canonical skeleton.
- Beat matching (paper 5.6): dance beats are the strict local minima of the mean joint speed (central
  differences, no smoothing); matched within ±2 frames (±{M.BEAT_TOLERANCE_S:.2f} s) of a music beat; ratio
  pooled over all dance beats of a style. Chance level: the same dance beats against the music beats moved
  by a random fraction of their own interval (20 stratified draws), which keeps tempo and destroys phase.
- Ground truth (re-timed) is on the beat by construction of the data preparation: an upper reference,
  not evidence. The figure that matters is a generator's beat matching minus chance on test music it
  never saw (and on new music).
- FID (eq. 11, squared mean term as in Heusel et al.): features of the style classifier (skeleton-graph
  CNN, 64-d penultimate features, no further normalisation) of clips of 100-250 frames, drawn style by
  style; reference: real clips of the training split. "Ground truth (train split)" is the reference
  against fresh clips of itself: the resampling floor.
- Diversity: 20 clips of the same length from different music (different songs or non-overlapping
  windows); multimodality: 5 dances (seeds) for the same music window; mean pairwise feature distance,
  20 trials. The paper's numbers come from AGCN features, so only orderings compare.
- Calibration rows (`--calibration`): the re-timed ground truth played at half speed, and with its
  limb motion about its mean pose halved. They show what each metric sees of a dance that is too slow
  or too stiff (e.g. the classifier FID hardly sees speed; FID_k does).
- A style with no test song is generated on every test song (its per-style entries use those dances;
  "all" columns, the pooled FIDs included, use only dances in the song's own style).
"""


def raw_test_sequences(data_dir: str | Path, names: Iterable[str], raw_cache: str | Path,
                       log: Callable[[str], None] = print, *,
                       beat_interval_hints_s: dict[str, float | None] | None = None) -> list:
    """The test sequences prepared with the raw timing (frames contiguous from ``start_position``).

    Each is read from ``raw_cache`` when its file there is current (same inputs, timing and code as
    ``training.prepare`` hashes them), else prepared now (IK and features, no re-timing) and stored.
    ``beat_interval_hints_s`` maps a name to the beat-level hint its re-timed version was prepared
    with (``report["beat_interval_hint_s"]``), so both rows score against the same music beats:
    without it a song the tracker follows at eighth notes keeps them in the raw row.
    """
    hints = dict(beat_interval_hints_s or {})
    from mdot_live.features import FeatureConfig
    from training import prepare as P
    from training.dataset import load_sequence

    raw_cache = Path(raw_cache)
    raw_cache.mkdir(parents=True, exist_ok=True)
    config = FeatureConfig()
    out = []
    for name in sorted(names):
        folder = Path(data_dir) / name
        path = raw_cache / f"{name}.npz"
        hint = hints.get(name)
        want = (P.input_hash(folder, timing="raw", config=config, beat_interval_hint_s=hint)
                if folder.is_dir() else None)
        current = False
        if path.is_file():
            with np.load(path) as d:
                current = want is None or ("input_hash" in d and str(d["input_hash"]) == want)
        if not current:
            if want is None:
                raise DataError(f"{folder}: test sequence missing from the dataset and from {raw_cache}")
            t = time.time()
            seq = P.prepare_sequence(load_sequence(folder), timing="raw", config=config, beat_interval_hint_s=hint)
            P.save_prepared(path, seq, input_hash=want, config=config)
            log(f"  prepared {name} with raw timing in {time.time() - t:.1f} s")
    files = {p.stem for p in raw_cache.glob("DANCE_*.npz")}
    for seq in P.load_prepared(raw_cache):
        if seq.name in set(names) and seq.name in files:
            out.append(seq)
    return out
