"""SIGINT and SIGTERM at several moments, to real processes: every stop is prompt and safe.

``mdot perform`` in real time on the simulator gets each signal at three moments: at start-up (the
command has begun, the model is not loaded yet), while its outputs open (the simulator's processes
start) and while it dances. ``mdot robot pose`` on virtual servos served over a pseudo-terminal by
this process gets them at start-up and while the servos move. Every time the process exits within
2 s with code 130 and no traceback, the recording written so far loads (nothing half-written is
left), its child processes are gone, and the servos end at rest with torque off.

Moments are found by markers, not by sleeps: the command's own SIGTERM handler appearing in
``/proc/PID/status`` (installed on the command's first line), the line it prints before opening
its outputs, the recording's spill file growing, and the servos' goal registers changing.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs Linux /proc")

EXIT_WITHIN_S = 2.0
READY_TIMEOUT_S = 120.0  # start-up on a loaded 2-core machine


def _catches(pid: int, signum: int) -> bool:
    """Whether process ``pid`` has a handler installed for ``signum`` (its SigCgt mask)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    mask = int(next(line.split()[1] for line in status.splitlines() if line.startswith("SigCgt:")), 16)
    return bool(mask >> (signum - 1) & 1)


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def _wait_for(predicate, proc: subprocess.Popen, what: str, timeout_s: float = READY_TIMEOUT_S) -> None:
    end = time.monotonic() + timeout_s
    while not predicate():
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"exited ({proc.returncode}) before {what}:\n{out}\n{err}")
        if time.monotonic() > end:
            proc.kill()
            pytest.fail(f"no {what} within {timeout_s:g} s")
        time.sleep(0.005)


def _stop(proc: subprocess.Popen, signum: int) -> tuple[float, str, str, list[int]]:
    """Send ``signum``; ``(seconds to exit, stdout, stderr, the children it had)``."""
    children = _children(proc.pid)
    t0 = time.monotonic()
    proc.send_signal(signum)
    try:
        out, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"still running 30 s after {signal.Signals(signum).name}:\n{err}")
    return time.monotonic() - t0, out, err, children


def _mdot(*args: str, **kwargs) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "mdot_live.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, **kwargs)


def _lines_until(proc: subprocess.Popen, needle: str) -> bool:
    line = proc.stdout.readline()
    return needle in line


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("moment", ["start-up", "opening", "dancing"])
def test_perform_on_the_simulator_stops_promptly_and_keeps_its_recording(moment, signum, tmp_path):
    from mdot_live.export.npz import load_npz

    record = tmp_path / "rec" / "perf.npz"
    proc = _mdot("perform", "--input", "demo", "--duration-s", "20", "--output", "sim", "--record", str(record),
                 "--no-video", "--quiet", "--realtime-priority", "0", "--style", "waltz")
    try:
        if moment == "start-up":
            _wait_for(lambda: _catches(proc.pid, signal.SIGTERM), proc, "SIGTERM handler")
        elif moment == "opening":  # the line printed just before the outputs open
            _wait_for(lambda: _lines_until(proc, "mdot perform: demo music"), proc, "start line")
        else:
            spill = record.with_name(record.name + ".frames")
            _wait_for(lambda: spill.exists() and spill.stat().st_size > 0, proc, "recorded poses")
        took, out, err, children = _stop(proc, signum)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "Traceback" not in err, err
    assert proc.returncode == 130, (out, err)
    assert "interrupted" in out + err
    assert took < EXIT_WITHIN_S, f"took {took:.2f} s to stop ({moment})"
    end = time.monotonic() + EXIT_WITHIN_S
    while any(_alive(c) for c in children) and time.monotonic() < end:
        time.sleep(0.01)
    assert not [c for c in children if _alive(c)], "child processes left running"
    left = sorted(p.name for p in record.parent.glob("*")) if record.parent.exists() else []
    assert not [n for n in left if n.endswith((".part", ".frames"))], left
    if moment == "dancing":
        motion = load_npz(record)
        assert motion.num_frames > 0 and np.isfinite(motion.rotations).all()
        assert record.with_suffix(".bvh").is_file()
    elif record.exists():  # an early stop may have recorded nothing; what is there loads
        load_npz(record)


