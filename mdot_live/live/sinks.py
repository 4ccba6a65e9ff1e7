"""What a pose sink is, and :class:`BackgroundSink`, which drives a slow one from its own thread.

Every pose sink has ``open()``, ``send(rotations (24, 3, 3), root_translation (3,), time_s)`` and
``close()`` and works as a context manager; ``close`` is safe to call twice and is what a
performance calls on Ctrl-C and on errors (:class:`PoseSink`). A sink may also take the coming
poses ahead of time (``preview``), which the robot's dance mode uses for its balance plan.

:class:`BackgroundSink` runs a slow sink (a robot waits on the bus) on its own thread, always with
the newest pose, so the control loop keeps its rate; poses it had no time for are counted, not
queued.
"""

from __future__ import annotations

import threading
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["BackgroundSink", "PoseSink"]


@runtime_checkable
class PoseSink(Protocol):
    """Where the live poses go: a recorder, the simulator, the robot, a process running one."""

    def open(self) -> "PoseSink": ...

    def send(self, rotations: np.ndarray, root_translation: np.ndarray, time_s: float) -> None: ...

    def close(self) -> object: ...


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
    loop) and by :meth:`close`.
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

    def send(self, rotations: np.ndarray, root_translation: np.ndarray, time_s: float) -> None:
        self._raise()
        with self._cv:
            if self._slot is not None:
                self.skipped += 1
            self._slot = (rotations, root_translation, time_s)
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
                self.sink.send(*item)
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
