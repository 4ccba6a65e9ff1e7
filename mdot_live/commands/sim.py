"""``mdot sim play`` (a dance in pybullet through the virtual bus) and ``mdot sim-bus`` (the
virtual servo bus on a pseudo-terminal, optionally wired to pybullet)."""

from __future__ import annotations

import argparse
import json

from mdot_live.commands.perform import ROBOT_MODE


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="simulate the robot in pybullet")
    ssub = p.add_subparsers(dest="sim_command", metavar="SIMCOMMAND")
    play = ssub.add_parser("play", help="play a dance .npz through retarget -> driver -> virtual bus -> pybullet")
    play.add_argument("dance", help="dance file (.npz: AIST++ keys or a prepared sequence)")
    play.add_argument("--mode", choices=("dance", "stable", "upper", "full"), default=ROBOT_MODE,
                      help="retargeting mode (docs/robot.md): dance (default: the whole body, with steps and "
                           "dynamic balance), stable (feet planted), upper (arms and head), full (the human's legs "
                           "open loop: only with --fixed-base)")
    play.add_argument("--preview-s", type=float, default=None,
                      help="how far ahead dance mode sees the dance, seconds (default: robot.retarget.PREVIEW_S, "
                           "about one beat)")
    play.add_argument("--profile", default="op3", help="robot profile name or YAML path (default: op3)")
    play.add_argument("--video", default=None, help="write an .mp4 or .gif of the run")
    play.add_argument("--beside", action=argparse.BooleanOptionalAction, default=True,
                      help="the SMPL figure beside the robot in the video (default: on)")
    play.add_argument("--trace", default=None, metavar="FILE.npz",
                      help="write the per-tick trace (commanded and simulated angles, torso, soles, contacts, "
                           "centre of mass; docs/robot.md)")
    play.add_argument("--gui", action="store_true", help="open the pybullet window (needs a display)")
    play.add_argument("--fixed-base", action="store_true", help="bolt the torso in place")
    play.add_argument("--seconds", type=float, default=None, help="play at most this long")
    play.add_argument("--report", default=None, help="write the measurements as JSON to this file")
    play.set_defaults(func=_play)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])

    b = sub.add_parser("sim-bus", help="serve virtual Dynamixel servos on a pseudo-terminal (prints its path)")
    b.add_argument("--profile", default="op3", help="robot profile name or YAML path (default: op3)")
    b.add_argument("--pybullet", action="store_true", help="wire the servos to the pybullet simulator")
    b.add_argument("--fixed-base", action="store_true", help="with --pybullet: bolt the torso in place")
    b.add_argument("--gui", action="store_true", help="with --pybullet: open the pybullet window")
    b.add_argument("--seconds", type=float, default=None, help="stop after this long (default: until Ctrl-C)")
    b.set_defaults(func=_sim_bus)


def _play(args) -> int:
    from robot.retarget import PREVIEW_S
    from sim.play import load_dance, play

    _check_play_args(args)
    load_dance(args.dance)  # a bad dance file is named before the simulator starts
    report = play(args.dance, profile=args.profile, mode=args.mode, video=args.video, gui=args.gui,
                  beside=args.beside, fixed_base=args.fixed_base, duration_s=args.seconds, trace=args.trace,
                  preview_s=PREVIEW_S if args.preview_s is None else args.preview_s)
    plan = report.get("dance_plan")
    if plan is not None and not plan["imu_feedback"]:
        import sys

        print(f"mdot sim play: profile {report['profile']} has no IMU: dance mode ran open loop, with the larger "
              "ZMP margin", file=sys.stderr)
    text = json.dumps(report, indent=2)
    if args.report:
        from pathlib import Path

        Path(args.report).parent.mkdir(parents=True, exist_ok=True)
        Path(args.report).write_text(text + "\n")
    print(text)
    return 0


def _check_play_args(args) -> None:
    """``mdot sim play``'s numbers and outputs, checked before the simulator starts."""
    from mdot_live.core.checks import check_number, check_output

    from mdot_live.core.errors import ConfigError

    check_number(args.seconds, "--seconds", low=0.0, low_open=True)
    check_number(args.preview_s, "--preview-s", low=0.0, high=10.0)
    if args.mode == "full" and not args.fixed_base:
        raise ConfigError("--mode full passes the human's legs open loop and falls free-standing: "
                          "use it with --fixed-base (or --mode dance)")
    if args.video:
        check_output(args.video, "--video", suffixes=(".mp4", ".gif"))
    if args.report:
        check_output(args.report, "--report")
    if args.trace:
        check_output(args.trace, "--trace", suffixes=(".npz",))


def _sim_bus(args) -> int:
    import sys
    import time

    from mdot_live.core.checks import check_number

    check_number(args.seconds, "--seconds", low=0.0, low_open=True)

    from robot.profile import load_profile
    from sim.virtual_bus import VirtualBus
    from sim.serial_port import PtyBusServer

    profile = load_profile(args.profile)
    bus = VirtualBus.from_profile(profile, angles_rad=profile.rest_pose_rad(), realtime=True)
    sim = None
    on_idle = None
    if args.pybullet:
        from sim.simulator import Simulator

        bus.kinematic = False
        sim = Simulator(profile, bus, fixed_base=args.fixed_base, gui=args.gui)
        dt = 1.0 / profile.control_rate_hz
        on_idle = lambda now: sim.run_realtime(now, dt)  # noqa: E731
    server = PtyBusServer(bus, on_idle=on_idle, poll_s=0.001)
    server.start()
    print(server.path, flush=True)
    print(f"{profile.name}: {profile.num_servos} virtual servos (Protocol {profile.protocol}, IDs "
          f"{min(profile.ids)}-{max(profile.ids)}){' wired to pybullet' if sim else ''}; Ctrl-C to stop",
          file=sys.stderr, flush=True)
    try:
        end = None if args.seconds is None else time.monotonic() + args.seconds
        while end is None or time.monotonic() < end:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
        if sim is not None:
            m = sim.metrics
            print(f"simulated {m.seconds:.1f} s: falls {m.falls}, self-collisions {m.self_collisions}, "
                  f"bad packets {bus.bad_packets}", file=sys.stderr)
            sim.close()
    return 0
