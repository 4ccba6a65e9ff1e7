"""Long-song drift of generators: FID on each third of the song, and the pelvis's height over time.

A generator that goes on from its own poses for a whole song can drift away from the data while each
beat still looks plausible (a model trained without seed replay crouched deeper and deeper over a
song; docs/experiments.md). This scores the test split's dances of each checkpoint, and its ground truth:

- FID (the evaluation's own: :func:`training.evaluation.evaluate.fid_scores`, same clips and seeds as
  ``mdot eval``, so the whole-song figure equals its table's) on the whole dances and on their first,
  middle and last thirds;
- diversity (the evaluation's, paper 5.5) on the same parts: a dancer that drifts to a different
  posture in each song looks more "diverse" late in the song than early;
- the pelvis's height above the body's lowest joint (about 1 m with straight legs in this data),
  averaged over 1-s windows starting at ``COURSE_S`` seconds, per style.

``python -m training.evaluation.drift CHECKPOINT[=LABEL] ... [--cache DIR] [--seeds 5] [--out DIR] [--validation]``
(``shipped`` names the shipped checkpoint); ``--out`` writes ``drift.json`` and ``drift.png``;
``--validation`` dances the selection's validation songs (training split,
:data:`training.evaluation.selection.VALIDATION_SEQUENCES`) instead of the test songs, so what the selection's
rule sees can be examined without looking at the test split.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Sequence

import numpy as np

from training import evaluation as E

__all__ = ["COURSE_S", "PARTS", "drift_table", "pelvis_height_m", "main"]

PARTS: tuple[tuple[str, float, float], ...] = (("whole", 0.0, 1.0), ("first third", 0.0, 1 / 3),
                                               ("middle third", 1 / 3, 2 / 3), ("last third", 2 / 3, 1.0))
COURSE_S: tuple[int, ...] = (0, 4, 8, 16, 32, 48, 64)
"""Start times (s) of the 1-s windows of the pelvis-height course."""


def pelvis_height_m(positions: np.ndarray) -> np.ndarray:
    """Height of the pelvis above the lowest joint of each frame: ``(T, 24, 3)`` metres -> ``(T,)``."""
    positions = np.asarray(positions, dtype=np.float64)
    return positions[:, 0, 1] - positions[:, :, 1].min(axis=1)


def _part(dances: Sequence[E.Dance], start: float, stop: float) -> list[E.Dance]:
    return [dataclasses.replace(d, positions=d.positions[int(start * d.num_frames):int(stop * d.num_frames)])
            for d in dances]


def drift_table(rows: dict[str, Sequence[E.Dance]], reference: Sequence[E.Dance], classifier,
                cfg: E.EvalConfig = E.EvalConfig(), fps: float = 25.0) -> dict[str, dict]:
    """``{row: {"fid": {part: {style or "all": value}}, "diversity": {part: value},
    "pelvis_height_m": {style: {t_s: value}}}}``.

    Each part is scored with the same random draws as ``mdot eval`` scores a row (its clip windows
    then lie inside the part). Course points with no dance that long are left out.
    """
    ref_feats = E.reference_features(reference, classifier, cfg, np.random.default_rng(cfg.seed))
    out: dict[str, dict] = {}
    for name, dances in rows.items():
        fid, diversity = {}, {}
        for label, a, b in PARTS:
            part = _part(dances, a, b)
            if all(d.num_frames < E.CLIP_LENGTHS[0] for d in part):
                continue
            fid[label] = E.fid_scores(part, ref_feats, classifier, cfg, E.table_rng(cfg, "test"))["fid"]
            spread = E.spread_metrics(part, classifier, cfg, E.table_rng(cfg, "test"), multimodal=False)
            if "all" in spread["diversity"]:
                diversity[label] = spread["diversity"]["all"]
        course: dict[str, dict[int, float]] = {}
        for style in sorted({d.style for d in dances if not d.cross_style}):
            own = [d for d in dances if d.style == style and not d.cross_style]
            pts = {}
            for t in COURSE_S:
                a, b = int(t * fps), int((t + 1) * fps)
                vals = [pelvis_height_m(d.positions[a:b]).mean() for d in own if d.num_frames >= b]
                if vals:
                    pts[t] = float(np.mean(vals))
            course[style] = pts
        out[name] = {"fid": fid, "diversity": diversity, "pelvis_height_m": course}
    return out


def _plot(table: dict[str, dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = sorted({s for row in table.values() for s in row["pelvis_height_m"]})
    fig, axes = plt.subplots(1, len(styles), figsize=(4 * len(styles), 3.2), sharey=True, squeeze=False)
    for ax, style in zip(axes[0], styles):
        for name, row in table.items():
            pts = row["pelvis_height_m"].get(style, {})
            if pts:
                ax.plot(list(pts), list(pts.values()), marker="o", label=name)
        ax.set_title(style)
        ax.set_xlabel("time in the song (s)")
    axes[0][0].set_ylabel("pelvis above lowest joint (m)")
    axes[0][-1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _print(table: dict[str, dict]) -> None:
    labels = [p[0] for p in PARTS]
    print("FID (pooled; waltz / cha-cha / rumba ... per style in drift.json) by part of the song:")
    print(f"  {'':34s}" + "".join(f"{lab:>14s}" for lab in labels))
    for name, row in table.items():
        print(f"  {name[:34]:34s}" + "".join(f"{row['fid'].get(lab, {}).get('all', float('nan')):14.1f}"
                                           for lab in labels))
    print("diversity (paper 5.5) by part of the song:")
    for name, row in table.items():
        print(f"  {name[:34]:34s}" + "".join(f"{row.get('diversity', {}).get(lab, float('nan')):14.2f}"
                                           for lab in labels))
    print("pelvis above the lowest joint (m) at t seconds:")
    for name, row in table.items():
        for style, pts in row["pelvis_height_m"].items():
            print(f"  {name[:34]:34s} {style:8s} " + "  ".join(f"{t}s {v:.3f}" for t, v in pts.items()))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.evaluation.drift", description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", metavar="CK[=LABEL]",
                        help="generator checkpoints ('shipped' for the shipped one)")
    parser.add_argument("--cache", type=Path, default=None, help="prepared data (default: the user cache 'prepared')")
    parser.add_argument("--split", type=Path, default=None, help="train/test split (default configs/split.yaml)")
    parser.add_argument("--seeds", type=int, default=5, help="dances per test song and checkpoint (default 5)")
    parser.add_argument("--out", type=Path, default=None, help="folder for drift.json and drift.png")
    parser.add_argument("--validation", action="store_true",
                        help="the selection's validation songs (training split) instead of the test songs")
    args = parser.parse_args(argv)
    from mdot_live.core.checks import check_number

    check_number(args.seeds, "--seeds", low=1, high=1000, integer=True)

    import torch
    from threadpoolctl import threadpool_limits

    from mdot_live.dance.generator import Generator
    from training.evaluation.style_classifier import load_style_classifier

    torch.set_num_threads(1)
    cache = args.cache if args.cache is not None else E.default_cache(None)
    gens = []
    for spec in args.checkpoints:  # every file is read before minutes of generation
        path, label = spec.split("=", 1) if "=" in spec else (spec, spec)
        gens.append((label, Generator.load(None if path == "shipped" else Path(path))))
    classifier = load_style_classifier(None)
    train, test = E.load_split_sequences(cache, args.split)
    if args.validation:  # as the selection scores: its songs, against all the training data
        from training.evaluation.selection import VALIDATION_SEQUENCES

        songs, where = [s for s in train if s.name in VALIDATION_SEQUENCES], "validation"
    else:
        songs, where = test, "test"
    sequences = [E.eval_sequence(s) for s in songs if s.has_audio]
    reference = [E.Dance("train", s.name, s.style, 0, E.sequence_positions(s), None) for s in train]
    rows: dict[str, list[E.Dance]] = {f"ground truth ({where})": E.ground_truth_dances(sequences, "gt")}
    with threadpool_limits(1):
        for label, gen in gens:
            rows[label] = E.generate_dances(gen.generate, list(gen.styles), sequences, label, args.seeds)
            print(f"  generated {len(rows[label])} dances for {label}", flush=True)
        table = drift_table(rows, reference, classifier, E.EvalConfig(n_seeds=args.seeds))
    _print(table)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "drift.json").write_text(json.dumps(table, indent=1))
        print(f"wrote {args.out / 'drift.json'} and {_plot(table, args.out / 'drift.png')}")
    return 0


if __name__ == "__main__":
    from mdot_live.core.entry import run_tool

    raise SystemExit(run_tool(main, "python -m training.evaluation.drift"))
