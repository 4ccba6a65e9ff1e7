"""Live latency, control jitter and model step time, measured on this machine.

Runs the demo music (known beats) through the whole live path in real time (paced source, the
control loop on its own thread, the generator stepping once per beat) and prints:

- beat-to-first-pose latency, p50 and p99: the stream time at which the first pose at a beat's
  phase left the control loop, minus the true beat time of the audio; with the budget broken
  down per beat (tracker announcement vs the true beat, waiting for the audio block to complete,
  block delivery, features, tracker, model step, queue until the pose is due);
- control-loop jitter p50/p99 and underruns at the control rate while the model runs, where the
  poses leave (a clocked null sink in its own process, as the simulator and the robot run in
  ``mdot perform``: the live process queues each pose ``queue_lead_s`` ahead), against a baseline
  run of the same loop with no audio, features or model (ratio printed);
- model step p50/p99 (wall and thread CPU time) on one torch thread over many steps, now and with
  the decoder as it was before its 6D feedback change (interleaved in the same run, ratio
  printed), and on the default number of threads.

Usage::

    python benchmarks/latency.py [--duration-s 30] [--checkpoint PATH | --untrained] [--tracker net|onset]

``--untrained`` times a generator of the default architecture with random weights (timings do not
depend on the weights); it is labelled as such in the output.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

from mdot_live.commands.perform import ROBOT_MODE, ROBOT_MODES


def load_generator(args):
    from mdot_live.dance.generator import Generator

    if not args.untrained:
        return Generator.load(args.checkpoint), "trained" if args.checkpoint is None else str(args.checkpoint)
    from mdot_live.core import rotations as R
    from mdot_live.dance.checkpoint import checkpoint_from_model
    from mdot_live.audio.features import FeatureConfig
    from mdot_live.dance.model import MDOTGenerator, ModelConfig

    torch.manual_seed(0)
    fc = FeatureConfig()
    model = MDOTGenerator(ModelConfig(music_dim=fc.dim))
    styles = ["waltz", "tango", "cha-cha", "rumba"]
    seeds = {s: (R.axis_angle_to_matrix(0.1 * torch.randn(2, 24, 3)), torch.tensor([[0.0, 0.9, 0.0]]).repeat(2, 1))
             for s in styles}
    ckpt = checkpoint_from_model(model, feature_config=fc.to_dict(), styles=styles, seed_poses=seeds,
                                 metadata={"note": "untrained, timing only"})
    return Generator(ckpt, source="<untrained default architecture>"), "UNTRAINED (timing only)"


class NullSink:
    """Takes poses and does nothing (the loop's own cost is what is measured)."""

    def __init__(self, **_):
        pass

    def open(self):
        return self

    def close(self):
        pass

    def send(self, rotations, root_translation, time_s):
        pass


def null_process():
    """A :class:`NullSink` in its own process on its own clock (where the poses leave)."""
    from mdot_live.live.process_sink import ProcessSink

    return ProcessSink(NullSink, name="null sink", clocked=True)


def control_baseline(rate_hz: float, duration_s: float, priority: int | None,
                     lead_s: float) -> tuple[float, float, int]:
    """Jitter p50/p99 (ms) and underruns where the poses leave, the control loop alone: scheduler
    idle, nothing else running."""
    from mdot_live.live.control_loop import ControlLoop
    from mdot_live.live.scheduler import Scheduler

    sink = null_process().open()
    loop = ControlLoop(Scheduler(), [sink], rate_hz=rate_hz, realtime_priority=priority, lead_s=lead_s)
    loop.start(time.perf_counter())
    time.sleep(duration_s)
    loop.stop()
    sink.close()
    if loop.error is not None:
        raise loop.error
    return pct(sink.jitter_s * 1e3, 50), pct(sink.jitter_s * 1e3, 99), sink.underruns


def step_timing(gen, n_steps: int, threads: int) -> tuple[np.ndarray, np.ndarray]:
    """Wall and thread CPU time (ms) of ``n_steps`` generator steps on ``threads`` torch threads."""
    return ab_step_timing(gen, n_steps, threads, {"now": gen.model._decode_beat})["now"]


def ab_step_timing(gen, n_steps: int, threads: int, decoders: dict) -> dict:
    """Wall and thread CPU time (ms) of ``n_steps`` steps with each of ``decoders`` (name ->
    bound ``_decode_beat``), interleaved in blocks of 50 steps so that all see the same load."""
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    rng = np.random.default_rng(0)
    dim = gen.feature_config.dim
    states = {name: gen.init(gen.styles[0], 0) for name in decoders}
    times = {name: ([], []) for name in decoders}
    original = gen.model._decode_beat
    try:
        for _ in range(max(1, n_steps // 50)):
            for name, decode in decoders.items():
                gen.model._decode_beat = decode
                for _ in range(50):
                    music = rng.standard_normal((10, dim)).astype(np.float32)
                    t0, c0 = time.perf_counter(), time.thread_time()
                    _, states[name] = gen.step(states[name], music, 0.5)
                    times[name][0].append((time.perf_counter() - t0) * 1e3)
                    times[name][1].append((time.thread_time() - c0) * 1e3)
    finally:
        gen.model._decode_beat = original
        torch.set_num_threads(before)
    # the first steps warm up the allocator
    return {name: (np.asarray(w[10:]), np.asarray(c[10:])) for name, (w, c) in times.items()}


def round_trip_decoder(gen):
    """The decoder as it was before the 6D feedback change (a matrix and back per frame), bound
    to ``gen.model``: the oracle of tests/test_model_decode.py, loaded from there."""
    import importlib.util
    import types
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "tests" / "test_model_decode.py"
    spec = importlib.util.spec_from_file_location("_round_trip_oracle", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return types.MethodType(module._round_trip_decode_beat, gen.model)


def pct(x, q) -> float:
    return float(np.percentile(x, q)) if len(x) else float("nan")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration-s", type=float, default=30.0)
    p.add_argument("--rate", type=float, default=50.0)
    p.add_argument("--checkpoint", default=None)
    p.add_argument("--untrained", action="store_true")
    p.add_argument("--tracker", choices=("net", "onset"), default="net")
    p.add_argument("--style", default="cha-cha")
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--realtime-priority", type=int, default=None, help="SCHED_FIFO priority of the control thread")
    p.add_argument("--robot-mode", choices=ROBOT_MODES, default=ROBOT_MODE, help="the simulator's retargeting mode (--sim)")
    p.add_argument("--sim", action="store_true", help="also drive the simulator (in its own process), as mdot perform does")
    args = p.parse_args()
    default_threads = torch.get_num_threads()  # before the live path pins torch to one thread

    from mdot_live.audio.sources import ArraySource
    from mdot_live.audio.synth import demo_music
    from mdot_live.live.performance import Performance, PerformanceConfig

    gen, label = load_generator(args)
    fc = gen.feature_config
    music, style = demo_music(args.style, duration_s=args.duration_s, tempo_bpm=None, sr=fc.sr)
    print(f"generator: {label}; demo music {style}, {args.duration_s:.0f} s; control {args.rate:g} Hz; "
          f"tracker {args.tracker}; control priority {args.realtime_priority or 'normal'}; sinks: {'simulator + ' if args.sim else ''}null; torch {torch.__version__}; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")

    config = PerformanceConfig(style=style, control_rate_hz=args.rate, realtime_priority=args.realtime_priority)
    base50, base99, base_under = control_baseline(args.rate, min(10.0, args.duration_s), args.realtime_priority,
                                                  config.queue_lead_s)
    print(f"control loop alone      jitter p50 {base50:6.3f} ms  p99 {base99:6.3f} ms   "
          f"{base_under} underruns (baseline)")

    tracker = config.tracker(fc, activation=args.tracker)
    source = ArraySource(music.y, sr=fc.sr, play=False, name="demo music")
    sinks = [null_process()]
    if args.sim:
        from mdot_live.commands._sinks import open_sim_process

        sinks.append(open_sim_process(rate_hz=args.rate, clocked=True, mode=args.robot_mode))
    perf = Performance(source, gen, sinks, config=config, tracker=tracker)
    report = perf.run()
    print(f"control loop + live run jitter p50 {report.jitter_p50_ms:6.3f} ms  p99 {report.jitter_p99_ms:6.3f} ms   "
          f"ratio p99 {report.jitter_p99_ms / base99:5.2f}x baseline; {report.underruns} underruns in "
          f"{report.ticks} ticks; {report.dropped_blocks} dropped blocks; live process: poses "
          f"{config.queue_lead_s * 1e3:.0f} ms ahead, {report.late_poses} a period late, longest wake-up delay "
          f"{report.stall_max_ms:.1f} ms"
          + (f"; simulator took {sinks[1].sent} poses, skipped {sinks[1].skipped}" if args.sim else ""))
    for sink in sinks:
        print(f"  {sink.name} clock process: {sink.due} ticks due, {sink.late_ticks} late wake-ups, {sink.dry_ticks} dry, {sink.tardy} handed over late; "
              f"hand-over jitter p50 {pct(sink.jitter_s * 1e3, 50):.3f} ms p99 {pct(sink.jitter_s * 1e3, 99):.3f} ms")

    truth = music.beat_times_s
    beats = [b for b in report.beats if b.pose_s is not None]
    pred = np.array([b.time_s for b in beats])
    near = truth[np.abs(pred[:, None] - truth[None, :]).argmin(axis=1)] if len(beats) else np.zeros(0)
    ok = np.abs(pred - near) < 0.1  # beats the tracker placed within 100 ms of a true beat
    beats = [b for b, k in zip(beats, ok) if k]
    near = near[ok]
    lat = np.array([b.pose_s for b in beats]) - near
    print(f"beats: {len(report.beats)} announced, {len(beats)} within 100 ms of a true beat "
          f"(of {int(np.sum(truth < report.duration_s))})")
    print(f"beat -> first pose latency  p50 {pct(lat, 50) * 1e3:+7.1f} ms  p99 {pct(lat, 99) * 1e3:+7.1f} ms  "
          f"(negative: the pose left before the beat)")
    parts = {
        "tracker announcement - true beat": [b.emitted_s - t for b, t in zip(beats, near)],
        "audio block completes after it": [b.block_end_s - b.emitted_s for b in beats],
        "block delivery (pacing, queue)": [b.arrival_s - b.block_end_s for b in beats],
        "features (compute)": [b.features_ms / 1e3 for b in beats],
        "tracker (compute)": [b.tracker_ms / 1e3 for b in beats],
        "model step (compute)": [b.step_ms / 1e3 for b in beats],
        "queued until the pose is due": [b.pose_s - b.ready_s for b in beats],
        "predicted beat - true beat": [b.time_s - t for b, t in zip(beats, near)],
    }
    print("budget per beat (ms)                       p50      p99")
    for name, vals in parts.items():
        v = np.asarray(vals) * 1e3
        print(f"  {name:38s} {pct(v, 50):+8.2f} {pct(v, 99):+8.2f}")
    ready_lead = np.array([t - b.ready_s for b, t in zip(beats, near)]) * 1e3
    print(f"  poses ready before their beat          {pct(ready_lead, 50):+8.2f} {pct(ready_lead, 99):+8.2f}   "
          f"({np.mean(ready_lead > 0) * 100:.0f} % of beats ready in time)")

    ab = ab_step_timing(gen, args.steps, 1, {"round trip (before)": round_trip_decoder(gen),
                                              "now": gen.model._decode_beat})
    for name, (wall, cpu) in ab.items():
        print(f"model step, 1 thread, {name:20s} wall p50 {pct(wall, 50):6.3f} ms  p99 {pct(wall, 99):6.3f} ms  "
              f"(target p99 < 5 ms: {pct(wall, 99) / 5.0:4.2f}x of it); thread CPU p50 {pct(cpu, 50):6.3f} "
              f"p99 {pct(cpu, 99):6.3f} ms; {len(wall)} steps")
    (w0, c0), (w1, c1) = ab.values()
    print(f"model step now / before: wall p50 {pct(w1, 50) / pct(w0, 50):4.2f}x, "
          f"p99 {pct(w1, 99) / pct(w0, 99):4.2f}x; "
          f"CPU p50 {pct(c1, 50) / pct(c0, 50):4.2f}x, p99 {pct(c1, 99) / pct(c0, 99):4.2f}x")
    one = ab["now"][0]
    many_threads = default_threads
    many, _ = step_timing(gen, args.steps, many_threads)
    print(f"model step, {many_threads} threads    p50 {pct(many, 50):6.3f} ms  p99 {pct(many, 99):6.3f} ms  "
          f"(1 thread / {many_threads} threads p99 ratio {pct(one, 99) / pct(many, 99):4.2f})")

if __name__ == "__main__":
    main()
