"""``mdot sim play`` (a dance in pybullet through the virtual bus) and ``mdot sim-bus`` (the
virtual servo bus on a pseudo-terminal, optionally wired to pybullet)."""

from __future__ import annotations

import argparse
import json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="simulate the robot in pybullet")
    ssub = p.add_subparsers(dest="sim_command", metavar="SIMCOMMAND")
    play = ssub.add_parser("play", help="play a dance .npz through retarget -> driver -> virtual bus -> pybullet")
    play.add_argument("dance", help="dance file (.npz: AIST++ keys or a prepared sequence)")
    play.add_argument("--mode", choices=("stable", "full", "upper"), default="stable",
                      help="retargeting mode (default: stable)")
    play.add_argument("--profile", default="op3", help="robot profile name or YAML path (default: op3)")
    play.add_argument("--video", default=None, help="write an .mp4 or .gif of the run")
    play.add_argument("--beside", action="store_true", help="put the SMPL stick figure beside the robot in the video")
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
    from sim.play import play

    report = play(args.dance, profile=args.profile, mode=args.mode, video=args.video, gui=args.gui,
                  beside=args.beside, fixed_base=args.fixed_base, duration_s=args.seconds)
    text = json.dumps(report, indent=2)
    if args.report:
        from pathlib import Path

        Path(args.report).parent.mkdir(parents=True, exist_ok=True)
        Path(args.report).write_text(text + "\n")
    print(text)
    return 0


def _sim_bus(args) -> int:
    import sys
    import time

    from robot.profile import load_profile
    from sim.virtual_bus import PtyBusServer, VirtualBus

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
