"""The beat grid: a least-squares line through the announced beats, restarted where the music jumps."""

import numpy as np
import pytest

from mdot_live.beats.grid import BeatGrid
from mdot_live.core.errors import ConfigError


def run(grid: BeatGrid, times, intervals):
    return np.array([grid.update(t, d) for t, d in zip(times, intervals)])


def test_a_steady_beat_passes_unchanged():
    times = 0.5 + 0.6 * np.arange(20)
    out = run(BeatGrid(8), times, np.full(20, 0.6))
    np.testing.assert_allclose(out[:, 0], times, atol=1e-9)
    np.testing.assert_allclose(out[:, 1], 0.6, atol=1e-9)


def test_the_next_beat_is_predicted_better_than_by_the_trackers_own_interval():
    """What the scheduler lands each accent on: the previous beat's time plus its interval."""
    rng = np.random.default_rng(0)
    true = 0.5 + 0.6 * np.arange(200)
    times = true + rng.normal(0.0, 0.02, true.size)  # announced beats jitter
    intervals = 0.6 + rng.normal(0.0, 0.03, true.size)  # and so does the tracker's interval
    grid = BeatGrid(8)
    out = run(grid, times, intervals)
    raw_err = (times + intervals)[10:-1] - true[11:]
    grid_err = (out[:, 0] + out[:, 1])[10:-1] - true[11:]
    assert np.std(grid_err) < 0.6 * np.std(raw_err)
    assert grid.resets == 0  # jitter is not a jump


def test_a_tempo_jump_restarts_the_grid_at_the_new_tempo():
    slow = 0.5 + (60 / 90) * np.arange(12)
    fast = slow[-1] + (60 / 130) * np.arange(1, 13)
    times = np.concatenate([slow, fast])
    intervals = np.concatenate([np.full(12, 60 / 90), np.full(12, 60 / 130)])
    grid = BeatGrid(8)
    out = run(grid, times, intervals)
    assert grid.resets == 1
    # the beats after the jump are on the new line at once (the first two as announced, then fitted)
    np.testing.assert_allclose(out[12:, 0], times[12:], atol=1e-9)
    np.testing.assert_allclose(out[12:, 1], 60 / 130, atol=1e-9)


def test_a_gap_restarts_the_grid():
    times = np.concatenate([0.5 + 0.6 * np.arange(10), 9.0 + 0.6 * np.arange(10)])
    grid = BeatGrid(8)
    out = run(grid, times, np.full(20, 0.6))
    assert grid.resets == 1
    np.testing.assert_allclose(out[10:, 0], times[10:], atol=1e-9)


def test_a_window_of_one_beat_is_the_tracker_itself_and_zero_is_refused():
    rng = np.random.default_rng(1)
    times = 0.6 * np.arange(10) + rng.normal(0, 0.02, 10)
    out = run(BeatGrid(1), times, np.full(10, 0.6))
    np.testing.assert_array_equal(out[:, 0], times)
    with pytest.raises(ConfigError, match="at least 1 beat"):
        BeatGrid(0)
