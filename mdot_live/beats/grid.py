"""A beat grid fitted to the online tracker's announced beats, so the dance is timed by a steadier line.

The scheduler lands each beat's accent where the announcement *before* it put the beat (its
goals are at least half a beat ahead, so a new announcement re-aims the beat after it), i.e. at
``time + interval`` of the previous beat: a one-beat-ahead prediction. The tracker's own
``interval_s`` makes that prediction noisy (validation songs, against librosa's reference beats:
sd 27 ms, 69 % within 40 ms); a least-squares line through the last few announced beats predicts
it better (8 beats: sd 24 ms, 74 %; docs/experiments.md). :class:`BeatGrid` replaces each
announced beat's time and interval by that line's value at the beat and its slope, and starts the
line afresh where the music does something a line cannot follow: a beat off the line by more than
``reset_fraction`` of the interval (a tempo jump, a phase correction of the tracker) or an interval
far from the tracker's own (a gap, beats resuming after a break).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from mdot_live.core.errors import ConfigError

__all__ = ["BeatGrid"]


class BeatGrid:
    """Smooths announced beats ``(time_s, interval_s)`` into a least-squares beat grid.

    Parameters
    ----------
    window : int
        Beats the line is fitted through (the newest one included); below 3 beats the
        announcement passes unchanged.
    reset_fraction : float
        A beat further than this fraction of the interval from where the line predicted it
        restarts the grid at that beat.
    interval_range : tuple of float
        The gap since the previous beat, over the tracker's interval, must lie inside this range
        for the beat to continue the grid.
    """

    def __init__(self, window: int = 8, *, reset_fraction: float = 0.15,
                 interval_range: tuple[float, float] = (0.6, 1.4)) -> None:
        if window < 1:
            raise ConfigError(f"a beat grid needs a window of at least 1 beat, got {window}")
        self.window = int(window)
        self.reset_fraction = float(reset_fraction)
        self.interval_range = interval_range
        self._times: deque[float] = deque(maxlen=self.window)
        self.resets = 0

    def _fit(self) -> tuple[float, float]:
        """(time at the newest beat, slope) of the least-squares line through the kept beats."""
        y = np.asarray(self._times, dtype=np.float64)
        x = np.arange(len(y), dtype=np.float64) - (len(y) - 1)
        xm, ym = x.mean(), y.mean()
        slope = float(np.sum((x - xm) * (y - ym)) / np.sum((x - xm) ** 2))
        return float(ym - slope * xm), slope

    def update(self, time_s: float, interval_s: float) -> tuple[float, float]:
        """Add an announced beat; return its time and the interval after it on the grid, seconds."""
        if self._times:
            gap = (time_s - self._times[-1]) / interval_s
            off_line = False
            if len(self._times) >= 3:
                at, slope = self._fit()
                off_line = abs(time_s - (at + slope)) > self.reset_fraction * interval_s
            if not self.interval_range[0] < gap < self.interval_range[1] or off_line:
                self._times.clear()
                self.resets += 1
        self._times.append(float(time_s))
        if len(self._times) < 3:
            return float(time_s), float(interval_s)
        at, slope = self._fit()
        lo, hi = self.interval_range
        if not lo * interval_s < slope < hi * interval_s:  # the line disagrees with the tracker: trust the tracker
            return float(time_s), float(interval_s)
        return at, slope
