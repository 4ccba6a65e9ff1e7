"""The live pipeline end to end on synthetic sources, as fast as possible (``fast=True``).

The generator here is a small stand-in with the contract's shapes (10 poses per beat, music
``(10, dim)`` in), so these tests exercise features, tracker, scheduler, control loop and sinks
without a trained checkpoint.
"""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from mdot_live.core import rotations as R
from mdot_live.audio.sources import ArraySource, file_source
from mdot_live.beats.tracker import OnlineBeatTracker
from mdot_live.live.control_loop import ControlLoop
from mdot_live.core.errors import ConfigError
from mdot_live.audio.features import FeatureConfig
from mdot_live.export.npz import load_npz
from mdot_live.live.scheduler import Scheduler
from mdot_live.live.recorder import Recorder
from mdot_live.core.skeleton import JOINT_INDEX
from mdot_live.live.performance import FeatureHistory, Performance, PerformanceConfig
from mdot_live.audio.synth import synth_music

SR = 24000
RATE_HZ = 50.0


class FakeBeat:
    def __init__(self, rotations, root_translation):
        self.rotations, self.root_translation = rotations, root_translation
        self.positions = None  # the scheduler computes them


class FakeGenerator:
    """Contract-shaped stand-in: a sway whose size follows the music's onset strength."""

    styles = ["waltz", "tango", "cha-cha", "rumba"]

    def __init__(self) -> None:
        self.feature_config = FeatureConfig()
        self.source = "<fake>"
        rot = np.repeat(np.eye(3)[None, None], 24, axis=1).repeat(2, axis=0)
        trans = np.tile([0.0, 0.9, 0.0], (2, 1))
        self.seed_poses = {s: (rot, trans) for s in self.styles}
        self.calls: list[tuple[np.ndarray, float]] = []

    def start_pose(self, style: str, seed: int = 0):
        rot, trans = self.seed_poses[style]
        k = int(np.random.default_rng(seed).integers(rot.shape[0]))
        return rot[k], trans[k]

    def init(self, style: str, seed: int = 0) -> dict:
        return {"style": style, "seed": seed, "beats": 0}

    def restyle(self, state: dict, style: str) -> dict:
        return {**state, "style": style}

    def step(self, state: dict, music: np.ndarray, interval_s: float):
        assert music.shape == (10, self.feature_config.dim) and np.isfinite(music).all()
        self.calls.append((music.copy(), interval_s))
        j = state["beats"]
        size = 0.6 + 0.2 * np.tanh(float(music[:, -1].mean()))
        u = j + np.arange(10) / 10
        swing = size * (np.cos(np.pi * u) + 0.1 * np.cos(2 * np.pi * u))
        aa = np.zeros((10, 24, 3))
        aa[:, JOINT_INDEX["left_shoulder"], 2] = -0.5 + swing
        aa[:, JOINT_INDEX["right_shoulder"], 2] = 0.5 + swing
        aa[:, JOINT_INDEX["pelvis"], 2] = 0.2 * swing
        trans = np.tile([0.0, 0.9, 0.0], (10, 1))
        trans[:, 0] = 0.05 * swing
        beat = FakeBeat(R.axis_angle_to_matrix(aa).astype(np.float32), trans.astype(np.float32))
        return beat, {**state, "beats": j + 1}


class ListSink:
    """Keeps every pose; counts open/close."""

    def __init__(self, fail_after: int | None = None, interrupt_after: int | None = None) -> None:
        self.poses, self.opened, self.closed = [], 0, 0
        self.fail_after, self.interrupt_after = fail_after, interrupt_after

    def open(self):
        self.opened += 1
        return self

    def close(self):
        self.closed += 1

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()

    def send(self, rotations, root_translation, time_s):
        if self.fail_after is not None and len(self.poses) >= self.fail_after:
            raise RuntimeError("sink broke")
        if self.interrupt_after is not None and len(self.poses) >= self.interrupt_after:
            raise KeyboardInterrupt
        self.poses.append((time_s, rotations.copy(), root_translation.copy()))


def tracker() -> OnlineBeatTracker:
    return OnlineBeatTracker(FeatureConfig(), activation="onset", lead_frames=6)


def perform(y, *, sinks=None, seed=0, beat_lock=True, style="cha-cha", source=None):
    gen = FakeGenerator()
    sink = ListSink()
    src = source if source is not None else ArraySource(y, sr=SR, fast=True)
    perf = Performance(src, gen, [sink] + list(sinks or []), tracker=tracker(),
                       config=PerformanceConfig(style=style, seed=seed, beat_lock=beat_lock))
    report = perf.run()
    return report, sink, gen


