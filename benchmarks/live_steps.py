"""How late the simulated robot lifts its feet after the dancer in a recorded ``mdot perform``.

    python benchmarks/live_steps.py out/perform/performance.npz [--trace FILE_sim.npz] [--out r.json]

The dancer is the recording (the poses as played, one per control tick); its lift-offs come from
the SMPL feet (:func:`robot.steps.foot_contacts`, as ``mdot sim play --mode dance`` reports them).
The robot's are the simulator's contact flags in its trace (``*_sim.npz`` beside the recording,
:func:`sim.trace.lift_offs_s`). Each robot lift-off is matched to the latest human lift-off of the
same foot at most ``--window-s`` (0.6 s) before it; printed: the counts, the lift-off F-measure at
+-0.12 s, the delays' median, p90 and mean, and the torso's largest tilt (and the times it passed
the simulator's fall tilt, 45 degrees).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def lift_off_delays(recording: str | Path, trace: str | Path | None = None, *, window_s: float = 0.6) -> dict:
    """Human and robot lift-offs of one recorded performance, their F-measure and the delays (s)."""
    from mdot_live.export.npz import load_npz
    from robot.steps import foot_contacts, lift_offs, step_f_measure
    from sim.trace import lift_offs_s, load_trace

    recording = Path(recording)
    trace = Path(trace) if trace is not None else recording.with_name(recording.stem + "_sim.npz")
    motion = load_npz(recording)
    human = lift_offs(foot_contacts(motion.rotations, motion.root_translation, motion.fps), motion.fps)
    rows = load_trace(trace)
    robot = [np.asarray(lift_offs_s(rows["time_s"], rows["foot_contact"][:, i])) for i in range(2)]
    delays = []
    for h, r in zip(human, robot):
        for t in r:
            before = h[(h <= t + 1e-9) & (h >= t - window_s)]
            if before.size:
                delays.append(float(t - before[-1]))
    d = np.asarray(delays)
    q = np.asarray(rows["torso_quat_xyzw"], float)
    tilt = np.degrees(np.arccos(np.clip(1.0 - 2.0 * (q[:, 0] ** 2 + q[:, 1] ** 2), -1.0, 1.0)))
    over = tilt > 45.0
    return {"recording": str(recording), "trace": str(trace), "seconds": motion.num_frames / motion.fps,
            "human_lift_offs": int(sum(len(h) for h in human)), "robot_lift_offs": int(sum(len(r) for r in robot)),
            "matched": int(d.size), "steps": step_f_measure(human, robot),
            "delay_median_s": float(np.median(d)) if d.size else None,
            "delay_p90_s": float(np.percentile(d, 90)) if d.size else None,
            "delay_mean_s": float(d.mean()) if d.size else None,
            "max_tilt_deg": float(tilt.max()) if tilt.size else None,
            "falls": int(np.count_nonzero(over[1:] & ~over[:-1]) + int(over[:1].sum())), "delays_s": [round(x, 3) for x in delays]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recording", help="the .npz of mdot perform")
    ap.add_argument("--trace", default=None, help="the simulator's trace (default: RECORDING_sim.npz)")
    ap.add_argument("--window-s", type=float, default=0.6, help="how far back a robot lift-off's human one may be")
    ap.add_argument("--out", default=None, help="write the figures as JSON")
    args = ap.parse_args(argv)
    report = lift_off_delays(args.recording, args.trace, window_s=args.window_s)
    text = json.dumps(report, indent=2)
    if args.out:
        Path(args.out).write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
