"""ProcessSink: a sink in a child process gets the newest pose; its errors and death reach the parent.

The child sinks below are module-level (the spawned child imports this module to build them); they
log what they did to a file, since they live in another process.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import numpy as np
import pytest

from mdot_live.core.errors import BusError, MdotError
from mdot_live.live.process_sink import ProcessSink

ROT = np.eye(3, dtype=np.float32)[None].repeat(24, 0)
TRANS = np.array([0.0, 0.9, 0.0], np.float32)


class LogSink:
    """Appends a JSON line per call to ``log``; ``hold`` (a file) blocks the first send until it is gone."""

    def __init__(self, log: str, hold: str | None = None, fail: str | None = None, exit_code: int | None = None,
                 open_hold: str | None = None):
        self.log, self.hold, self.fail, self.exit_code = log, hold, fail, exit_code
        self.open_hold = open_hold  # a file: open() waits while it exists (a slow start)

    def _write(self, **row) -> None:
        with open(self.log, "a") as fh:
            fh.write(json.dumps(row) + "\n")

    def open(self):
        if self.fail == "open":
            raise BusError("servo 7 does not answer")
        while self.open_hold and os.path.exists(self.open_hold):
            time.sleep(0.01)
        self._write(event="open", pid=os.getpid())
        return self

    def send(self, rotations, root_translation, time_s):
        while self.hold and os.path.exists(self.hold):
            time.sleep(0.01)
        if self.fail == "send":
            raise RuntimeError("physics exploded")
        if self.exit_code is not None:
            os._exit(self.exit_code)
        self._write(event="send", time_s=time_s, trace=float(np.trace(rotations[0])), y=float(root_translation[1]))

    def close(self):
        self._write(event="close")


def read_log(path):
    return [json.loads(line) for line in open(path)] if os.path.exists(path) else []


def test_the_child_gets_the_newest_pose_and_every_skip_is_counted(tmp_path):
    log, hold = str(tmp_path / "log"), tmp_path / "hold"
    hold.touch()
    sink = ProcessSink(LogSink, {"log": log, "hold": str(hold)}, name="test sink")
    with sink:
        assert sink.pid != os.getpid() and read_log(log)[0] == {"event": "open", "pid": sink.pid}
        for k in range(20):  # the child is stuck on the first pose meanwhile
            sink.send(ROT, TRANS, k / 50)
        hold.unlink()
    rows = read_log(log)
    sends = [r for r in rows if r["event"] == "send"]
    assert rows[-1] == {"event": "close"} and [r["event"] for r in rows].count("open") == 1
    assert sends[-1]["time_s"] == 19 / 50 and sends[-1]["trace"] == 3.0 and sends[-1]["y"] == pytest.approx(0.9)
    assert sink.sent == len(sends) < 20 and sink.sent + sink.skipped == 20
    sink.close()  # twice is fine


def test_an_error_in_the_child_is_raised_in_the_parent_naming_the_sink(tmp_path):
    with pytest.raises(BusError, match=r"simulator process \(pid \d+\): servo 7 does not answer"):
        ProcessSink(LogSink, {"log": str(tmp_path / "a"), "fail": "open"}, name="simulator").open()

    sink = ProcessSink(LogSink, {"log": str(tmp_path / "b"), "fail": "send"}, name="simulator").open()
    sink.send(ROT, TRANS, 0.0)
    with pytest.raises(MdotError, match=r"simulator process \(pid \d+\): RuntimeError: physics exploded") as info:
        for k in range(1, 500):  # the next send after the failure raises it
            sink.send(ROT, TRANS, k / 50)
            time.sleep(0.01)
    assert "Traceback" in "".join(info.value.__notes__)
    assert read_log(tmp_path / "b")[-1] == {"event": "close"}  # the child closed its sink
    sink.close()


def test_a_child_that_dies_is_an_error_with_its_exit_code(tmp_path):
    sink = ProcessSink(LogSink, {"log": str(tmp_path / "log"), "exit_code": 3}, name="simulator").open()
    sink.send(ROT, TRANS, 0.0)
    time.sleep(0.5)
    with pytest.raises(MdotError, match=r"simulator process \(pid \d+\) died \(exit code 3\)"):
        sink.close()


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_stop_signals_are_the_parents_and_close_still_closes_the_child(tmp_path, signum):
    # SIGINT: a terminal's Ctrl-C to the whole process group; SIGTERM: systemd, docker stop or
    # `kill -- -PGID`. Either must leave the child (a robot: servos torqued) to the parent's close.
    log = str(tmp_path / "log")
    sink = ProcessSink(ClockLogSink, {"log": log}, name="robot", clocked=True, ring_slots=16).open()
    sink.start_clock(time.perf_counter() + 0.05, 0.02)
    os.kill(sink.pid, signum)
    os.kill(sink.clock_pid, signum)
    time.sleep(0.2)
    sink.send(ROT, TRANS, 0.5)
    sink.close()
    rows = read_log(log)
    assert [r["event"] for r in rows] == ["open", "send", "close"] and rows[1]["time_s"] == 0.5


def test_the_simulator_runs_in_its_own_process_and_records_its_video(tmp_path):
    """The real pybullet simulator behind the process sink; its video file is finished on close."""
    pytest.importorskip("pybullet")
    from mdot_live.commands._sinks import open_sim_process

    video = tmp_path / "sim.gif"
    sink = open_sim_process(video_path=video, rate_hz=50.0, mode="stable")
    with sink:
        for k in range(25):
            sink.send(ROT, TRANS, k / 50)
            time.sleep(0.02)
    assert sink.sent > 0 and sink.sent + sink.skipped == 25
    assert video.is_file() and video.stat().st_size > 1000


class ClockLogSink(LogSink):
    """Logs the wall time (``time.perf_counter``, shared by all processes) of every send."""

    def send(self, rotations, root_translation, time_s):
        self._write(event="send", time_s=time_s, wall_s=time.perf_counter())


def test_a_clocked_sink_sends_each_queued_pose_at_its_time_never_early(tmp_path):
    log, period = str(tmp_path / "log"), 0.02
    sink = ProcessSink(ClockLogSink, {"log": log}, name="clocked sink", clocked=True, ring_slots=16)
    with sink:
        start = time.perf_counter() + 0.05
        sink.start_clock(start, period)
        for k in range(10):  # queued far ahead of their time (the whole lead at once)
            sink.send(ROT, TRANS, k * period)
    sends = [r for r in read_log(log) if r["event"] == "send"]
    assert [round(r["time_s"] / period) for r in sends] == list(range(10))  # in order, each once
    assert all(r["wall_s"] >= start + k * period for k, r in enumerate(sends))  # never before its time
    assert sink.due == 10 and sink.sent + sink.skipped + sink.late_ticks == 10 and sink.dry_ticks == 0
    assert sink.jitter_s.shape == (sink.sent,) and (sink.jitter_s >= 0).all()


class AheadLogSink(ClockLogSink):
    """Logs the look-ahead frames it is handed with each pose: (time, trace of the first rotation, root x)."""

    def send(self, rotations, root_translation, time_s, ahead=None):
        self._write(event="send", time_s=time_s, ahead=[[t, float(np.trace(r[0])), float(tr[0])] for r, tr, t in ahead])


def _frames(ticks, period):
    """Look-ahead frames whose content names their tick (rotation scaled by it, root x = tick)."""
    return [(ROT * (j + 1), np.array([j, 0.9, 0.0], np.float32), j * period) for j in ticks]


def test_the_look_ahead_poses_travel_with_each_pose_through_the_clock(tmp_path):
    log, period = str(tmp_path / "log"), 0.02
    sent = {0: range(1, 6), 1: [6], 2: [], 3: [7, 8], 4: [9]}  # as the control loop hands them (0.1 s: 5 ticks)
    sink = ProcessSink(AheadLogSink, {"log": log}, name="clocked sink", clocked=True, ring_slots=16,
                       look_ahead_s=0.1, rate_hz=50.0)
    with sink:
        assert sink.look_ahead_s == 0.1 and sink.ahead_capacity == 5
        sink.start_clock(time.perf_counter() + 0.05, period)
        for k, ticks in sent.items():
            sink.send(ROT, TRANS, k * period, ahead=_frames(ticks, period))
    sends = [r for r in read_log(log) if r["event"] == "send"]
    got = [round(r["time_s"] / period) for r in sends]  # a pose the child had no time for goes with its frames
    assert got == sorted(set(got)) and set(got) <= set(sent) and len(got) >= 3
    assert sink.sent + sink.skipped + sink.late_ticks == len(sent)
    for r in sends:
        want = list(sent[round(r["time_s"] / period)])
        assert [round(t / period) for t, _, _ in r["ahead"]] == want
        assert all(abs(t - j * period) < 1e-6 and tr == 3.0 * (j + 1) and x == j
                   for (t, tr, x), j in zip(r["ahead"], want))


def test_a_row_holds_only_the_look_ahead_it_was_sized_for():
    from mdot_live.core.errors import ConfigError
    from mdot_live.live.process_sink import pack_row, row_length, unpack_row

    row = np.zeros(row_length(2), np.float32)
    pack_row(row, ROT, TRANS, 10.0, _frames([501, 502], 0.02))
    rot, trans, ahead = unpack_row(row, 10.0)
    assert np.array_equal(rot, ROT) and np.array_equal(trans, TRANS)
    assert [(round(t / 0.02), float(tr[0])) for _, tr, t in ahead] == [(501, 501.0), (502, 502.0)]
    with pytest.raises(ConfigError, match="holds 2"):
        pack_row(row, ROT, TRANS, 10.0, _frames([501, 502, 503], 0.02))
    with pytest.raises(ConfigError, match="control rate"):
        ProcessSink(AheadLogSink, {"log": "x"}, look_ahead_s=0.5)


def test_a_clocked_sink_counts_ticks_not_queued_in_time_as_dry(tmp_path):
    log, period = str(tmp_path / "log"), 0.02
    sink = ProcessSink(ClockLogSink, {"log": log}, name="clocked sink", clocked=True, ring_slots=16)
    with sink:
        start = time.perf_counter() + 0.05
        sink.start_clock(start, period)
        for k in range(5):
            sink.send(ROT, TRANS, k * period)
        time.sleep(max(0.0, start + 10.5 * period - time.perf_counter()))  # ticks 5..10 pass unqueued
        for k in range(11, 15):
            sink.send(ROT, TRANS, k * period)
    ticks = [round(r["time_s"] / period) for r in read_log(log) if r["event"] == "send"]
    assert set(ticks) <= set(range(5)) | set(range(11, 15)) and ticks == sorted(ticks)
    assert sink.due == 15 and sink.sent + sink.skipped + sink.late_ticks + sink.dry_ticks == 15
    assert sink.dry_ticks + sink.late_ticks >= 6 and sink.underruns == sink.dry_ticks + sink.late_ticks
    dry = [k for k, kind, _ in sink.misses if kind == "dry"]  # the clock's log of what it missed, by tick
    assert len(dry) == sink.dry_ticks and set(dry) <= set(range(5, 11))


def test_a_clocked_sink_needs_its_clock_first(tmp_path):
    with ProcessSink(ClockLogSink, {"log": str(tmp_path / "log")}, name="clocked sink", clocked=True) as sink:
        with pytest.raises(RuntimeError, match="start_clock"):
            sink.send(ROT, TRANS, 0.0)
    with ProcessSink(ClockLogSink, {"log": str(tmp_path / "log2")}, name="plain sink") as plain:
        with pytest.raises(RuntimeError, match="not clocked"):
            plain.start_clock(time.perf_counter(), 0.02)


def test_a_live_process_stall_shorter_than_the_lead_costs_no_tick(tmp_path):
    """The control thread stalls 120 ms once (more than one 50 ms period late for the next tick);
    the poses queued 150 ms ahead still leave the clocked sink's process on time, while the thread's
    own record shows the stall."""
    from mdot_live.live.control_loop import ControlLoop
    from mdot_live.live.scheduler import Scheduler

    class StallingScheduler(Scheduler):
        calls = 0

        def pose_at(self, time_s):
            StallingScheduler.calls += 1
            if StallingScheduler.calls == 8:
                time.sleep(0.12)
            return super().pose_at(time_s)

    log = str(tmp_path / "log")
    sink = ProcessSink(ClockLogSink, {"log": log}, name="clocked sink", clocked=True)
    with sink:
        loop = ControlLoop(StallingScheduler(), [sink], rate_hz=20.0, lead_s=0.15)
        loop.start(time.perf_counter())
        time.sleep(1.0)
        loop.stop()
    assert loop.error is None and max(loop.stats.stalls_s) >= 0.05 and loop.stats.underruns == 0
    assert max(loop.stats.behind_s) >= 0.12  # the stalled pose was queued the whole stall late
    assert sink.dry_ticks == 0 and sink.sent >= 15
    sends = [r for r in read_log(log) if r["event"] == "send"]
    assert all(r["wall_s"] >= loop.start_wall_s + r["time_s"] - 1e-6 for r in sends)


def test_a_clocked_sinks_error_and_its_clocks_death_reach_the_parent(tmp_path):
    period = 0.02
    sink = ProcessSink(LogSink, {"log": str(tmp_path / "a"), "fail": "send"}, name="simulator", clocked=True).open()
    assert sink.clock_pid not in (None, sink.pid, os.getpid())
    sink.start_clock(time.perf_counter(), period)
    with pytest.raises(MdotError, match=r"simulator process \(pid \d+\): RuntimeError: physics exploded"):
        for k in range(1, 500):  # the clock hands the first due pose over; the next send raises
            sink.send(ROT, TRANS, k * period)
            time.sleep(period)
    assert read_log(tmp_path / "a")[-1] == {"event": "close"}
    sink.close()

    sink = ProcessSink(LogSink, {"log": str(tmp_path / "b")}, name="simulator", clocked=True).open()
    sink.start_clock(time.perf_counter(), period)
    os.kill(sink.clock_pid, signal.SIGKILL)
    time.sleep(0.5)
    with pytest.raises(MdotError, match=r"simulator clock process \(pid \d+\) died \(exit code -9\)"):
        sink.send(ROT, TRANS, 1.0)
    assert read_log(tmp_path / "b")[-1] == {"event": "close"}  # the sink's process was closed too


def test_ticks_after_the_control_loop_stopped_are_not_dry(tmp_path):
    from mdot_live.live.control_loop import ControlLoop
    from mdot_live.live.scheduler import Scheduler

    sink = ProcessSink(ClockLogSink, {"log": str(tmp_path / "log")}, name="clocked sink", clocked=True)
    with sink:
        loop = ControlLoop(Scheduler(), [sink], rate_hz=50.0, lead_s=0.04)
        loop.start(time.perf_counter())
        time.sleep(0.5)
        loop.stop()
        time.sleep(0.5)  # the sink stays open a while (another sink closing first, say)
    assert sink.dry_ticks == 0 and sink.due == sink.sent + sink.skipped + sink.late_ticks >= 20


class FakeTime:
    """A clock for :func:`run_clock` that only moves when it sleeps; ``at`` runs the parent's
    actions (queueing a pose, closing) once their time has come."""

    def __init__(self, actions):
        self.t = 0.0
        self.actions = sorted(actions, key=lambda a: a[0])

    def clock(self):
        return self.t

    def sleep(self, seconds):
        self.t += seconds
        while self.actions and self.actions[0][0] <= self.t + 1e-12:
            self.actions.pop(0)[1]()


class Handed:
    """The writer side: records which tick's pose was handed over, and when."""

    def __init__(self, fake, period):
        self.fake, self.period, self.sent = fake, period, []

    def send(self, row, time_s):
        self.sent.append((round(time_s / self.period), self.fake.t))