def music(bpm=120.0, duration_s=10.0, meter=4, seed=0):
    return synth_music(bpm=bpm, meter=meter, duration_s=duration_s, sr=SR, seed=seed, start_s=0.5)


def test_a_song_is_danced_deterministically_for_its_whole_duration():
    m = music(duration_s=10.0)
    r1, s1, g1 = perform(m.y)
    r2, s2, _ = perform(m.y)
    assert len(r1.beats) >= 12 and len(g1.calls) == len(r1.beats)
    assert [b.time_s for b in r1.beats] == [b.time_s for b in r2.beats]
    np.testing.assert_array_equal(np.stack([p[1] for p in s1.poses]), np.stack([p[1] for p in s2.poses]))
    duration = len(m.y) / SR
    assert abs(len(s1.poses) / RATE_HZ - duration) <= 1.0 / RATE_HZ
    times = np.array([p[0] for p in s1.poses])
    np.testing.assert_allclose(np.diff(times), 1.0 / RATE_HZ)
    assert r1.dropped_blocks == 0 and r1.underruns == 0
    # every beat's pose left the loop, no earlier than the tracker announced it
    assert all(b.pose_s is not None and b.pose_s >= b.emitted_s - 1e-9 for b in r1.beats[1:-1])


def test_the_generator_hears_only_the_music_up_to_each_announcement():
    m = music(duration_s=6.0)
    silent_tail = m.y.copy()
    cut = int(4.0 * SR)
    silent_tail[cut:] = 0.0
    r_full, _, g_full = perform(m.y)
    r_cut, _, g_cut = perform(silent_tail)
    for b, (a, _), (c, _) in zip(r_full.beats, g_full.calls, g_cut.calls):
        if b.block_end_s <= 4.0:  # announced before the audio differs: identical input
            np.testing.assert_array_equal(a, c)


def test_silence_is_idle_and_keeps_the_clock():
    y = np.zeros(5 * SR, dtype=np.float32)
    report, sink, gen = perform(y)
    assert report.beats == [] and gen.calls == []
    assert abs(len(sink.poses) / RATE_HZ - 5.0) <= 1.0 / RATE_HZ
    assert report.style is None


def test_white_noise_does_not_crash_and_keeps_the_clock(rng):
    y = (0.3 * rng.standard_normal(6 * SR)).astype(np.float32)
    report, sink, _ = perform(y)
    assert abs(len(sink.poses) / RATE_HZ - 6.0) <= 1.0 / RATE_HZ
    assert all(np.isfinite(p[1]).all() for p in sink.poses)


def test_a_two_second_gap_idles_and_the_dance_picks_up_within_two_beats():
    a, b = music(duration_s=8.0), music(duration_s=8.0, seed=1)
    y = np.concatenate([a.y, np.zeros(2 * SR, np.float32), b.y])
    gen = FakeGenerator()
    src = ArraySource(y, sr=SR, fast=True)
    perf = Performance(src, gen, [], tracker=tracker(), config=PerformanceConfig(style="cha-cha"))
    w = []
    original = perf.scheduler.pose_at
    perf.scheduler.pose_at = lambda t: (lambda p: (w.append((t, p.dance_weight)), p)[1])(original(t))
    report = perf.run()
    t, weight = np.array(w).T
    gap = (t > 8.0) & (t < 10.0)
    assert weight[gap].min() == 0.0  # idle during the gap
    resumed = [bt for bt in report.beats if bt.emitted_s > 10.0]
    assert resumed, "no beat after the gap"
    first = resumed[0]
    k = np.searchsorted(t, first.time_s + 2 * first.interval_s)
    assert weight[k] == 1.0


def test_a_tempo_jump_from_90_to_130_bpm_is_followed():
    m = synth_music(bpm=[(0.0, 90.0), (8.0, 130.0)], meter=4, duration_s=16.0, sr=SR, start_s=0.5)
    report, sink, _ = perform(m.y)
    late = [b for b in report.beats if b.emitted_s > 8.0 + 4 * 60 / 130 + 1.0]
    assert late and np.median([b.interval_s for b in late]) == pytest.approx(60 / 130, rel=0.05)
    assert abs(len(sink.poses) / RATE_HZ - 16.0) <= 1.0 / RATE_HZ


