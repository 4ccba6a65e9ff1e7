"""Where a stall of the live process comes from: garbage collections, page faults, CPU steal, threads.

:class:`StallProbe` (used by ``soak.py --probe``) logs every garbage collection (generation,
duration, objects collected; ``gc.callbacks``) and samples every ``period_s`` on a thread of its
own: the process's page faults and involuntary context switches (``getrusage``), the machine's
CPU steal and busy time (``/proc/stat``) and each thread's CPU time (``/proc/self/task``). When the
probe's own wake-up comes ``stall_s`` or more late (it needs the GIL, as the control thread does),
it keeps what changed over that gap: which threads ran, how many page faults, whether the
virtual CPUs were stolen, which collections overlapped.
"""

from __future__ import annotations

import gc
import os
import resource
import threading
import time
from dataclasses import dataclass, field

import numpy as np

__all__ = ["SlowCalls", "Stall", "StallProbe"]


def _cpu_jiffies() -> tuple[int, int]:
    """(steal, busy) jiffies of all CPUs from ``/proc/stat``."""
    with open("/proc/stat") as fh:
        f = [int(v) for v in fh.readline().split()[1:]]
    user, nice, system, idle, iowait, irq, softirq, steal = f[:8]
    return steal, user + nice + system + irq + softirq


def _thread_cpu() -> dict[int, int]:
    """Per native thread id of this process: utime + stime in clock ticks."""
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
            out[int(tid)] = int(fields[11]) + int(fields[12])
        except (OSError, IndexError, ValueError):
            continue
    return out


@dataclass
class Stall:
    """One late wake-up of the probe and what happened in the gap before it."""

    at_s: float
    gap_ms: float
    minflt: int
    majflt: int
    nivcsw: int
    steal_ticks: int
    busy_ticks: int
    threads_ms: dict = field(default_factory=dict)
    collections: list = field(default_factory=list)

    def describe(self, t0: float) -> str:
        ran = ", ".join(f"{k} {v:.0f}" for k, v in sorted(self.threads_ms.items(), key=lambda kv: -kv[1]) if v > 0)
        slow = [c for c in self.collections if c[2] >= 1.0]
        gcs = "; ".join(f"gen {g} {d:.1f} ms ({n} freed)" for _, g, d, n in slow) or "none of 1 ms or more"
        return (f"at {self.at_s - t0:7.1f} s gap {self.gap_ms:6.1f} ms: page faults {self.minflt} minor / "
                f"{self.majflt} major, {self.nivcsw} involuntary switches, CPU steal {self.steal_ticks} ticks, "
                f"busy {self.busy_ticks} ticks (all CPUs); thread CPU ms: {ran or 'none'}; collections: {gcs}")


