"""Cross-validate the beat tracker's filter settings over the two gtzan_dev folds (issue 20).

The shipped filter settings were chosen looking at gtzan_dev and the held-out dance songs, so the
gtzan_dev figure of the shipped tracker is not clean evidence. This benchmark chooses the settings
without the scored excerpts and compares them with the shipped ones on the same excerpts, in the
same run.

Protocol (written down before the first run):

- Excerpts: the 40 of ``../shared/beat_dataset/gtzan_dev``, folds as :func:`training.folds.gtzan_clips`
  deals them (2 folds, 20 excerpts each). Each excerpt is tracked with the mean activation of the 8
  fold networks that never saw it (``benchmarks/beat_nets/beat_net_[flux_]fold{F}_seed{0..3}.npz``),
  exactly as ``benchmarks/beat_tracker.py`` does: features streamed in 1024-sample blocks, the nets
  pushed in the same blocks; each beat acted on at ``max(time_s, emitted_s)``; mir_eval F-measure,
  70 ms window, beats before 5 s dropped.
- Grid: every combination of the four filter settings below (3 x 3 x 2 x 3 = 54 settings); all
  other constructor arguments stay at the tracker's defaults. The shipped defaults are the
  centre of the grid (marked *):

  ======================  ==========================  ==============================================
  argument                values                      why
  ======================  ==========================  ==============================================
  ``transition_lambda``   50, 100*, 200               tempo-change stiffness at the beat
  ``observation_lambda``  8, 12*, 16                  share of beat states (1/lambda of a cycle)
  ``miss_probability``    0*, 0.1                     floor of the missed-beat probability
  ``weak_peak``           0.25, 0.4*, 0.6             recent peak under which misses become likely
  ======================  ==========================  ==============================================

  Left out, on the evidence of docs/experiments.md ("Beat tracker"): ``jump_probability`` and
  ``surprise_threshold`` (round 6: 0, 1e-7 or thresholds 0.7 / 0.9 move the training waltzes by
  under 0.002; the jump is also what the tempo-jump test needs), ``min_peak`` (it gates the "no
  beat" state, silence and noise, more than the tracking), the tempo prior (a product choice).
- Rule: for each fold ``f``, the setting with the best mean F over the *other* fold's 20 excerpts
  is chosen and scored on fold ``f``'s excerpts; both directions, so every one of the 40 excerpts
  is scored with a setting chosen without it ("CV-chosen"). Ties in mean F (within 1e-9) go to the
  setting that changes the fewest arguments from the shipped defaults, then to the first in grid
  order (the order of the table above, last argument fastest).
- Reported: the CV-chosen F over the 40 excerpts, the shipped defaults' F on them, the paired
  bootstrap 95 % interval of (CV-chosen - shipped) over the excerpts (10000 resamples, seed 0, as
  ``beat_tracker.py``), and each fold's choice. The same again with every setting announcing beats
  ``--lead`` frames ahead (default: the live path's lead, 8 frames), the choice made at that lead.
  Also, for reference only, the best setting chosen on all 40 excerpts (in-sample, optimistic).
- ``--madmom`` (added after the first run, protocol unchanged): madmom's online tracker on the same
  excerpts in the same run (``beat_tracker.madmom_beats``, scored the same way), and the paired
  intervals of CV-chosen - madmom and shipped - madmom at lead 0 (madmom acts on a beat when it
  detects it, as ours does at lead 0).

The fold networks' activations (and the streamed feature frames the tracker also reads) are
computed once per excerpt and cached under ``cache_dir("filter_cv")`` (``~/.cache/mdot-live``),
keyed by the audio's and the networks' SHA-1, so each setting re-runs only the filter.

Usage::

    python benchmarks/filter_cv.py [--out FILE.json] [--lead N] [--jobs J] [--limit N] [--madmom]

``--lead 0`` skips the announced-ahead half; ``--jobs`` (default 2) runs the filter in that many
processes; ``--limit N`` keeps the first N excerpts of each fold (a smoke test, not a result).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # small matrices; the processes share 2 cores

import argparse
import hashlib
import inspect
import itertools
import json
import multiprocessing as mp
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.beat_tracker import activations, madmom_beats, paired_interval, score_events, stream_frames, track
from mdot_live.audio.features import FeatureConfig, load_audio
from mdot_live.beats.activation import BeatActivationEnsemble
from mdot_live.beats.tracker import OnlineBeatTracker
from mdot_live.core.paths import cache_dir, shared_beat_dataset
from training.folds import file_sha1, gtzan_clips
from training.train_beat_net import fold_net_paths

#: The grid (written down before the first run; see the module docstring). Shipped defaults: the middle values.
GRID = {
    "transition_lambda": [50.0, 100.0, 200.0],
    "observation_lambda": [8, 12, 16],
    "miss_probability": [0.0, 0.1],
    "weak_peak": [0.25, 0.4, 0.6],
}
SHIPPED = {k: inspect.signature(OnlineBeatTracker).parameters[k].default for k in GRID}
"""The tracker's own defaults for the grid's arguments (the grid must hold them: checked in main)."""
BLOCK = 1024  # audio samples a block, as beat_tracker.py's default


def grid_settings() -> list[dict]:
    """Every combination of :data:`GRID`, last argument fastest."""
    names = list(GRID)
    return [dict(zip(names, vals)) for vals in itertools.product(*(GRID[n] for n in names))]


def n_changed(settings: dict) -> int:
    return sum(settings[k] != SHIPPED[k] for k in SHIPPED)


def choose(settings: list[dict], mean_f: np.ndarray) -> int:
    """Index of the best mean F; ties (1e-9) to the fewest changes from the shipped defaults, then grid order."""
    best = float(np.max(mean_f))
    tied = [i for i in range(len(settings)) if mean_f[i] >= best - 1e-9]
    return min(tied, key=lambda i: (n_changed(settings[i]), i))


# -- activations, cached once per excerpt ------------------------------------------------------------


def cached_clip(name: str, audio: Path, beats: Path, fold: int, config: FeatureConfig,
                ensembles: dict) -> dict:
    """Frames, mean fold-net activation and reference beats of one excerpt (computed once, then cached)."""
    nets = fold_net_paths(fold)
    key = hashlib.sha1("|".join([file_sha1(audio), str(BLOCK), repr(config)]
                                + [file_sha1(p) for p in nets]).encode()).hexdigest()[:16]
    path = cache_dir("filter_cv") / f"{name}_{key}.npz"
    ref = np.loadtxt(beats, ndmin=2)[:, 0]
    if path.is_file():
        with np.load(path) as z:
            return {"name": name, "fold": fold, "ref": ref, "frames": z["frames"], "act": z["act"]}
    if fold not in ensembles:
        ensembles[fold] = BeatActivationEnsemble.load(nets)
    y = load_audio(audio, sr=config.sr)
    frames, _ = stream_frames(y, config, BLOCK)
    act, _ = activations(ensembles[fold], frames, max(1, round(BLOCK / config.hop_length)))
    mean_act = act.mean(axis=0)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, frames=frames, act=mean_act)
    tmp.replace(path)
    return {"name": name, "fold": fold, "ref": ref, "frames": frames, "act": mean_act}


# -- the filter runs (in worker processes) -------------------------------------------------------------

_CLIPS: list[dict] = []
_CONFIG = FeatureConfig()


def _init(clips: list[dict]) -> None:
    global _CLIPS
    _CLIPS = clips
    warnings.filterwarnings("ignore")


def _run(task: tuple[int, dict, int]) -> tuple[int, int, list[float], float]:
    """F of every excerpt under one setting at one lead; (setting index, lead, Fs, CPU s)."""
    i, settings, lead = task
    t0 = time.process_time()
    fs = []
    for c in _CLIPS:
        events, _ = track(c["frames"], c["act"], _CONFIG, {**settings, "lead_frames": lead})
        fs.append(float(score_events(c["ref"], events)["F"]))
    return i, lead, fs, time.process_time() - t0


# -- report --------------------------------------------------------------------------------------------


def short(settings: dict) -> str:
    """The arguments that differ from the shipped defaults ("shipped" when none)."""
    diff = {k: v for k, v in settings.items() if v != SHIPPED[k]}
    return ", ".join(f"{k}={v:g}" for k, v in diff.items()) or "shipped defaults"


def analyse(settings: list[dict], F: np.ndarray, folds: np.ndarray) -> dict:
    """The CV choice and its figures from the F table ``F[setting, excerpt]`` at one lead."""
    shipped = settings.index(SHIPPED)
    cv = np.full(F.shape[1], np.nan)
    per_fold = []
    for f in sorted(set(folds.tolist())):
        on, other = folds == f, folds != f
        k = choose(settings, F[:, other].mean(axis=1))
        cv[on] = F[k, on]
        rank = int(np.sum(F[:, other].mean(axis=1) > F[shipped, other].mean() + 1e-9)) + 1
        per_fold.append({"scored_fold": f, "chosen_on_fold": [int(g) for g in sorted(set(folds[other].tolist()))],
                         "chosen": settings[k], "chosen_index": k,
                         "F_choosing_fold_chosen": float(F[k, other].mean()),
                         "F_choosing_fold_shipped": float(F[shipped, other].mean()),
                         "shipped_rank_on_choosing_fold": rank,
                         "F_scored_fold_chosen": float(F[k, on].mean()),
                         "F_scored_fold_shipped": float(F[shipped, on].mean())})
    k_all = choose(settings, F.mean(axis=1))
    d, lo, hi = paired_interval(cv, F[shipped])
    return {"F_cv": float(cv.mean()), "F_shipped": float(F[shipped].mean()),
            "cv_minus_shipped": d, "ci95": [lo, hi],
            "better_by_0.05": int(np.sum(cv - F[shipped] > 0.05)),
            "worse_by_0.05": int(np.sum(cv - F[shipped] < -0.05)),
            "per_fold": per_fold,
            "in_sample_best": settings[k_all], "F_in_sample_best": float(F[k_all].mean()),
            "grid_F_range": [float(F.mean(axis=1).min()), float(F.mean(axis=1).max())],
            "per_excerpt_cv": cv.tolist(), "per_excerpt_shipped": F[shipped].tolist()}


def madmom_f(listed: list[tuple], clips: list[dict]) -> np.ndarray:
    """madmom online's F on each excerpt (scored as ours), in the order of ``clips``."""
    from mdot_live.beats.madmom import import_madmom

    import_madmom()                           # a clear error when madmom is not installed
    out = []
    for (_name, audio, _beats, _fold), c in zip(listed, clips):
        out.append(float(score_events(c["ref"], madmom_beats(load_audio(audio, sr=44100)))["F"]))
    return np.array(out)