def test_clipped_music_is_danced():
    m = music(duration_s=8.0)
    y = np.clip(2.0 * m.y, -1.0, 1.0)
    assert np.mean(np.abs(y) == 1.0) > 0.001  # really clipped
    report, sink, _ = perform(y)
    assert len(report.beats) >= 4
    assert all(np.isfinite(p[1]).all() for p in sink.poses)
    assert abs(len(sink.poses) / RATE_HZ - 8.0) <= 1.0 / RATE_HZ


@pytest.mark.parametrize("file_sr,channels", [(24000, 1), (44100, 2), (8000, 1), (96000, 2)])
def test_files_of_any_rate_and_layout_are_danced_for_their_duration(tmp_path, file_sr, channels):
    m = synth_music(bpm=120.0, meter=4, duration_s=6.0, sr=file_sr, start_s=0.5)
    data = np.stack([m.y] * channels, axis=1) if channels > 1 else m.y
    path = tmp_path / "song.wav"
    sf.write(path, data, file_sr)
    src = file_source(path, sr=SR, fast=True)
    report, sink, _ = perform(None, source=src)
    assert len(report.beats) >= 6
    assert abs(len(sink.poses) / RATE_HZ - src.duration_s) <= 1.0 / RATE_HZ


def test_ctrl_c_closes_the_sinks_and_keeps_the_recording(tmp_path):
    m = music(duration_s=8.0)
    rec = Recorder(tmp_path / "take.npz", rate_hz=RATE_HZ)
    stopper = ListSink(interrupt_after=200)
    gen = FakeGenerator()
    perf = Performance(ArraySource(m.y, sr=SR, fast=True), gen, [rec, stopper], tracker=tracker(),
                       config=PerformanceConfig(style="cha-cha"))
    report = perf.run()
    assert report.interrupted and stopper.closed == 1
    motion = load_npz(tmp_path / "take.npz")
    assert motion.num_frames == 201 and motion.fps == RATE_HZ  # the recorder got the tick before the stop
    assert not (tmp_path / "take.npz.frames").exists()


def test_a_failing_sink_stops_the_performance_and_closes_the_others():
    m = music(duration_s=4.0)
    good, bad = ListSink(), ListSink(fail_after=50)
    perf = Performance(ArraySource(m.y, sr=SR, fast=True), FakeGenerator(), [good, bad], tracker=tracker(),
                       config=PerformanceConfig(style="cha-cha"))
    with pytest.raises(RuntimeError, match="sink broke"):
        perf.run()
    assert good.closed == 1 and bad.closed == 1


def test_paced_run_uses_the_control_thread_and_keeps_the_clock():
    import gc

    class FrozenCount(ListSink):
        """Records how many objects are frozen out of garbage collection at each tick."""

        def send(self, rotations, root_translation, time_s):
            self.poses.append(gc.get_freeze_count())

    m = music(duration_s=2.0)
    frozen = FrozenCount()
    report, sink, _ = perform(None, source=ArraySource(m.y, sr=SR, play=False), sinks=[frozen])
    assert min(frozen.poses) > 10_000 and gc.get_freeze_count() == 0  # frozen during the run only
    assert report.ticks == len(sink.poses) > 0
    # stream times of the ticks are on the control grid and cover the music
    times = np.array([p[0] for p in sink.poses])
    np.testing.assert_allclose(times * RATE_HZ, np.round(times * RATE_HZ), atol=1e-6)
    assert times[-1] >= 2.0 - 3.0 / RATE_HZ
    assert times[-1] <= len(m.y) / SR + 1e-9  # computed ahead (the queue lead), but not past the music
    assert np.isfinite(report.jitter_p99_ms)


def test_beat_lock_can_be_switched_off():
    m = music(duration_s=6.0)
    on, _, _ = perform(m.y, beat_lock=True)
    off, _, _ = perform(m.y, beat_lock=False)
    assert all(abs(b.phase - round(b.phase)) < 1e-9 for b in off.beats)
    assert len(on.beats) == len(off.beats)


def test_unknown_style_is_refused():
    from mdot_live.core.errors import ConfigError

    with pytest.raises(ConfigError, match="salsa"):
        Performance(ArraySource(np.zeros(SR, np.float32), sr=SR, fast=True), FakeGenerator(), [],
                    tracker=tracker(), config=PerformanceConfig(style="salsa"))


