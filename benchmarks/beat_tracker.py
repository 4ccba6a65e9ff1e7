"""Benchmark the online beat tracker against madmom's online tracker and librosa's offline one.

On the GTZAN excerpts of ``../shared/beat_dataset/gtzan_dev`` (and optionally the dance songs
against their librosa offline beats) it prints, per tracker: mir_eval F-measure (70 ms window,
beats before 5 s dropped), CMLt, AMLt, the median time from a matched beat to its emission, and
the CPU time per second of audio. Online scores use, for each beat, ``max(time_s, emitted_s)``:
a live dancer can act on nothing earlier.

Honesty: the beat network was trained on part of gtzan_dev. ``--cv`` (default) scores each
excerpt with the fold network that never saw it (``mdot_live/assets/beat_net_fold{0,1}.npz``);
``--no-cv`` uses the shipped network, trained on all excerpts (in-sample, optimistic).

Usage::

    python benchmarks/beat_tracker.py [--limit N] [--skip-madmom] [--dance N] [--block 1024]
                                      [--lead 6] [--fold-dir DIR] [--no-cv]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from mdot_live.beats import BeatActivationNet, OnlineBeatTracker, madmom_online_beats  # noqa: E402
from mdot_live.features import FeatureConfig, load_audio, offline_beats  # noqa: E402
from mdot_live.paths import ASSET_DIR, shared_beat_dataset, shared_dance_dataset  # noqa: E402

WINDOW_S = 0.07


def score(reference_s: np.ndarray, act_s: np.ndarray, emitted_s: np.ndarray | None) -> dict:
    """mir_eval scores of beats acted on at ``act_s``, and the emission delay of matched beats."""
    import mir_eval

    s = mir_eval.beat.evaluate(reference_s, act_s)
    out = {"F": s["F-measure"], "CMLt": s["Correct Metric Level Total"], "AMLt": s["Any Metric Level Total"]}
    delays = []
    if emitted_s is not None and len(act_s):
        ref = mir_eval.beat.trim_beats(reference_s)
        keep = act_s >= 5.0
        est, emit = act_s[keep], emitted_s[keep]
        for i, j in mir_eval.util.match_events(ref, est, WINDOW_S):
            delays.append(emit[j] - ref[i])
    out["delays"] = delays
    return out


def run_ours(y: np.ndarray, config: FeatureConfig, net: BeatActivationNet, block: int,
             lead_frames: int = 0) -> tuple[list, float]:
    tracker = OnlineBeatTracker(config, activation=net, lead_frames=lead_frames)
    t0 = time.process_time()
    events = []
    for i in range(0, len(y), block):
        events += tracker.push_audio(y[i : i + block])
    return events, time.process_time() - t0


def fold_of(clips: list[Path]) -> dict[str, int]:
    """The fold of each excerpt, as training/train_beat_net.py splits them."""
    sys.path.insert(0, str(ROOT / "training"))
    from train_beat_net import gtzan_clips

    return {name: fold for name, _, _, fold in gtzan_clips(clips[0].parent)}


def summarise(rows: dict[str, list[dict]], cpu: dict[str, float], audio_s: float, title: str) -> None:
    print(f"\n{title}: {len(next(iter(rows.values())))} clips, {audio_s:.0f} s of audio")
    print(f"{'tracker':28s} {'F':>6s} {'CMLt':>6s} {'AMLt':>6s} {'delay_ms':>9s} {'cpu_ms/s':>9s}")
    for name, r in rows.items():
        delays = np.concatenate([np.asarray(x["delays"], dtype=float) for x in r]) if r else np.zeros(0)
        delay = f"{1000 * np.median(delays):9.1f}" if delays.size else f"{'n/a':>9s}"
        print(f"{name:28s} {np.mean([x['F'] for x in r]):6.3f} {np.mean([x['CMLt'] for x in r]):6.3f} "
              f"{np.mean([x['AMLt'] for x in r]):6.3f} {delay} {1000 * cpu[name] / audio_s:9.2f}")


def main(argv: list[str] | None = None) -> int:
    import warnings

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--limit", type=int, default=None, help="only the first N excerpts")
    parser.add_argument("--skip-madmom", action="store_true")
    parser.add_argument("--dance", type=int, default=0,
                        help="also score up to N held-out dance songs (first 60 s) against librosa's offline beats")
    parser.add_argument("--block", type=int, default=1024, help="audio block size for our tracker")
    parser.add_argument("--lead", type=int, default=6,
                        help="also score ours announcing beats this many frames ahead (the live path's 0.12 s)")
    parser.add_argument("--fold-dir", type=Path, default=ASSET_DIR,
                        help="folder of beat_net_fold{0,1}.npz (e.g. from train_beat_net.py --only folds --out-dir)")
    parser.add_argument("--no-cv", dest="cv", action="store_false", help="score with the shipped net")
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore")

    root = shared_beat_dataset()
    if root is None or not (root / "gtzan_dev").is_dir():
        print("beat dataset not found (../shared/beat_dataset/gtzan_dev)", file=sys.stderr)
        return 1
    clips = sorted((root / "gtzan_dev").glob("*.flac"))[: args.limit]
    config = FeatureConfig()
    folds = fold_of(clips)
    if args.cv:
        nets = {f: BeatActivationNet.load(args.fold_dir / f"beat_net_fold{f}.npz") for f in set(folds.values())}
        ours_name = "ours (held-out fold net)"
    else:
        shipped = BeatActivationNet.load()
        nets = {f: shipped for f in set(folds.values())}
        ours_name = "ours (shipped net, in-sample)"
    lead_name = f"ours, {args.lead} frames ahead"
    names = [ours_name] + ([lead_name] if args.lead else []) + ([] if args.skip_madmom else ["madmom online"])
    names += ["librosa offline"]
    rows: dict[str, list[dict]] = {n: [] for n in names}
    cpu = dict.fromkeys(names, 0.0)
    audio_s = 0.0
    for clip in clips:
        ref = np.loadtxt(clip.with_suffix(".beats"), ndmin=2)[:, 0]
        y = load_audio(clip, sr=config.sr)
        audio_s += len(y) / config.sr
        events, t = run_ours(y, config, nets[folds[clip.stem]], args.block)
        cpu[ours_name] += t
        act = np.array([max(e.time_s, e.emitted_s) for e in events])
        rows[ours_name].append(score(ref, act, np.array([e.emitted_s for e in events])))
        if args.lead:
            events, t = run_ours(y, config, nets[folds[clip.stem]], args.block, lead_frames=args.lead)
            cpu[lead_name] += t
            act = np.array([max(e.time_s, e.emitted_s) for e in events])
            rows[lead_name].append(score(ref, act, np.array([e.emitted_s for e in events])))
        if not args.skip_madmom:
            y44 = load_audio(clip, sr=44100)
            t0 = time.process_time()
            mm = madmom_online_beats(y=y44, sr=44100)
            cpu["madmom online"] += time.process_time() - t0
            act = np.array([max(e.time_s, e.emitted_s) for e in mm])
            rows["madmom online"].append(score(ref, act, np.array([e.emitted_s for e in mm])))
        y22 = load_audio(clip, sr=22050)
        t0 = time.process_time()
        lb = offline_beats(y=y22, sr=22050)
        cpu["librosa offline"] += time.process_time() - t0
        rows["librosa offline"].append(score(ref, lb, None))
        print(f"  {clip.stem:16s} " + "  ".join(f"{n.split()[0]} {rows[n][-1]['F']:.2f}" for n in names), flush=True)
    summarise(rows, cpu, audio_s, "gtzan_dev (70 ms F-measure after 5 s)")

    if args.dance:
        from train_beat_net import dance_songs

        dance = shared_dance_dataset()
        songs = [(n, p) for n, p, held_out in dance_songs(dance) if held_out][: args.dance] if dance else []
        shipped = BeatActivationNet.load()
        dnames = ["ours (shipped net)"] + ([] if args.skip_madmom else ["madmom online"])
        drows: dict[str, list[dict]] = {n: [] for n in dnames}
        dcpu = dict.fromkeys(dnames, 0.0)
        dur = 0.0
        for name, song in songs:
            y = load_audio(song, sr=config.sr, duration_s=60.0)
            dur += len(y) / config.sr
            ref = offline_beats(y=load_audio(song, sr=22050, duration_s=60.0), sr=22050)
            events, t = run_ours(y, config, shipped, args.block)
            dcpu[dnames[0]] += t
            act = np.array([max(e.time_s, e.emitted_s) for e in events])
            drows[dnames[0]].append(score(ref, act, np.array([e.emitted_s for e in events])))
            if not args.skip_madmom:
                t0 = time.process_time()
                mm = madmom_online_beats(y=load_audio(song, sr=44100, duration_s=60.0), sr=44100)
                dcpu["madmom online"] += time.process_time() - t0
                act = np.array([max(e.time_s, e.emitted_s) for e in mm])
                drows["madmom online"].append(score(ref, act, np.array([e.emitted_s for e in mm])))
            print(f"  {name:16s} " + "  ".join(f"{n.split()[0]} {drows[n][-1]['F']:.2f}" for n in dnames), flush=True)
        if songs:
            summarise(drows, dcpu, dur, "held-out dance songs vs librosa offline beats (first 60 s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
