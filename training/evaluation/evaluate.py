"""The evaluation pipeline: ground truth and generators on the test split, and on new music.

Every figure is computed here from motions (``training.evaluation.metrics``) and written by
:func:`training.evaluation.report.write_report` as ``results.json`` (method -> metric -> style), ``results.md`` (the paper's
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

import math
import time
import zlib
from dataclasses import dataclass, field
from typing import Callable, Iterable, Sequence

import numpy as np

from mdot_live.core.motion import Motion
from training.evaluation import metrics as M
from training.evaluation.style_classifier import CLIP_FRAMES, STYLES, StyleClassifier

from training.evaluation.sequences import EvalSequence

__all__ = ["CALIBRATIONS", "CLIP_LENGTHS", "Dance", "EvalConfig", "EvalResult", "calibration_dances", "evaluate", "fid_scores", "generate_dances",
           "ground_truth_dances", "reference_features", "spread_metrics", "table_rng"]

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