def test_each_beat_reaches_the_scheduler_ahead_of_playback_and_moves_the_poses_a_queue_lead_after_it_is_heard():
    """The cost of the queue lead: playback stands ``queue_lead_s`` ahead of the audio heard, so a
    beat announced ``lead_s`` before its time reaches the scheduler ``lead_s - queue_lead_s`` before
    playback does (less the tracker's rounding to a feature frame), and the first pose that can
    follow it is the one ``queue_lead_s`` after the block it was heard in."""
    config = PerformanceConfig(style="cha-cha")
    gen = FakeGenerator()
    fc = gen.feature_config
    trk = config.tracker(fc, activation="onset")
    perf = Performance(ArraySource(music(duration_s=8.0).y, sr=SR, fast=True), gen, [], tracker=trk, config=config)
    pushed, push = [], perf.scheduler.push

    def spy(**kw):
        pushed.append((kw["beat_time_s"], kw["now_s"], perf.scheduler._t_prev))  # _t_prev: the last pose made
        return push(**kw)

    perf.scheduler.push = spy
    report = perf.run()
    assert len(pushed) == len(report.beats) >= 10
    slack = config.lead_s - config.queue_lead_s
    for (beat_s, now_s, last_pose_s), b in zip(pushed, report.beats):
        assert now_s == pytest.approx(b.block_end_s + config.queue_lead_s, abs=1e-9)
        assert slack - 1.0 / fc.fps < beat_s - now_s <= slack + 1e-9
        assert last_pose_s + 1.0 / RATE_HZ - b.block_end_s == pytest.approx(config.queue_lead_s, abs=1e-9)


def test_the_dance_is_timed_by_the_beat_grid_and_the_trackers_own_beats_are_kept(rng):
    """Jittered announcements: the model, the scheduler and the record get the grid's steadier
    beats (``time_s``), the record also the tracker's (``tracked_s``); ``beat_grid=0`` is the tracker."""
    from mdot_live.beats.tracker import BeatEvent

    jitter = rng.uniform(-0.03, 0.03, 100)

    class JitteryTracker:  # announces a 0.5 s beat 0.16 s ahead, each time off by up to 30 ms
        tempo_bpm, style, meter = 120.0, None, None

        def __init__(self):
            self.n, self.k, self.jitter = 0, 0, jitter

        def push(self, frames):
            self.n += len(frames)
            now, out = self.n / 50.0, []
            while 0.5 + 0.5 * self.k - 0.16 <= now:
                out.append(BeatEvent(time_s=0.5 + 0.5 * self.k + self.jitter[self.k], emitted_s=now,
                                     interval_s=0.5 + self.jitter[self.k], confidence=1.0))
                self.k += 1
            return out

    def run(beat_grid):
        gen = FakeGenerator()
        perf = Performance(ArraySource(music(duration_s=10.0).y, sr=SR, fast=True), gen, [], tracker=JitteryTracker(),
                           config=PerformanceConfig(style="cha-cha", beat_grid=beat_grid))
        pushed, push = [], perf.scheduler.push
        perf.scheduler.push = lambda **kw: (pushed.append((kw["beat_time_s"], kw["interval_s"])), push(**kw))[1]
        return perf.run(), pushed

    raw, raw_pushed = run(0)
    grid, grid_pushed = run(8)
    true = 0.5 + 0.5 * np.arange(len(grid.beats))
    assert [b.tracked_s for b in grid.beats] == [b.tracked_s for b in raw.beats] == [b.time_s for b in raw.beats]
    assert grid_pushed == [(b.time_s, b.interval_s) for b in grid.beats]
    # the accent of each beat lands where the beat before put it: time + interval
    ahead = lambda beats: np.array([b.time_s + b.interval_s for b in beats[8:-1]]) - true[9:len(beats)]
    assert np.std(ahead(grid.beats)) < 0.5 * np.std(ahead(raw.beats))
    with pytest.raises(ConfigError, match="beat_grid -1"):
        PerformanceConfig(beat_grid=-1)


def test_poses_cannot_be_queued_further_ahead_than_the_beats_are_announced():
    from mdot_live.core.errors import ConfigError

    with pytest.raises(ConfigError, match="queue_lead_s 0.12 s.*lead_s 0.12 s"):
        PerformanceConfig(queue_lead_s=0.12, lead_s=0.12)
    with pytest.raises(ConfigError, match="queue_lead_s -0.01 s"):
        PerformanceConfig(queue_lead_s=-0.01)


def test_auto_style_comes_from_the_style_recogniser():
    m = music(duration_s=12.0, meter=3, bpm=90.0)  # the style recogniser decides within 8 s of music
    report, _, _ = perform(m.y, style="auto")
    assert report.style in FakeGenerator.styles
    assert "auto" in report.style_note and "provisional" not in report.style_note  # decided by the end


