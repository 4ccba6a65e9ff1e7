"""Soak test: a long song played in real time through the whole live path (10 minutes by default).

Prints, at the end: dropped audio blocks, control-loop underruns, control jitter (against a bare
clock process with a null sink fed half a second ahead over the same minutes: the machine's own
wake-up delays), the live process's late wake-ups, and the
resident memory of the whole process tree (this process and its children: the simulator's
process with ``--sim``) after the first minute and at the end (growth must stay under 10 MB),
with the live process's and the children's share. The poses go to the recorder (spilled to disk
as they arrive) and, with ``--sim``, to the simulator in its own process, as ``mdot perform``
does. It takes as long as the song: never run it from the tests.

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


def rss_mb(pid: int | str = "self") -> float:
    """Resident set size of a process in MiB (Linux ``/proc/<pid>/statm``; 0 if it is gone)."""
    try:
        with open(f"/proc/{pid}/statm") as fh:
            pages = int(fh.read().split()[1])
    except (OSError, ValueError, IndexError):
        return 0.0
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def descendants(pid: int) -> list[int]:
    """Process ids of every descendant of ``pid`` (children, their children, ...), from ``/proc``."""
    parent_of = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
                parent_of[int(entry)] = int(fields[1])
            except (OSError, IndexError, ValueError):
                continue
    found, frontier = [], [pid]
    while frontier:
        p = frontier.pop()
        kids = [c for c, pp in parent_of.items() if pp == p]
        found += kids
        frontier += kids
    return found


def tree_rss_mb(exclude: tuple = ()) -> tuple[float, float]:
    """(this process, its descendants but ``exclude`` together) resident memory in MiB."""
    return rss_mb(), sum(rss_mb(c) for c in descendants(os.getpid()) if c not in exclude)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration-s", type=float, default=600.0)
    p.add_argument("--rate", type=float, default=50.0)
    p.add_argument("--checkpoint", default=None)
    p.add_argument("--untrained", action="store_true")
    p.add_argument("--tracker", choices=("net", "onset"), default="net")
    p.add_argument("--sim", action="store_true", help="also drive the simulator (in its own process)")
    p.add_argument("--realtime-priority", type=int, default=None, help="SCHED_FIFO priority of the control thread")
    p.add_argument("--probe", action="store_true",
                   help="log garbage collections and the context of each live-process stall (stall_probe.py)")
    args = p.parse_args()

    from latency import load_generator, null_process

    from mdot_live.audio_in import ArraySource
    from mdot_live.beats import OnlineBeatTracker
    from mdot_live.control_loop import ControlLoop
    from mdot_live.scheduler import Scheduler
    from mdot_live.sinks import Recorder, open_sim_process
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
        sinks.append(open_sim_process(rate_hz=args.rate, clocked=True))
    config = PerformanceConfig(style="cha-cha", control_rate_hz=args.rate, realtime_priority=args.realtime_priority)
    tracker = OnlineBeatTracker(fc, activation=args.tracker, lead_frames=max(1, round(config.lead_s * fc.fps)))
    perf = Performance(ArraySource(music.y, sr=fc.sr, play=False, name="soak music"), gen, sinks,
                       config=config, tracker=tracker)
    del music  # only the source's copy is needed from here

    # Baseline in the same run: a bare clock process (null sink) fed half a second ahead by an idle
    # control loop, started with the performance's: its late wake-ups are the machine's own.
    bare = null_process().open()
    bare_loop = ControlLoop(Scheduler(), [bare], rate_hz=args.rate, realtime_priority=args.realtime_priority,
                            lead_s=0.5)
    samples: list[tuple[float, float, float]] = []  # (seconds, live process MiB, children MiB)
    done = threading.Event()

    def sample_memory() -> None:
        t0 = time.monotonic()
        while not done.wait(5.0):
            samples.append((time.monotonic() - t0, *tree_rss_mb(exclude=(bare.pid, bare.clock_pid))))

    sampler = threading.Thread(target=sample_memory, daemon=True)
    sampler.start()

    def start_bare() -> None:
        while not perf.control.running and not done.is_set():
            time.sleep(0.01)
        if perf.control.running:
            bare_loop.start(time.perf_counter())

    starter = threading.Thread(target=start_bare, daemon=True)
    starter.start()
    probe = None
    if args.probe:
        from stall_probe import StallProbe

        probe = StallProbe().start()
    report = perf.run()
    if probe is not None:
        probe.stop()
    done.set()
    starter.join()
    bare_loop.stop()
    bare.close()
    sampler.join()
    # Only the samples while the music played (closing writes the recording, the simulator exits).
    samples = [s for s in samples if s[0] <= args.duration_s]
    t = np.array([s[0] for s in samples])
    own = np.array([s[1] for s in samples])
    kids = np.array([s[2] for s in samples])
    where = "the simulator's clock process" if args.sim else "the control thread"
    print(f"dropped audio blocks {report.dropped_blocks} of {report.blocks + report.dropped_blocks}; "
          f"underruns {report.underruns} in {report.ticks} ticks, where the poses leave ({where}); "
          f"jitter p50 {report.jitter_p50_ms:.3f} ms p99 {report.jitter_p99_ms:.3f} ms; "
          f"load average at the end {os.getloadavg()[0]:.1f}")
    print(f"baseline, the same minutes: a bare clock process (null sink, fed 0.5 s ahead): {bare.late_ticks} late "
          f"wake-ups in {bare.due} ticks ({bare.dry_ticks} dry); jitter p50 "
          f"{np.percentile(bare.jitter_s, 50) * 1e3:.3f} ms p99 {np.percentile(bare.jitter_s, 99) * 1e3:.3f} ms")
    st = perf.control.stats
    stalls = np.asarray(st.stalls_s) * 1e3
    print(f"live process: poses computed {perf.control.lead_s * 1e3:.0f} ms ahead; {report.late_poses} computed a "
          f"period or more after they were due; wake-ups a period or more late: {stalls.size}"
          + (f" (ms: {', '.join(f'{v:.1f}' for v in sorted(stalls)[-12:])})" if stalls.size else "")
          + f"; longest {max(report.stall_max_ms, stalls.max(initial=0.0)):.1f} ms")
    if probe is not None:
        at = np.asarray(st.stall_at_s) - probe.t0
        long = [(a, v) for a, v in zip(at, stalls) if v > perf.control.lead_s * 1e3]
        print(f"live process wake-ups later than the lead ({perf.control.lead_s * 1e3:.0f} ms): "
              + (", ".join(f"{v:.1f} ms at {a:.1f} s" for a, v in long) or "none"))
        for line in probe.summary(since=getattr(perf.control, "start_wall_s", 0.0)):
            print(line)
    after = t >= 60.0
    for label, m in (("process tree", own + kids), ("live process", own), ("children", kids)):
        if not after.any():
            print(f"{label}: shorter than a minute, no growth figure")
            continue
        a = m[after]
        print(f"{label:12s} resident memory: {a[0]:.1f} MiB at 1 min, max after {a.max():.1f} MiB, end {m[-1]:.1f} MiB; "
              f"growth after the first minute {a.max() - a[0]:.2f} MiB" + (" (limit 10)" if label == "process tree" else ""))
    tree = own + kids
    minutes = [f"{tree[np.searchsorted(t, 60.0 * k)]:.1f}" for k in range(1, int(t[-1] // 60) + 1)
               if np.searchsorted(t, 60.0 * k) < len(t)] if t.size else []
    print(f"process tree resident memory at each minute (MiB): {', '.join(minutes)}")
    print(f"beats danced {len(report.beats)}; recording {out / 'soak.npz'}")
    if args.sim:
        bg = sinks[1]
        print(f"simulator clock (own process): {bg.due} ticks due, {bg.late_ticks} late wake-ups, {bg.dry_ticks} dry "
              f"(no pose queued in time); simulator (own process): {bg.sent} poses simulated, {bg.skipped} skipped "
              f"(it was busy)")

if __name__ == "__main__":
    main()