def run_fake_clock(queue_at, *, period=0.02, close_at, slots=16):
    """Run the clock loop in this process on a fake clock: tick ``k`` is queued at ``queue_at[k]``
    (seconds; ticks not in it never are), closing at ``close_at``. Returns (handed over (tick,
    time), counters, misses)."""
    from collections import deque

    from mdot_live.live.clock import CLOCK, CLOSING, FIRST, LAST, N_COUNTERS, run_clock

    poses = np.zeros((slots, 24 * 9 + 3), np.float32)
    tags = np.full(slots, -1, np.int64)
    times = np.zeros(slots)
    clock_values = np.array([0.0, period, 0.0])
    state = np.zeros(N_COUNTERS, np.int64)
    state[FIRST] = state[LAST] = -1

    def queue(k):
        def act():
            tags[k % slots] = -1
            poses[k % slots, -3:] = (0.0, 0.9, float(k))
            times[k % slots] = k * period
            tags[k % slots] = k
            state[LAST] = max(state[LAST], k)
            if state[FIRST] < 0:
                state[FIRST] = k
        return act

    def close():
        state[CLOSING] = 1

    fake = FakeTime([(t, queue(k)) for k, t in queue_at.items()] + [(close_at, close)])
    fake.sleep(0.0)  # what is queued at time 0
    state[CLOCK] = 1
    writer, jitter, misses = Handed(fake, period), deque(), deque()
    run_clock(writer, (poses, tags, times, clock_values), state, None, os.getppid(), jitter, misses,
              clock=fake.clock, sleep=fake.sleep)
    return writer.sent, state, list(misses)


