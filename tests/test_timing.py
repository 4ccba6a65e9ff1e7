"""Live timing has one owner (mdot_live/live/timing.py), and each beat's joint positions are computed once."""

from __future__ import annotations

import numpy as np
import pytest

from mdot_live.beats.grid import BeatGrid
from mdot_live.core.skeleton import forward_kinematics
from mdot_live.live import scheduler as scheduler_module
from mdot_live.live.performance import PerformanceConfig
from mdot_live.live.scheduler import Scheduler
from mdot_live.live.timing import BeatTiming, lead_frames


@pytest.mark.parametrize("lead_s, fps, frames", [(0.16, 50.0, 8), (0.12, 50.0, 6), (0.0, 50.0, 1), (0.011, 50.0, 1)])
def test_lead_frames_rounds_and_is_at_least_one(lead_s, fps, frames):
    assert lead_frames(lead_s, fps) == frames


def test_the_performance_tracker_announces_the_configured_lead():
    from mdot_live.audio.features import FeatureConfig

    fc = FeatureConfig()
    assert PerformanceConfig().tracker(fc, activation="onset").lead_frames == lead_frames(0.16, fc.fps) == 8
    assert PerformanceConfig(lead_s=0.3, queue_lead_s=0.1).tracker(fc, activation="onset").lead_frames == 15


def test_beat_timing_keeps_the_latest_beat_and_the_one_before():
    t = BeatTiming(0)
    first = t.announce(1.0, 0.5)
    assert (first.time_s, first.interval_s, first.tracked_s) == (1.0, 0.5, 1.0)
    assert t.music_start_s() == 0.5  # the first beat: one interval back
    t.announce(1.5, 0.5)
    assert t.previous.time_s == 1.0 and t.latest.time_s == 1.5 and t.music_start_s() == 1.0
    t.announce(3.0, 0.5)  # after a break (1.5 s > 1.5 intervals): one interval back again
    assert t.music_start_s() == 2.5


def test_beat_timing_fits_announcements_to_the_grid_as_the_grid_alone_does():
    rng = np.random.default_rng(0)
    times = 0.5 * np.arange(20) + rng.normal(0.0, 0.01, 20)
    timing, grid = BeatTiming(8), BeatGrid(8)
    for t in times:
        beat = timing.announce(float(t), 0.5)
        want = grid.update(float(t), 0.5)
        assert (beat.time_s, beat.interval_s) == want and beat.tracked_s == t
    assert timing.grid.resets == 0


def _beat(seed: int):
    from mdot_live.core import rotations as R

    rng = np.random.default_rng(seed)
    rot = R.axis_angle_to_matrix(rng.normal(0.0, 0.3, (10, 24, 3)))
    trans = np.tile([0.0, 0.9, 0.0], (10, 1)) + rng.normal(0.0, 0.01, (10, 3))
    return rot, trans


def test_the_scheduler_uses_the_positions_it_is_given(monkeypatch):
    """Positions handed in are used as they are: the key poses do not go through forward kinematics
    a second time (the beat lock's refinement still runs it on interpolated poses, as before)."""
    calls = []

    def counting(*a, **k):
        calls.append(np.shape(a[0]))
        return forward_kinematics(*a, **k)

    monkeypatch.setattr(scheduler_module, "forward_kinematics", counting)
    beats = [_beat(s) for s in range(6)]
    runs = {}
    for mode in ("computed", "given"):
        calls.clear()
        s = Scheduler(beat_lock=True)
        for j, (rot, trans) in enumerate(beats):
            pos = forward_kinematics(rot, trans)[0] if mode == "given" else None
            s.push(beat_time_s=0.5 * j, interval_s=0.5, rotations=rot, root_translation=trans, positions=pos)
        runs[mode] = (s, list(calls))
    (computed, c_calls), (given, g_calls) = runs["computed"], runs["given"]
    assert len(c_calls) - len(g_calls) == len(beats)  # one FK per pushed beat saved, nothing else changed
    np.testing.assert_array_equal(given._kf_speed, computed._kf_speed)
    assert given.beat_phase(5) == computed.beat_phase(5)


def test_a_generated_beat_carries_the_positions_of_its_own_poses():
    from mdot_live.dance.generator import Generator

    gen = Generator.load()
    state = gen.init("waltz", 0)
    music = np.zeros((10, gen.feature_config.dim), np.float32)
    for _ in range(2):
        beat, state = gen.step(state, music, 0.6)
        want, _ = forward_kinematics(beat.rotations.astype(np.float64), beat.root_translation.astype(np.float64),
                                     gen.rest_offsets)
        np.testing.assert_allclose(beat.positions, want, atol=1e-5)