def against_madmom(result: dict, madmom: np.ndarray) -> dict:
    """CV-chosen and shipped against madmom on the same excerpts (paired bootstrap 95 %)."""
    out = {"F_madmom": float(madmom.mean())}
    for name, key in (("cv", "per_excerpt_cv"), ("shipped", "per_excerpt_shipped")):
        d, lo, hi = paired_interval(np.asarray(result[key]), madmom)
        out[f"{name}_minus_madmom"], out[f"{name}_minus_madmom_ci95"] = d, [lo, hi]
    return out


def print_tables(results: dict) -> None:
    leads = list(results)
    print("\n| settings | " + " | ".join(f"F, lead {lead}" for lead in leads) + " |")
    print("|---|" + "---:|" * len(leads))
    print("| shipped defaults | " + " | ".join(f"{results[lead]['F_shipped']:.3f}" for lead in leads) + " |")
    print("| CV-chosen (each fold's setting chosen on the other fold) | "
          + " | ".join(f"**{results[lead]['F_cv']:.3f}**" for lead in leads) + " |")
    print("| CV-chosen - shipped, paired bootstrap 95 % | "
          + " | ".join(f"{r['cv_minus_shipped']:+.3f} ({r['ci95'][0]:+.3f} .. {r['ci95'][1]:+.3f})"
                       for r in results.values()) + " |")
    print("| best of the grid on all 40 (in-sample, optimistic) | "
          + " | ".join(f"{r['F_in_sample_best']:.3f}" for r in results.values()) + " |")
    print("| grid's mean F, worst .. best | "
          + " | ".join(f"{r['grid_F_range'][0]:.3f} .. {r['grid_F_range'][1]:.3f}" for r in results.values()) + " |")
    print("\n| lead | scored fold | chosen on the other fold | F there: chosen / shipped (shipped's rank) "
          "| F scored fold: chosen / shipped |")
    print("|---:|---:|---|---|---|")
    for lead, r in results.items():
        for p in r["per_fold"]:
            print(f"| {lead} | {p['scored_fold']} | {short(p['chosen'])} | {p['F_choosing_fold_chosen']:.3f} / "
                  f"{p['F_choosing_fold_shipped']:.3f} ({p['shipped_rank_on_choosing_fold']}) | "
                  f"{p['F_scored_fold_chosen']:.3f} / {p['F_scored_fold_shipped']:.3f} |")
    mm = results[0].get("madmom")
    if mm is not None:
        print(f"\nmadmom online, same excerpts: F {mm['F_madmom']:.3f}; against it at lead 0, paired bootstrap 95 %: "
              f"CV-chosen {mm['cv_minus_madmom']:+.3f} ({mm['cv_minus_madmom_ci95'][0]:+.3f} .. "
              f"{mm['cv_minus_madmom_ci95'][1]:+.3f}), shipped {mm['shipped_minus_madmom']:+.3f} "
              f"({mm['shipped_minus_madmom_ci95'][0]:+.3f} .. {mm['shipped_minus_madmom_ci95'][1]:+.3f})")
    for lead, r in results.items():
        print(f"\nlead {lead}: in-sample best on all 40: {short(r['in_sample_best'])}; CV-chosen better than "
              f"shipped by > 0.05 on {r['better_by_0.05']} excerpts, worse by > 0.05 on {r['worse_by_0.05']}")


