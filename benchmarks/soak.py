"""Soak test: a long song played in real time through the whole live path (10 minutes by default).

Prints, at the end: dropped audio blocks, control-loop underruns, control jitter, and the
process's resident memory after the first minute and at the end (growth must stay under 10 MB).
The poses go to the recorder (spilled to disk as they arrive) and, with ``--sim``, to the
simulator on its own thread. It takes as long as the song: never run it from the tests.

Usage::

    python benchmarks/soak.py [--duration-s 600] [--checkpoint PATH | --untrained] [--sim]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np


def rss_mb() -> float:
    """Resident set size of this process in MiB (Linux ``/proc/self/statm``)."""
    with open("/proc/self/statm") as fh:
        pages = int(fh.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration-s", type=float, default=600.0)
    p.add_argument("--rate", type=float, default=50.0)
    p.add_argument("--checkpoint", default=None)
    p.add_argument("--untrained", action="store_true")
    p.add_argument("--tracker", choices=("net", "onset"), default="net")
    p.add_argument("--sim", action="store_true", help="also drive the simulator (on its own thread)")
    p.add_argument("--realtime-priority", type=int, default=None, help="SCHED_FIFO priority of the control thread")
    args = p.parse_args()

    from latency import load_generator

    from mdot_live.audio_in import ArraySource
    from mdot_live.beats import OnlineBeatTracker
    from mdot_live.sinks import BackgroundSink, Recorder, open_sim_sink
    from mdot_live.stream import Performance, PerformanceConfig
    from mdot_live.synth import synth_music

    gen, label = load_generator(args)
    fc = gen.feature_config
    # A long piece with tempo changes every two minutes (120, 126, 112, ... BPM).
    tempi = [(120.0 * k, bpm) for k, bpm in enumerate([120.0, 126.0, 112.0, 124.0, 118.0])]
    music = synth_music(bpm=tempi, meter=4, duration_s=args.duration_s, sr=fc.sr, start_s=0.5)
    print(f"generator: {label}; {args.duration_s:.0f} s of music in real time; control {args.rate:g} Hz, "
          f"priority {args.realtime_priority or 'normal'}; simulator {'on' if args.sim else 'off'}; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")

    out = Path(tempfile.mkdtemp(prefix="mdot-soak-"))
    sinks = [Recorder(out / "soak.npz", rate_hz=args.rate)]
    if args.sim:
        sinks.append(BackgroundSink(open_sim_sink(rate_hz=args.rate), name="mdot-sim"))
    config = PerformanceConfig(style="cha-cha", control_rate_hz=args.rate, realtime_priority=args.realtime_priority)
    tracker = OnlineBeatTracker(fc, activation=args.tracker, lead_frames=max(1, round(config.lead_s * fc.fps)))
    perf = Performance(ArraySource(music.y, sr=fc.sr, play=False, name="soak music"), gen, sinks,
                       config=config, tracker=tracker)
    del music  # only the source's copy is needed from here

    samples: list[tuple[float, float]] = []
    done = threading.Event()

    def sample_memory() -> None:
        t0 = time.monotonic()
        while not done.wait(5.0):
            samples.append((time.monotonic() - t0, rss_mb()))

    sampler = threading.Thread(target=sample_memory, daemon=True)
    sampler.start()
    report = perf.run()
    done.set()
    sampler.join()
    t = np.array([s[0] for s in samples])
    m = np.array([s[1] for s in samples])
    after_first = m[t >= 60.0]
    base = after_first[0] if after_first.size else float("nan")
    growth = (after_first.max() - base) if after_first.size else float("nan")
    print(f"dropped audio blocks {report.dropped_blocks} of {report.blocks + report.dropped_blocks}; "
          f"underruns {report.underruns} in {report.ticks} ticks; "
          f"jitter p50 {report.jitter_p50_ms:.3f} ms p99 {report.jitter_p99_ms:.3f} ms")
    print(f"resident memory: {base:.1f} MiB at 1 min, max {after_first.max() if after_first.size else float('nan'):.1f}"
          f" MiB after, end {m[-1] if m.size else float('nan'):.1f} MiB; growth after the first minute "
          f"{growth:.2f} MiB (limit 10)")
    minutes = [f"{m[np.searchsorted(t, 60.0 * k)]:.1f}" for k in range(1, int(t[-1] // 60) + 1)] if m.size else []
    print(f"resident memory at each minute (MiB): {', '.join(minutes)}")
    print(f"beats danced {len(report.beats)}; recording {out / 'soak.npz'}")
    if args.sim:
        bg = sinks[1]
        print(f"simulator: {bg.sent} poses simulated, {bg.skipped} skipped (it was busy)")


if __name__ == "__main__":
    main()
