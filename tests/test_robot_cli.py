"""`mdot robot ...` against virtual servos on a pseudo-terminal."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from mdot_live.cli import main
from robot.profile import load_profile
from robot.tables import Reg
from sim.virtual_bus import VirtualBus
from sim.serial_port import PtyBusServer

PROFILES = Path(__file__).resolve().parents[1] / "configs" / "robots"


@pytest.fixture
def served(tmp_path):
    """A copy of the op3 profile (so calibration lands in tmp) and its servos on a pty."""
    prof_path = tmp_path / "op3.yaml"
    shutil.copy(PROFILES / "op3.yaml", prof_path)
    prof = load_profile(prof_path)
    bus = VirtualBus.from_profile(prof, realtime=True)
    with PtyBusServer(bus) as server:
        yield prof_path, bus, server.path


def test_scan_ping_torque(served, capsys):
    prof_path, bus, port = served
    assert main(["robot", "scan", "--port", port, "--profile", str(prof_path), "--ids", "1-22"]) == 0
    out = capsys.readouterr().out
    assert "20 servo(s)" in out and "ID  13  model  1020 (XM430-W350)  profile joint: r_knee" in out
    bus.servos[4].online = False
    assert main(["robot", "ping", "--port", port, "--profile", str(prof_path)]) == 1
    assert "ID   5  r_el          no answer" in capsys.readouterr().out
    bus.servos[4].online = True
    assert main(["robot", "torque", "on", "--port", port, "--profile", str(prof_path)]) == 0
    assert all(s.torque_on for s in bus.servos)
    assert main(["robot", "torque", "off", "--port", port, "--profile", str(prof_path)]) == 0
    assert not any(s.torque_on for s in bus.servos)


def test_pose_rest_and_calibrate(served, capsys):
    prof_path, bus, port = served
    assert main(["robot", "pose", "REST", "--port", port, "--profile", str(prof_path), "--speed", "200"]) == 0
    prof = load_profile(prof_path)
    knee = bus.servo(14)
    assert knee.torque_on and knee.get(Reg.GOAL_POSITION) == prof.servos[13].to_ticks(prof.rest_pose_rad()[13])
    for s in bus.servos:                       # someone holds the robot in a zero pose a bit off
        s.set(Reg.TORQUE_ENABLE, 0)
        s.set(Reg.PRESENT_POSITION, 2048 + s.id)
    assert main(["robot", "calibrate", "--yes", "--port", port, "--profile", str(prof_path)]) == 0
    cal = load_profile(prof_path)
    assert cal.calibration_path is not None
    assert [s.zero_offset_ticks for s in cal.servos] == list(range(1, 21))
    assert not any(s.torque_on for s in bus.servos)


def test_garbled_replies_are_named_and_fail(tmp_path, capsys):
    """Every reply corrupted (as at a wrong baud rate): scan and ping fail and say the replies were garbled."""
    from sim.virtual_bus import FaultPlan

    prof = load_profile("op3")
    bus = VirtualBus.from_profile(prof, realtime=True, faults=FaultPlan(corrupt_prob=1.0, seed=1))
    with PtyBusServer(bus) as server:
        assert main(["robot", "scan", "--port", server.path, "--ids", "1-3"]) == 1
        out = capsys.readouterr().out
        assert "0 servo(s)" in out and "garbled" in out and "baud rate" in out
        bus.faults.corrupt_prob = 0.0
        bus.servos[0].online = False
        assert main(["robot", "ping", "--port", server.path]) == 1
        out = capsys.readouterr().out
        assert "no answer" in out and "garbled" not in out and "19/20" in out
        bus.servos[0].online = True
        bus.faults.corrupt_prob = 1.0
        assert main(["robot", "ping", "--port", server.path]) == 1
        out = capsys.readouterr().out
        assert "ID   1  r_sho_pitch   garbled reply" in out and "0/20" in out


def test_missing_port_is_a_clear_error(capsys):
    assert main(["robot", "ping", "--port", "/dev/ttyNOPE9"]) == 1
    assert "/dev/ttyNOPE9" in capsys.readouterr().err
