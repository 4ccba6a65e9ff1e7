"""Generator step time on one CPU thread (one beat = 10 poses), p50/p99, and the real-time factor.

Steps the shipped checkpoint (or ``--checkpoint``) through ``--beats`` beats of random music
features, as the live path does (:meth:`mdot_live.dance.generator.Generator.step`), and prints the
per-step time percentiles and the real-time factor ``RTF = step time / beat duration`` at the given
tempo (below 1: faster than real time), against a baseline in the same run: the same number of
steps with torch's default thread count (ratio printed).

Usage::

    python benchmarks/generation.py [--checkpoint PATH] [--beats 300] [--tempo-bpm 120]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mdot_live.dance.generator import Generator  # noqa: E402


def step_times_ms(gen: Generator, beats: int, interval_s: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    music = rng.normal(size=(beats, gen.frames_per_beat, gen.config.music_dim)).astype(np.float32)
    music = music * gen.model.music_std.numpy() + gen.model.music_mean.numpy()
    state = gen.init(gen.styles[0], seed)
    for i in range(5):  # warm-up
        _, state = gen.step(state, music[i], interval_s)
    out = []
    for i in range(beats):
        t0 = time.perf_counter()
        _, state = gen.step(state, music[i], interval_s)
        out.append(time.perf_counter() - t0)
    return np.asarray(out) * 1e3


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", type=Path, default=None)
    parser.add_argument("--beats", type=int, default=300)
    parser.add_argument("--tempo-bpm", type=float, default=120.0)
    args = parser.parse_args(argv)
    gen = Generator.load(args.checkpoint)
    interval_s = 60.0 / args.tempo_bpm
    default_threads = torch.get_num_threads()
    rows = {}
    for threads in (1, default_threads):
        torch.set_num_threads(threads)
        ms = step_times_ms(gen, args.beats, interval_s)
        rows[threads] = ms
        print(f"{threads} thread(s): step p50 {np.percentile(ms, 50):.2f} ms, p99 {np.percentile(ms, 99):.2f} ms, "
              f"mean {ms.mean():.2f} ms; RTF at {args.tempo_bpm:.0f} BPM = {ms.mean() / 1e3 / interval_s:.4f} "
              f"({interval_s / (ms.mean() / 1e3):.0f}x faster than real time)")
    if default_threads != 1:
        print(f"p50 ratio, {default_threads} threads / 1 thread: "
              f"{np.percentile(rows[default_threads], 50) / np.percentile(rows[1], 50):.2f}")
    print(f"checkpoint: {gen.source}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
