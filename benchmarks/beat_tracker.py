"""Benchmark the online beat tracker against madmom's online tracker and librosa's offline one.

On the GTZAN excerpts of ``../shared/beat_dataset/gtzan_dev`` (and optionally dance songs) it
prints, per tracker: mir_eval F-measure (70 ms window, beats before 5 s dropped), CMLt, AMLt, the
median time from a matched beat to its emission, and the CPU time per second of audio. Online
scores use, for each beat, ``max(time_s, emitted_s)``: a live dancer can act on nothing earlier.

Honesty:

- The beat networks were trained on part of gtzan_dev: each excerpt is scored by the ensemble of
  fold networks (``benchmarks/beat_nets/beat_net_fold{F}_seed{S}.npz``, one per seed) trained
  without its fold.
- ``--singles`` also scores each fold network alone and the ensembles of the first k seeds (the
  spread between training runs). ``--tags`` names the recipes in the ensemble (file-name tags,
  "" for ``beat_net_seed{S}``); ``--compare-tags`` also scores each recipe's networks alone, on
  GTZAN (fold networks) and on the dance songs (full-data networks), in the same run.
- The filter settings are cross-validated by ``benchmarks/filter_cv.py`` (a grid written down
  before the run, chosen on one fold and scored on the other, madmom in the same run).
- ``--candidate JSON`` adds rows with other filter settings (a pre-registered candidate default) on
  every set, scored with the same activations in the same run.
- ``--cross`` feeds madmom's activation (100 fps, max of the two frames ending in each of ours) to
  our filter and ours to madmom's online DBN (``fps=50``): which half of a tracker is at fault.
- ``--levels`` prints, per dance song, the F-measure against the reference at twice and half its
  rate and against the off-beats, so a metrical-level or phase error shows as such.
- ``--style-prior`` (product setting) scores the dance songs with a tempo prior at the style's
  beat interval, the median over the *trained-on* songs of that style (never the scored song's
  own): once with ``tempo_prior_bpm`` alone and once with :func:`style_tracker_settings`; madmom
  gets no prior, so these rows are not part of the comparison with it.
- madmom runs as its ``DBNBeatTracker online`` program does: frames that end at the current
  sample (``origin='online'``), 100 fps, forward DBN fed one activation at a time; a beat is
  reported (and could be acted on) at the frame it is detected in.
- ``--lead N`` (default: the live path's announcement lead, ``PerformanceConfig.lead_s`` in
  frames) also scores ours announcing each beat N frames ahead.

Usage::

    python benchmarks/beat_tracker.py [--limit N] [--skip-madmom] [--dance N] [--test-split]
                                      [--singles] [--fold-dir DIR] [--seeds 0 1 2 3]
                                      [--tags "" flux] [--compare-tags]
                                      [--no-gtzan] [--candidate JSON] [--cross] [--lead N]
                                      [--levels] [--style-prior]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from mdot_live.beats.tracker import OnlineBeatTracker
from mdot_live.beats.madmom import import_madmom, madmom_online_beats
from mdot_live.beats.style import style_tracker_settings
from mdot_live.beats.activation import N_SHIPPED_NETS, SHIPPED_TAGS, BeatActivationEnsemble
from mdot_live.beats.tracker import BeatEvent  # noqa: E402
from mdot_live.audio.features import FeatureConfig, StreamingFeatures, load_audio  # noqa: E402
from mdot_live.beats.offline import offline_beats
from mdot_live.core.paths import ASSET_DIR, shared_beat_dataset, shared_dance_dataset  # noqa: E402
from training.data.dataset import danced_span_s  # noqa: E402
from training.train_beat_net import FOLD_NET_DIR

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


def score_events(reference_s: np.ndarray, events: list) -> dict:
    act = np.array([max(e.time_s, e.emitted_s) for e in events])
    return score(reference_s, act, np.array([e.emitted_s for e in events]))


class Replay:
    """Cached activations handed to the tracker as its network (filter settings cost nothing to vary)."""

    def __init__(self, activation: np.ndarray, feature_config: FeatureConfig) -> None:
        self.activation = activation
        self.feature_config = feature_config
        self.reset()

    def reset(self) -> None:
        self._i = 0

    def push(self, frames: np.ndarray) -> np.ndarray:
        out = self.activation[self._i : self._i + len(frames)]
        self._i += len(frames)
        return out


def stream_frames(y: np.ndarray, config: FeatureConfig, block: int) -> tuple[np.ndarray, float]:
    """Feature frames of ``y`` streamed in ``block``-sample blocks, and the CPU seconds it took."""
    t0 = time.process_time()
    sf = StreamingFeatures(config)
    frames = [sf.push(y[i : i + block]) for i in range(0, len(y), block)]
    return np.concatenate(frames), time.process_time() - t0


def activations(ensemble: BeatActivationEnsemble, frames: np.ndarray, block_frames: int) -> tuple[np.ndarray, float]:
    """Each network's activations (K, n), pushed in blocks as a stream would, and the CPU seconds."""
    e = ensemble.__copy__()
    t0 = time.process_time()
    out = [e.push_each(frames[i : i + block_frames]) for i in range(0, len(frames), block_frames)]
    return np.concatenate(out, axis=1), time.process_time() - t0


