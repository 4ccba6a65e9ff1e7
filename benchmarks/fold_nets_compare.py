"""Fold-network ensembles from several folders, scored in one run: does a training change help?

Each condition ``NAME=DIR`` is a folder of cross-validation beat networks
(``beat_net_[TAG_]fold{F}_seed{S}.npz``, as ``python -m training.train_beat_net --only folds`` writes
them; the current ones are ``benchmarks/beat_nets``). The tracker runs with its default settings on
the features streamed in 1024-sample blocks (the pieces of ``benchmarks/beat_tracker.py``).

- gtzan_dev, fold cross-validation: each excerpt is tracked by the ensemble of the fold that never
  saw it (nor any copy of it).
- The held-out dance songs (never trained on by any network; librosa's beats at the style's level as
  references): by the networks of both folds, and of each fold alone.

F-measure (70 ms, after 5 s), CPU per second of audio, and each condition against the first one
with a paired bootstrap over the excerpts or songs; also with beats announced ``--lead`` frames
ahead (default: the live path's lead).

Usage::

    python benchmarks/fold_nets_compare.py current=benchmarks/beat_nets aug=/tmp/beat_nets_aug --dance 9
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.beat_tracker import (activations, dance_items, fold_of, paired_difference,  # noqa: E402
                                     score_events, stream_frames, summarise, track)
from mdot_live.audio.features import FeatureConfig, load_audio  # noqa: E402
from mdot_live.beats.activation import SHIPPED_TAGS, BeatActivationEnsemble  # noqa: E402
from mdot_live.core.paths import shared_beat_dataset, shared_dance_dataset  # noqa: E402
from mdot_live.live.performance import PerformanceConfig  # noqa: E402
from mdot_live.live.timing import lead_frames  # noqa: E402
from training.train_beat_net import dance_songs, fold_net_paths  # noqa: E402

BLOCK = 1024


def score(rows: dict, cpu: dict, label: str, ensemble, frames, t_feat: float, ref, lead: int, config) -> float:
    """Track ``frames`` with ``ensemble``; append the scores under ``label`` (and its lead row)."""
    act, t_net = activations(ensemble, frames, max(1, round(BLOCK / config.hop_length)))
    events, t_track = track(frames, act.mean(axis=0), config, {})
    rows.setdefault(label, []).append(score_events(ref, events))
    cpu[label] = cpu.get(label, 0.0) + t_feat + t_net + t_track
    ahead = f"{label}, {lead} frames ahead"
    rows.setdefault(ahead, []).append(score_events(ref, track(frames, act.mean(axis=0), config,
                                                               {"lead_frames": lead})[0]))
    cpu.setdefault(ahead, None)
    return rows[label][-1]["F"]


def compare(rows: dict, names: list[str], first: str, lead: int) -> None:
    for n in names:
        if n != first:
            paired_difference(rows, n, first)
            paired_difference(rows, f"{n}, {lead} frames ahead", f"{first}, {lead} frames ahead")


def main(argv: list[str] | None = None) -> int:
    warnings.filterwarnings("ignore")
    config = FeatureConfig()
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("conditions", nargs="+", metavar="NAME=DIR", help="a folder of fold networks; the first is the baseline")
    p.add_argument("--dance", type=int, default=0, help="also score this many held-out dance songs (first 60 s)")
    p.add_argument("--no-gtzan", action="store_true", help="skip gtzan_dev")
    p.add_argument("--limit", type=int, default=None, help="only the first N gtzan_dev excerpts")
    p.add_argument("--lead", type=int, default=lead_frames(PerformanceConfig().lead_s, config.fps),
                   help="frames ahead for the announced-early rows (default: the live path's lead)")
    p.add_argument("--tags", nargs="+", default=list(SHIPPED_TAGS), help="recipes in each ensemble")
    a = p.parse_args(argv)
    conds = dict(c.split("=", 1) for c in a.conditions)
    first = next(iter(conds))
    ens = {n: {f: BeatActivationEnsemble.load(fold_net_paths(f, tags=a.tags, folder=d)) for f in (0, 1)}
           for n, d in conds.items()}
    if not a.no_gtzan:
        t0 = time.time()
        paths = sorted((shared_beat_dataset() / "gtzan_dev").glob("*.flac"))[: a.limit]
        folds = fold_of(paths)
        rows, cpu, audio_s = {}, {}, 0.0
        for path in paths:
            ref = np.loadtxt(path.with_suffix(".beats"), ndmin=2)[:, 0]
            y = load_audio(path, sr=config.sr)
            audio_s += len(y) / config.sr
            frames, t_feat = stream_frames(y, config, BLOCK)
            f = [f"{n} {score(rows, cpu, n, ens[n][folds[path.stem]], frames, t_feat, ref, a.lead, config):.2f}"
                 for n in conds]
            print(f"  {path.stem:16s} fold {folds[path.stem]} " + "  ".join(f), flush=True)
        summarise(rows, cpu, audio_s, "gtzan_dev, fold CV (70 ms F after 5 s)")
        compare(rows, list(conds), first, a.lead)
        print(f"gtzan_dev: {time.time() - t0:.0f} s wall", flush=True)
    if a.dance:
        t0 = time.time()
        items, dance = dance_items(config), shared_dance_dataset()
        songs = [n for n, _, held in dance_songs(dance) if held][: a.dance]
        both = {n: BeatActivationEnsemble.load([p for f in (0, 1) for p in fold_net_paths(f, tags=a.tags, folder=d)])
                for n, d in conds.items()}
        rows, cpu, audio_s = {}, {}, 0.0
        for song in songs:
            y = load_audio(dance / song / "audio.mp3", sr=config.sr, duration_s=60.0)
            audio_s += len(y) / config.sr
            ref = items[song]["beats_s"]
            ref = ref[ref <= len(y) / config.sr]
            frames, t_feat = stream_frames(y, config, BLOCK)
            line = []
            for n in conds:
                for label, e in [(f"{n} (both folds)", both[n]), (f"{n} (fold0 nets)", ens[n][0]),
                                 (f"{n} (fold1 nets)", ens[n][1])]:
                    line.append(f"[{label}] {score(rows, cpu, label, e, frames, t_feat, ref, a.lead, config):.2f}")
            print(f"  {song:14s} " + "  ".join(line), flush=True)
        summarise(rows, cpu, audio_s, "held-out dance songs vs level-fixed librosa beats (first 60 s)")
        for suffix in (" (both folds)", " (fold0 nets)", " (fold1 nets)"):
            compare(rows, [n + suffix for n in conds], first + suffix, a.lead)
        print(f"dance songs: {time.time() - t0:.0f} s wall", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
