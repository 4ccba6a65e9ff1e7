"""Where beat-locked accents land, and why: the dance beats' offset from the beats, decomposed.

For each demo piece (its true beats, announced as early as the tracker announces, so the tracker is
factored out) the live path runs as fast as possible with beat lock and the scheduler's accent
estimate: the minimum of the played motion's speed, central differences over +-``accent_span_s``
of the slerped content, around the slowest key interval (how it was chosen: docs/experiments.md).

Printed per piece (medians over the beats, ms after the beat): when playback passes
the estimated accent phase (the phase rate's own error), the output's speed minima at the control
rate (central differences), and the paper's dance beats at 25 fps (``training.evaluation.metrics``), with
beat matching minus chance. Usage::

    python benchmarks/accent_timing.py [--demo-s 40] [--styles waltz tango]
"""

from __future__ import annotations

import argparse

import numpy as np


def run(style: str, duration_s: float, gen):
    from beat_lock import Collect, GivenBeats

    from mdot_live.audio.sources import ArraySource
    from mdot_live.audio.synth import demo_music
    from mdot_live.core.motion import Motion
    from mdot_live.live.performance import Performance, PerformanceConfig
    from training.evaluation.metrics import beat_matching, beat_matching_chance, dance_beats, joint_positions

    fc = gen.feature_config
    music, _ = demo_music(style, duration_s=duration_s, tempo_bpm=None, sr=fc.sr)
    beats = music.beat_times_s
    config = PerformanceConfig(style=style, beat_lock=True)
    sink = Collect()
    perf = Performance(ArraySource(music.y, sr=fc.sr, fast=True), gen, [sink],
                       tracker=GivenBeats(beats, config.lead_s, fc.fps), config=config)
    sch = perf.scheduler
    log, pushes = [], []
    pose_at, push = sch.pose_at, sch.push

    def logged_pose_at(time_s):
        pose = pose_at(time_s)
        log.append((time_s, pose.phase))
        return pose

    def logged_push(**kw):
        pushes.append((push(**kw), sch._offset))
        return pushes[-1][0]

    sch.pose_at, sch.push = logged_pose_at, logged_push
    perf.run()
    t, ph = np.array(log).T
    rate = perf.config.control_rate_hz
    motion = Motion(np.stack(sink.rot), np.stack(sink.trans), rate)
    ref = beats[(beats > 2.0) & (beats < t[-1] - 1.0)]

    def offset_ms(events):
        d = events[None, :] - ref[:, None]
        d = d[np.arange(len(ref)), np.abs(d).argmin(axis=1)]
        return float(np.median(d[np.abs(d) < 0.25 * np.median(np.diff(ref))]) * 1e3)

    accent_phase = np.array([j + off for j, off in pushes])
    phase_ms = offset_ms(np.interp(accent_phase, ph, t))
    out_ms = offset_ms(dance_beats(joint_positions(motion, fps=rate), fps=rate))
    db = dance_beats(joint_positions(motion))
    span = (ref[0], ref[-1])
    db_in = db[(db >= span[0]) & (db <= span[1])]
    bm = beat_matching(db_in, beats).ratio - beat_matching_chance(db_in, beats).ratio
    return np.median(np.diff(beats)), phase_ms, out_ms, offset_ms(db), bm


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--demo-s", type=float, default=40.0)
    p.add_argument("--styles", nargs="+", default=["waltz", "tango", "cha-cha", "rumba"])
    p.add_argument("--checkpoint", default=None)
    args = p.parse_args()

    import torch

    from mdot_live.dance.generator import Generator
    from mdot_live.live.performance import PerformanceConfig

    torch.set_num_threads(1)
    gen = Generator.load(args.checkpoint)
    print(f"checkpoint {gen.source}; demo music, true beats announced {PerformanceConfig().lead_s * 1e3:.0f} ms "
          "ahead; medians, ms after the beat")
    print(f"{'piece':8s} {'beat ms':>7s} {'phase at accent':>15s} {'output minima':>13s} "
          f"{'dance beats 25 fps':>18s} {'BM - chance':>11s}")
    for style in args.styles:
        interval, phase_ms, out_ms, db_ms, bm = run(style, args.demo_s, gen)
        print(f"{style:8s} {interval * 1e3:7.0f} {phase_ms:+15.1f} {out_ms:+13.1f} {db_ms:+18.1f} "
              f"{bm:+11.3f}", flush=True)


if __name__ == "__main__":
    main()
