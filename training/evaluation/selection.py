"""Pick a run's checkpoint on training sequences only: ``python -m training.evaluation.selection RUN_DIR ...``.

Every ``epoch_NNNN.pt`` of each run dances a fixed set of *training-split* songs (the test split
plays no part), scored with the evaluation's own metrics (:func:`training.evaluation.evaluate.evaluate`: FID
against the training data, beat matching minus chance, diversity, speed and acceleration against
the data). The rule: **the lowest style-wise validation FID**, the mean of the per-style FIDs
(``fid_style_mean``; not the pooled FID, which compares mixtures of the styles and rewards a
generator that blends them, docs/training.md; ``--criterion fid`` selects by the pooled FID; the
history: docs/experiments.md). The chosen
checkpoint is written as ``RUN_DIR/selected.pt`` (an export, no optimiser) with the criterion and
the table in ``metadata["selection"]``, and the table as ``RUN_DIR/selection.json``.

The same rule picks the checkpoint of every method, so baselines and ablations are compared at
their best epoch by a criterion none of them was tuned on.

Runs of one method that end in a near-tie go to a final round: ``python -m training.evaluation.selection
--final A.pt B.pt ... --out final.json`` scores the named checkpoints on the same songs with more
dances and FID draws (5 seeds, 10 draws instead of 2 and 3) and names the lowest by the same criterion (a scored run
folder sends its lowest checkpoint and its lowest one with 85 % of the ground truth's diversity);
``--min-diversity 0.9`` lets only checkpoints with at least 90 % of the ground truth's validation
diversity compete (the evaluation issue's target, as a constraint), in a run's selection as in the
final round. ``--reuse-scores`` picks a run's checkpoint from the table its ``selection.json`` already
holds (same validation songs, same checkpoints) instead of scoring it again.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Sequence

import numpy as np

VALIDATION_SEQUENCES = ("DANCE_W_3", "DANCE_W_10", "DANCE_W_20", "DANCE_R_2", "DANCE_R_4", "DANCE_C_2", "DANCE_T_5")
"""Training-split songs the selection dances (every style; the same list chose the first shipped model)."""

RULES = {
    "fid_style_mean": "lowest style-wise FID (mean of the per-style FIDs) on the validation songs (training split), "
                      "against the training data",
    "fid": "lowest FID on the validation songs (training split), against the training data",
}
"""The selection criteria (a column of :func:`score_checkpoints`'s table) and how a rule names them."""
CRITERION = "fid_style_mean"
RULE = RULES[CRITERION]
ROUND = {"seeds": 2, "fid_trials": 3, "trials": 5}
"""Dances per song and generator, FID draws and diversity trials of a run's selection."""
FINAL_ROUND = {"seeds": 5, "fid_trials": 10, "trials": 10}
"""The same for the final round among near-tied runs."""
COLUMNS = ("fid", "beat_matching", "beat_matching_minus_chance", "diversity", "speed_p95_vs_data",
           "accel_p95_vs_data")


def _epoch_of(path: str | Path) -> int:
    return int(Path(path).stem.split("_")[-1])


NONE_DIVERSE = ": none is, so among all"
"""How a rule's note ends when no checkpoint met the diversity floor (all then compete)."""


def _lowest_fid(table: dict[str, dict], *, min_diversity: float | None = None,
                criterion: str = CRITERION) -> tuple[str, str]:
    """The checkpoint of a :func:`score_checkpoints` table with the lowest ``criterion`` (the rule).

    With ``min_diversity`` (a fraction of the ground truth's diversity on the same songs), only
    checkpoints at least that diverse compete; when none is, all do, and the returned note says so.
    Returns ``(path, note)``.
    """
    from mdot_live.core.errors import CheckpointError

    if criterion not in RULES:
        raise CheckpointError(f"unknown selection criterion {criterion!r}; expected one of {', '.join(RULES)}")
    runs, rule = [p for p in table if p != "ground truth"], RULES[criterion]
    lacking = [p for p in runs if criterion not in table[p]]
    if lacking:
        raise CheckpointError(f"no {criterion} score for {', '.join(map(str, lacking))} (scored before it existed?); "
                              "score again")
    if min_diversity is not None:
        floor = min_diversity * table["ground truth"]["diversity"]
        diverse = [p for p in runs if table[p].get("diversity", -np.inf) >= floor]
        rule = f"{rule}, among those with diversity >= {min_diversity:.0%} of the ground truth's ({floor:.2f})"
        runs, rule = (diverse, rule) if diverse else (runs, rule + NONE_DIVERSE)
    return min(runs, key=lambda p: table[p][criterion]), rule


def _row(res: dict, styles: set[str]) -> dict[str, float]:
    """A table row from an evaluation row: the pooled ``COLUMNS``, the FID of each of the validation
    songs' ``styles`` (``fid_<style>``) and their mean (``fid_style_mean``, from the evaluation)."""
    row = {k: float(res[k]["all"]) for k in COLUMNS if k in res and "all" in res[k]}
    row.update({f"fid_{s}": float(v) for s, v in res.get("fid", {}).items() if s in styles})
    if "fid_style_mean" in res:
        row["fid_style_mean"] = float(res["fid_style_mean"]["all"])
    return row


def score_checkpoints(paths: Sequence[str | Path], *, cache: str | Path | None, split: str | Path | None = None,
                      validation: Sequence[str] = VALIDATION_SEQUENCES, seeds: int = ROUND["seeds"],
                      fid_trials: int = ROUND["fid_trials"], trials: int = ROUND["trials"],
                      classifier: str | Path | None = None) -> dict[str, dict]:
    """Validation figures of each checkpoint, ``{path: {metric: value}}`` pooled over styles, and of
    the validation songs' own dances under ``"ground truth"``."""
    import torch
    from threadpoolctl import threadpool_limits

    from mdot_live.core.errors import ConfigError, DataError
    from mdot_live.dance.generator import Generator
    from training import evaluation as E
    from training.evaluation.style_classifier import load_style_classifier

    torch.set_num_threads(1)
    cache = Path(cache) if cache is not None else E.default_cache(None)
    train, test = E.load_split_sequences(cache, split)
    leaked = sorted(set(validation) & {s.name for s in test})
    if leaked:
        raise ConfigError(f"validation sequences {', '.join(leaked)} are in the test split; selection must not see it")
    val = [E.eval_sequence(s) for s in train if s.name in set(validation) and s.has_audio]
    if not val:
        raise DataError(f"{cache}: none of the validation sequences {', '.join(validation)} is prepared")
    reference = [E.Dance("train", s.name, s.style, 0, E.sequence_positions(s), None) for s in train]
    classifier = load_style_classifier(classifier)
    cfg = E.EvalConfig(n_seeds=seeds, n_fid_trials=fid_trials, n_trials=trials)
    table: dict[str, dict] = {}
    with threadpool_limits(1):
        ev = E.evaluate(reference=reference, ground_truth={"gt": E.ground_truth_dances(val, "gt")}, generators={},
                        test_sequences=val, classifier=classifier, cfg=cfg, log=lambda _msg: None)
    gt = ev.results["gt"]
    own = {s.style for s in val}
    table["ground truth"] = _row(gt, own)
    print("  ground truth: " + ", ".join(f"{k} {v:.3f}" for k, v in table["ground truth"].items()), flush=True)
    for path in paths:
        gen = Generator.load(path)
        with threadpool_limits(1):
            ev = E.evaluate(reference=reference, ground_truth={}, generators={"g": (gen.generate, list(gen.styles))},
                            test_sequences=val, classifier=classifier, cfg=cfg, log=lambda _msg: None)
        res = ev.results["g"]
        table[str(path)] = _row(res, own)
        if "epochs" in gen.metadata:
            table[str(path)]["epoch"] = int(gen.metadata["epochs"])
        print(f"  {path}: " + ", ".join(f"{k} {v:.3f}" for k, v in table[str(path)].items()), flush=True)
    return table


def _stored_scores(run_dir: Path, paths: Sequence[Path], validation: Sequence[str]) -> dict[str, dict]:
    """The scores in ``run_dir/selection.json``, keyed like :func:`score_checkpoints`'s table.

    Raises :class:`~mdot_live.core.errors.CheckpointError` naming the file when it is missing, was scored on
    other validation songs, or does not cover exactly the run's checkpoints (a run that went on since).
    """
    from mdot_live.core.errors import CheckpointError

    stored = run_dir / "selection.json"
    try:
        saved = json.loads(stored.read_text())
        table, songs = saved["table"], saved["validation_sequences"]
    except (OSError, ValueError, KeyError) as exc:
        raise CheckpointError(f"{stored}: no stored scores to reuse ({exc})") from exc
    if list(songs) != list(validation):
        raise CheckpointError(f"{stored}: scored on {songs}, not on {list(validation)}; score the run again")
    names = {p.name for p in paths}
    if set(table) - {"ground truth"} != names:
        raise CheckpointError(f"{stored}: scores {sorted(set(table) - {'ground truth'})}, the run holds "
                              f"{sorted(names)}; score the run again")
    by_name = {p.name: str(p) for p in paths}
    return {by_name.get(k, k): v for k, v in table.items()}


def export_selected(chosen: str | Path, out: str | Path, selection: dict) -> Path:
    """Write the export of checkpoint ``chosen`` (no optimiser) to ``out`` with ``selection`` (the
    rule and table that chose it) as ``metadata["selection"]``; a shipped file must say why it won."""
    from mdot_live.dance.checkpoint import load_checkpoint, save_checkpoint

    ckpt = load_checkpoint(chosen)
    ckpt.training_state = None
    ckpt.metadata = {**ckpt.metadata, "selection": selection}
    return save_checkpoint(out, ckpt)


def select_run(run_dir: str | Path, *, cache: str | Path | None, split: str | Path | None = None,
               validation: Sequence[str] = VALIDATION_SEQUENCES, classifier: str | Path | None = None,
               min_diversity: float | None = None, reuse_scores: bool = False, criterion: str = CRITERION) -> Path:
    """Score every epoch checkpoint of ``run_dir``, write ``selected.pt`` and ``selection.json``.

    ``min_diversity``: the diversity floor of :func:`_lowest_fid`. ``reuse_scores``: take the scores
    from the run's ``selection.json`` (see :func:`_stored_scores`) instead of scoring again.
    """
    from mdot_live.core.errors import CheckpointError

    run_dir = Path(run_dir)
    paths = sorted(run_dir.glob("epoch_*.pt"), key=_epoch_of)
    if not paths:
        raise CheckpointError(f"{run_dir}: no epoch_NNNN.pt checkpoints to select from")
    t0 = time.time()
    if reuse_scores:
        table = _stored_scores(run_dir, paths, validation)
    else:
        table = score_checkpoints(paths, cache=cache, split=split, validation=validation, classifier=classifier)
    best, rule = _lowest_fid(table, min_diversity=min_diversity, criterion=criterion)
    selection = {"rule": rule, "criterion": criterion, "validation_sequences": list(validation),
                 "chosen": Path(best).name,
                 "table": {(Path(p).name if p != "ground truth" else p): v for p, v in table.items()}}
    out = export_selected(best, run_dir / "selected.pt", selection)
    (run_dir / "selection.json").write_text(json.dumps(selection, indent=1))
    print(f"{run_dir}: chose {Path(best).name} ({criterion} {table[best][criterion]:.1f}, FID {table[best]['fid']:.1f}, diversity "
          f"{table[best]['diversity']:.2f} of the ground truth's {table['ground truth']['diversity']:.2f}; {rule}) "
          f"of {len(paths)} checkpoints "
          f"in {time.time() - t0:.0f} s -> {out}")
    return out


CANDIDATE_FLOOR = 0.85
"""Diversity floor (fraction of the ground truth's) for a run's second candidate in the final round:
below the final round's 0.9, because a run's own round (2 dances per song, 5 trials) is noisier."""


def run_candidates(run_dir: str | Path, *, validation: Sequence[str] = VALIDATION_SEQUENCES,
                   floor: float = CANDIDATE_FLOOR, criterion: str = CRITERION) -> list[Path]:
    """What a run sends to the final round, from its stored scores (:func:`_stored_scores`): its
    lowest-``criterion`` checkpoint and its lowest one at least ``floor`` as diverse as the ground
    truth (one path when they coincide or none is that diverse)."""
    run_dir = Path(run_dir)
    table = _stored_scores(run_dir, sorted(run_dir.glob("epoch_*.pt"), key=_epoch_of), validation)
    picks = [_lowest_fid(table, criterion=criterion)[0]]
    best, rule = _lowest_fid(table, min_diversity=floor, criterion=criterion)
    if not rule.endswith(NONE_DIVERSE):
        picks.append(best)
    return [Path(p) for p in dict.fromkeys(picks)]


def final_round(paths: Sequence[str | Path], *, cache: str | Path | None, out: str | Path,
                split: str | Path | None = None, validation: Sequence[str] = VALIDATION_SEQUENCES,
                classifier: str | Path | None = None, min_diversity: float | None = None,
                criterion: str = CRITERION, ship: str | Path | None = None) -> Path:
    """Score near-tied checkpoints (of different runs) in the larger round; the lowest ``criterion`` wins.

    A run folder among ``paths`` stands for its :func:`run_candidates`.

    ``min_diversity``: only checkpoints whose validation diversity is at least this fraction of
    the ground truth's compete (the issue's target is 0.9); see :func:`_lowest_fid`.
    Writes ``out`` (JSON: rule, round sizes, chosen path, table) and returns the chosen path; with
    ``ship``, also the chosen checkpoint's export there (:func:`export_selected`, the final round's
    JSON as its ``metadata["selection"]``, e.g. ``mdot_live/assets/mdot_default.pt``).
    """
    from mdot_live.core.errors import CheckpointError

    paths = [c for p in paths
             for c in (run_candidates(p, validation=validation, criterion=criterion) if Path(p).is_dir() else [p])]
    missing = [str(p) for p in paths if not Path(p).is_file()]
    if missing:
        raise CheckpointError(f"no such checkpoint: {', '.join(missing)}")
    table = score_checkpoints(paths, cache=cache, split=split, validation=validation, classifier=classifier,
                              **FINAL_ROUND)
    best, rule = _lowest_fid(table, min_diversity=min_diversity, criterion=criterion)
    result = {"rule": rule, "criterion": criterion, "round": FINAL_ROUND, "validation_sequences": list(validation),
              "chosen": str(best), "final_round": Path(out).name, "table": table}
    Path(out).write_text(json.dumps(result, indent=1))
    if ship is not None:
        print(f"shipped {best} -> {export_selected(best, ship, result)}")
    print(f"final round ({rule}): {best} ({criterion} {table[best][criterion]:.1f}, FID {table[best]['fid']:.1f}, "
          f"diversity {table[best]['diversity']:.2f}) "
          f"of {len(paths)} -> {out}")
    return Path(best)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.evaluation.selection", description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="+", help="run folders holding epoch_NNNN.pt checkpoints (with --final: "
                                                 "checkpoint files, or scored run folders for their candidates)")
    parser.add_argument("--final", action="store_true",
                        help="score the named checkpoint files in the larger final round instead")
    parser.add_argument("--out", help="with --final: where to write the table (JSON)")
    parser.add_argument("--ship", metavar="PATH",
                        help="with --final: also write the winner's export there, the table in its metadata "
                             "(e.g. mdot_live/assets/mdot_default.pt)")
    parser.add_argument("--cache", help="prepared data (default: the user cache 'prepared')")
    parser.add_argument("--split", help="split YAML (default: configs/split.yaml)")
    parser.add_argument("--min-diversity", type=float, metavar="FRACTION",
                        help="only checkpoints with at least this fraction of the ground truth's validation "
                             "diversity compete (e.g. 0.9), in a run's selection or the final round")
    parser.add_argument("--criterion", choices=sorted(RULES), default=CRITERION,
                        help=f"the column the lowest of wins (default {CRITERION}; 'fid': the pooled FID over "
                             "all styles)")
    parser.add_argument("--reuse-scores", action="store_true",
                        help="(runs) pick from the scores each run's selection.json holds instead of scoring again")
    args = parser.parse_args(argv)
    from mdot_live.core.checks import check_number

    check_number(args.min_diversity, "--min-diversity", low=0.0, high=1.0)
    if args.ship and not args.final:
        parser.error("--ship goes with --final (a run's own choice is written as RUN_DIR/selected.pt)")
    if args.final:
        if not args.out:
            parser.error("--final needs --out FILE.json")
        final_round(args.paths, cache=args.cache, split=args.split, out=args.out, min_diversity=args.min_diversity,
                    criterion=args.criterion, ship=args.ship)
        return 0
    for run in args.paths:
        select_run(run, cache=args.cache, split=args.split, min_diversity=args.min_diversity, criterion=args.criterion,
                   reuse_scores=args.reuse_scores)
    return 0


if __name__ == "__main__":
    from mdot_live.core.entry import run_tool

    raise SystemExit(run_tool(main, "python -m training.evaluation.selection"))
