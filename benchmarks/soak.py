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

from mdot_live.commands.perform import ROBOT_MODE, ROBOT_MODES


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


def clock_misses(sink, origin_s: float, label: str) -> list[tuple[str, float, float]]:
    """A clocked sink's ticks not handed over on time as (label, deadline, wake-up) on
    ``time.perf_counter`` (its clock's origin is ``origin_s``)."""
    period = sink._period_s
    return [(f"{label} {kind}", origin_s + k * period, origin_s + k * period + late)
            for k, kind, late in sink.misses]


def print_timeline(perf, report, slow, changes_s: list, probe_stalls: list, extra: list = ()) -> None:
    """Each live-process wake-up later than the lead, each probe stall and each ``extra`` event
    ``(label, start, end perf_counter)`` on the stream clock, against the music's tempo changes,
    the beats announced and the slow calls in its gap."""
    st = perf.control.stats
    origin = perf.control.start_wall_s
    lead = perf.control.lead_s
    ready = np.array([b.ready_s for b in report.beats])
    beat_t = np.array([b.time_s for b in report.beats])
    intervals = np.array([b.interval_s for b in report.beats])
    changes = np.asarray(changes_s)
    events = [("control", at - d, at) for d, at in zip(st.stalls_s, st.stall_at_s) if d > lead]
    events += [("probe", s.at_s - s.gap_ms / 1e3, s.at_s) for s in probe_stalls]
    events += list(extra)
    print(f"timeline (stream s; wall clock UTC); tempo changes at {', '.join(f'{c:.1f}' for c in changes) or 'none'}")
    for who, t0, t1 in sorted(events, key=lambda e: e[1]):
        s0, s1 = t0 - origin, t1 - origin
        utc = time.strftime("%H:%M:%S", time.gmtime(time.time() - (time.perf_counter() - t1)))
        near = f"{s0 - changes[np.abs(changes - s0).argmin()]:+.1f} s from a tempo change" if changes.size else ""
        j = int(np.searchsorted(ready, s0))
        around = [i for i in (j - 1, j) if 0 <= i < len(ready)]
        beats = "; ".join(f"beat {i} at {beat_t[i]:.2f} (interval {intervals[i] * 1e3:.0f} ms) ready {ready[i]:.2f}"
                          for i in around)
        calls = ", ".join(f"{name} {1e3 * (c1 - c0):.1f} ms at {c0 - origin:+.3f}"
                          for c0, c1, name in slow.around(t0 - 0.05, t1))
        print(f"  {who:14s} {s0:8.3f}-{s1:8.3f} s ({1e3 * (t1 - t0):5.1f} ms, {utc}, perf_counter {t0:.3f}) {near}; {beats}; "
              f"slow calls: {calls or 'none'}")
    # The music's tempo changes: what the live process did around each (tracker re-locking, the
    # scheduler re-planning, the model): its longest calls and late wake-ups within 5 s of it.
    wake = [(at - origin, d) for d, at in zip(st.stalls_s, st.stall_at_s)]
    for c in changes:
        near = [(name, 1e3 * (c1 - c0)) for c0, c1, name in slow.calls if abs(c0 - origin - c) <= 5.0]
        longest: dict = {}
        for name, ms in near:
            longest[name] = max(longest.get(name, 0.0), ms)
        late = [1e3 * d for a, d in wake if abs(a - c) <= 5.0]
        print(f"tempo change at {c:.1f} s, within 5 s: control wake-ups a period or more late: {len(late)}"
              + (f" (longest {max(late):.1f} ms)" if late else "") + "; longest calls (5 ms or more): "
              + (", ".join(f"{n} {ms:.1f} ms" for n, ms in sorted(longest.items())) or "none"))
    per_name: dict = {}
    for c0, c1, name in slow.calls:
        per_name.setdefault(name, []).append(1e3 * (c1 - c0))
    for name, d in sorted(per_name.items()):
        print(f"slow calls (5 ms or more) {name}: {len(d)}, max {max(d):.1f} ms")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration-s", type=float, default=600.0)
    p.add_argument("--rate", type=float, default=50.0)
    p.add_argument("--checkpoint", default=None)
    p.add_argument("--untrained", action="store_true")
    p.add_argument("--tracker", choices=("net", "onset"), default="net")
    p.add_argument("--sim", action="store_true", help="also drive the simulator (in its own process)")
    p.add_argument("--realtime-priority", type=int, default=None, help="SCHED_FIFO priority of the control thread")
    p.add_argument("--robot-mode", choices=ROBOT_MODES, default=ROBOT_MODE, help="the simulator's retargeting mode (--sim)")
    p.add_argument("--probe", action="store_true",
                   help="log garbage collections, slow calls and the context of each live-process stall "
                        "(stall_probe.py), each stall against the music's tempo changes and the beats")
    p.add_argument("--tempo-change-s", type=float, default=120.0,
                   help="the music changes tempo every this many seconds (default 120)")
    args = p.parse_args()

    from latency import load_generator, null_process

    from mdot_live.audio.sources import ArraySource
    from mdot_live.live.control_loop import ControlLoop
    from mdot_live.live.scheduler import Scheduler
    from mdot_live.commands._sinks import open_sim_process
    from mdot_live.live.recorder import Recorder
    from mdot_live.live.performance import Performance, PerformanceConfig
    from mdot_live.audio.synth import synth_music

    gen, label = load_generator(args)
    fc = gen.feature_config
    # A long piece with tempo changes every two minutes (120, 126, 112, ... BPM).
    bpms = [120.0, 126.0, 112.0, 124.0, 118.0]
    n_changes = int(args.duration_s // args.tempo_change_s) + 1
    tempi = [(args.tempo_change_s * k, bpms[k % len(bpms)]) for k in range(n_changes)]
    music = synth_music(bpm=tempi, meter=4, duration_s=args.duration_s, sr=fc.sr, start_s=0.5)
    # Stream time of the first beat at each new tempo.
    beat_s = music.beat_times_s
    changes_s = [float(beat_s[np.searchsorted(beat_s, t - 1e-9)]) for t, _ in tempi[1:] if t < beat_s[-1]]
    config = PerformanceConfig(style="cha-cha", control_rate_hz=args.rate, realtime_priority=args.realtime_priority)
    print(f"generator: {label}; {args.duration_s:.0f} s of music in real time (tempo changes at "
          f"{', '.join(f'{c:.1f}' for c in changes_s) or 'none'} s); control {args.rate:g} Hz, "
          f"priority {args.realtime_priority or 'normal'}; simulator {'on' if args.sim else 'off'}; "
          f"queue lead {config.queue_lead_s * 1e3:.0f} ms, announcement lead {config.lead_s * 1e3:.0f} ms; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")

    out = Path(tempfile.mkdtemp(prefix="mdot-soak-"))
    sinks = [Recorder(out / "soak.npz", rate_hz=args.rate)]
    if args.sim:
        sinks.append(open_sim_process(rate_hz=args.rate, clocked=True, mode=args.robot_mode))
    tracker = config.tracker(fc, activation=args.tracker)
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
    probe = slow = None
    if args.probe:
        from stall_probe import SlowCalls, StallProbe

        slow = SlowCalls(min_ms=5.0)
        slow.wrap(perf, "_process", "worker: block (features, tracker, model step, scheduler push)")
        slow.wrap(perf.scheduler, "push", "worker: scheduler push")
        slow.wrap(perf.generator, "step", "worker: model step")
        slow.wrap(perf.tracker, "push", "worker: tracker")
        slow.wrap(perf.scheduler, "pose_at", "control: scheduler pose_at")
        for i, sink in enumerate(sinks):
            slow.wrap(sink, "send", f"control: {type(sink).__name__} send")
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
          f"wake-ups in {bare.due} ticks ({bare.dry_ticks} dry, {bare.tardy} handed over late); jitter p50 "
          f"{np.percentile(bare.jitter_s, 50) * 1e3:.3f} ms p99 {np.percentile(bare.jitter_s, 99) * 1e3:.3f} ms")
    st = perf.control.stats
    stalls = np.asarray(st.stalls_s) * 1e3
    print(f"live process: poses computed {perf.control.lead_s * 1e3:.0f} ms ahead; {report.late_poses} computed a "
          f"period or more after they were due; wake-ups a period or more late: {stalls.size}"
          + (f" (ms: {', '.join(f'{v:.1f}' for v in sorted(stalls)[-12:])})" if stalls.size else "")
          + f"; longest {max(report.stall_max_ms, stalls.max(initial=0.0)):.1f} ms")
    # Against any queue lead: a wake-up later than the lead is a pose queued after its due time
    # (handed over late, 'tardy'), later than the lead plus a period a dry tick.
    wall = time.time() - time.perf_counter()
    big = [(v, time.strftime("%H:%M:%S", time.gmtime(wall + a))) for v, a in zip(stalls, st.stall_at_s) if v >= 40.0]
    print("live process wake-ups 40 ms or more late (UTC): "
          + (", ".join(f"{v:.1f} ms at {utc}" for v, utc in big) or "none")
          + "; over 40 / 60 / 80 / 100 ms: " + " / ".join(str(int((stalls > x).sum())) for x in (40, 60, 80, 100)))
    behind = np.asarray(st.behind_s) * 1e3
    late = [(v, time.strftime("%H:%M:%S", time.gmtime(wall + a))) for v, a in zip(behind, st.behind_at_s) if v >= 40.0]
    print(f"live process: poses queued a period or more after their time to compute (wake-up and computing): "
          f"{behind.size}; 40 ms or more (UTC): " + (", ".join(f"{v:.1f} ms at {utc}" for v, utc in late) or "none")
          + "; over 40 / 60 / 80 / 100 ms: " + " / ".join(str(int((behind > x).sum())) for x in (40, 60, 80, 100))
          + " (a lead of L ms: over L handed over late, over L + a period lost)")
    if probe is not None:
        at = np.asarray(st.stall_at_s) - probe.t0
        long = [(a, v) for a, v in zip(at, stalls) if v > perf.control.lead_s * 1e3]
        print(f"live process wake-ups later than the lead ({perf.control.lead_s * 1e3:.0f} ms): "
              + (", ".join(f"{v:.1f} ms at {a:.1f} s" for a, v in long) or "none"))
        for line in probe.summary(since=getattr(perf.control, "start_wall_s", 0.0)):
            print(line)
        extra = clock_misses(bare, bare_loop.start_wall_s, "bare clock")
        if args.sim:
            extra += clock_misses(sinks[1], perf.control.start_wall_s, "sim clock")
        print_timeline(perf, report, slow, changes_s, probe.stalls, extra)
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
              f"(no pose queued within the period), {bg.tardy} queued after their deadline and handed over late "
              f"within the period; simulator (own process): {bg.sent} poses simulated, {bg.skipped} skipped "
              f"(it was busy)")

if __name__ == "__main__":
    main()