def track(frames: np.ndarray, act: np.ndarray, config: FeatureConfig, settings: dict) -> tuple[list, float]:
    """The tracker's events over ``frames`` with activation ``act``, and the filter's CPU seconds."""
    tracker = OnlineBeatTracker(config, activation=Replay(act, config), **settings)
    t0 = time.process_time()
    events = tracker.push(frames)
    return events, time.process_time() - t0


def madmom_beats(y44: np.ndarray) -> list:
    """madmom online as documented (causal frames)."""
    return madmom_online_beats(y=y44, sr=44100)


def madmom_activation(y44: np.ndarray) -> np.ndarray:
    """madmom's online beat activation (8 LSTMs, causal frames, 100 fps) of 44.1 kHz audio."""
    madmom = import_madmom()
    from madmom.features.beats import RNNBeatProcessor

    signal = madmom.audio.signal.Signal(np.asarray(y44, dtype=np.float32), sample_rate=44100)
    return np.asarray(RNNBeatProcessor(online=True, origin="online")(signal), dtype=np.float64)


def madmom_to_our_frames(act100: np.ndarray, n_frames: int) -> np.ndarray:
    """madmom's 100 fps activation on our 50 fps frames: the max of the two frames ending in each of ours.

    madmom's frame ``i`` ends at ``i / 100`` s, ours ``k`` at ``(k + 1) / 50`` s: ours takes 2k+1, 2k+2.
    """
    a = np.concatenate([act100, np.zeros(2 * n_frames + 2)])
    return np.maximum(a[1 : 2 * n_frames : 2], a[2 : 2 * n_frames + 1 : 2])


def madmom_dbn_times(act: np.ndarray, fps: float, stamp_offset_s: float = 0.0) -> list:
    """madmom's online DBN (its program's settings) fed ``act`` one value at a time; BeatEvents.

    ``stamp_offset_s`` is added to madmom's ``frame / fps`` times (ours: frame k ends at (k+1)/fps,
    less the tracker's half-frame latency: 0.5 / fps).
    """
    import_madmom()
    from madmom.features.beats import DBNBeatTrackingProcessor

    dbn = DBNBeatTrackingProcessor(fps=fps, online=True)
    times: list[float] = []
    for a in act:
        times += [float(t) + stamp_offset_s for t in dbn.process_online(np.atleast_1d(a), reset=False)]
    return [BeatEvent(time_s=t, emitted_s=t, interval_s=0.0, confidence=1.0) for t in times]


def level_scores(reference_s: np.ndarray, events: list) -> dict:
    """F-measure of the acted-on beats against the reference at x2, at x1/2 (better parity), off-beat."""
    import mir_eval

    est = mir_eval.beat.trim_beats(np.array([max(e.time_s, e.emitted_s) for e in events]))
    mid = (reference_s[:-1] + reference_s[1:]) / 2

    def f(ref):
        return mir_eval.beat.f_measure(mir_eval.beat.trim_beats(ref), est)

    return {"x2": f(np.sort(np.concatenate([reference_s, mid]))),
            "x1/2": max(f(reference_s[::2]), f(reference_s[1::2])), "off": f(mid)}


def style_beat_intervals(items: dict[str, dict]) -> dict[str, float]:
    """Per style, the median over the trained-on songs (source "dance") of their median beat interval
    in the danced span, seconds: the tempo the live path may assume for a known style."""
    from training.data.dataset import style_of

    by_style: dict[str, list[float]] = {}
    for name, it in items.items():
        if it["source"] != "dance":
            continue
        b = it["beats_s"][(it["beats_s"] >= it["span_s"][0]) & (it["beats_s"] <= it["span_s"][1])]
        if len(b) > 4:
            by_style.setdefault(style_of(name), []).append(float(np.median(np.diff(b))))
    return {k: float(np.median(v)) for k, v in by_style.items()}


