"""Tracking error of the unmodified driver over a pseudo-terminal against `mdot sim-bus --pybullet`.

    python benchmarks/pty_tracking.py [--cache /work/cache/prepared] [--dances 3] [--seconds 20]

The virtual bus and pybullet run in their own process (``mdot sim-bus --profile op3 --pybullet``,
free-standing, real time); this process streams retargeted dataset dances at 50 Hz through
``robot.sink.RobotSink`` (plain dynamixel-sdk ``PortHandler`` on the pty path). The error is the
present position read back over the bus (GroupSyncRead of the state block, every 10th tick) minus the goal sent one
tick before, RMS over joints and reads. Also prints the late ticks and the bus counters, and as a
baseline the same error measured in-process (SimSink) on the same dances in the same run.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def pty_run(dance: Path, seconds: float, mode: str) -> dict:
    from robot.dynamixel import DynamixelDriver
    from robot.profile import load_profile
    from robot.sink import RobotSink
    from sim.play import load_dance, resample

    proc = subprocess.Popen([sys.executable, "-m", "mdot_live.cli", "sim-bus", "--profile", "op3", "--pybullet",
                             "--seconds", str(seconds + 30)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            text=True)
    try:
        path = proc.stdout.readline().strip()
        poses = resample(load_dance(dance), 50.0, seconds)
        errors, late = [], 0
        prof = load_profile("op3")
        driver = DynamixelDriver(prof, port=path, retries=5)   # a loaded host can starve the server
        with RobotSink(prof, mode=mode, driver=driver) as sink:
            d, prev, t0 = sink.driver, None, time.monotonic()
            for k, rot in enumerate(poses):
                cmd = sink.send(rot, None, k / 50.0)
                if d._tick % (2 * d.state_every) == 0 and prev is not None:   # ticks that read positions
                    errors.append(d.state.position_rad - prev)
                prev = cmd
                wait = t0 + (k + 1) / 50.0 - time.monotonic()
                late += wait < 0
                time.sleep(max(0.0, wait))
            counters = d.counters
        e = np.array(errors)
        return {"dance": dance.stem, "seconds": seconds, "reads": len(e),
                "tracking_rms_deg": math.degrees(float(np.sqrt(np.mean(e ** 2)))),
                "p99_abs_deg": math.degrees(float(np.percentile(np.abs(e), 99))),
                "late_ticks": int(late), "ticks": len(poses), "bus_errors": counters.errors}
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", default="/work/cache/prepared")
    ap.add_argument("--dances", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--mode", default="stable")
    args = ap.parse_args(argv)
    from sim.play import load_dance, play

    files = sorted(Path(args.cache).glob("DANCE_*.npz"))
    pick = [files[i] for i in np.linspace(0, len(files) - 1, args.dances).round().astype(int)]
    rows = []
    for f in pick:
        r = pty_run(f, args.seconds, args.mode)
        base = play(load_dance(f), mode=args.mode, duration_s=args.seconds, fidelity_every=0)
        r["in_process_rms_deg"] = base["tracking_rms_deg"]
        rows.append(r)
        print(json.dumps(r), flush=True)
    total = math.sqrt(sum(r["tracking_rms_deg"] ** 2 * r["reads"] for r in rows) / sum(r["reads"] for r in rows))
    print(json.dumps({"pty_tracking_rms_deg": total, "dances": len(rows), "seconds_each": args.seconds}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