def test_a_pose_queued_after_its_deadline_but_within_the_period_is_handed_over_late_not_dropped():
    from mdot_live.live.clock import DRY, DUE, LATE, SENT, TARDY

    period = 0.02
    queue_at = {k: 0.0 for k in range(5)}
    # The live process 12 ms behind the deadline of tick 5, then it catches up (in order, as it queues).
    queue_at.update({k: 5 * period + 0.012 for k in range(5, 10)})
    sent, state, misses = run_fake_clock(queue_at, period=period, close_at=9.5 * period)
    assert [k for k, _ in sent] == list(range(10))  # every tick reached the sink, in order
    assert abs(sent[5][1] - (5 * period + 0.012)) <= 0.001  # tick 5 as soon as it was queued
    assert all(t >= k * period - 1e-12 for k, t in sent)  # none early
    assert state[DRY] == 0 and state[LATE] == 0 and state[TARDY] == 1 and state[SENT] == 10
    assert state[DUE] == 10 and misses == []


def test_a_pose_not_queued_within_the_period_is_dry_and_the_clock_keeps_its_deadlines():
    from mdot_live.live.clock import DRY, DUE, SENT, TARDY

    period = 0.02
    queue_at = {k: 0.0 for k in range(5)}
    queue_at.update({5: 6 * period + 0.001, 6: 6 * period + 0.001})  # tick 5 came a period too late
    queue_at.update({k: 6 * period + 0.001 for k in range(7, 10)})
    sent, state, misses = run_fake_clock(queue_at, period=period, close_at=9.5 * period)
    assert [k for k, _ in sent] == [0, 1, 2, 3, 4, 6, 7, 8, 9]  # tick 5 lost, 6 handed over at once
    assert state[DRY] == 1 and state[DUE] == 10 and state[SENT] == 9 and state[TARDY] == 1
    assert [(k, kind) for k, kind, _ in misses] == [(5, "dry")]
    assert all(t <= k * period + 0.0015 for k, t in sent if k != 6) and sent[5][1] <= 6 * period + 0.0015


