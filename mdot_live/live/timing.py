"""Live beat timing, kept in one place: how far ahead beats are announced, and the beats so far.

A performance hears beats from the online tracker (:class:`mdot_live.beats.tracker.OnlineBeatTracker`),
which announces each one ``lead_s`` ahead of it; :func:`lead_frames` turns that lead into the
tracker's frames, for every caller. :class:`BeatTiming` takes each announcement once: it fits it
to the beat grid (:class:`mdot_live.beats.grid.BeatGrid`, when on) and keeps the announced beat
and the one before it, whose interval holds the music the generator reads for the coming beat.

The scheduler gets each beat's time and interval with its poses (``Scheduler.push``) and keeps
them under its own lock, since the control thread reads them every tick.
"""

from __future__ import annotations

from dataclasses import dataclass

from mdot_live.beats.grid import BeatGrid

__all__ = ["AnnouncedBeat", "BeatTiming", "lead_frames"]


def lead_frames(lead_s: float, fps: float) -> int:
    """Feature frames ahead of a beat at which the tracker announces it: ``lead_s`` rounded, at least 1."""
    return max(1, int(round(float(lead_s) * float(fps))))


@dataclass(frozen=True)
class AnnouncedBeat:
    """One beat as the performance times it: on the grid, and as the tracker announced it (seconds)."""

    time_s: float
    interval_s: float
    tracked_s: float


class BeatTiming:
    """The announced beats of a performance, each taken once (:meth:`announce`).

    Parameters
    ----------
    grid_window : int
        Beats the :class:`~mdot_live.beats.grid.BeatGrid` is fitted through (0: no grid, the
        tracker's own times and intervals are used).
    """

    def __init__(self, grid_window: int = 0) -> None:
        self.grid = BeatGrid(grid_window) if grid_window else None
        self.latest: AnnouncedBeat | None = None
        self.previous: AnnouncedBeat | None = None

    def announce(self, time_s: float, interval_s: float) -> AnnouncedBeat:
        """Take the tracker's announcement of a beat; returns it as the performance times it."""
        t, interval = (time_s, interval_s) if self.grid is None else self.grid.update(time_s, interval_s)
        self.previous, self.latest = self.latest, AnnouncedBeat(float(t), float(interval), float(time_s))
        return self.latest

    def music_start_s(self) -> float:
        """Where the music of the latest beat's interval begins: the beat before it, or one interval
        back for the first beat and after a break (no beat for over 1.5 intervals)."""
        beat, prev = self.latest, self.previous
        if beat is None:
            raise RuntimeError("no beat announced yet")
        if prev is None or prev.time_s >= beat.time_s or beat.time_s - prev.time_s > 1.5 * beat.interval_s:
            return beat.time_s - beat.interval_s
        return prev.time_s