def main(argv: list[str] | None = None) -> int:
    from mdot_live.live.performance import PerformanceConfig
    from mdot_live.live.timing import lead_frames

    live_lead = lead_frames(PerformanceConfig().lead_s, FeatureConfig().fps)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="write the figures as JSON")
    parser.add_argument("--lead", type=int, default=live_lead,
                        help=f"also run the protocol with beats announced N frames ahead (default {live_lead}, "
                             "the live path's; 0: not)")
    parser.add_argument("--jobs", type=int, default=2, help="filter processes (default 2)")
    parser.add_argument("--limit", type=int, default=None, help="first N excerpts of each fold (smoke test)")
    parser.add_argument("--madmom", action="store_true", help="madmom online on the same excerpts, same run")
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore")
    t_start = time.time()

    root = shared_beat_dataset()
    if root is None or not (root / "gtzan_dev").is_dir():
        print("beat dataset not found (../shared/beat_dataset/gtzan_dev)", file=sys.stderr)
        return 1
    listed = gtzan_clips(root / "gtzan_dev")
    if args.limit:
        listed = [c for f in sorted({c[3] for c in listed}) for c in [c for c in listed if c[3] == f][: args.limit]]
    config = FeatureConfig()
    ensembles: dict = {}
    clips = []
    for j, (name, audio, beats, fold) in enumerate(listed):
        clips.append(cached_clip(name, audio, beats, fold, config, ensembles))
        if (j + 1) % 10 == 0 or j + 1 == len(listed):
            print(f"activations {j + 1}/{len(listed)} ({time.time() - t_start:.0f} s)", flush=True)
    folds = np.array([c["fold"] for c in clips])

    settings = grid_settings()
    assert SHIPPED in settings
    leads = [0] + ([args.lead] if args.lead else [])
    tasks = [(i, s, lead) for lead in leads for i, s in enumerate(settings)]
    F = {lead: np.full((len(settings), len(clips)), np.nan) for lead in leads}
    cpu = 0.0
    print(f"{len(settings)} settings x {len(leads)} lead(s) x {len(clips)} excerpts, {args.jobs} process(es)", flush=True)
    t_grid = time.time()
    if args.jobs > 1:
        ctx = mp.get_context("fork")
        pool = ctx.Pool(args.jobs, initializer=_init, initargs=(clips,))
        results = pool.imap_unordered(_run, tasks)
    else:
        _init(clips)
        pool, results = None, map(_run, tasks)
    try:
        for done, (i, lead, fs, t) in enumerate(results, 1):
            F[lead][i] = fs
            cpu += t
            el = time.time() - t_grid
            print(f"  [{done}/{len(tasks)}] lead {lead} {short(settings[i]):58s} F {np.mean(fs):.3f}  "
                  f"({el:.0f} s, ~{el / done * (len(tasks) - done):.0f} s left)", flush=True)
    finally:
        if pool is not None:
            pool.close()
            pool.join()

    results = {lead: analyse(settings, F[lead], folds) for lead in leads}
    if args.madmom:
        t_mm = time.time()
        results[0]["madmom"] = against_madmom(results[0], madmom_f(listed, clips))
        print(f"madmom online on {len(clips)} excerpts ({time.time() - t_mm:.0f} s)", flush=True)
    print_tables(results)
    wall = time.time() - t_start
    print(f"\n{len(clips)} excerpts, {sum(len(c['frames']) for c in clips) / config.fps:.0f} s of audio; "
          f"wall {wall:.0f} s, filter CPU {cpu:.0f} s")
    if args.out is not None:
        out = {"protocol": "choose on one gtzan_dev fold by mean F, score on the other, both directions",
               "grid": GRID, "shipped": SHIPPED, "excerpts": [c["name"] for c in clips], "folds": folds.tolist(),
               "leads": leads, "results": {str(k): v for k, v in results.items()},
               "F_grid": {str(k): v.tolist() for k, v in F.items()},
               "settings": settings, "wall_s": wall, "filter_cpu_s": cpu}
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