def test_auto_style_dances_from_the_first_beat_while_the_recogniser_listens():
    """Start fast: the first beat is danced in a provisional style, well before the 8 s decision."""
    m = music(duration_s=5.0, meter=4, bpm=120.0)
    report, _, _ = perform(m.y, style="auto")
    assert report.beats and report.beats[0].time_s < m.beat_times_s[0] + 3.0
    assert report.style in FakeGenerator.styles
    assert report.style_note.startswith("provisional ") and "by 8 s" in report.style_note


# --------------------------------------------------------------------------- parts


def test_control_loop_emits_every_tick_up_to_a_time_and_marks_beats():
    sched = Scheduler(beat_lock=False)
    sink = ListSink()
    loop = ControlLoop(sched, [sink], rate_hz=100.0)
    assert loop.run_until(0.5) == 51
    assert loop.run_until(0.5) == 0
    with pytest.raises(ConfigError, match="200"):
        ControlLoop(sched, [], rate_hz=400.0)
    with pytest.raises(ConfigError, match="1..99"):
        ControlLoop(sched, [], realtime_priority=0)


def test_the_first_ticks_are_timed_from_the_control_threads_start():
    from mdot_live.live.control_loop import wake_delay_s

    # Due 10 ms after the thread started, 80 ms lead: its time to compute came before the thread did.
    assert wake_delay_s(now_s=1.001, due_s=1.010, lead_s=0.08, started_s=1.0) == pytest.approx(0.001)
    # Later ticks: from their time to compute, the lead before they are due.
    assert wake_delay_s(now_s=2.0, due_s=2.05, lead_s=0.08, started_s=1.0) == pytest.approx(0.03)
    assert wake_delay_s(now_s=1.95, due_s=2.05, lead_s=0.08, started_s=1.0) == pytest.approx(-0.02)


def test_feature_history_keeps_the_latest_frames_with_their_index(rng):
    h = FeatureHistory(3, capacity=10)
    all_frames = rng.standard_normal((57, 3)).astype(np.float32)
    for k in range(0, 57, 4):
        h.append(all_frames[k:k + 4])
        np.testing.assert_array_equal(h.frames, all_frames[h.first_index:h.end_index])
        assert h.end_index == min(k + 4, 57) and len(h.frames) >= min(10, h.end_index) - 4
    h.append(rng.standard_normal((25, 3)).astype(np.float32))  # more than the capacity at once
    assert h.end_index == 82 and len(h.frames) == 10


def test_background_sink_sends_the_newest_pose_and_reraises_errors():
    import threading

    from mdot_live.live.sinks import BackgroundSink

    gate = threading.Event()

    class Slow(ListSink):
        def send(self, rotations, root_translation, time_s):
            gate.wait(5.0)
            super().send(rotations, root_translation, time_s)

    inner = Slow()
    bg = BackgroundSink(inner)
    rot, trans = np.eye(3)[None].repeat(24, 0), np.zeros(3)
    with bg:
        for k in range(20):  # the inner sink is stuck on the first pose meanwhile
            bg.send(rot, trans, k / 50)
        gate.set()
    assert inner.opened == inner.closed == 1
    assert inner.poses[-1][0] == 19 / 50  # the last pose always arrives
    assert bg.sent == len(inner.poses) and bg.sent + bg.skipped == 20

    broken = BackgroundSink(ListSink(fail_after=0))
    broken.open()
    broken.send(rot, trans, 0.0)
    with pytest.raises(RuntimeError, match="sink broke"):
        broken.close()


def test_the_status_line_shows_the_latest_beat_whose_pose_has_left():
    # the newest beat is announced 0.12 s ahead: a redraw in between shows the one before it,
    # not "-" (at 120 BPM with 0.5 s redraws that happened for seconds on end)
    import io
    import types

    from mdot_live.live.status import StatusLine
    from mdot_live.live.performance import Performance

    out = io.StringIO()
    beats = [types.SimpleNamespace(index=i, time_s=0.5 * i) for i in range(3)]
    fake = types.SimpleNamespace(
        status=StatusLine(out), beats=beats, style="cha-cha", tracker=types.SimpleNamespace(tempo_bpm=120.0),
        control=types.SimpleNamespace(marker_times={0: 0.004, 1: 0.507}),  # beat 2 not played yet
        source=types.SimpleNamespace(stats=types.SimpleNamespace(dropped_blocks=0, overflows=0)),
        _underruns_now=lambda: 0)
    Performance._show_status(fake, 0.9)
    assert "beat->pose   +7.0 ms" in out.getvalue()
