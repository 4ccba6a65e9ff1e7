"""What a pose sink is, the look-ahead a sink may ask for, and :class:`BackgroundSink`, which
drives a slow sink from its own thread.

Every pose sink has ``open()``, ``send(rotations (24, 3, 3), root_translation (3,), time_s)`` and
``close()`` and works as a context manager; ``close`` is safe to call twice and is what a
performance calls on Ctrl-C and on errors (:class:`PoseSink`). A sink may also ask for the coming
poses ahead of time (``look_ahead_s``), which the robot's dance mode uses for its step and
balance plan; :class:`LookAheadBuffer` keeps them on the sink's side.

:class:`BackgroundSink` runs a slow sink (a robot waits on the bus) on its own thread, always with
the newest pose, so the control loop keeps its rate; poses it had no time for are counted, not
queued.
"""

from __future__ import annotations

import threading
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["BackgroundSink", "LookAheadBuffer", "PoseSink", "look_ahead_ticks"]


def look_ahead_ticks(look_ahead_s: float, rate_hz: float) -> int:
    """How many control ticks a look-ahead of ``look_ahead_s`` covers at ``rate_hz`` (rounded)."""
    return max(0, round(float(look_ahead_s) * float(rate_hz)))


@runtime_checkable
class PoseSink(Protocol):
    """Where the live poses go: a recorder, the simulator, the robot, a process running one.

    The look-ahead (optional): a sink whose attribute ``look_ahead_s`` is above 0 is called as
    ``send(rotations, root_translation, time_s, ahead=frames)`` instead. ``frames`` is a list
    (often empty) of ``(rotations, root_translation, time_s)``: the scheduler's predictions of
    coming ticks, each tick once, in order, contiguous from one call to the next, at most
    ``look_ahead_ticks(look_ahead_s, rate)`` ticks after ``time_s``. A tick comes as soon as its
    content is known (the generator's beat is in; up to the re-timing of a later beat it is what
    will be played), so the look-ahead reaches as far as the announced beats do, often less than
    asked. A sink without the attribute (or at 0) is called exactly as above.
    :class:`LookAheadBuffer` turns the frames into the contiguous list of coming poses that
    :meth:`robot.retarget.Retargeter.retarget` takes as ``preview``.
    """

    def open(self) -> "PoseSink": ...

    def send(self, rotations: np.ndarray, root_translation: np.ndarray, time_s: float) -> None: ...

    def close(self) -> object: ...


class LookAheadBuffer:
    """The sink's side of the look-ahead: predicted poses by tick, and the coming ones as a list.

    Parameters
    ----------
    rate_hz : float
        The control rate (a pose's tick is ``round(time_s * rate_hz)``).
    look_ahead_s : float
        How far :meth:`preview` reaches.
    """

    def __init__(self, rate_hz: float, look_ahead_s: float) -> None:
        self.rate_hz = float(rate_hz)
        self.ticks = look_ahead_ticks(look_ahead_s, rate_hz)
        self._frames: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def tick(self, time_s: float) -> int:
        """The control tick of stream time ``time_s``."""
        return round(float(time_s) * self.rate_hz)

    def add(self, frames) -> None:
        """Keep ``(rotations, root_translation, time_s)`` frames (a later one for a tick replaces it)."""
        for rot, root, t in frames:
            self._frames[self.tick(t)] = (rot, root)

    def preview(self, time_s: float, rotations: np.ndarray, root_translation: np.ndarray) -> list:
        """The coming ticks' ``(rotations, root_translation)`` after the pose of ``time_s`` (given):
        ticks ``k + 1`` up to the last one known within the look-ahead, contiguous. A tick missing
        in between (its frame came with a pose the sink had no time for) repeats the nearest known
        one (the present pose included; the earlier on a tie). Frames of ticks up to ``k`` are
        dropped."""
        k = self.tick(time_s)
        for old in [j for j in self._frames if j <= k]:
            del self._frames[old]
        known = sorted(j for j in self._frames if j <= k + self.ticks)
        if not known:
            return []
        out, prev, nxt = [], k, 0  # the known ticks around each tick
        for j in range(k + 1, known[-1] + 1):
            while known[nxt] < j:
                prev, nxt = known[nxt], nxt + 1
            near = known[nxt] if known[nxt] == j or known[nxt] - j < j - prev else prev
            out.append((rotations, root_translation) if near == k else self._frames[near])
        return out


class BackgroundSink:
    """A sink driven from its own thread with the latest pose (open, send and close all run there).

    Parameters
    ----------
    sink : object
        Any pose sink (``open``/``send``/``close``).
    name : str
        Thread name, for debugging.

    Attributes
    ----------
    sent : int
        Poses the inner sink received.
    skipped : int
        Poses replaced by a newer one before the inner sink was free.

    An exception in the inner sink is raised again by the next :meth:`send` (stopping the control
    loop) and by :meth:`close`. The inner sink's look-ahead (``look_ahead_s``) is this one's: the
    frames of a replaced pose are kept and handed over with the next one.
    """

    def __init__(self, sink, *, name: str = "mdot-sink") -> None:
        self.sink = sink
        self.name = name
        self.sent = 0
        self.skipped = 0
        self.error: BaseException | None = None
        self._slot = None
        self._cv = threading.Condition()
        self._closing = False
        self._opened = threading.Event()
        self._thread: threading.Thread | None = None

    def open(self) -> "BackgroundSink":
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
            self._thread.start()
            self._opened.wait()
            self._raise()
        return self

    def _raise(self) -> None:
        if self.error is not None:
            err, self.error = self.error, None
            raise err

    @property
    def look_ahead_s(self) -> float:
        """The inner sink's look-ahead (0: it asks for none)."""
        return float(getattr(self.sink, "look_ahead_s", 0.0) or 0.0)

    def send(self, rotations: np.ndarray, root_translation: np.ndarray, time_s: float,
             ahead: list | None = None) -> None:
        """Hand the newest pose (and its look-ahead frames, see :class:`PoseSink`) to the thread."""
        self._raise()
        with self._cv:
            if self._slot is not None:
                self.skipped += 1
                if ahead is not None and self._slot[3] is not None:
                    ahead = self._slot[3] + list(ahead)  # a replaced pose's frames are not lost
            self._slot = (rotations, root_translation, time_s, None if ahead is None else list(ahead))
            self._cv.notify()

    def _run(self) -> None:
        try:
            self.sink.open()
        except BaseException as exc:
            self.error = exc
            self._opened.set()
            return
        self._opened.set()
        try:
            while True:
                with self._cv:
                    while self._slot is None and not self._closing:
                        self._cv.wait()
                    item, self._slot = self._slot, None
                    if item is None:  # closing and nothing left to send
                        break
                rot, root, t, ahead = item
                if ahead is None:
                    self.sink.send(rot, root, t)
                else:
                    self.sink.send(rot, root, t, ahead=ahead)
                self.sent += 1
        except BaseException as exc:
            self.error = exc
        finally:
            try:
                self.sink.close()
            except BaseException as exc:
                self.error = self.error or exc

    def close(self) -> None:
        """Send the last pose, close the inner sink (on its thread) and wait for it."""
        if self._thread is None:
            return
        with self._cv:
            self._closing = True
            self._cv.notify()
        self._thread.join()
        self._thread = None
        self._raise()

    def __enter__(self) -> "BackgroundSink":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()
