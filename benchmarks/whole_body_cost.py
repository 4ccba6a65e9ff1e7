"""Host cost of one control tick's retargeting and write path, ``dance`` mode against ``stable``.

    python benchmarks/whole_body_cost.py [--dance DANCE_C_2 | --dance random:0 | --dance FILE.npz] \
        [--seconds 30] [--cpu 0] [--out /tmp/whole_body_cost.json]

Pinned to one CPU (``os.sched_setaffinity``) with one torch thread. Both modes run side by side
on the same dance, tick by tick (so a load change on a shared machine hits both alike), each in
its own :class:`sim.sink.SimSink` (op3 profile: in-process virtual bus and pybullet, free-standing).
Per tick, as :func:`sim.play.play` feeds a dance, each sink gets the pose, the root translation
and a ``--preview`` second look-ahead; timed is only what a real robot's host does per tick:
``sink.retargeter.retarget(rotations, root, preview, imu)`` (``stable`` ignores root and preview)
plus ``sink.driver.write_goals(angles)`` (the clip to limits and speed, one sync write through
dynamixel-sdk, the IMU read on op3 and, every 5th tick, a state read; the in-process virtual bus
answers inside it). The physics
step after it is not timed. The first ``--warmup`` ticks are left out. Prints p50, p99 and max
(ms) per mode (and the two calls' shares), the ratio dance / stable, and whether dance's p99 is
under ``--budget-ms`` (5 ms).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np


def _dance(name: str, cache: str):
    from sim.play import load_dance, random_dance

    if name.startswith("random:"):
        return random_dance(int(name[len("random:"):]))
    path = Path(name) if name.endswith(".npz") else Path(cache) / f"{name}.npz"
    return load_dance(path)


def tick_costs_ms(motion, *, modes=("dance", "stable"), profile: str = "op3", seconds: float | None = 30.0,
                  preview_s: float | None = None) -> dict[str, np.ndarray]:
    """Per-tick cost (ms) for each of ``modes``, side by side on ``motion``: ``(T, 2)``, the
    retarget call and the write_goals call (their sum is the tick's cost); ``preview_s``: the
    look-ahead (``robot.retarget.PREVIEW_S`` when None, as play())."""
    from robot.retarget import PREVIEW_S
    from sim.play import resample, resample_translation
    from sim.sink import SimSink

    preview_s = PREVIEW_S if preview_s is None else preview_s
    sinks = {m: SimSink(profile, mode=m) for m in modes}
    rate = next(iter(sinks.values())).retargeter.control_rate_hz
    poses = resample(motion, rate, seconds)
    root = resample_translation(motion, rate, len(poses))
    ahead = max(0, int(round(preview_s * rate)))
    costs = {m: np.zeros((len(poses), 2)) for m in modes}
    opened = []
    try:
        for s in sinks.values():
            opened.append(s.open())
        for k, rot in enumerate(poses):
            preview = list(zip(poses[k + 1:k + 1 + ahead], root[k + 1:k + 1 + ahead]))
            for m, sink in sinks.items():
                imu = sink.driver.imu
                t0 = time.perf_counter()
                angles = sink.retargeter.retarget(rot, root[k], preview, imu)
                t1 = time.perf_counter()
                cmd = sink.driver.write_goals(angles)
                costs[m][k] = (t1 - t0) * 1e3, (time.perf_counter() - t1) * 1e3
                sink.sim.step_until(sink.sim.time_s + sink.dt_s, sink.dt_s)     # physics, not timed
                sink.sim.record_tracking(cmd)
    finally:
        for s in opened:
            s.close()
    return costs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dance", default="DANCE_C_2", help="prepared dance name, random:SEED or a .npz file")
    ap.add_argument("--cache", default="/work/cache/prepared")
    ap.add_argument("--seconds", type=float, default=30.0, help="play this much of the dance (default 30)")
    ap.add_argument("--profile", default="op3")
    ap.add_argument("--preview", type=float, default=None, help="look-ahead, seconds (default: as play())")
    ap.add_argument("--cpu", type=int, default=None, help="CPU to pin to (default: the first one allowed)")
    ap.add_argument("--warmup", type=int, default=5, help="first ticks left out (default 5)")
    ap.add_argument("--budget-ms", type=float, default=5.0)
    ap.add_argument("--out", default=None, help="write the figures and per-tick costs here (JSON)")
    args = ap.parse_args(argv)

    cpu = min(os.sched_getaffinity(0)) if args.cpu is None else args.cpu
    os.sched_setaffinity(0, {cpu})
    import torch

    torch.set_num_threads(1)
    costs = tick_costs_ms(_dance(args.dance, args.cache), profile=args.profile, seconds=args.seconds,
                          preview_s=args.preview)
    stats = {}
    for m, parts in costs.items():
        parts = parts[args.warmup:]
        c = parts.sum(axis=1)
        stats[m] = {"ticks": int(len(c)), "p50_ms": float(np.percentile(c, 50)), "p99_ms": float(np.percentile(c, 99)),
                    "max_ms": float(c.max()), "mean_ms": float(c.mean()),
                    "retarget_p50_ms": float(np.percentile(parts[:, 0], 50)),
                    "retarget_p99_ms": float(np.percentile(parts[:, 0], 99)),
                    "write_p50_ms": float(np.percentile(parts[:, 1], 50)),
                    "write_p99_ms": float(np.percentile(parts[:, 1], 99))}
    ratio = {k: stats["dance"][k] / stats["stable"][k] for k in ("p50_ms", "p99_ms", "max_ms", "mean_ms")}
    load = os.getloadavg()[0]
    print(f"{args.dance}, {args.seconds:g} s, profile {args.profile}, CPU {cpu}, load average {load:.1f}, "
          f"first {args.warmup} ticks left out")
    print("| mode | ticks | p50 (ms) | p99 (ms) | max (ms) | mean (ms) | retarget p50 / p99 (ms) | "
          "write_goals p50 / p99 (ms) |")
    print("|---|---|---|---|---|---|---|---|")
    for m, s in stats.items():
        print(f"| {m} | {s['ticks']} | {s['p50_ms']:.3f} | {s['p99_ms']:.3f} | {s['max_ms']:.3f} | "
              f"{s['mean_ms']:.3f} | {s['retarget_p50_ms']:.3f} / {s['retarget_p99_ms']:.3f} | "
              f"{s['write_p50_ms']:.3f} / {s['write_p99_ms']:.3f} |")
    print(f"| dance / stable | | {ratio['p50_ms']:.2f} | {ratio['p99_ms']:.2f} | {ratio['max_ms']:.2f} | "
          f"{ratio['mean_ms']:.2f} | | |")
    ok = stats["dance"]["p99_ms"] < args.budget_ms
    print(f"dance p99 {stats['dance']['p99_ms']:.3f} ms {'<' if ok else '>='} {args.budget_ms:g} ms: "
          f"{'meets' if ok else 'misses'} the budget")
    if args.out:
        Path(args.out).write_text(json.dumps({"dance": args.dance, "seconds": args.seconds, "cpu": cpu,
                                              "load_average": load, "stats": stats, "ratio": ratio,
                                              "dance_p99_under_budget": ok, "budget_ms": args.budget_ms,
                                              "ticks_ms": {m: c.round(4).tolist() for m, c in costs.items()},
                                              "ticks_columns": ["retarget_ms", "write_goals_ms"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
