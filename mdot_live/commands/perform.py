"""``mdot perform``: dance live to the demo music, a microphone or a file.

With no arguments: the built-in demo music, the shipped checkpoint, the simulator (headless), a
recording (``.npz`` and ``.bvh``) and a video rendered at the end (the simulated robot, from the
simulator's trace ``*_sim.npz``, beside the SMPL figure, with the music; the stick figure alone
when there is no simulator). Ctrl-C stops
cleanly: the outputs are closed (servos eased to rest, torque off) and the recording is written.
"""

from __future__ import annotations

import argparse
from pathlib import Path

STYLES = ("auto", "waltz", "tango", "cha-cha", "rumba")
OUTPUTS = ("sim", "robot", "record")
ROBOT_MODES = ("dance", "stable", "upper")
ROBOT_MODE = "dance"
"""The commands' default retargeting mode, ``robot.retarget.DEFAULT_MODE`` (a test holds them equal;
written out so that parsing the command line does not import the robot's packages)."""
# Demo music per style: (beats per bar, tempo in BPM), typical ballroom tempi.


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
    p.add_argument("--robot-mode", choices=ROBOT_MODES, default=ROBOT_MODE,
                   help="how the robot follows the dance (docs/robot.md): dance (default: the whole body, with "
                        "steps), stable (feet planted), upper (arms and head)")
    p.add_argument("--preview-s", type=float, default=None, metavar="S",
                   help="dance mode: how far ahead the robot's step and balance plan sees the dance, seconds "
                        "(default: as mdot sim play, about one beat; 0: none); the live look-ahead reaches only "
                        "as far as the announced beats")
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
    p.add_argument("--report", type=Path, default=None, metavar="FILE.json",
                   help="write the run's figures (style, meter, tempo, first beat and its delay after the music's, "
                        "latency, jitter, the beats) as JSON")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("perform", help="dance live to the demo music, a microphone or a file",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_perform_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from mdot_live.core import shutdown

    shutdown.check()  # a stop from the first line on (the CLI routes SIGINT and SIGTERM to it)
    from mdot_live.audio import sources as audio_in
    from mdot_live.audio.synth import demo_music
    from mdot_live.commands._sinks import (open_robot_process, open_robot_sink, open_sim_process, open_sim_sink,
                                           render_recording)
    from mdot_live.core.checks import check_output
    from mdot_live.core.errors import ConfigError
    from mdot_live.core.jsonfile import write_json
    from mdot_live.dance.generator import Generator
    from mdot_live.live.control_loop import MAX_RATE_HZ
    from mdot_live.live.performance import Performance, PerformanceConfig
    from mdot_live.live.recorder import Recorder
    from mdot_live.live.status import StatusLine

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
    _check_numbers(args)
    if not args.no_record:
        check_output(args.record, "--record", suffixes=(".npz",))
    if args.report is not None:
        check_output(args.report, "--report", suffixes=(".json",))
    if "sim" in outputs or "robot" in outputs:
        from robot.profile import load_profile

        load_profile(args.profile)  # a bad profile is named now, not from inside a child process
    shutdown.check()
    gen = Generator.load(args.checkpoint)
    shutdown.check()
    sr = gen.feature_config.sr
    style_hint = None
    music_path = None  # the music muxed into the video
    if args.input == "demo":
        music, style_hint = demo_music(args.style, duration_s=args.duration_s, tempo_bpm=args.tempo_bpm, sr=sr,
                                       seed=args.seed)
        if not args.no_record:  # written beside the recording once there is one
            music_path = args.record.with_name(args.record.stem + "_music.wav")
        source = audio_in.ArraySource(music.y, sr=sr, fast=args.fast, name=f"demo music ({style_hint})")
        if args.style != "auto":
            style_hint = None
    elif args.input == "mic":
        device = int(args.device) if args.device is not None and str(args.device).isdigit() else args.device
        source = audio_in.MicSource(device, sr=sr)
    else:
        source = audio_in.file_source(args.input, sr=sr, fast=args.fast)
        music_path = Path(args.input)
    shutdown.check()

    sinks = []
    recorder = None
    if not args.no_record:
        recorder = Recorder(args.record, rate_hz=args.rate, bvh_path=args.record.with_suffix(".bvh"))
        sinks.append(recorder)
    # The simulator writes its trace (robot joints and torso per tick) on close; the video draws the robot from it.
    sim_trace = None
    if recorder is not None and "sim" in outputs:
        sim_trace = args.record.with_name(args.record.stem + "_sim.npz")
        sim_trace.unlink(missing_ok=True)  # never a robot from an earlier run
    # In real time the simulator and the robot each run in their own process on their own clock: the
    # control loop queues every pose ahead and the process sends it at its time; with --fast every
    # pose reaches them, in order, in this process, for a deterministic result.
    for name in dict.fromkeys(outputs):  # each output once, in the order given
        if name == "sim":
            sinks.append(open_sim_sink(profile=args.profile, gui=args.gui, rate_hz=args.rate, trace_path=sim_trace,
                                       mode=args.robot_mode, preview_s=args.preview_s)
                         if args.fast else open_sim_process(profile=args.profile, gui=args.gui, rate_hz=args.rate,
                                                            mode=args.robot_mode, preview_s=args.preview_s,
                                                            clocked=True, trace_path=sim_trace))
        elif name == "robot":
            sinks.append(open_robot_sink(profile=args.profile, port=args.port, rate_hz=args.rate, mode=args.robot_mode,
                                         preview_s=args.preview_s)
                         if args.fast else open_robot_process(profile=args.profile, port=args.port, rate_hz=args.rate,
                                                              mode=args.robot_mode, preview_s=args.preview_s))
    priority = choose_priority(args.realtime_priority, realtime=not args.fast)
    config = PerformanceConfig(style=args.style, seed=args.seed, control_rate_hz=args.rate,
                               beat_lock=not args.no_beat_lock, realtime_priority=priority,
                               **({} if args.beat_grid is None else {"beat_grid": args.beat_grid}))
    status = StatusLine(enabled=not args.quiet)
    fc = gen.feature_config
    tracker = config.tracker(fc, activation=args.tracker)
    perf = Performance(source, gen, sinks, config=config, tracker=tracker, style_hint=style_hint, status=status)
    if recorder is not None:
        recorder.extra = perf.recording_keys  # what was heard, beside the motion (asked as the recording closes)
    print(f"mdot perform: {source.name} -> {', '.join(outputs)}"
          f"{' (fast)' if args.fast else ''}; checkpoint {gen.source}; beat lock {'on' if config.beat_lock else 'off'}"
          + ("" if args.fast else f"; clock priority {'SCHED_FIFO ' + str(priority) if priority else 'ordinary'}"))
    shutdown.check()
    report = perf.run()
    print(summary(report))
    if args.report is not None:
        first_music = (float(music.beat_times_s[0]), "the demo music's known beats") if args.input == "demo" else (
            _first_file_beat(args.input) if args.input != "mic" else (None, None))
        print(f"  report: {write_json(args.report, run_figures(report, args.input, *first_music))}")
    if not report.beats and not report.interrupted:
        print(f"  no beat heard in {source.name} (silence, noise or speech?): the dance stayed idle, as `mdot beats` "
              "and `mdot generate` would find no beat either")
    if recorder is not None and recorder.motion is not None:
        print(f"  recording: {recorder.npz_path}" + (f", {recorder.bvh_path}" if recorder.bvh_path else "")
              + (f", {sim_trace}" if sim_trace is not None and sim_trace.is_file() else ""))
        if args.input == "demo" and music_path is not None:
            _write_wav(music_path, music.y, sr)
        if not args.no_video and not report.interrupted and not shutdown.requested():
            print("  rendering the video ...", flush=True)
            robot_trace = sim_trace if sim_trace is not None and sim_trace.is_file() else None
            video = render_recording(recorder.motion, args.record.with_suffix(".mp4"), audio_path=music_path,
                                     title=f"mdot perform: {source.name}", robot_trace=robot_trace)
            print(f"  video: {video}")
    if report.interrupted or shutdown.requested():
        print("mdot perform: interrupted; outputs closed and recording written")
        return 130
    return 0


def run_figures(report, input_name: str, first_music_beat_s: float | None = None,
                first_music_beat_from: str | None = None) -> dict:
    """The figures of ``--report``: what was heard and danced, and how well it kept time.

    ``first_beat_delay_s``: the first danced beat (the time it was announced for) after the music's
    first beat (``first_music_beat_s``, from ``first_music_beat_from``; None when not known).
    Latencies: first pose at the beat's phase minus the predicted beat, ms.
    """
    import numpy as np

    def pct(values, q):
        return float(np.percentile(values, q)) if values.size else None

    lat, step = report.latency_ms(), np.asarray(report.step_ms, dtype=np.float64)
    first = report.beats[0].time_s if report.beats else None
    return {
        "input": input_name, "duration_s": report.duration_s, "interrupted": report.interrupted,
        "style": report.style, "style_note": report.style_note, "meter": report.meter or None,
        "tempo_bpm": report.tempo_bpm, "beats_danced": len(report.beats),
        "first_beat_s": first, "first_music_beat_s": first_music_beat_s,
        "first_music_beat_from": first_music_beat_from,
        "first_beat_delay_s": None if first is None or first_music_beat_s is None else first - first_music_beat_s,
        "latency_p50_ms": pct(lat, 50), "latency_p99_ms": pct(lat, 99),
        "model_step_p50_ms": pct(step, 50), "model_step_p99_ms": pct(step, 99),
        "ticks": report.ticks, "underruns": report.underruns, "late_poses": report.late_poses,
        "jitter_p50_ms": report.jitter_p50_ms, "jitter_p99_ms": report.jitter_p99_ms,
        "dropped_blocks": report.dropped_blocks, "overflows": report.overflows,
        "beats": [{"index": b.index, "announced_at_s": b.emitted_s, "beat_s": b.time_s, "interval_s": b.interval_s,
                   "tracked_s": b.tracked_s, "confidence": b.confidence, "pose_s": b.pose_s,
                   "latency_ms": None if b.pose_s is None else (b.pose_s - b.time_s) * 1e3} for b in report.beats],
    }


def _first_file_beat(path) -> tuple[float | None, str]:
    """The first beat of an audio file by librosa's offline tracker (whole file, after the run)."""
    from mdot_live.core.errors import MdotError
    from mdot_live.beats.offline import offline_beats

    what = "librosa's offline beats of the file"
    try:
        beats = offline_beats(path=path)
    except MdotError as exc:
        return None, f"{what}: {exc}"
    return (float(beats[0]) if len(beats) else None), what


def _check_numbers(args) -> None:
    """The numeric options, before anything is loaded (one ConfigError line naming the option)."""
    from mdot_live.core.checks import check_number, check_seed

    check_seed(args.seed)
    check_number(args.duration_s, "--duration-s", low=0.0, high=24 * 3600.0, low_open=True)
    check_number(args.tempo_bpm, "--tempo-bpm", low=20.0, high=400.0)
    check_number(args.preview_s, "--preview-s", low=0.0, high=2.0)


def _write_wav(path: Path, y, sr: int) -> None:
    """The demo music beside the recording, through a ``.part`` file (never half-written)."""
    import soundfile as sf

    tmp = path.with_name(path.name + ".part")
    try:
        sf.write(tmp, y, sr, format="WAV")
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


def choose_priority(requested: int | None, *, realtime: bool) -> int | None:
    """The ``SCHED_FIFO`` priority of the control thread (None: ordinary); the clocks run one above.

    Not given: :data:`~mdot_live.live.control_loop.DEFAULT_REALTIME_PRIORITY` where this system allows
    it, else ordinary priority, printed (never silently). Given: exactly that (0: ordinary), a
    refusal is a ConfigError.
    """
    from mdot_live.live.control_loop import DEFAULT_REALTIME_PRIORITY, clock_priority, realtime_refusal
    from mdot_live.core.errors import ConfigError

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