def fold_of(clips: list[Path]) -> dict[str, int]:
    """The fold of each excerpt, as the beat networks' training splits them (training.folds.gtzan_clips)."""
    from training.folds import gtzan_clips

    return {name: fold for name, _, _, fold in gtzan_clips(clips[0].parent)}


def summarise(rows: dict[str, list[dict]], cpu: dict[str, float | None], audio_s: float, title: str) -> None:
    print(f"\n{title}: {len(next(iter(rows.values())))} clips, {audio_s:.0f} s of audio")
    print(f"{'tracker':56s} {'F':>6s} {'CMLt':>6s} {'AMLt':>6s} {'delay_ms':>9s} {'cpu_ms/s':>9s}")
    for name, r in rows.items():
        delays = np.concatenate([np.asarray(x["delays"], dtype=float) for x in r]) if r else np.zeros(0)
        delay = f"{1000 * np.median(delays):9.1f}" if delays.size else f"{'n/a':>9s}"
        c = cpu.get(name)
        cpu_txt = f"{1000 * c / audio_s:9.2f}" if c is not None else f"{'n/a':>9s}"
        print(f"{name:56s} {np.mean([x['F'] for x in r]):6.3f} {np.mean([x['CMLt'] for x in r]):6.3f} "
              f"{np.mean([x['AMLt'] for x in r]):6.3f} {delay} {cpu_txt}")


def _tag_name(tag: str) -> str:
    return tag or "base"


def dance_items(config: FeatureConfig) -> dict[str, dict]:
    """Dance songs with their level-fixed offline beats, as the beat networks' training sees them."""
    from training.train_beat_net import prepare

    return {it["name"]: it for it in prepare(config, verbose=False)
            if it["source"] in ("dance", "dance_test", "dance_off_level")}


def phase_profile(reference_s: np.ndarray, events: list) -> tuple[float, float, int]:
    """Share of beats (acted-on times) within 10 % of an interval of a reference beat, share near
    the half-way point between two (off-beat eighths), and the number of gaps > 1.5 median intervals."""
    t = np.array([max(e.time_s, e.emitted_s) for e in events])
    i = np.searchsorted(reference_s, t) - 1
    ok = (i >= 0) & (i < len(reference_s) - 1)
    ph = (t[ok] - reference_s[i[ok]]) / (reference_s[i[ok] + 1] - reference_s[i[ok]])
    on = float(np.mean((ph < 0.1) | (ph > 0.9))) if ph.size else float("nan")
    half = float(np.mean(np.abs(ph - 0.5) < 0.1)) if ph.size else float("nan")
    gaps = int(np.sum(np.diff(t) > 1.5 * np.median(np.diff(t)))) if len(t) > 2 else 0
    return on, half, gaps


def split_test_songs() -> list[str]:
    import yaml

    split = yaml.safe_load((ROOT / "configs" / "split.yaml").read_text())
    return sorted(n for names in split["test"].values() for n in names)