@pytest.fixture
def op3_bus():
    """The op3's servos at rest on a pty, served (and inspectable) in this process."""
    from robot.profile import load_profile
    from sim.virtual_bus import VirtualBus
    from sim.serial_port import PtyBusServer

    profile = load_profile("op3")
    bus = VirtualBus.from_profile(profile, angles_rad=profile.rest_pose_rad(), realtime=True)
    with PtyBusServer(bus) as server:
        yield profile, bus, server.path


@pytest.mark.slow
@pytest.mark.parametrize("moment, signum", [("start-up", signal.SIGTERM), ("moving", signal.SIGINT),
                                            ("moving", signal.SIGTERM)],
                         ids=["start-up-SIGTERM", "moving-SIGINT", "moving-SIGTERM"])
def test_robot_pose_eases_back_to_rest_and_lets_go_on_a_stop(moment, signum, op3_bus):
    from robot.tables import Reg

    profile, bus, port = op3_bus
    rest = profile.to_ticks(profile.rest_pose_rad())
    goals = lambda: [s.get(Reg.GOAL_POSITION) for s in bus.servos]  # noqa: E731
    proc = _mdot("robot", "pose", "ZERO", "--port", port, "--speed", "15")
    try:
        if moment == "start-up":
            _wait_for(lambda: _catches(proc.pid, signal.SIGTERM), proc, "SIGTERM handler")
        else:
            start = goals()
            _wait_for(lambda: any(s.torque_on for s in bus.servos) and goals() != start and goals() != rest, proc,
                      "servos moving")
        took, out, err, _ = _stop(proc, signum)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "Traceback" not in err, err
    assert proc.returncode == 130, (out, err)
    assert took < EXIT_WITHIN_S, f"took {took:.2f} s to stop ({moment})"
    assert not any(s.torque_on for s in bus.servos), "torque left on"
    if moment == "moving":
        assert "eased to REST, torque off" in out
        assert goals() == rest  # eased all the way back before letting go
    present = np.array([s.get(Reg.PRESENT_POSITION) for s in bus.servos])
    assert np.abs(present - np.array(rest)).max() <= 20, "servos not at rest"


def test_a_stop_whose_interrupt_was_lost_still_ends_start_up(monkeypatch, tmp_path, capsys):
    """A signal whose KeyboardInterrupt a C callback swallowed (as llvmlite's did during start-up)
    leaves the stop event set: start-up checks it, and no show starts."""
    from mdot_live.core import shutdown
    from mdot_live.cli import main
    from mdot_live.dance.generator import Generator
    from mdot_live.live.performance import Performance

    load = Generator.load.__func__
    monkeypatch.setattr(Generator, "load", classmethod(lambda cls, *a, **k: (load(cls, *a, **k),
                                                                             shutdown.request(signal.SIGINT))[0]))
    monkeypatch.setattr(Performance, "run", lambda self: pytest.fail("the show started after a stop"))
    record = tmp_path / "p.npz"
    assert main(["perform", "--fast", "--output", "record", "--no-video", "--quiet", "--record", str(record)]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not record.exists() and not shutdown.requested()  # the event is cleared once the command ends


def test_a_stop_whose_interrupt_was_lost_still_ends_the_show(monkeypatch, tmp_path, capsys):
    """Mid-show, the event is checked after every block: the show ends there and keeps its recording."""
    from mdot_live.core import shutdown
    from mdot_live.cli import main
    from mdot_live.export.npz import load_npz
    from mdot_live.live.performance import Performance

    process, blocks = Performance._process, []

    def counted(self, *args, **kwargs):
        blocks.append(1)
        if len(blocks) == 50:  # 1 s of audio
            shutdown.request(signal.SIGTERM)
        return process(self, *args, **kwargs)

    monkeypatch.setattr(Performance, "_process", counted)
    record = tmp_path / "p.npz"
    rc = main(["perform", "--fast", "--duration-s", "10", "--output", "record", "--no-video", "--quiet",
               "--record", str(record)])
    assert rc == 130 and len(blocks) == 50
    assert "interrupted; outputs closed and recording written" in capsys.readouterr().out
    assert 0.9 < load_npz(record).duration_s < 1.5
