"""Play prepared dataset dances in the simulator, per retargeting mode, and summarise.

    python benchmarks/robot_dataset.py --cache /work/cache/prepared --modes stable \
        --out /tmp/robot_stable.json [--seconds 60] [--limit 8] [--per-style 2]

Every dance goes through retarget -> DynamixelDriver -> dynamixel-sdk -> in-process virtual bus
-> pybullet, free-standing. Prints per dance and per mode: falls and self-collisions per
minute, tracking RMS, limit and velocity violations, bus errors, human-robot direction errors.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", default="/work/cache/prepared")
    ap.add_argument("--modes", default="stable,full,upper")
    ap.add_argument("--seconds", type=float, default=None, help="play at most this long per dance")
    ap.add_argument("--per-style", type=int, default=None, help="at most this many dances per style")
    ap.add_argument("--profile", default="op3")
    ap.add_argument("--reverse", action="store_true", help="play the dances in reverse order")
    ap.add_argument("--only", default=None, help="comma-separated dance names (e.g. DANCE_W_1,DANCE_C_2)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from sim.play import load_dance, play

    files = sorted(Path(args.cache).glob("DANCE_*.npz"))
    if args.per_style:
        by_style = defaultdict(list)
        for f in files:
            by_style[f.stem.split("_")[1]].append(f)
        files = [f for fs in by_style.values() for f in fs[: args.per_style]]
    if args.only:
        keep = set(args.only.split(","))
        files = [f for f in files if f.stem in keep]
    if args.reverse:
        files = files[::-1]
    results = []
    for mode in args.modes.split(","):
        for f in files:
            t = time.perf_counter()
            r = play(load_dance(f), profile=args.profile, mode=mode, duration_s=args.seconds, fidelity_every=10)
            r["dance"] = f.stem
            r["wall_s"] = round(time.perf_counter() - t, 1)
            results.append(r)
            print(json.dumps({k: r[k] for k in ("dance", "mode", "seconds", "falls", "self_collisions", "max_tilt_deg",
                                                 "tracking_rms_deg", "limit_violations", "velocity_violations",
                                                 "bus_errors", "wall_s")}), flush=True)
            if args.out:
                Path(args.out).write_text(json.dumps({"runs": results, "summary": summarise(results)}, indent=1))
    print(json.dumps(summarise(results), indent=1))
    return 0


def summarise(results: list[dict]) -> dict:
    out = {}
    for mode in sorted({r["mode"] for r in results}):
        rs = [r for r in results if r["mode"] == mode]
        minutes = sum(r["seconds"] for r in rs) / 60.0
        sq = sum(r["tracking_rms_deg"] ** 2 * r["seconds"] for r in rs) / sum(r["seconds"] for r in rs)
        out[mode] = {
            "dances": len(rs), "minutes": round(minutes, 2),
            "falls": sum(r["falls"] for r in rs), "falls_per_min": sum(r["falls"] for r in rs) / minutes,
            "self_collisions": sum(r["self_collisions"] for r in rs),
            "self_collisions_per_min": sum(r["self_collisions"] for r in rs) / minutes,
            "dances_with_a_fall": sum(r["falls"] > 0 for r in rs),
            "max_tilt_deg": max(r["max_tilt_deg"] for r in rs),
            "tracking_rms_deg": float(np.sqrt(sq)),
            "limit_violations": sum(r["limit_violations"] for r in rs),
            "velocity_violations": sum(r["velocity_violations"] for r in rs),
            "bus_errors": sum(r["bus_errors"] for r in rs),
            "direction_error_deg": {k: float(np.mean([r["direction_error_deg"][k] for r in rs]))
                                    for k in rs[0]["direction_error_deg"]},
        }
    return out


if __name__ == "__main__":
    sys.exit(main())
