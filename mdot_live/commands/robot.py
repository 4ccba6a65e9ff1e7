"""``mdot robot scan|ping|pose|torque|calibrate``: the real Dynamixel robot on a serial port."""

from __future__ import annotations

import argparse


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port", default=None, help="serial device (default: the profile's port)")
    p.add_argument("--profile", default="op3", help="robot profile name or YAML path (default: op3)")
    p.add_argument("--baud", type=int, default=None, help="baud rate (default: the profile's)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("robot", help="talk to the Dynamixel robot")
    rsub = p.add_subparsers(dest="robot_command", metavar="ROBOTCOMMAND")
    s = rsub.add_parser("scan", help="list every servo that answers")
    _common(s)
    s.add_argument("--ids", default=None, help="ID range to ping, e.g. 1-20 (default: broadcast / all)")
    s.set_defaults(func=_scan)
    s = rsub.add_parser("ping", help="ping the profile's servos and check their models")
    _common(s)
    s.set_defaults(func=_ping)
    s = rsub.add_parser("pose", help="ease to a named pose (REST or ZERO) and hold it")
    s.add_argument("name", choices=("REST", "ZERO", "rest", "zero"))
    _common(s)
    s.add_argument("--speed", type=float, default=30.0, help="easing speed, deg/s (default: 30)")
    s.add_argument("--release", action="store_true", help="turn torque off once there")
    s.set_defaults(func=_pose)
    s = rsub.add_parser("torque", help="torque on or off for every servo")
    s.add_argument("state", choices=("on", "off"))
    _common(s)
    s.set_defaults(func=_torque)
    s = rsub.add_parser("calibrate", help="read the zero pose and write the zero offsets beside the profile")
    _common(s)
    s.add_argument("--yes", action="store_true", help="do not wait for Enter (the robot is already in its zero pose)")
    s.set_defaults(func=_calibrate)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def _driver(args, **options):
    from mdot_live.core.checks import check_number
    from robot.dynamixel import DynamixelDriver
    from robot.profile import load_profile

    check_number(args.baud, "--baud", low=0, high=20_000_000, low_open=True, integer=True)
    profile = load_profile(args.profile)
    return profile, DynamixelDriver(profile, port=args.port, baud_rate=args.baud, **options).open()


def _stoppable_sleep(seconds: float) -> None:
    """The driver's pacing sleep, ending at once in StopRequested on a stop signal: the one point
    a moving robot is stopped at, between two whole bus exchanges."""
    from mdot_live.core import shutdown

    if shutdown.wait(seconds):
        shutdown.check()


def _scan(args) -> int:
    from robot.tables import MODELS_BY_NUMBER

    ids = _id_range(args.ids) if args.ids else None
    profile, d = _driver(args)
    try:
        found = d.scan(ids)
    finally:
        d.close(ease=False, torque_off=False)
    by_id = {s.id: s for s in profile.servos}
    for i, m in found.items():
        name = MODELS_BY_NUMBER[m].name if m in MODELS_BY_NUMBER else "unknown model"
        joint = by_id[i].joint if i in by_id else "-"
        print(f"ID {i:3d}  model {m:5d} ({name})  profile joint: {joint}")
    print(f"{len(found)} servo(s) on {d.port_name}" + ("" if found else f" at {d.baud_rate} baud; {_bus_hint(d)}"))
    return 0 if found else 1


def _id_range(text: str) -> range:
    """``--ids`` as a range of servo IDs ("7" or "1-20", within 0..252)."""
    from mdot_live.core.errors import ConfigError

    lo, _, hi = text.partition("-")
    try:
        ids = range(int(lo), int(hi or lo) + 1)
    except ValueError:
        ids = range(0)
    if not ids or ids.start < 0 or ids.stop > 253:
        raise ConfigError(f"--ids {text!r}: give an ID or a range such as 1-20, within 0-252")
    return ids


def _bus_hint(d) -> str:
    """What the failed exchanges were: garbled replies point at the baud rate, silence at the wiring."""
    c = d.counters
    if c.rx_corrupt or c.status_errors:
        return (f"{c.rx_corrupt} garbled and {c.status_errors} error replies, {c.rx_timeouts} timeouts "
                "(garbled replies: check the baud rate, the protocol and the bus's noise)")
    return f"{c.rx_timeouts} timeouts, no reply at all (check power, wiring, baud rate and IDs)"


def _ping(args) -> int:
    profile, d = _driver(args)
    bad = 0
    try:
        for s in profile.servos:
            garbled = d.counters.rx_corrupt
            m = d.ping(s.id)
            garbled = d.counters.rx_corrupt > garbled
            ok = m == s.model.model_number
            bad += not ok
            status = "ok" if ok else (("garbled reply" if garbled else "no answer") if m is None
                                      else f"model {m}, expected {s.model.model_number}")
            print(f"ID {s.id:3d}  {s.joint:12s}  {status}")
    finally:
        d.close(ease=False, torque_off=False)
    print(f"{profile.num_servos - bad}/{profile.num_servos} servos as the profile says"
          + (f"; {_bus_hint(d)}" if bad else ""))
    return 0 if bad == 0 else 1


def _pose(args) -> int:
    import time

    import numpy as np

    from mdot_live.core import shutdown
    from mdot_live.core.checks import check_number

    check_number(args.speed, "--speed", low=0.0, high=360.0, low_open=True)
    profile, d = _driver(args, sleep=_stoppable_sleep)
    target = profile.rest_pose_rad() if args.name.upper() == "REST" else np.zeros(profile.num_servos)
    held = interrupted = False
    with shutdown.deferred():  # a stop signal is acted on between bus exchanges, never inside one
        try:
            shutdown.check()
            d.check_models()
            d.configure()
            d.start()
            d.ease_to(target, speed_dps=args.speed)
            shutdown.check()
            held = not args.release
        except shutdown.StopRequested:
            interrupted = True
        finally:
            d.sleep = time.sleep  # the way back to rest is not cut short by a second signal
            d.close(ease=interrupted, torque_off=not held)
    if interrupted:
        print(f"{profile.name}: interrupted; eased to REST, torque off")
        return 130
    print(f"{profile.name}: at {args.name.upper()}" + (", holding (torque on; `mdot robot torque off` releases)"
                                                       if held else ", torque off"))
    return 0


def _torque(args) -> int:
    profile, d = _driver(args)
    try:
        failed = d.set_torque(args.state == "on", strict=False)
    finally:
        d.close(ease=False, torque_off=False)
    if failed:
        print(f"torque {args.state}: no confirmation from ID(s) {failed}")
        return 1
    print(f"torque {args.state}: {profile.num_servos} servos")
    return 0


def _calibrate(args) -> int:
    from mdot_live.core.errors import BusError
    from robot.profile import save_calibration

    profile, d = _driver(args)
    try:
        d.check_models()
        d.set_torque(False)
        if not args.yes:
            input(f"Torque is off. Hold the {profile.name} in its zero pose (every joint at 0), then press Enter: ")
        if not d.read_state(strict=True):
            raise BusError(f"could not read every servo's position on {d.port_name}")
        offsets = {}
        for s, a in zip(profile.servos, d.state.position_rad):
            ticks = s.to_ticks(float(a))
            offsets[s.joint] = ticks - s.model.center_ticks
    finally:
        d.close(ease=False, torque_off=True)
    path = save_calibration(profile, offsets)
    print(f"zero offsets of {len(offsets)} servos written to {path}")
    return 0