def gtzan(args: argparse.Namespace, config: FeatureConfig, block_frames: int) -> bool:
    """Score ours (fold ensembles), madmom online and librosa on gtzan_dev; False without the data."""
    root = shared_beat_dataset()
    if root is None or not (root / "gtzan_dev").is_dir():
        print("beat dataset not found (../shared/beat_dataset/gtzan_dev)", file=sys.stderr)
        return False
    paths = sorted((root / "gtzan_dev").glob("*.flac"))[: args.limit]
    folds = fold_of(paths)
    from training.train_beat_net import fold_net_paths

    nets = [(t, s) for t in args.tags for s in args.seeds]
    ens = {f: BeatActivationEnsemble.load(fold_net_paths(f, tags=args.tags, seeds=args.seeds, folder=args.fold_dir))
           for f in sorted(set(folds.values()))}
    default: dict = {}
    K = len(nets)
    ours = f"ours, ensemble of {K} (shipped settings)"
    rows: dict[str, list[dict]] = {ours: []}
    cpu: dict[str, float | None] = {ours: 0.0}
    if args.compare_tags and len(args.tags) > 1:
        for t in args.tags:
            rows[f"  {_tag_name(t)} nets only ({len(args.seeds)})"] = []
    cand = f"ours, ensemble of {K}, candidate {json.dumps(args.candidate)}"
    if args.candidate is not None:
        rows[cand], cpu[cand] = [], 0.0
    if args.lead:
        lead_name = f"ours, ensemble of {K}, {args.lead} frames ahead"
        rows[lead_name], cpu[lead_name] = [], 0.0
        if args.candidate is not None:
            lead_cand = f"ours, candidate, {args.lead} frames ahead"
            rows[lead_cand], cpu[lead_cand] = [], 0.0
    clips = []
    audio_s = 0.0
    t_start = time.time()
    for path in paths:
        ref = np.loadtxt(path.with_suffix(".beats"), ndmin=2)[:, 0]
        y = load_audio(path, sr=config.sr)
        audio_s += len(y) / config.sr
        frames, t_feat = stream_frames(y, config, args.block)
        act, t_net = activations(ens[folds[path.stem]], frames, block_frames)
        c = {"name": path.stem, "fold": folds[path.stem], "ref": ref, "frames": frames, "act": act,
             "mean_act": act.mean(axis=0), "t_front": t_feat + t_net, "n": len(y)}
        clips.append(c)
        events, t = track(frames, c["mean_act"], config, default)
        rows[ours].append(score_events(ref, events))
        cpu[ours] += t_feat + t_net + t
        if args.candidate is not None:
            events, t = track(frames, c["mean_act"], config, args.candidate)
            rows[cand].append(score_events(ref, events))
            cpu[cand] += t_feat + t_net + t
        if args.compare_tags and len(args.tags) > 1:
            for t in args.tags:
                sub = [j for j, (tj, _) in enumerate(nets) if tj == t]
                rows[f"  {_tag_name(t)} nets only ({len(args.seeds)})"].append(
                    score_events(ref, track(frames, act[sub].mean(axis=0), config, default)[0]))
        if args.lead:
            events, t = track(frames, c["mean_act"], config, {"lead_frames": args.lead})
            rows[lead_name].append(score_events(ref, events))
            cpu[lead_name] += t_feat + t_net + t
            if args.candidate is not None:
                events, t = track(frames, c["mean_act"], config, {**args.candidate, "lead_frames": args.lead})
                rows[lead_cand].append(score_events(ref, events))
                cpu[lead_cand] += t_feat + t_net + t
    print(f"ours: {len(clips)} clips tracked ({time.time() - t_start:.0f} s)", flush=True)

    if args.singles:
        for j, (tag, s) in enumerate(nets):
            name = f"  single net, {_tag_name(tag)} seed {s}"
            rows[name], cpu[name] = [], 0.0
            for c in clips:
                events, t = track(c["frames"], c["act"][j], config, default)
                rows[name].append(score_events(c["ref"], events))
                cpu[name] = None
        for k in range(2, K):
            name = f"  ensemble of the first {k} nets"
            rows[name], cpu[name] = [], None
            for c in clips:
                events, _ = track(c["frames"], c["act"][:k].mean(axis=0), config, default)
                rows[name].append(score_events(c["ref"], events))
        singles = [np.mean([x["F"] for x in rows[f"  single net, {_tag_name(t)} seed {s}"]]) for t, s in nets]
        print(f"single nets: F mean {np.mean(singles):.3f}, sd {np.std(singles, ddof=1) if K > 1 else 0:.3f}, "
              f"range {min(singles):.3f}-{max(singles):.3f}", flush=True)

    others = [] if args.skip_madmom else ["madmom online"]
    for n in others + ["librosa offline"]:
        rows[n], cpu[n] = [], 0.0
    cross = ["  madmom's activation -> our filter", "  our activation -> madmom's DBN"] if args.cross else []
    for n in cross:
        rows[n], cpu[n] = [], None
    for i, (path, c) in enumerate(zip(paths, clips)):
        if not args.skip_madmom:
            y44 = load_audio(path, sr=44100)
            t0 = time.process_time()
            mm = madmom_beats(y44)
            cpu["madmom online"] += time.process_time() - t0
            rows["madmom online"].append(score_events(c["ref"], mm))
        if args.cross:
            mm_act = madmom_activation(load_audio(path, sr=44100))
            events, _ = track(c["frames"], madmom_to_our_frames(mm_act, len(c["frames"])), config, default)
            rows[cross[0]].append(score_events(c["ref"], events))
            rows[cross[1]].append(score_events(c["ref"], madmom_dbn_times(c["mean_act"], config.fps, 0.5 / config.fps)))
        y22 = load_audio(path, sr=22050)
        t0 = time.process_time()
        lb = offline_beats(y=y22, sr=22050)
        cpu["librosa offline"] += time.process_time() - t0
        rows["librosa offline"].append(score(c["ref"], lb, None))
        short = {ours: "ours", "madmom online": "madmom", "librosa offline": "librosa"}
        print(f"  {path.stem:16s} " + "  ".join(f"{short[n]} {rows[n][i]['F']:.2f}"
                                                for n in [ours] + others + ["librosa offline"]), flush=True)
    summarise(rows, cpu, audio_s, "gtzan_dev (70 ms F-measure after 5 s)")
    paired_difference(rows, ours, "madmom online")
    if args.candidate is not None:
        paired_difference(rows, cand, ours)
    return True