def test_the_clock_stops_waiting_for_a_pose_when_the_parent_closes():
    from mdot_live.live.clock import DRY, SENT

    period = 0.02
    sent, state, misses = run_fake_clock({k: 0.0 for k in range(3)}, period=period, close_at=3 * period + 0.005)
    assert [k for k, _ in sent] == [0, 1, 2] and state[SENT] == 3
    assert state[DRY] == 0 and misses == []  # closing is not an underrun


def queued_by_a_stalling_live_process(lead_s, period, n, stall_at_s, stall_s):
    """When each of ticks 0..n-1 is queued by a control thread that computes tick ``k`` at
    ``k * period - lead_s`` but does nothing for ``stall_s`` from ``stall_at_s`` (then queues, at
    once, every tick whose time has come)."""
    resume = stall_at_s + stall_s
    return {k: (resume if stall_at_s <= k * period - lead_s < resume else max(k * period - lead_s, 0.0))
            for k in range(n)}


@pytest.mark.parametrize("lead_s, stall_s, tardy, dry", [
    (0.04, 0.0574, True, False),   # the fifth round's 120-s stalls (42-57 ms) with the old 40 ms lead
    (0.04, 0.0611, True, True),    # a 61 ms stall (sixth round's soak): a tick lost
    (None, 0.0574, False, False),  # the default lead hides both
    (None, 0.0611, False, False),
    (None, 0.0900, True, False),   # past the default lead, within its period of grace: late, not lost
])
def test_the_queue_lead_decides_which_live_process_stalls_a_servo_sees(lead_s, stall_s, tardy, dry):
    from mdot_live.live.clock import DRY, LATE, SENT, TARDY
    from mdot_live.live.performance import PerformanceConfig

    period, n = 0.02, 20
    lead = PerformanceConfig().queue_lead_s if lead_s is None else lead_s
    # The worst moment: the stall begins as tick 6 is to be computed, so tick 6 waits the whole stall.
    queue_at = queued_by_a_stalling_live_process(lead, period, n, stall_at_s=6 * period - lead, stall_s=stall_s)
    sent, state, misses = run_fake_clock(queue_at, period=period, close_at=(n - 0.5) * period)
    assert state[LATE] == 0 and (state[TARDY] > 0) == tardy and (state[DRY] > 0) == dry
    assert state[SENT] + state[DRY] == n and [k for k, _ in sent] == sorted(k for k, _ in sent)
    assert all(t <= k * period + 1e-9 for k, t in sent) == (not tardy)  # every pose at its deadline


