"""The live look-ahead: the control loop hands a sink that asks the scheduler's predictions of the
coming ticks, each once; the sink's buffer turns them into the contiguous list the robot's dance
mode takes. All on explicit tick times (``run_until``), no clock."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from mdot_live.core import rotations as R
from mdot_live.core.skeleton import JOINT_INDEX
from mdot_live.live.control_loop import ControlLoop
from mdot_live.live.scheduler import POSES_PER_BEAT, Scheduler
from mdot_live.live.sinks import BackgroundSink, LookAheadBuffer, look_ahead_ticks

RATE_HZ = 50.0


def beat_poses(j: int) -> tuple[np.ndarray, np.ndarray]:
    u = j + np.arange(POSES_PER_BEAT) / POSES_PER_BEAT
    swing = np.cos(np.pi * u) + 0.1 * np.cos(2 * np.pi * u)
    aa = np.zeros((POSES_PER_BEAT, 24, 3))
    aa[:, JOINT_INDEX["left_shoulder"], 2] = -0.2 + swing
    aa[:, JOINT_INDEX["left_knee"], 0] = 0.3 * swing
    trans = np.tile([0.0, 0.9, 0.0], (POSES_PER_BEAT, 1))
    trans[:, 0] = 0.1 * swing
    return R.axis_angle_to_matrix(aa).astype(np.float32), trans.astype(np.float32)


def push(s: Scheduler, j: int, beat_s: float, now_s: float, interval_s: float = 0.5) -> None:
    rot, trans = beat_poses(j)
    s.push(beat_time_s=beat_s, interval_s=interval_s, rotations=rot, root_translation=trans, now_s=now_s)


class PlainSink:
    """No look-ahead: ``send`` takes the three arguments only (an ``ahead=`` would be a TypeError)."""

    def __init__(self):
        self.poses = {}

    def send(self, rotations, root_translation, time_s):
        self.poses[round(time_s * RATE_HZ)] = (rotations.copy(), root_translation.copy())


class AskingSink(PlainSink):
    def __init__(self, look_ahead_s: float):
        super().__init__()
        self.look_ahead_s = look_ahead_s
        self.ahead: dict[int, list] = {}  # tick -> [(predicted tick, rotations, root), ...]

    def send(self, rotations, root_translation, time_s, ahead=None):
        super().send(rotations, root_translation, time_s)
        self.ahead[round(time_s * RATE_HZ)] = [(round(t * RATE_HZ), r.copy(), tr.copy()) for r, tr, t in ahead]


def test_a_sink_that_asks_gets_the_pose_predicted_for_tick_k_plus_n_and_one_that_does_not_is_called_as_before():
    s = Scheduler()
    for j in range(8):  # the whole dance is known from the start
        push(s, j, 0.5 * j, now_s=0.0)
    asking, plain = AskingSink(0.5), PlainSink()
    loop = ControlLoop(s, [plain, asking], rate_hz=RATE_HZ)
    loop.run_until(3.0)
    n = look_ahead_ticks(0.5, RATE_HZ)
    assert n == 25
    assert [t for t, _, _ in asking.ahead[0]] == list(range(1, n + 1))  # the first tick: all it can see
    for k in range(1, 150):
        assert [t for t, _, _ in asking.ahead[k]] == [k + n]  # then one a tick: k + round(0.5 * rate)
    for k, frames in asking.ahead.items():  # nothing was pushed since: exactly what was then played
        for t, rot, trans in frames:
            if t in asking.poses:
                assert np.array_equal(rot, asking.poses[t][0]) and np.array_equal(trans, asking.poses[t][1])
    assert sorted(plain.poses) == sorted(asking.poses) == list(range(151))


def test_each_coming_tick_reaches_each_sink_once_and_only_where_the_content_reaches():
    """Beats pushed 80 ms before playback reaches them, as live: each tick is predicted once, in
    order, within each sink's own look-ahead, never past the announced key poses."""
    s = Scheduler()
    near, far = AskingSink(0.1), AskingSink(0.5)
    loop = ControlLoop(s, [near, far], rate_hz=RATE_HZ)
    beats = 1.0 + 0.5 * np.arange(12)
    j = 0
    for k in range(int(7.0 * RATE_HZ)):
        t = k / RATE_HZ
        while j < len(beats) and beats[j] - 0.08 <= t + 1e-9:
            push(s, j, beats[j], now_s=t)
            j += 1
        loop.run_until(t)
    for sink, n in ((near, 5), (far, 25)):
        ticks = [(k, t) for k, frames in sorted(sink.ahead.items()) for t, _, _ in frames]
        got = [t for _, t in ticks]
        assert got == sorted(set(got)) and all(k < t <= k + n for k, t in ticks)
        reach = [max([t for t, _, _ in frames], default=0) - k for k, frames in sink.ahead.items()]
        assert max(reach) == n
    # the far sink's look-ahead is limited by the announced beats: short just before each push
    lengths = []
    buf = LookAheadBuffer(RATE_HZ, 0.5)
    for k in sorted(far.ahead):
        buf.add([(r, tr, t / RATE_HZ) for t, r, tr in far.ahead[k]])
        lengths.append(len(buf.preview(k / RATE_HZ, *far.poses[k])))
    dancing = np.array(lengths[int(1.5 * RATE_HZ):int(6.0 * RATE_HZ)])
    assert dancing.min() <= 2 and np.median(dancing) > 10 and dancing.max() == 25
    # and what was predicted is what was played, up to the re-timing of a beat pushed later
    errs = [np.abs(r - far.poses[t][0]).max() for frames in far.ahead.values() for t, r, _ in frames if t in far.poses]
    assert len(errs) > 200 and np.percentile(errs, 50) < 1e-6 and max(errs) < 0.05


