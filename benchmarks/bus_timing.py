"""Bus time of one control tick, computed from packet sizes, against the tick period.

    python benchmarks/bus_timing.py [--rate 100] [--servos 20]

Per tick the driver sends one SYNC_WRITE of all goals and, when the profile has an IMU (the OP3's
OpenCR, ID 200), one READ of its 18-byte gyro/accelerometer/roll-pitch-yaw block; every 5th tick
it also reads state (Protocol 2.0: SYNC_READ of 21 bytes from each servo, or, every other time,
SYNC_READ of the hardware error byte; Protocol 1.0: one READ of one servo, round-robin).
The bytes are those dynamixel-sdk actually writes (captured on the in-process virtual bus) and
the status packets the servos answer; time = bytes x 10 bits / baud, plus each servo's Return
Delay Time (0 after configure). Printed: the share of the tick period used on average and in a
state-reading tick, per baud rate, and the host-side cost of one sync write through the SDK.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--profile", default="op3")
    args = ap.parse_args(argv)
    from robot.dynamixel import DynamixelDriver
    from robot.tables import bus_time_s
    from robot.profile import load_profile
    from sim.virtual_bus import VirtualBus
    from sim.serial_port import VirtualPortHandler

    prof = load_profile(args.profile)
    bus = VirtualBus.from_profile(prof)
    port = VirtualPortHandler(bus)
    drv = DynamixelDriver(prof, port_handler=port, sleep=lambda s: None).open()
    drv.configure()
    drv.start()
    sent, recv = [], []
    orig_write, orig_handle = port.ser.write, bus.handle
    port.ser.write = lambda data: (sent.append(len(data)), orig_write(data))[1]

    def handle(data, now):
        out = orig_handle(data, now)
        recv.append(sum(len(p) for _, p in out))
        return out

    bus.handle = handle
    goal = np.zeros(prof.num_servos)
    sent.clear(), recv.clear()
    drv._send(goal)
    write_bytes = sum(sent)
    reads = {}
    for part in ("state", "hardware"):
        sent.clear(), recv.clear()
        drv.read_state(part=part)
        reads[part] = sum(sent) + sum(recv)
    sent.clear(), recv.clear()
    drv.read_imu()
    imu_bytes = sum(sent) + sum(recv)          # 0 without an IMU
    read_bytes = max(reads.values()) if prof.protocol == 2.0 else reads["state"]
    mean_read = sum(reads.values()) / 2 if prof.protocol == 2.0 else reads["state"]
    period = 1.0 / args.rate
    print(f"{prof.name}: {prof.num_servos} servos, Protocol {prof.protocol}, {args.rate:.0f} Hz "
          f"(tick {period * 1e3:.1f} ms); sync write {write_bytes} B; every {drv.state_every} ticks a state "
          f"read of {reads} B (Protocol 2.0 alternates the two); IMU read every tick {imu_bytes} B")
    for baud in (57_600, 1_000_000, 2_000_000, 3_000_000, 4_000_000):
        w = bus_time_s(write_bytes, baud)
        r = bus_time_s(read_bytes, baud)
        imu = bus_time_s(imu_bytes, baud)
        avg = (w + imu + bus_time_s(mean_read, baud) / drv.state_every) / period
        peak = (w + imu + r) / period
        print(f"  {baud:>9d} baud: write {w * 1e3:6.2f} ms, IMU {imu * 1e3:5.2f} ms, read {r * 1e3:6.2f} ms; "
              f"tick use average "
              f"{avg:6.1%}, state tick {peak:6.1%} -> {'fits' if peak < 1 else 'does NOT fit'}")
    n = 2000
    t = time.perf_counter()
    for _ in range(n):
        drv._send(goal)
    host = (time.perf_counter() - t) / n
    print(f"  host cost of one sync write through dynamixel-sdk (in-process bus): {host * 1e6:.0f} us "
          f"= {host / period:.1%} of the tick")
    if prof.imu is not None:
        t = time.perf_counter()
        for _ in range(n):
            drv.read_imu()
        host = (time.perf_counter() - t) / n
        print(f"  host cost of one IMU read through dynamixel-sdk (in-process bus): {host * 1e6:.0f} us "
              f"= {host / period:.1%} of the tick")
    return 0


if __name__ == "__main__":
    sys.exit(main())
