"""How early or late the live beat tracker's announced beats sit against the reference beats.

For each song of a split (default: the training split, so a correction chosen from it is not
fitted to the test songs), the song's audio runs block by block through the live path's feature
stream and the online tracker (as ``mdot perform`` does), and each announced beat is matched to
the nearest reference beat (librosa's offline beats at the style's level, as the evaluation and
``benchmarks/beat_lock.py`` use) within 70 ms. Prints per song the F-measure and the median
offset, and over all matched beats the median (the constant a live performance could add to
the tracker's beat times).

``--gtzan`` measures against human annotations instead: the excerpts of
``../shared/beat_dataset/gtzan_dev``, each tracked by the fold networks that never saw it
(``benchmarks/beat_nets``, as ``benchmarks/beat_tracker.py`` scores them), and librosa's offline
beats of the same excerpts against the same annotations, so an offset against librosa can be split
into the tracker's own and librosa's.

Usage::

    python benchmarks/tracker_offset.py [--split train] [--max-songs N] [--latency-s S]
    python benchmarks/tracker_offset.py --gtzan [--max-songs N] [--latency-s S]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def announced_beats(y: np.ndarray, fc, *, lead_s: float, latency_s: float | None, activation="net") -> np.ndarray:
    """Beat times the online tracker announces over ``y``, 20 ms blocks as in the live path."""
    from mdot_live.beats.tracker import OnlineBeatTracker
    from mdot_live.live.timing import lead_frames
    from mdot_live.audio.features import StreamingFeatures

    features = StreamingFeatures(fc)
    tracker = OnlineBeatTracker(fc, activation=activation, lead_frames=lead_frames(lead_s, fc.fps),
                                latency_s=latency_s)
    block = int(round(0.02 * fc.sr))
    out = []
    for i in range(0, len(y), block):
        out += [ev.time_s for ev in tracker.push(features.push(y[i:i + block]))]
    return np.asarray(out)


def matched_offsets(reference_s: np.ndarray, est_s: np.ndarray, start_s: float = 0.0) -> np.ndarray:
    """``est - reference`` (s) of the beats mir_eval pairs one to one within 70 ms, both after ``start_s``."""
    import mir_eval

    ref, est = reference_s[reference_s >= start_s], est_s[est_s >= start_s]
    if not ref.size or not est.size:
        return np.zeros(0)
    return np.array([est[j] - ref[i] for i, j in mir_eval.util.match_events(ref, est, 0.07)])


def summary(label: str, per_clip: list[np.ndarray]) -> str:
    d = np.concatenate(per_clip)
    medians = [np.median(x) for x in per_clip if x.size]
    return (f"{label}: {len(per_clip)} clips, {d.size} matched beats: median offset {np.median(d) * 1e3:+.1f} ms, "
            f"mean {d.mean() * 1e3:+.1f} ms, quartiles {np.percentile(d, 25) * 1e3:+.1f} / "
            f"{np.percentile(d, 75) * 1e3:+.1f} ms; median of the clips' medians {np.median(medians) * 1e3:+.1f} ms")


def gtzan(args) -> None:
    """Offsets of the tracker (fold networks) and of librosa's offline beats against gtzan_dev's annotations."""
    import sys

    import torch

    root_dir = str(Path(__file__).resolve().parents[1])
    if root_dir not in sys.path:  # training/ is not an installed package
        sys.path.insert(0, root_dir)
    from mdot_live.beats.activation import BeatActivationEnsemble
    from mdot_live.audio.features import FeatureConfig, load_audio
    from mdot_live.beats.offline import offline_beats
    from mdot_live.core.paths import shared_beat_dataset
    from mdot_live.live.performance import PerformanceConfig
    from training.folds import gtzan_clips
    from training.train_beat_net import fold_net_paths

    torch.set_num_threads(1)
    root = shared_beat_dataset()
    if root is None or not (root / "gtzan_dev").is_dir():
        raise SystemExit("beat dataset not found (../shared/beat_dataset/gtzan_dev)")
    clips = gtzan_clips(root / "gtzan_dev")[: args.max_songs]
    fc = FeatureConfig()
    ens = {f: BeatActivationEnsemble.load(fold_net_paths(f))
           for f in sorted({c[3] for c in clips})}
    lead = PerformanceConfig().lead_s
    ours, lib = [], []
    for name, audio, beats_file, fold in clips:
        ref = np.loadtxt(beats_file, ndmin=2)[:, 0]
        y = load_audio(audio, sr=fc.sr)
        ours.append(matched_offsets(ref, announced_beats(y, fc, lead_s=lead, latency_s=args.latency_s,
                                                         activation=ens[fold]), 5.0))
        lib.append(matched_offsets(ref, offline_beats(path=audio), 5.0))
        med = [f"{np.median(d) * 1e3:+6.1f}" if d.size else "   n/a" for d in (ours[-1], lib[-1])]
        print(f"{name:16s} fold {fold}: tracker {med[0]} ms ({ours[-1].size} matched), "
              f"librosa offline {med[1]} ms ({lib[-1].size})", flush=True)
    print("against gtzan_dev's human annotations (after 5 s, 70 ms window); tracker announced "
          f"{lead:.2f} s ahead, its beat times (time_s)")
    print(summary("tracker (fold networks)", ours))
    print(summary("librosa offline beat_track", lib))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--split", default="train")
    p.add_argument("--max-songs", type=int, default=None)
    p.add_argument("--latency-s", type=float, default=None, help="the tracker's latency_s (default: its own)")
    p.add_argument("--report", type=Path, default=None, help="prepared cache's report.json (style beat intervals)")
    p.add_argument("--gtzan", action="store_true",
                   help="against gtzan_dev's human annotations (fold networks), with librosa's offsets beside")
    args = p.parse_args()
    if args.gtzan:
        gtzan(args)
        return

    import mir_eval
    import torch
    import yaml
    from beat_lock import reference_beats, style_beat_intervals

    from mdot_live.audio.features import load_audio
    from mdot_live.dance.generator import Generator
    from mdot_live.core.paths import CONFIG_DIR, cache_dir, shared_dance_dataset
    from mdot_live.live.performance import PerformanceConfig

    torch.set_num_threads(1)
    gen = Generator.load()
    fc = gen.feature_config
    hints = style_beat_intervals(args.report or cache_dir() / "prepared" / "report.json")
    data = shared_dance_dataset()
    if data is None:
        raise SystemExit("no shared dance dataset")
    split = yaml.safe_load((CONFIG_DIR / "split.yaml").read_text())[args.split]
    names = [(style, n) for style, ns in split.items() for n in ns or []]
    if args.max_songs:  # every k-th song, so every style keeps its share
        names = names[:: max(1, len(names) // args.max_songs)][: args.max_songs]
    lead = PerformanceConfig().lead_s
    all_d = []
    for style, name in names:
        path = data / name / "audio.mp3"
        if not path.is_file():
            continue
        y = load_audio(path, sr=fc.sr)
        ref, _ = reference_beats(path, y, fc.sr, gen, hints[style])
        est = announced_beats(y, fc, lead_s=lead, latency_s=args.latency_s)
        f = mir_eval.beat.f_measure(mir_eval.beat.trim_beats(ref, 0.0), mir_eval.beat.trim_beats(est, 0.0))
        d = est - ref[np.abs(est[:, None] - ref[None, :]).argmin(axis=1)] if est.size else np.zeros(0)
        d = d[np.abs(d) <= 0.07]
        all_d.append(d)
        print(f"{name:12s} {style:8s} F {f:.2f}, {d.size} matched, median offset {np.median(d) * 1e3 if d.size else np.nan:+.1f} ms",
              flush=True)
    d = np.concatenate(all_d)
    print(f"{len(all_d)} {args.split} songs, {d.size} matched beats: median offset {np.median(d) * 1e3:+.1f} ms, "
          f"mean {d.mean() * 1e3:+.1f} ms, quartiles {np.percentile(d, 25) * 1e3:+.1f} / {np.percentile(d, 75) * 1e3:+.1f} ms")


if __name__ == "__main__":
    main()
