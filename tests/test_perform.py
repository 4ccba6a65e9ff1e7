"""The ``mdot demo``, ``mdot perform`` and ``mdot devices`` commands, end to end on short inputs."""

from __future__ import annotations

import re
import sys

import numpy as np
import pytest
import soundfile as sf

from mdot_live.dance import generator as generator_module
from mdot_live.cli import main
from mdot_live.export.npz import load_npz
from mdot_live.audio.synth import synth_music
from test_audio_in import fake_sounddevice
from test_stream import FakeGenerator

SR = 24000


@pytest.fixture
def fake_generator(monkeypatch):
    """``Generator.load`` returns the contract-shaped stand-in (no trained checkpoint needed)."""
    monkeypatch.setattr(generator_module.Generator, "load", classmethod(lambda cls, path=None: FakeGenerator()))


@pytest.fixture
def song(tmp_path):
    m = synth_music(bpm=120.0, meter=4, duration_s=6.0, sr=44100, start_s=0.5)
    path = tmp_path / "song.wav"
    sf.write(path, np.stack([m.y, m.y], axis=1), 44100)
    return path


def test_demo_is_perform_on_its_defaults_and_renders_a_video(tmp_path, capsys):
    """``make demo``: demo music, shipped checkpoint, simulator, recording and video (here --fast, 3 s)."""
    rec = tmp_path / "demo" / "performance.npz"
    assert main(["demo", "--fast", "--duration-s", "3", "--record", str(rec), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "demo music (cha-cha) -> sim (fast)" in out and "mdot_default.pt" in out
    motion = load_npz(rec)
    assert abs(motion.num_frames / motion.fps - 3.0) <= 1 / 50 + 1e-9
    assert rec.with_suffix(".bvh").is_file() and (tmp_path / "demo" / "performance_music.wav").is_file()
    video = rec.with_suffix(".mp4")
    assert video.is_file() and video.stat().st_size > 10_000


def perform_args(song, out, *extra):
    return ["perform", "--input", str(song), "--fast", "--output", "record", "--record", str(out),
            "--no-video", "--tracker", "onset", "--quiet", "--style", "cha-cha", *extra]


def test_perform_records_a_file_for_its_whole_duration_deterministically(fake_generator, song, tmp_path, capsys):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    assert main(perform_args(song, a)) == 0
    assert main(perform_args(song, b)) == 0
    out = capsys.readouterr().out
    assert "beats danced" in out and "model step" in out
    ma, mb = load_npz(a), load_npz(b)
    assert ma.fps == 50.0 and abs(ma.num_frames / ma.fps - 6.0) <= 1 / 50
    np.testing.assert_array_equal(ma.rotations, mb.rotations)
    assert np.ptp(ma.root_translation[:, 0]) > 0.01  # it danced, not only idled
    assert a.with_suffix(".bvh").read_text().startswith("HIERARCHY")


def test_perform_without_beat_lock_or_beat_grid_runs(fake_generator, song, tmp_path):
    assert main(perform_args(song, tmp_path / "c.npz", "--no-beat-lock", "--rate", "100", "--beat-grid", "0")) == 0
    assert load_npz(tmp_path / "c.npz").fps == 100.0


def test_unreadable_file_is_a_clear_error(fake_generator, tmp_path, capsys):
    bad = tmp_path / "noise.mp3"
    bad.write_bytes(b"\x00\x01 definitely not an mp3")
    assert main(perform_args(bad, tmp_path / "x.npz")) == 1
    assert "noise.mp3" in capsys.readouterr().err


def test_missing_and_busy_microphones_are_clear_errors(fake_generator, monkeypatch, tmp_path, capsys):
    args = ["perform", "--input", "mic", "--output", "record", "--record", str(tmp_path / "m.npz"),
            "--no-video", "--quiet", "--tracker", "onset", "--style", "rumba"]
    monkeypatch.setitem(sys.modules, "sounddevice", fake_sounddevice())
    assert main(args + ["--device", "7"]) == 1
    assert "no audio input device 7" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "sounddevice", fake_sounddevice(busy=True))
    assert main(args + ["--device", "0"]) == 1
    assert "busy" in capsys.readouterr().err


@pytest.mark.parametrize("extra,message", [(["--rate", "500"], "--rate"),
                                           (["--no-record"], "conflicts"),
                                           (["--tempo-bpm", "0"], "--tempo-bpm must be above 0, got 0"),
                                           (["--tempo-bpm", "-90"], "--tempo-bpm must be above 0"),
                                           (["--duration-s", "0"], "--duration-s must be above 0 s"),
                                           (["--duration-s", "-1"], "--duration-s must be above 0 s"),
                                           (["--beat-grid", "-2"], "beat_grid -2 must be 0 (off)")])
def test_bad_options_are_refused(fake_generator, song, tmp_path, capsys, extra, message):
    assert main(perform_args(song, tmp_path / "y.npz", *extra)) == 1
    assert message in capsys.readouterr().err


def test_devices_lists_inputs_and_outputs(monkeypatch, capsys):
    sd = fake_sounddevice()
    sd.default = type("Default", (), {"device": [0, -1]})()
    monkeypatch.setitem(sys.modules, "sounddevice", sd)
    assert main(["devices"]) == 0
    out = capsys.readouterr().out
    assert "Fake Mic" in out and "in 2ch" in out and "44100 Hz" in out


def test_devices_without_portaudio_says_so(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "sounddevice", None)
    assert main(["devices"]) == 1
    assert "PortAudio" in capsys.readouterr().err


def test_perform_with_the_shipped_checkpoint_drives_the_simulator(song, tmp_path, capsys):
    """The real generator and simulator: the product path, deterministic with --fast."""
    a = tmp_path / "real.npz"
    args = ["perform", "--input", str(song), "--fast", "--output", "sim", "--record", str(a), "--no-video",
            "--tracker", "onset", "--quiet", "--style", "cha-cha"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "sim (fast)" in out and "beats danced" in out
    motion = load_npz(a)
    assert abs(motion.num_frames / motion.fps - 6.0) <= 1 / 50
    assert np.isfinite(motion.rotations).all()


def _record_process_sinks(monkeypatch) -> list:
    """A list that collects every ProcessSink the command makes."""
    from mdot_live.live import process_sink

    made = []
    real = process_sink.ProcessSink.__init__

    def spy(self, *a, **k):
        real(self, *a, **k)
        made.append(self)

    monkeypatch.setattr(process_sink.ProcessSink, "__init__", spy)
    return made


def test_perform_in_real_time_drives_the_simulator_in_its_own_process(fake_generator, tmp_path, capsys, monkeypatch):
    """Paced demo music: the simulator runs in a child process on its own clock and takes (nearly)
    every pose."""
    made = _record_process_sinks(monkeypatch)
    monkeypatch.setitem(sys.modules, "sounddevice", None)  # no music played out loud
    rec = tmp_path / "rt.npz"
    assert main(["perform", "--duration-s", "2", "--record", str(rec), "--no-video", "--quiet",
                 "--tracker", "onset"]) == 0
    assert "-> sim;" in capsys.readouterr().out
    (sim,) = made
    assert sim.name == "simulator" and sim.clocked and sim.pid is not None and sim.sent > 50
    assert sim.sent + sim.skipped >= 95  # 2 s at 50 Hz, the ticks before the loop started aside
    assert sim.sent + sim.skipped + sim.underruns == sim.due  # every tick due is accounted for once
    assert abs(load_npz(rec).num_frames / 50.0 - 2.0) <= 0.1


def test_perform_in_real_time_drives_the_robot_from_its_own_process(fake_generator, tmp_path, capsys, monkeypatch):
    """``--output robot`` over a virtual Dynamixel bus (``mdot sim-bus`` on a pty, its own process):
    the robot sink runs in a child process on its own clock, opened, fed every tick and closed."""
    import subprocess

    made = _record_process_sinks(monkeypatch)
    monkeypatch.setitem(sys.modules, "sounddevice", None)
    bus = subprocess.Popen([sys.executable, "-m", "mdot_live.cli", "sim-bus", "--profile", "op3", "--seconds", "60"],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        port = bus.stdout.readline().strip()
        assert port.startswith("/dev/")
        assert main(["perform", "--duration-s", "2", "--output", "robot", "--port", port, "--no-record", "--quiet",
                     "--tracker", "onset"]) == 0
    finally:
        bus.terminate()
        bus.wait(timeout=10)
    assert "-> robot;" in capsys.readouterr().out
    (robot,) = made
    assert robot.name == "robot" and robot.clocked and robot.sent > 50
    assert robot.sent + robot.skipped + robot.underruns == robot.due >= 95


def test_perform_names_the_robot_process_when_its_port_fails(fake_generator, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "sounddevice", None)
    assert main(["perform", "--duration-s", "1", "--output", "robot", "--port", "/dev/nonexistent-mdot",
                 "--no-record", "--quiet", "--tracker", "onset"]) != 0
    assert re.search(r"robot process \(pid \d+\): cannot open /dev/nonexistent-mdot", capsys.readouterr().err)


def test_clock_priority_real_time_by_default_where_allowed_and_said_when_not(monkeypatch, capsys):
    from mdot_live.live import control_loop
    from mdot_live.commands.perform import choose_priority
    from mdot_live.core.errors import ConfigError

    monkeypatch.setattr(control_loop, "realtime_refusal", lambda p: None)
    assert choose_priority(None, realtime=True) == control_loop.DEFAULT_REALTIME_PRIORITY
    assert choose_priority(20, realtime=True) == 20
    assert choose_priority(0, realtime=True) is None and choose_priority(None, realtime=False) is None
    assert capsys.readouterr().out == ""
    monkeypatch.setattr(control_loop, "realtime_refusal", lambda p: "PermissionError: [Errno 1] Operation not permitted")
    assert choose_priority(None, realtime=True) is None
    assert "refused here (PermissionError" in capsys.readouterr().out  # said, not silent
    with pytest.raises(ConfigError, match="--realtime-priority 20: SCHED_FIFO refused"):
        choose_priority(20, realtime=True)
    with pytest.raises(ConfigError, match="0..99"):
        choose_priority(120, realtime=True)
    asked = []  # the clocks run one above the control thread: that is the priority tried
    monkeypatch.setattr(control_loop, "realtime_refusal", lambda p: asked.append(p))
    assert choose_priority(None, realtime=True) == 50 and choose_priority(99, realtime=True) == 99
    assert asked == [51, 99]


def test_the_clocks_run_one_real_time_priority_above_the_control_thread():
    from mdot_live.live.control_loop import ControlLoop, clock_priority
    from mdot_live.live.scheduler import Scheduler

    assert clock_priority(None) is None and clock_priority(50) == 51 and clock_priority(99) == 99

    class ClockedSink:
        clocked = True

        def start_clock(self, start_wall_s, period_s, realtime_priority=None):
            self.priority = realtime_priority
            raise RuntimeError("stop here")  # the loop's own thread never starts

    sink = ClockedSink()
    loop = ControlLoop(Scheduler(), [sink], rate_hz=50.0, realtime_priority=40, lead_s=0.04)
    with pytest.raises(RuntimeError, match="stop here"):
        loop.start(0.0)
    assert sink.priority == 41 and not loop.running


def test_realtime_refusal_tries_on_a_thread_of_its_own():
    import os

    from mdot_live.live.control_loop import realtime_refusal

    assert "Invalid argument" in realtime_refusal(0)  # SCHED_FIFO has no priority 0
    before = os.sched_getscheduler(0)
    realtime_refusal(10)  # allowed or not, the calling thread keeps its policy
    assert os.sched_getscheduler(0) == before


def test_the_summary_of_a_silent_performance_has_no_dangling_parts():
    import types

    from mdot_live.commands.perform import summary

    silent = types.SimpleNamespace(latency_ms=lambda: np.zeros(0), step_ms=[], jitter_p50_ms=0.1, jitter_p99_ms=0.2,
                                   duration_s=5.0, style=None, style_note="", beats=[], ticks=250, underruns=0,
                                   dropped_blocks=0, overflows=0)
    lines = summary(silent).splitlines()
    assert lines[1].strip() == "no beat reached the output"
    danced = types.SimpleNamespace(**{**vars(silent), "latency_ms": lambda: np.array([1.0, 3.0]), "step_ms": [2.0, 4.0]})
    assert "; model step p50 3.00 ms" in summary(danced).splitlines()[1]
