"""Beat matching of live performances, with and without beat lock, against offline generation.

For each song (the test split's dataset songs when ``../shared/dance_dataset`` is present, or
with ``--split validation`` the model selection's validation songs, and the demo music of each
style), the song runs through the live path as fast as possible
(deterministic: features, online tracker, ``Generator.step`` per beat, scheduler, control loop at
50 Hz, recorded) with beat lock on and off, and offline as ``mdot generate`` does (whole-song
features, :meth:`mdot_live.dance.generator.Generator.generate` over the reference beats). Each dance is
scored with the paper's beat matching (section 5.6; :mod:`training.evaluation.metrics`: minima of the mean
joint speed at 25 fps within +-2 frames of the music beats) minus its chance level (music beats
shifted by random fractions of their interval), over the span from the first to the last
reference beat (``--span danced``: of a dataset song, only the part of it inside its danced span,
``config.json``'s ``start_position`` / ``end_position``; the demo pieces whole either way).

Reference beats, the same for every method: for a dataset song, librosa's offline beats (as the
evaluation uses) brought to the style's beat level as the data preparation does
(``mdot_live.beats.level.fix_beat_level`` with the style's median beat interval from the prepared
cache's ``report.json``: two test waltzes are tracked at the eighth note); offline generation gets
those beats. For the demo music, its true beats. Two more live columns feed the live path the
reference beats instead of the online tracker's (announced as early as the tracker would), to
separate the tracker's share of the gap to offline generation from the scheduler's. Per song the
online tracker's beats are also scored against the reference (mir_eval F-measure, +-70 ms; median
offset of the matched beats).

Usage::

    python benchmarks/beat_lock.py [--checkpoint PATH] [--split test|validation] [--max-songs N] [--no-dataset]
                                   [--report PATH]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


class GivenBeats:
    """Announces known beats ``lead_s`` before each (the tracker factored out of the comparison)."""

    def __init__(self, beats_s: np.ndarray, lead_s: float, fps: float) -> None:
        self.beats, self.lead_s, self.fps = np.asarray(beats_s, dtype=np.float64), lead_s, fps
        self.k = self.n = 0
        self.tempo_bpm = self.style = self.meter = None

    def push(self, frames: np.ndarray) -> list:
        from mdot_live.beats.tracker import BeatEvent

        self.n += len(frames)
        now, out = self.n / self.fps, []
        while self.k < len(self.beats) - 1 and self.beats[self.k] - self.lead_s <= now:
            b = self.beats
            out.append(BeatEvent(time_s=b[self.k], emitted_s=now, interval_s=b[self.k + 1] - b[self.k], confidence=1.0))
            self.k += 1
        return out


class Collect:
    """Keeps every emitted pose."""

    def __init__(self) -> None:
        self.rot, self.trans = [], []

    def open(self):
        return self

    def close(self):
        pass

    def send(self, rotations, root_translation, time_s):
        self.rot.append(rotations)
        self.trans.append(root_translation)


def live_motion(y, sr, gen, style, *, beat_lock: bool, seed: int, lead_s: float, activation: str,
                rate_hz: float = 50.0, given_beats: np.ndarray | None = None, beat_grid: int | None = None):
    from mdot_live.audio.sources import ArraySource
    from mdot_live.beats.tracker import OnlineBeatTracker
    from mdot_live.live.timing import lead_frames
    from mdot_live.core.motion import Motion
    from mdot_live.live.performance import Performance, PerformanceConfig

    sink = Collect()
    fc = gen.feature_config
    if given_beats is None:
        tracker = OnlineBeatTracker(fc, activation=activation, lead_frames=lead_frames(lead_s, fc.fps))
    else:
        tracker = GivenBeats(given_beats, lead_s, fc.fps)
    perf = Performance(ArraySource(y, sr=sr, fast=True), gen, [sink], tracker=tracker,
                       config=PerformanceConfig(style=style, seed=seed, beat_lock=beat_lock, control_rate_hz=rate_hz,
                                                lead_s=lead_s, **({} if beat_grid is None else {"beat_grid": beat_grid})))
    report = perf.run()
    return Motion(np.stack(sink.rot), np.stack(sink.trans), rate_hz), report


def score(motion, music_beats_s, span_s) -> tuple[float, float, int, float]:
    """(beat matching, chance level, dance beats, median offset in ms of the dance beat nearest
    each music beat, within a quarter of the beat interval) of ``motion`` within ``span_s``."""
    from training.evaluation.metrics import beat_matching, beat_matching_chance, dance_beats, joint_positions

    db = dance_beats(joint_positions(motion))
    db = db[(db >= span_s[0]) & (db <= span_s[1])]
    mb = music_beats_s[(music_beats_s >= span_s[0] - 1.0) & (music_beats_s <= span_s[1] + 1.0)]
    inner = mb[(mb >= span_s[0]) & (mb <= span_s[1])]
    offset = float("nan")
    if db.size and inner.size > 1:
        d = db[None, :] - inner[:, None]
        d = d[np.arange(len(inner)), np.abs(d).argmin(axis=1)]
        d = d[np.abs(d) <= 0.25 * np.median(np.diff(inner))]
        offset = float(np.median(d) * 1e3) if d.size else offset
    return beat_matching(db, mb).ratio, beat_matching_chance(db, mb).ratio, len(db), offset


def style_beat_intervals(report_path: Path) -> dict[str, float]:
    """Per style, the median beat interval (s) of the prepared training data (``report.json``)."""
    import json

    from mdot_live.core.errors import DataError

    try:
        styles = json.loads(Path(report_path).read_text())["total"]["styles"]
        return {style: float(v["median_beat_interval_s"]) for style, v in styles.items()}
    except (OSError, KeyError, TypeError, ValueError) as exc:
        raise DataError(f"{report_path}: no per-style median beat interval ({exc})") from exc


def reference_beats(path: Path, y: np.ndarray, sr: int, gen, hint_s: float) -> tuple[np.ndarray, str]:
    """librosa's offline beats of a song at its style's level; (beats, what the level fix did)."""
    from mdot_live.beats.level import fix_beat_level
    from mdot_live.audio.features import extract_features
    from mdot_live.beats.offline import offline_beats

    beats = offline_beats(path=path)
    frames, _ = extract_features(y=y, sr=sr, config=gen.feature_config)
    fixed, fix = fix_beat_level(beats, start_s=0.0, end_s=len(y) / sr, hint_s=hint_s,
                                onset=frames[:, gen.feature_config.onset_column], onset_fps=gen.feature_config.fps)
    note = "level as tracked" if fix is None else f"{fix['action']} (tracked interval {fix['from_interval_s']:.3f} s)"
    return fixed, note


def songs(args, sr, gen):
    """(name, style, y, reference beats, note, danced span or None) for every song to score."""
    import yaml

    from mdot_live.audio.synth import DEMO_MUSIC, demo_music
    from mdot_live.audio.features import load_audio
    from mdot_live.core.paths import CONFIG_DIR, shared_dance_dataset
    from training.data.dataset import danced_span_s
    from training.evaluation.selection import VALIDATION_SEQUENCES

    out = []
    data = None if args.no_dataset else shared_dance_dataset()
    if data is not None:
        hints = style_beat_intervals(args.report)
        split = yaml.safe_load((CONFIG_DIR / "split.yaml").read_text())
        for style, names in split["train" if args.split == "validation" else "test"].items():
            for name in names or []:
                if args.split == "validation" and name not in VALIDATION_SEQUENCES:
                    continue
                path = data / name / "audio.mp3"
                if path.is_file():
                    y = load_audio(path, sr=sr)
                    beats, note = reference_beats(path, y, sr, gen, hints[style])
                    out.append((name, style, y, beats, note, danced_span_s(data / name)))
    out = out[: args.max_songs]
    for style in DEMO_MUSIC:
        music, _ = demo_music(style, duration_s=args.demo_s, tempo_bpm=None, sr=sr)
        out.append((f"demo {style}", style, music.y, music.beat_times_s, "true beats", None))
    return out


def offline_motion(y: np.ndarray, sr: int, gen, style: str, beats_s: np.ndarray, seed: int, *, beat_lock: bool):
    """``mdot generate``'s dance of a song over given beats (whole-song features, offline steps; with
    ``beat_lock`` timed by the live scheduler, as ``mdot generate`` does by default)."""
    from mdot_live.audio.features import extract_features
    from mdot_live.live.offline import dance_to_beats

    frames, _ = extract_features(y=y, sr=sr, config=gen.feature_config)
    return dance_to_beats(frames, beats_s, generator=gen, style=style, seed=seed, fps=25.0, beat_lock=beat_lock)


def tracker_agreement(report, reference_s: np.ndarray, span_s: tuple[float, float] | None = None) -> tuple[float, float]:
    """(F-measure, median offset in ms of the matched beats) of the tracker's beats against the
    reference (both only within ``span_s``, widened by the 70 ms window, when given)."""
    import mir_eval

    est = np.array([b.time_s for b in report.beats])
    if span_s is not None:
        est = est[(est >= span_s[0] - 0.07) & (est <= span_s[1] + 0.07)]
        reference_s = reference_s[(reference_s >= span_s[0]) & (reference_s <= span_s[1])]
    if est.size == 0:
        return 0.0, float("nan")
    f = mir_eval.beat.f_measure(mir_eval.beat.trim_beats(reference_s, 0.0), mir_eval.beat.trim_beats(est, 0.0))
    near = reference_s[np.abs(est[:, None] - reference_s[None, :]).argmin(axis=1)]
    d = est - near
    d = d[np.abs(d) <= 0.07]
    return float(f), float(np.median(d) * 1e3) if d.size else float("nan")


COLUMNS = {  # key: (heading, live or offline, beat lock, beats given)
    "lock": ("live lock", "live", True, False),
    "nolock": ("live no lock", "live", False, False),
    "given": ("given beats, lock", "live", True, True),
    "given_nolock": ("given, no lock", "live", False, True),
    "offline": ("offline lock", "offline", True, True),
    "offline_nolock": ("offline no lock", "offline", False, True),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", default=None)
    p.add_argument("--max-songs", type=int, default=None)
    p.add_argument("--songs", default=None, help="comma-separated song names to keep (e.g. DANCE_W_14,demo waltz)")
    p.add_argument("--no-dataset", action="store_true")
    p.add_argument("--split", choices=("test", "validation"), default="test",
                   help="dataset songs to score: the test split, or the model selection's validation songs "
                        "(training split: tune live settings there, not on the test songs)")
    p.add_argument("--demo-s", type=float, default=60.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tracker", choices=("net", "onset"), default="net")
    p.add_argument("--lead-s", type=float, default=None, help="tracker announcement lead (default: the live default)")
    p.add_argument("--columns", default="lock,nolock,given,given_nolock,offline,offline_nolock",
                   help=f"which dances to score, comma-separated from {', '.join(COLUMNS)}")
    p.add_argument("--span", choices=("song", "danced"), default="song",
                   help="score a dataset song from its first to its last reference beat, or only inside its danced span")
    p.add_argument("--beat-grid", type=int, default=None, metavar="N",
                   help="the live path's beat grid (beats in the fit; 0: the tracker's beats; default: the live default)")
    p.add_argument("--report", type=Path, default=None,
                   help="prepared cache's report.json (style beat intervals; default: <cache>/prepared/report.json)")
    args = p.parse_args()

    import torch

    from mdot_live.dance.generator import Generator
    from mdot_live.core.paths import cache_dir
    from mdot_live.live.performance import PerformanceConfig

    if args.report is None:
        args.report = cache_dir() / "prepared" / "report.json"
    torch.set_num_threads(1)
    lead_s = PerformanceConfig().lead_s if args.lead_s is None else args.lead_s
    gen = Generator.load(args.checkpoint)
    sr = gen.feature_config.sr
    keys = [k.strip() for k in args.columns.split(",")]
    unknown = set(keys) - set(COLUMNS)
    if unknown:
        p.error(f"unknown columns {sorted(unknown)}")
    print(f"checkpoint {gen.source}; tracker {args.tracker}, lead {lead_s:.2f} s; beat matching (paper 5.6) "
          f"minus chance, within the reference beats' span; reference beats at the style's level")
    print(f"{'song':12s} {'style':8s} " + " ".join(f"{COLUMNS[k][0]:>19s}" for k in keys)
          + "   tracker F / offset per live column; reference")
    keep = None if args.songs is None else {n.strip() for n in args.songs.split(",")}
    rows = []
    for name, style, y, ref, note, danced in songs(args, sr, gen):
        if keep is not None and name not in keep:
            continue
        span = (float(ref[0]), float(ref[-1]))
        if args.span == "danced" and danced is not None:
            span = (max(span[0], danced[0]), min(span[1], danced[1]))
            note += f", scored in the danced span {span[0]:.1f}-{span[1]:.1f} s"
        res, agree = {}, {}
        for key in keys:
            _, where, lock, given = COLUMNS[key]
            if where == "offline":
                res[key] = score(offline_motion(y, sr, gen, style, ref, args.seed, beat_lock=lock), ref, span)
                continue
            motion, rep = live_motion(y, sr, gen, style, beat_lock=lock, seed=args.seed, lead_s=lead_s,
                                      activation=args.tracker, given_beats=ref if given else None,
                                      beat_grid=args.beat_grid)
            res[key] = score(motion, ref, span)
            if not given:
                agree[key] = tracker_agreement(rep, ref, span if args.span == "danced" else None)
        rows.append((name, res, agree))
        cells = " ".join(f"{r[0]:.3f}-{r[1]:.3f}={r[0] - r[1]:+.3f}" for r in (res[k] for k in keys))
        offsets = "/".join(f"{res[k][3]:+.0f}" for k in keys)
        trk = ", ".join(f"{k} F {f:.2f} / {off:+.0f} ms" for k, (f, off) in agree.items())
        print(f"{name:12s} {style:8s} {cells}   {trk}; {note}, {len(ref)} beats; dance beat - "
              f"beat, median ms (same columns) {offsets}", flush=True)
    for group, pick in (("dataset", lambda n: not n.startswith("demo")), ("demo", lambda n: n.startswith("demo"))):
        sel = [(r, a) for n, r, a in rows if pick(n)]
        if not sel:
            continue
        mean = {k: (np.mean([r[k][0] for r, _ in sel]), np.mean([r[k][1] for r, _ in sel])) for k in keys}
        med = {k: np.nanmedian([r[k][3] for r, _ in sel]) for k in keys}
        pairs = [(a, b) for a, b in (("lock", "offline"), ("nolock", "offline_nolock"), ("given", "offline"))
                 if a in mean and b in mean]
        fmean = {k: np.mean([a[k][0] for _, a in sel]) for k in sel[0][1]}
        print(f"mean over {len(sel)} {group} songs: "
              + ", ".join(f"{k} BM {v[0]:.3f} chance {v[1]:.3f} ({v[0] - v[1]:+.3f})" for k, v in mean.items())
              + "".join(f"; {a} - {b} BM {100 * (mean[a][0] - mean[b][0]):+.1f} points" for a, b in pairs)
              + "; tracker F " + ", ".join(f"{k} {v:.3f}" for k, v in fmean.items())
              + "; median over the songs of the dance beats' median offset from the beat (ms): "
              + ", ".join(f"{k} {v:+.0f}" for k, v in med.items()), flush=True)


if __name__ == "__main__":
    main()
