"""When the live path dances its first beat, against the music's first beat, on every dance song (issue 20).

Issue 20 asks for the first danced beat within 3 s of the music's first beat on every test song.
This measures it on all dance songs with audio, the test songs (``configs/split.yaml``) marked:

- the live path's tracker (:meth:`PerformanceConfig.tracker`: the shipped activation, the
  announcement lead of ``mdot perform``), fed the song's first ``--seconds`` of features from the
  file's start in 0.2-s chunks, as ``mdot perform --input SONG`` hears it; its first announced beat
  is the first danced beat (the one ``mdot perform --report`` gives as ``first_beat_s``: the
  performance dances from the first announced beat);
- the music's first beat: the first of librosa's offline beats of the whole file, as ``mdot
  perform --report`` takes it (``first_music_beat_from``).

Prints one line per song, the songs over the limit, and the count within it, for the test songs
and all songs.

Usage::

    python benchmarks/first_beat.py [--seconds 30] [--limit-s 3] [--out FILE.json]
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

from benchmarks.beat_tracker import split_test_songs  # noqa: E402
from mdot_live.audio.features import FeatureConfig, extract_features, load_audio  # noqa: E402
from mdot_live.beats.offline import offline_beats  # noqa: E402
from mdot_live.core.paths import shared_dance_dataset  # noqa: E402
from mdot_live.live.performance import PerformanceConfig  # noqa: E402

CHUNK_S = 0.2


def first_danced_beat_s(audio: Path, config: FeatureConfig, seconds: float) -> float | None:
    """Time (s) of the first beat the live path's tracker announces in the file's first ``seconds``."""
    y = load_audio(audio, sr=config.sr, duration_s=seconds)
    frames, _ = extract_features(y=y, sr=config.sr, config=config)
    tracker = PerformanceConfig().tracker(config)
    step = max(1, round(CHUNK_S * config.fps))
    for i in range(0, len(frames), step):
        events = tracker.push(frames[i:i + step])
        if events:
            return float(events[0].time_s)
    return None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="of each song heard (default 30)")
    parser.add_argument("--limit-s", type=float, default=3.0, help="the issue's limit (default 3 s)")
    parser.add_argument("--out", type=Path, default=None, help="write the rows as JSON")
    args = parser.parse_args(argv)
    root = shared_dance_dataset()
    if root is None:
        print("dance dataset not found (../shared/dance_dataset)", file=sys.stderr)
        return 1
    test = set(split_test_songs())
    config = FeatureConfig()
    rows, t0 = [], time.time()
    for folder in sorted(root.glob("DANCE_*")):
        audio = folder / "audio.mp3"
        if not audio.is_file():
            continue
        danced = first_danced_beat_s(audio, config, args.seconds)
        music = offline_beats(path=audio)
        first = float(music[0]) if len(music) else None
        delay = None if danced is None or first is None else danced - first
        rows.append({"song": folder.name, "test": folder.name in test, "first_music_beat_s": first,
                     "first_danced_beat_s": danced, "delay_s": delay})
        print(f"{folder.name:12s} {'test' if folder.name in test else '    '}  music {first:6.2f} s  danced "
              f"{'-' if danced is None else f'{danced:6.2f} s'}  delay "
              f"{'-' if delay is None else f'{delay:+.2f} s'}", flush=True)

    def within(rs: list[dict]) -> str:
        ok = [r for r in rs if r["delay_s"] is not None and r["delay_s"] <= args.limit_s]
        d = np.array([r["delay_s"] for r in rs if r["delay_s"] is not None])
        return (f"{len(ok)}/{len(rs)} within {args.limit_s:g} s; delay median {np.median(d):+.2f} s, "
                f"max {d.max():+.2f} s" if d.size else f"0/{len(rs)}")

    late = [r["song"] for r in rows if r["delay_s"] is None or r["delay_s"] > args.limit_s]
    print(f"\ntest songs: {within([r for r in rows if r['test']])}")
    print(f"all songs:  {within(rows)}")
    print(f"over {args.limit_s:g} s or no beat: {', '.join(late) or 'none'}  ({time.time() - t0:.0f} s)")
    if args.out is not None:
        args.out.write_text(json.dumps({"limit_s": args.limit_s, "seconds": args.seconds, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