class StallProbe:
    """Samples this process every ``period_s`` and keeps the context of gaps of ``stall_s`` or more."""

    def __init__(self, *, period_s: float = 0.02, stall_s: float = 0.04) -> None:
        self.period_s, self.stall_s = period_s, stall_s
        self.collections: list[tuple[float, int, float, int]] = []  # (end perf_counter, gen, ms, collected)
        self.stalls: list[Stall] = []
        self._gc_start = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.t0 = time.perf_counter()
        self._tick_ms = 1000.0 / os.sysconf("SC_CLK_TCK")

    def _on_gc(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._gc_start = time.perf_counter()
        else:
            now = time.perf_counter()
            self.collections.append((now, info["generation"], (now - self._gc_start) * 1e3, info["collected"]))

    def start(self) -> "StallProbe":
        self._steal0 = _cpu_jiffies()[0]
        gc.callbacks.append(self._on_gc)
        self._thread = threading.Thread(target=self._run, name="stall-probe", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if self._on_gc in gc.callbacks:
            gc.callbacks.remove(self._on_gc)
        self.steal_ms = (_cpu_jiffies()[0] - self._steal0) * self._tick_ms

    def _run(self) -> None:
        names = {}
        prev_t, prev_ru, prev_cpu, prev_thr = time.perf_counter(), resource.getrusage(resource.RUSAGE_SELF), \
            _cpu_jiffies(), _thread_cpu()
        while not self._stop.wait(self.period_s):
            t = time.perf_counter()
            ru, cpu, thr = resource.getrusage(resource.RUSAGE_SELF), _cpu_jiffies(), _thread_cpu()
            gap = t - prev_t
            if gap >= self.stall_s + self.period_s:
                names.update({th.native_id: th.name for th in threading.enumerate()})
                self.stalls.append(Stall(
                    at_s=t, gap_ms=(gap - self.period_s) * 1e3, minflt=ru.ru_minflt - prev_ru.ru_minflt,
                    majflt=ru.ru_majflt - prev_ru.ru_majflt, nivcsw=ru.ru_nivcsw - prev_ru.ru_nivcsw,
                    steal_ticks=cpu[0] - prev_cpu[0], busy_ticks=cpu[1] - prev_cpu[1],
                    threads_ms={names.get(tid, str(tid)): (v - prev_thr.get(tid, 0)) * self._tick_ms
                                for tid, v in thr.items()},
                    collections=[c for c in self.collections if c[0] >= prev_t - 0.2]))
            prev_t, prev_ru, prev_cpu, prev_thr = t, ru, cpu, thr

    def summary(self, since: float = 0.0) -> list[str]:
        """Lines: collections by generation (count, p99 and max ms) before and from ``since``
        (``time.perf_counter``, e.g. the control loop's start), CPU steal, each stall's context."""
        lines = []
        for label, keep in (("before the control loop", lambda c: c[0] < since),
                            ("while the control loop ran", lambda c: c[0] >= since)):
            for g in (0, 1, 2):
                d = sorted(c[2] for c in self.collections if c[1] == g and keep(c))
                if d:
                    lines.append(f"gc generation {g}, {label}: {len(d)} collections, p99 "
                                 f"{d[min(len(d) - 1, int(0.99 * len(d)))]:.2f} ms, max {d[-1]:.2f} ms")
        lines.append(f"CPU steal over the run (all CPUs): {self.steal_ms:.0f} ms; probe wake-ups "
                     f"{self.stall_s * 1e3:.0f} ms or more late: {len(self.stalls)} (times from the probe's start; "
                     f"control loop from {since - self.t0:.1f} s)")
        lines += ["  " + s.describe(self.t0) for s in self.stalls]
        return lines


class SlowCalls:
    """Logs the calls of chosen methods that take ``min_ms`` or more: (start, end perf_counter, name).

    :meth:`wrap` replaces ``obj.attr`` by a timed wrapper on that instance (a benchmark's probe,
    never the product's code path).
    """

    def __init__(self, *, min_ms: float = 5.0) -> None:
        self.min_s = min_ms / 1e3
        self.calls: list[tuple[float, float, str]] = []

    def wrap(self, obj, attr: str, name: str) -> None:
        inner = getattr(obj, attr)
        calls, min_s = self.calls, self.min_s

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                t1 = time.perf_counter()
                if t1 - t0 >= min_s:
                    calls.append((t0, t1, name))

        setattr(obj, attr, timed)

    def around(self, start_s: float, end_s: float) -> list[tuple[float, float, str]]:
        """The logged calls overlapping ``[start_s, end_s]``."""
        return [c for c in self.calls if c[1] >= start_s and c[0] <= end_s]


def machine_freezes(duration_s: float, *, period_s: float = 0.001, late_s: float = 0.01,
                    priority: int | None = None) -> tuple[list[tuple[float, float]], float, int]:
    """Sleep ``period_s`` at a time for ``duration_s`` (``SCHED_FIFO`` at ``priority`` when given)
    and keep every wake-up ``late_s`` or more after its deadline: ``(deadline, wake-up)`` on
    ``time.perf_counter``; also the CPU steal over the run (ms, all CPUs) and the wake-ups made.

    Doing nothing but sleep, such a thread is late only when the machine did not run it: another
    task of higher priority (none, under SCHED_FIFO) or the virtual machine itself not running.
    """
    from mdot_live.live.clock import set_realtime_priority

    if priority:
        set_realtime_priority(priority, "the freeze probe")
    tick_ms = 1000.0 / os.sysconf("SC_CLK_TCK")
    steal0 = _cpu_jiffies()[0]
    start = time.perf_counter()
    late, k = [], 0
    while True:
        k += 1
        deadline = start + k * period_s
        if deadline - start > duration_s:
            break
        left = deadline - time.perf_counter()
        if left > 0:
            time.sleep(left)
        now = time.perf_counter()
        if now - deadline >= late_s:
            late.append((deadline, now))
            k = int((now - start) / period_s)  # skip, don't bunch
    return late, (_cpu_jiffies()[0] - steal0) * tick_ms, k


def machine_silences(timehist_path: str, min_gap_s: float = 0.02) -> list[tuple[float, float]]:
    """Intervals of ``min_gap_s`` or more in which no CPU switched or woke any task, from the text
    of ``perf sched timehist -w`` (recorded with ``-k CLOCK_MONOTONIC``: ``time.perf_counter``'s
    clock). With timers due every few milliseconds (the clocks, the interpreter's switch
    interval), such a silence means the kernel itself did not run: the virtual machine was stopped."""
    stamps = []
    with open(timehist_path) as fh:
        for line in fh:
            head = line.split(None, 1)
            if head:
                try:
                    stamps.append(float(head[0]))
                except ValueError:
                    continue
    t = np.sort(np.asarray(stamps))
    gaps = np.flatnonzero(np.diff(t) >= min_gap_s)
    return [(float(t[i]), float(t[i + 1])) for i in gaps]


def print_misses_in_silences(soak_output: str, silences: list[tuple[float, float]]) -> None:
    """For each timeline line of a ``soak.py --probe`` output (a clock's miss, a live-process
    stall), how much of its delay lies in one of ``silences`` (perf_counter seconds); counted as
    the machine's when that is at least half of it."""
    import re

    counts: dict = {}
    pattern = re.compile(r"^  (\S.*?)\s+(-?[\d.]+)-\s*(-?[\d.]+) s \(\s*([\d.]+) ms, [\d:]+, perf_counter ([\d.]+)\)")
    for line in open(soak_output):
        m = pattern.match(line)
        if not m:
            continue
        what, start = m.group(1), float(m.group(5))
        end = start + float(m.group(4)) / 1e3
        overlap = max([min(end, b) - max(start, a) for a, b in silences] + [0.0])
        inside = overlap >= 0.5 * (end - start)  # most of the delay is the machine's
        n_in, n = counts.get(what, (0, 0))
        counts[what] = (n_in + inside, n + 1)
        print(f"  {what:16s} at {start:.3f} ({float(m.group(4)):.1f} ms): {1e3 * overlap:.1f} ms of it in a machine "
              f"silence" + ("" if inside else " (less than half)"))
    for what, (n_in, n) in counts.items():
        print(f"{what}: {n_in} of {n} mostly in a machine silence")


def main() -> None:
    import argparse

    p = argparse.ArgumentParser(description="Freezes of the whole machine: a real-time sleeper's late wake-ups.")
    p.add_argument("--duration-s", type=float, default=60.0)
    p.add_argument("--late-ms", type=float, default=10.0)
    p.add_argument("--realtime-priority", type=int, default=None)
    p.add_argument("--grid-ms", type=float, default=100.0,
                   help="print each wake-up's phase modulo this (a host's CPU-bandwidth period)")
    p.add_argument("--perf-timehist", default=None,
                   help="instead: list the whole-machine silences in this `perf sched timehist -w` text")
    p.add_argument("--soak-output", default=None,
                   help="with --perf-timehist: say for each clock miss and stall in this `soak.py --probe` "
                        "output whether it lies in a silence")
    args = p.parse_args()
    if args.perf_timehist:
        silences = machine_silences(args.perf_timehist, args.late_ms / 1e3)
        print(f"{len(silences)} intervals of {args.late_ms:g} ms or more with no task switched or woken on any CPU")
        for a, b in silences:
            print(f"  {a:.3f}-{b:.3f} ({1e3 * (b - a):.1f} ms), ends at phase {1e3 * (b % (args.grid_ms / 1e3)):.1f} ms "
                  f"of {args.grid_ms:g}")
        if args.soak_output:
            print_misses_in_silences(args.soak_output, silences)
        return
    late, steal_ms, n = machine_freezes(args.duration_s, late_s=args.late_ms / 1e3,
                                        priority=args.realtime_priority)
    grid = args.grid_ms / 1e3
    print(f"{n} wake-ups over {args.duration_s:g} s (1 ms sleeps, priority {args.realtime_priority or 'normal'}); "
          f"load average {os.getloadavg()[0]:.1f}; CPU steal {steal_ms:.0f} ms; "
          f"{len(late)} wake-ups {args.late_ms:g} ms or more late")
    for deadline, now in late:
        print(f"  at {deadline:.3f} s: {1e3 * (now - deadline):5.1f} ms late; woke at phase "
              f"{1e3 * (now % grid):5.1f} ms of {args.grid_ms:g}")
    if late:
        phases = np.array([now % grid for _, now in late])
        ang = np.exp(2j * np.pi * phases / grid)
        print(f"wake-up phases modulo {args.grid_ms:g} ms: circular spread {1 - abs(ang.mean()):.2f} "
              f"(0: all alike, ~1: uniform)")


if __name__ == "__main__":
    main()
