"""Beat matching of live performances, with and without beat lock, against offline generation.

For each song (the test split's dataset songs when ``../shared/dance_dataset`` is present, and
the demo music of each style), the song runs through the live path as fast as possible
(deterministic: features, online tracker, ``Generator.step`` per beat, scheduler, control loop at
50 Hz, recorded) with beat lock on and off, and offline through ``mdot generate``'s function
(:func:`mdot_live.generator.dance_to_audio`, offline beats). Each dance is scored with the
paper's beat matching (section 5.6; :mod:`training.metrics`: minima of the mean joint speed at
25 fps within +-2 frames of the music beats) minus its chance level (music beats shifted by
random fractions of their interval), over the span from the first to the last music beat.
Music beats: librosa's offline beats of the song (as the evaluation uses); for the demo music,
its true beats. Two more live columns feed the live path those music beats instead of the online
tracker's (announced as early as the tracker would), to separate the tracker's share of the gap
to offline generation from the scheduler's.

Usage::

    python benchmarks/beat_lock.py [--checkpoint PATH] [--max-songs N] [--no-dataset]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np


class GivenBeats:
    """Announces known beats ``lead_s`` before each (the tracker factored out of the comparison)."""

    def __init__(self, beats_s: np.ndarray, lead_s: float, fps: float) -> None:
        self.beats, self.lead_s, self.fps = np.asarray(beats_s, dtype=np.float64), lead_s, fps
        self.k = self.n = 0
        self.tempo_bpm = self.style = self.meter = None

    def push(self, frames: np.ndarray) -> list:
        from mdot_live.beats import BeatEvent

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
                rate_hz: float = 50.0, given_beats: np.ndarray | None = None):
    from mdot_live.audio_in import ArraySource
    from mdot_live.beats import OnlineBeatTracker
    from mdot_live.motion import Motion
    from mdot_live.stream import Performance, PerformanceConfig

    sink = Collect()
    fc = gen.feature_config
    if given_beats is None:
        tracker = OnlineBeatTracker(fc, activation=activation, lead_frames=max(1, round(lead_s * fc.fps)))
    else:
        tracker = GivenBeats(given_beats, lead_s, fc.fps)
    perf = Performance(ArraySource(y, sr=sr, fast=True), gen, [sink], tracker=tracker,
                       config=PerformanceConfig(style=style, seed=seed, beat_lock=beat_lock, control_rate_hz=rate_hz,
                                                lead_s=lead_s))
    report = perf.run()
    return Motion(np.stack(sink.rot), np.stack(sink.trans), rate_hz), report


def score(motion, music_beats_s, span_s) -> tuple[float, float, int]:
    """(beat matching, chance level, dance beats) of ``motion`` within ``span_s``."""
    from training.metrics import beat_matching, beat_matching_chance, dance_beats, joint_positions

    db = dance_beats(joint_positions(motion))
    db = db[(db >= span_s[0]) & (db <= span_s[1])]
    mb = music_beats_s[(music_beats_s >= span_s[0] - 1.0) & (music_beats_s <= span_s[1] + 1.0)]
    return beat_matching(db, mb).ratio, beat_matching_chance(db, mb).ratio, len(db)


def songs(args, sr):
    """(name, style, audio path or None, y, music beats) for every song to score."""
    import soundfile as sf
    import yaml

    from mdot_live.commands.perform import DEMO_MUSIC, demo_music
    from mdot_live.features import load_audio, offline_beats
    from mdot_live.paths import CONFIG_DIR, shared_dance_dataset

    out = []
    data = None if args.no_dataset else shared_dance_dataset()
    if data is not None:
        split = yaml.safe_load((CONFIG_DIR / "split.yaml").read_text())["test"]
        for style, names in split.items():
            for name in names or []:
                path = data / name / "audio.mp3"
                if path.is_file():
                    out.append((name, style, path, load_audio(path, sr=sr), offline_beats(path=path)))
    out = out[: args.max_songs]
    tmp = Path(tempfile.mkdtemp(prefix="mdot-beatlock-"))
    for style in DEMO_MUSIC:
        music, _ = demo_music(style, duration_s=args.demo_s, tempo_bpm=None, sr=sr)
        path = tmp / f"demo_{style}.wav"
        sf.write(path, music.y, sr)
        out.append((f"demo {style}", style, path, music.y, music.beat_times_s))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", default=None)
    p.add_argument("--max-songs", type=int, default=None)
    p.add_argument("--no-dataset", action="store_true")
    p.add_argument("--demo-s", type=float, default=60.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tracker", choices=("net", "onset"), default="net")
    p.add_argument("--lead-s", type=float, default=None, help="tracker announcement lead (default: the live default)")
    args = p.parse_args()

    import torch

    from mdot_live.generator import Generator, dance_to_audio

    from mdot_live.stream import PerformanceConfig

    torch.set_num_threads(1)
    lead_s = PerformanceConfig().lead_s if args.lead_s is None else args.lead_s
    gen = Generator.load(args.checkpoint)
    sr = gen.feature_config.sr
    print(f"checkpoint {gen.source}; tracker lead {lead_s:.2f} s; beat matching (paper 5.6) minus chance, "
          f"within the music's beat span")
    print(f"{'song':14s} {'style':8s} {'live lock':>18s} {'live no lock':>18s} {'given beats, lock':>18s} "
          f"{'given, no lock':>18s} {'offline':>18s}")
    rows = []
    for name, style, path, y, mbeats in songs(args, sr):
        span = (float(mbeats[0]), float(mbeats[-1]))
        res = {}
        for key, lock, given in (("lock", True, None), ("nolock", False, None), ("given", True, mbeats),
                                 ("given_nolock", False, mbeats)):
            motion, _ = live_motion(y, sr, gen, style, beat_lock=lock, seed=args.seed, lead_s=lead_s,
                                    activation=args.tracker, given_beats=given)
            res[key] = score(motion, mbeats, span)
        offline, _ = dance_to_audio(path, generator=gen, style=style, seed=args.seed)
        res["offline"] = score(offline, mbeats, span)
        rows.append((name, res))
        cells = " ".join(f"{r[0]:.3f}-{r[1]:.3f}={r[0] - r[1]:+.3f}" for r in
                         (res["lock"], res["nolock"], res["given"], res["given_nolock"], res["offline"]))
        print(f"{name:14s} {style:8s} {cells}")
    for group, pick in (("dataset", lambda n: not n.startswith("demo")), ("demo", lambda n: n.startswith("demo"))):
        sel = [r for n, r in rows if pick(n)]
        if not sel:
            continue
        mean = {k: (np.mean([r[k][0] for r in sel]), np.mean([r[k][1] for r in sel])) for k in ("lock", "nolock", "given", "given_nolock", "offline")}
        print(f"mean over {len(sel)} {group} songs: "
              + ", ".join(f"{k} BM {v[0]:.3f} chance {v[1]:.3f} (+{v[0] - v[1]:.3f})" for k, v in mean.items())
              + f"; live(lock) - offline BM {100 * (mean['lock'][0] - mean['offline'][0]):+.1f} points, "
              f"given beats (lock) - offline {100 * (mean['given'][0] - mean['offline'][0]):+.1f} points")


if __name__ == "__main__":
    main()