def test_idle_before_the_first_beat_predicts_nothing():
    asking = AskingSink(0.5)
    loop = ControlLoop(Scheduler(), [asking], rate_hz=RATE_HZ)
    loop.run_until(1.0)
    assert all(frames == [] for frames in asking.ahead.values())


def test_the_buffer_gives_the_coming_ticks_contiguously_and_fills_a_gap_with_the_nearest_frame():
    buf = LookAheadBuffer(RATE_HZ, 0.1)  # 5 ticks
    frame = {j: (np.full((24, 3, 3), j, np.float32), np.full(3, j, np.float32)) for j in range(20)}
    now = frame[1]

    def add(*ticks):
        buf.add([(frame[j][0], frame[j][1], j / RATE_HZ) for j in ticks])

    def ids(preview):
        return [int(rot[0, 0, 0]) for rot, _ in preview]

    assert buf.preview(1 / RATE_HZ, *now) == []  # nothing known: nothing ahead
    add(2, 3, 5, 9)  # 4 lost with a skipped pose; 9 beyond the look-ahead for now
    assert ids(buf.preview(1 / RATE_HZ, *now)) == [2, 3, 3, 5]  # a tie takes the earlier one
    buf = LookAheadBuffer(RATE_HZ, 0.1)
    add(4)
    assert ids(buf.preview(1 / RATE_HZ, *now)) == [1, 4, 4]  # the present pose is the nearest to tick 2
    add(5, 6, 7, 8)
    assert ids(buf.preview(3 / RATE_HZ, *frame[3])) == [4, 5, 6, 7, 8]
    assert ids(buf.preview(4 / RATE_HZ, *frame[4])) == [5, 6, 7, 8]  # ticks up to the present are dropped
    assert sorted(buf._frames) == [5, 6, 7, 8]


def test_a_background_sink_keeps_the_look_ahead_of_the_poses_it_had_no_time_for():
    gate = threading.Event()

    class Slow(AskingSink):
        def open(self):
            return self

        def close(self):
            pass

        def send(self, rotations, root_translation, time_s, ahead=None):
            gate.wait(5.0)
            super().send(rotations, root_translation, time_s, ahead)

    inner = Slow(0.5)
    bg = BackgroundSink(inner)
    assert bg.look_ahead_s == 0.5 and BackgroundSink(PlainSink()).look_ahead_s == 0.0
    rot, trans = np.eye(3, dtype=np.float32)[None].repeat(24, 0), np.zeros(3, np.float32)
    with bg:
        for k in range(10):  # the inner sink is stuck on the first pose meanwhile
            bg.send(rot, trans, k / RATE_HZ, ahead=[(rot, trans, (k + 25) / RATE_HZ)])
        gate.set()
    got = sorted(t for frames in inner.ahead.values() for t, _, _ in frames)
    assert got == list(range(25, 35)) and bg.sent + bg.skipped == 10


class FakeDriver:
    control_rate_hz = RATE_HZ
    imu = None

    def write_goals(self, angles):
        return angles


@pytest.mark.parametrize("mode, asks", [("dance", True), ("stable", False)])
def test_the_robot_sink_asks_only_in_dance_mode_and_passes_the_look_ahead_as_the_preview(mode, asks):
    from robot.retarget import PREVIEW_S
    from robot.sink import RobotSink

    sink = RobotSink("op3", mode=mode, control_rate_hz=RATE_HZ, driver=FakeDriver())
    assert sink.look_ahead_s == (PREVIEW_S if asks else 0.0)
    seen = []
    sink.retargeter.retarget = lambda rot, root, preview, imu, ticks=1: seen.append(preview) or np.zeros(3)
    rot, trans = beat_poses(0)
    sink.send(rot[0], trans[0], 0.0, ahead=[(rot[j], trans[j], j / RATE_HZ) for j in range(1, 4)])
    sink.send(rot[1], trans[1], 1 / RATE_HZ, ahead=[(rot[j], trans[j], j / RATE_HZ) for j in range(4, 6)])
    if asks:
        assert [len(p) for p in seen] == [3, 4]
        assert all(np.array_equal(r, rot[j]) for (r, _), j in zip(seen[1], range(2, 6)))
    else:
        assert seen == [None, None]