def test_an_open_interrupted_by_a_stop_kills_a_simulator_and_finishes_a_robot(tmp_path):
    """open_unless: a stop during a slow open kills the half-started processes of a sink without
    hardware at once; a robot's open is finished so that it can be closed the safe way."""
    import multiprocessing as mp

    hold = tmp_path / "hold"
    hold.touch()
    sim = ProcessSink(LogSink, {"log": str(tmp_path / "sim"), "open_hold": str(hold)}, name="simulator")
    stop = threading.Event()
    threading.Timer(0.5, stop.set).start()  # the stop comes while the child waits in open()
    assert sim.open_unless(stop.is_set) is False
    assert sim.pid is None or sim.pid not in {c.pid for c in mp.active_children()}
    assert not any(r["event"] == "open" for r in read_log(tmp_path / "sim"))

    robot = ProcessSink(LogSink, {"log": str(tmp_path / "robot"), "open_hold": str(hold)}, name="robot",
                        holds_hardware=True)
    threading.Timer(0.5, hold.unlink).start()  # the robot's open completes only later
    assert robot.open_unless(lambda: True) is True  # stopped from the start, and still opened
    robot.close()
    assert [r["event"] for r in read_log(tmp_path / "robot")] == ["open", "close"]
    with pytest.raises(BusError, match="servo 7 does not answer"):  # an error while opening is raised
        ProcessSink(LogSink, {"log": str(tmp_path / "bad"), "fail": "open"}, name="simulator").open_unless(
            lambda: False)
