"""How early or late the live beat tracker's announced beats sit against the reference beats.

For each song of a split (default: the training split, so a correction chosen from it is not
fitted to the test songs), the song's audio runs block by block through the live path's feature
stream and the online tracker (as ``mdot perform`` does), and each announced beat is matched to
the nearest reference beat (librosa's offline beats at the style's level, as the evaluation and
``benchmarks/beat_lock.py`` use) within 70 ms. Prints per song the F-measure and the median
offset, and over all matched beats the median (the constant a live performance could add to
the tracker's beat times).

Usage::

    python benchmarks/tracker_offset.py [--split train] [--max-songs N] [--latency-s S]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def announced_beats(y: np.ndarray, fc, *, lead_s: float, latency_s: float | None) -> np.ndarray:
    """Beat times the online tracker announces over ``y``, 20 ms blocks as in the live path."""
    from mdot_live.beats import OnlineBeatTracker
    from mdot_live.features import StreamingFeatures

    features = StreamingFeatures(fc)
    tracker = OnlineBeatTracker(fc, lead_frames=max(1, round(lead_s * fc.fps)), latency_s=latency_s)
    block = int(round(0.02 * fc.sr))
    out = []
    for i in range(0, len(y), block):
        out += [ev.time_s for ev in tracker.push(features.push(y[i:i + block]))]
    return np.asarray(out)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--split", default="train")
    p.add_argument("--max-songs", type=int, default=None)
    p.add_argument("--latency-s", type=float, default=None, help="the tracker's latency_s (default: its own)")
    p.add_argument("--report", type=Path, default=None, help="prepared cache's report.json (style beat intervals)")
    args = p.parse_args()

    import mir_eval
    import torch
    import yaml
    from beat_lock import reference_beats, style_beat_intervals

    from mdot_live.features import load_audio
    from mdot_live.generator import Generator
    from mdot_live.paths import CONFIG_DIR, cache_dir, shared_dance_dataset
    from mdot_live.stream import PerformanceConfig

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