def paired_interval(a: np.ndarray, b: np.ndarray, n_boot: int = 10000) -> tuple[float, float, float]:
    """Mean of ``a - b`` (per clip) and its paired bootstrap 95 % interval over the clips (seed 0)."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    rng = np.random.default_rng(0)
    boot = d[rng.integers(0, len(d), size=(n_boot, len(d)))].mean(axis=1)
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return float(d.mean()), float(lo), float(hi)


def paired_difference(rows: dict[str, list[dict]], a: str, b: str, n_boot: int = 10000) -> None:
    """Print the mean per-clip F difference of rows ``a`` minus ``b`` and its paired bootstrap 95 % interval."""
    if a not in rows or b not in rows or not rows[a]:
        return
    d = np.array([x["F"] for x in rows[a]]) - np.array([x["F"] for x in rows[b]])
    mean, lo, hi = paired_interval(d, np.zeros_like(d), n_boot)
    print(f"{a.strip()} minus {b.strip()}: F {mean:+.3f} (paired bootstrap 95 % {lo:+.3f} .. {hi:+.3f}, "
          f"{len(d)} clips; better by > 0.05 on {int(np.sum(d > 0.05))}, worse by > 0.05 on {int(np.sum(d < -0.05))})")


def dance_benchmark(args, config, block_frames, shipped, settings, variants, items, dance) -> None:
    """Held-out dance songs (first 60 s): ours (shipped, recipe subsets, variants), madmom, cross-fed."""
    from training.train_beat_net import dance_songs, net_name

    songs = [n for n, _, held_out in dance_songs(dance) if held_out][: args.dance]
    subsets = {}
    if args.compare_tags and len(args.tags) > 1:
        subsets = {f"ours, {_tag_name(t)} nets only ({len(args.seeds)})":
                   BeatActivationEnsemble.load([ASSET_DIR / net_name(s, t) for s in args.seeds]) for t in args.tags}
    ours = f"ours, shipped ensemble of {len(shipped)}"
    vnames = [f"ours, {v}" for v, _ in variants]
    cross = ["  madmom's activation -> our filter", "  our activation -> madmom's DBN"] if args.cross else []
    leads = ([f"{ours}, {args.lead} frames ahead"] + [f"{v}, {args.lead} frames ahead" for v in vnames]
             if args.lead else [])
    dnames = [ours] + list(subsets) + ([] if args.skip_madmom else ["madmom online"]) + vnames + leads + cross
    drows: dict[str, list[dict]] = {n: [] for n in dnames}
    dcpu: dict[str, float | None] = {n: (None if n in cross else 0.0) for n in dnames}
    dur = 0.0
    for name in songs:
        y = load_audio(dance / name / "audio.mp3", sr=config.sr, duration_s=60.0)
        dur += len(y) / config.sr
        ref = items[name]["beats_s"]
        ref = ref[ref <= len(y) / config.sr]
        frames, t_feat = stream_frames(y, config, args.block)
        act, t_net = activations(shipped, frames, block_frames)
        mean_act = act.mean(axis=0)
        events, t = track(frames, mean_act, config, settings)
        dcpu[ours] += t_feat + t_net + t
        drows[ours].append(score_events(ref, events))
        levels = {ours: level_scores(ref, events)}
        for sub_name, sub in subsets.items():
            sub_act, t_sub = activations(sub, frames, block_frames)
            events, t = track(frames, sub_act.mean(axis=0), config, settings)
            dcpu[sub_name] += t_feat + t_sub + t
            drows[sub_name].append(score_events(ref, events))
        for vname, (_, make) in zip(vnames, variants):
            events, t = track(frames, mean_act, config, make(name))
            dcpu[vname] += t_feat + t_net + t
            drows[vname].append(score_events(ref, events))
            levels[vname] = level_scores(ref, events)
        for lname, sets in zip(leads, [settings] + [make(name) for _, make in variants]):
            events, t = track(frames, mean_act, config, {**sets, "lead_frames": args.lead})
            dcpu[lname] += t_feat + t_net + t
            drows[lname].append(score_events(ref, events))
        if not args.skip_madmom or args.cross:
            y44 = load_audio(dance / name / "audio.mp3", sr=44100, duration_s=60.0)
        if not args.skip_madmom:
            t0 = time.process_time()
            mm = madmom_beats(y44)
            dcpu["madmom online"] += time.process_time() - t0
            drows["madmom online"].append(score_events(ref, mm))
            levels["madmom online"] = level_scores(ref, mm)
        if args.cross:
            events, _ = track(frames, madmom_to_our_frames(madmom_activation(y44), len(frames)), config, settings)
            drows[cross[0]].append(score_events(ref, events))
            drows[cross[1]].append(score_events(ref, madmom_dbn_times(mean_act, config.fps, 0.5 / config.fps)))
        print(f"  {name:16s} " + "  ".join(f"[{n.strip()}] {drows[n][-1]['F']:.2f}" for n in dnames), flush=True)
        if args.levels:
            for n, lv in levels.items():
                r = drows[n][-1]
                print(f"      {n:48s} F {r['F']:.2f} CMLt {r['CMLt']:.2f} AMLt {r['AMLt']:.2f} | F against x2 "
                      f"{lv['x2']:.2f}, x1/2 {lv['x1/2']:.2f}, off-beats {lv['off']:.2f}", flush=True)
    if songs:
        summarise(drows, dcpu, dur, "held-out dance songs vs level-fixed librosa beats (first 60 s)")
        paired_difference(drows, ours, "madmom online")
        for vname in vnames:
            paired_difference(drows, vname, ours)


def split_benchmark(args, config, block_frames, shipped, settings, variants, items, dance) -> None:
    """The generator's test-split songs (danced span), per song: lead 0 and lead ``args.lead``."""
    print(f"\ntest-split songs, danced span, vs level-fixed librosa beats (settings {settings})")
    print(f"{'song':12s} {'settings':34s} {'trained on':>10s} {'ref ibi_s':>9s} {'ours F':>7s} {'ours ibi':>8s} "
          f"{'lead ' + str(args.lead) + ' F':>9s} {'on-beat':>7s} {'half':>5s} {'gaps':>4s}"
          + ("" if args.skip_madmom else f" {'madmom F':>9s} {'mm ibi':>7s}"))
    for name in split_test_songs():
        start_s, end_s = danced_span_s(dance / name)
        y = load_audio(dance / name / "audio.mp3", sr=config.sr, duration_s=end_s)
        it = items[name]
        ref = it["beats_s"][(it["beats_s"] >= start_s) & (it["beats_s"] <= end_s)]
        frames, _ = stream_frames(y, config, args.block)
        act, _ = activations(shipped, frames, block_frames)

        def in_span(events):
            return [e for e in events if start_s <= max(e.time_s, e.emitted_s) <= end_s]

        mm_txt = ""
        if not args.skip_madmom:
            mm = in_span(madmom_beats(load_audio(dance / name / "audio.mp3", sr=44100, duration_s=end_s)))
            mibi = np.median(np.diff([e.time_s for e in mm])) if len(mm) > 1 else float("nan")
            mm_txt = f" {score_events(ref, mm)['F']:9.2f} {mibi:7.3f}"
        for label, make in [("shipped", lambda n: settings)] + variants:
            sets = make(name)
            ev0 = in_span(track(frames, act.mean(axis=0), config, sets)[0])
            ev6 = in_span(track(frames, act.mean(axis=0), config, {**sets, "lead_frames": args.lead})[0])
            ibi = np.median(np.diff([e.time_s for e in ev0])) if len(ev0) > 1 else float("nan")
            print(f"{name:12s} {label[:34]:34s} {it['source'] == 'dance'!s:>10s} {np.median(np.diff(ref)):9.3f} "
                  f"{score_events(ref, ev0)['F']:7.2f} {ibi:8.3f} {score_events(ref, ev6)['F']:9.2f}"
                  + " {:7.2f} {:5.2f} {:4d}".format(*phase_profile(ref, ev6)) + mm_txt, flush=True)
            mm_txt = ""


