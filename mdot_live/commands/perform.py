"""``mdot perform``: dance live to the demo music, a microphone or a file.

With no arguments: the built-in demo music, the shipped checkpoint, the simulator (headless), a
recording (``.npz`` and ``.bvh``) and a stick-figure video rendered at the end. Ctrl-C stops
cleanly: the outputs are closed (servos eased to rest, torque off) and the recording is written.
"""

from __future__ import annotations

import argparse
from pathlib import Path

STYLES = ("auto", "waltz", "tango", "cha-cha", "rumba")
OUTPUTS = ("sim", "robot", "record")
# Demo music per style: (beats per bar, tempo in BPM), typical ballroom tempi.
DEMO_MUSIC = {"waltz": (3, 87.0), "tango": (4, 128.0), "cha-cha": (4, 120.0), "rumba": (4, 104.0)}
DEMO_DEFAULT_STYLE = "cha-cha"


def add_perform_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``mdot perform`` (``mdot demo`` runs them on their defaults)."""
    p.add_argument("--input", default="demo", help="demo (built-in music), mic, or an audio file (wav/flac/mp3)")
    p.add_argument("--fast", action="store_true", help="file or demo input as fast as possible (no pacing, no sound)")
    p.add_argument("--device", default=None, help="input device index or name for --input mic (see `mdot devices`)")
    p.add_argument("--style", choices=STYLES, default="auto", help="dance style (auto: from the music)")
    p.add_argument("--output", action="append", choices=OUTPUTS, default=None,
                   help="where the dance goes, repeatable (default: sim); a recording is always made "
                        "unless --no-record")
    p.add_argument("--profile", default="op3", help="robot profile name or YAML path (default: op3)")
    p.add_argument("--port", default=None, help="serial port of the robot for --output robot")
    p.add_argument("--gui", action="store_true", help="show the simulator window")
    p.add_argument("--record", type=Path, default=Path("out/perform/performance.npz"),
                   help="recording (.npz; a .bvh, a .mp4 and for the demo its music .wav beside it), "
                        "default out/perform/performance.npz")
    p.add_argument("--no-record", action="store_true", help="no recording and no video")
    p.add_argument("--no-video", action="store_true", help="no video at the end")
    p.add_argument("--checkpoint", type=Path, default=None, help="generator checkpoint (default: the shipped one)")
    p.add_argument("--seed", type=int, default=0, help="generator seed")
    p.add_argument("--rate", type=float, default=50.0, help="control rate in Hz (up to 200)")
    p.add_argument("--no-beat-lock", action="store_true", help="do not steer the dance's accents onto the beats")
    p.add_argument("--beat-grid", type=int, default=None, metavar="N",
                   help="time the dance by a line fitted through the last N announced beats (default 8; 0: the "
                        "tracker's beats as announced)")
    p.add_argument("--realtime-priority", type=int, default=None, metavar="P",
                   help="in real time, run the control thread under SCHED_FIFO priority P and the clock processes "
                        "at P + 1 (1-99; Linux, root or CAP_SYS_NICE; default 50 where the system allows it, said "
                        "when it does not); 0: ordinary priority")
    p.add_argument("--duration-s", type=float, default=30.0, help="length of the demo music in seconds")
    p.add_argument("--tempo-bpm", type=float, default=None, help="tempo of the demo music (default: the style's)")
    p.add_argument("--tracker", choices=("net", "onset"), default="net",
                   help="beat activation: the shipped network (default) or the onset strength alone")
    p.add_argument("--quiet", action="store_true", help="no status line")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("perform", help="dance live to the demo music, a microphone or a file",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_perform_arguments(p)
    p.set_defaults(func=run)


def demo_music(style: str, *, duration_s: float, tempo_bpm: float | None, sr: int, seed: int = 0):
    """The built-in demo piece for a style: ``(SynthMusic, style)`` (auto: the default style)."""
    from mdot_live.synth import synth_music

    style = DEMO_DEFAULT_STYLE if style == "auto" else style
    meter, bpm = DEMO_MUSIC[style]
    music = synth_music(bpm=bpm if tempo_bpm is None else tempo_bpm, meter=meter, duration_s=duration_s, sr=sr,
                        seed=seed, start_s=0.5)
    return music, style


def run(args: argparse.Namespace) -> int:
    from mdot_live import audio_in
    from mdot_live.beats import OnlineBeatTracker
    from mdot_live.control_loop import MAX_RATE_HZ
    from mdot_live.errors import ConfigError
    from mdot_live.generator import Generator
    from mdot_live.sinks import (Recorder, StatusLine, open_robot_process, open_robot_sink, open_sim_process,
                                 open_sim_sink, render_recording)
    from mdot_live.stream import Performance, PerformanceConfig

    outputs = args.output or ["sim"]
    if "record" in outputs and args.no_record:
        raise ConfigError("--output record conflicts with --no-record")
    if not 0 < args.rate <= MAX_RATE_HZ:
        raise ConfigError(f"--rate must be in (0, {MAX_RATE_HZ:g}] Hz, got {args.rate:g}")
    if args.input == "mic" and args.fast:
        raise ConfigError("--fast applies to files and the demo, not to a microphone")
    if args.tempo_bpm is not None and not args.tempo_bpm > 0:
        raise ConfigError(f"--tempo-bpm must be above 0, got {args.tempo_bpm:g}")
    if not args.duration_s > 0:
        raise ConfigError(f"--duration-s must be above 0 s, got {args.duration_s:g}")
    gen = Generator.load(args.checkpoint)
    sr = gen.feature_config.sr
    style_hint = None
    music_path = None  # the music muxed into the video
    if args.input == "demo":
        music, style_hint = demo_music(args.style, duration_s=args.duration_s, tempo_bpm=args.tempo_bpm, sr=sr,
                                       seed=args.seed)
        if not args.no_record:
            import soundfile as sf

            music_path = args.record.with_name(args.record.stem + "_music.wav")
            music_path.parent.mkdir(parents=True, exist_ok=True)
            sf.write(music_path, music.y, sr)
        source = audio_in.ArraySource(music.y, sr=sr, fast=args.fast, name=f"demo music ({style_hint})")
        if args.style != "auto":
            style_hint = None
    elif args.input == "mic":
        device = int(args.device) if args.device is not None and str(args.device).isdigit() else args.device
        source = audio_in.MicSource(device, sr=sr)
    else:
        source = audio_in.file_source(args.input, sr=sr, fast=args.fast)
        music_path = Path(args.input)

    sinks = []
    recorder = None
    if not args.no_record:
        recorder = Recorder(args.record, rate_hz=args.rate, bvh_path=args.record.with_suffix(".bvh"))
        sinks.append(recorder)
    # In real time the simulator and the robot each run in their own process on their own clock: the
    # control loop queues every pose ahead and the process sends it at its time; with --fast every
    # pose reaches them, in order, in this process, for a deterministic result.
    for name in dict.fromkeys(outputs):  # each output once, in the order given
        if name == "sim":
            sinks.append(open_sim_sink(profile=args.profile, gui=args.gui, rate_hz=args.rate) if args.fast
                         else open_sim_process(profile=args.profile, gui=args.gui, rate_hz=args.rate, clocked=True))
        elif name == "robot":
            sinks.append(open_robot_sink(profile=args.profile, port=args.port, rate_hz=args.rate) if args.fast
                         else open_robot_process(profile=args.profile, port=args.port, rate_hz=args.rate))
    priority = choose_priority(args.realtime_priority, realtime=not args.fast)
    config = PerformanceConfig(style=args.style, seed=args.seed, control_rate_hz=args.rate,
                               beat_lock=not args.no_beat_lock, realtime_priority=priority,
                               **({} if args.beat_grid is None else {"beat_grid": args.beat_grid}))
    status = StatusLine(enabled=not args.quiet)
    fc = gen.feature_config
    tracker = OnlineBeatTracker(fc, activation=args.tracker,
                                lead_frames=max(1, int(round(config.lead_s * fc.fps))))
    perf = Performance(source, gen, sinks, config=config, tracker=tracker, style_hint=style_hint, status=status)
    print(f"mdot perform: {source.name} -> {', '.join(outputs)}"
          f"{' (fast)' if args.fast else ''}; checkpoint {gen.source}; beat lock {'on' if config.beat_lock else 'off'}"
          + ("" if args.fast else f"; clock priority {'SCHED_FIFO ' + str(priority) if priority else 'ordinary'}"))
    report = perf.run()
    print(summary(report))
    if recorder is not None and recorder.motion is not None:
        print(f"  recording: {recorder.npz_path}" + (f", {recorder.bvh_path}" if recorder.bvh_path else ""))
        if not args.no_video and not report.interrupted:
            print("  rendering the video ...", flush=True)
            video = render_recording(recorder.motion, args.record.with_suffix(".mp4"), audio_path=music_path,
                                     title=f"mdot perform: {source.name}")
            print(f"  video: {video}")
    if report.interrupted:
        print("mdot perform: interrupted; outputs closed and recording written")
        return 130
    return 0


def choose_priority(requested: int | None, *, realtime: bool) -> int | None:
    """The ``SCHED_FIFO`` priority of the control thread (None: ordinary); the clocks run one above.

    Not given: :data:`~mdot_live.control_loop.DEFAULT_REALTIME_PRIORITY` where this system allows
    it, else ordinary priority, printed (never silently). Given: exactly that (0: ordinary), a
    refusal is a ConfigError.
    """
    from mdot_live.control_loop import DEFAULT_REALTIME_PRIORITY, clock_priority, realtime_refusal
    from mdot_live.errors import ConfigError

    if requested is not None and not 0 <= requested <= 99:
        raise ConfigError(f"--realtime-priority must be 0..99, got {requested}")
    if not realtime or requested == 0:
        return None
    priority = DEFAULT_REALTIME_PRIORITY if requested is None else requested
    refusal = realtime_refusal(clock_priority(priority))  # the clocks run one above (the highest asked)
    if refusal is None:
        return priority
    if requested is not None:
        raise ConfigError(f"--realtime-priority {priority}: SCHED_FIFO refused ({refusal}; needs Linux and root or "
                          "CAP_SYS_NICE)")
    print(f"mdot perform: real-time priority (SCHED_FIFO {priority}) refused here ({refusal}); the clocks run at "
          "ordinary priority, and poses may leave late on a loaded machine (grant CAP_SYS_NICE, or pass "
          "--realtime-priority 0 to not ask)", flush=True)
    return None


def summary(report) -> str:
    """A few lines on a finished performance (measured, not estimated)."""
    import numpy as np

    lat = report.latency_ms()
    lat_txt = (f"beat->pose latency vs predicted beat p50 {np.percentile(lat, 50):+.1f} ms, "
               f"p99 {np.percentile(lat, 99):+.1f} ms" if lat.size else "no beat reached the output")
    step = np.asarray(report.step_ms)
    step_txt = f"model step p50 {np.percentile(step, 50):.2f} ms, p99 {np.percentile(step, 99):.2f} ms" if step.size else ""
    jit = (f", control jitter p50 {report.jitter_p50_ms:.2f} ms p99 {report.jitter_p99_ms:.2f} ms"
           if np.isfinite(report.jitter_p99_ms) else "")
    return (f"  {report.duration_s:.1f} s of audio, style {report.style or '-'} ({report.style_note or 'no beat'}), "
            f"{len(report.beats)} beats danced\n  {'; '.join(t for t in (lat_txt, step_txt) if t)}\n"
            f"  {report.ticks} control ticks, {report.underruns} underruns{jit}; "
            f"{report.dropped_blocks} dropped blocks, {report.overflows} overflows")