def main(argv: list[str] | None = None) -> int:
    import warnings

    from mdot_live.live.performance import PerformanceConfig
    from mdot_live.live.timing import lead_frames

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--limit", type=int, default=None, help="only the first N excerpts")
    parser.add_argument("--no-gtzan", action="store_true", help="only the dance songs")
    parser.add_argument("--skip-madmom", action="store_true")
    parser.add_argument("--dance", type=int, default=0,
                        help="also score up to N held-out dance songs (first 60 s) against their level-fixed offline beats")
    parser.add_argument("--test-split", action="store_true",
                        help="also score the generator's test-split songs (danced span) per song; phase "
                             "profile (on-beat, half-beat shares, gaps) of the lead-frames beats the live path uses")
    parser.add_argument("--block", type=int, default=1024, help="audio block size for our tracker")
    live_lead_s = PerformanceConfig().lead_s
    live_lead = lead_frames(live_lead_s, FeatureConfig().fps)
    parser.add_argument("--lead", type=int, default=live_lead,
                        help="also score ours announcing beats this many frames ahead (0: not; default "
                             f"{live_lead}, the live path's PerformanceConfig.lead_s, {live_lead_s:g} s)")
    parser.add_argument("--fold-dir", type=Path, default=FOLD_NET_DIR,
                        help="folder of beat_net_[TAG_]fold{F}_seed{S}.npz (default benchmarks/beat_nets, "
                             "where train_beat_net.py --only folds writes them)")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(range(N_SHIPPED_NETS)))
    parser.add_argument("--tags", nargs="+", default=list(SHIPPED_TAGS),
                        help='recipes of the ensemble by file-name tag ("" = beat_net_seed{S}.npz)')
    parser.add_argument("--compare-tags", action="store_true",
                        help="also score each recipe's networks alone (GTZAN and dance songs)")
    parser.add_argument("--singles", action="store_true", help="also score each fold network alone")
    parser.add_argument("--candidate", type=json.loads, default=None,
                        help='other filter settings to score beside the shipped ones, as JSON (e.g. \'{"min_peak": 0.1}\')')
    parser.add_argument("--cross", action="store_true",
                        help="also feed madmom's activation to our filter and ours to madmom's DBN")
    parser.add_argument("--levels", action="store_true",
                        help="per dance song: F against the reference at x2, x1/2 and the off-beats")
    parser.add_argument("--style-prior", action="store_true",
                        help="dance songs also with a tempo prior at the style's beat interval (from the trained-on songs)")
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore")

    config = FeatureConfig()
    block_frames = max(1, round(args.block / config.hop_length))
    if not args.no_gtzan and not gtzan(args, config, block_frames):
        return 1

    if args.dance or args.test_split:
        shipped = BeatActivationEnsemble.load()
        settings: dict = {}  # the tracker's defaults: what the product runs
        items = dance_items(config)
        dance = shared_dance_dataset()
        from training.data.dataset import style_of

        style_s = style_beat_intervals(items)
        print("style beat intervals (median over the trained-on songs): "
              + ", ".join(f"{k} {v:.3f} s" for k, v in sorted(style_s.items())))
        # Our filter settings scored on the dance songs; the style-prior rows depend on the song's style.
        variants: list[tuple[str, object]] = []
        if args.candidate is not None:
            variants.append(("candidate", lambda name: args.candidate))
        if args.style_prior:
            variants.append(("style prior (tempo_prior_bpm only)",
                             lambda name: {"tempo_prior_bpm": 60.0 / style_s[style_of(name)]}))
            variants.append(("style_tracker_settings", lambda name: style_tracker_settings(style_s[style_of(name)])))
            if args.candidate is not None:
                variants.append(("candidate + style_tracker_settings",
                                 lambda name: {**args.candidate, **style_tracker_settings(style_s[style_of(name)])}))
    if args.dance:
        dance_benchmark(args, config, block_frames, shipped, settings, variants, items, dance)
    if args.test_split:
        split_benchmark(args, config, block_frames, shipped, settings, variants, items, dance)
    return 0


if __name__ == "__main__":
    sys.exit(main())
