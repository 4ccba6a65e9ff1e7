"""A pose sink run in its own process: the simulator off the live process's interpreter and heap.

:class:`ProcessSink` builds a sink in a child process (``multiprocessing``, spawn context) from a
picklable factory and drives it there with the newest pose, like :class:`mdot_live.sinks.BackgroundSink`
does on a thread. The parent writes each pose into one shared-memory slot and rings a semaphore; it
never waits for the child (no lock is shared: the slot is a sequence lock, whose counter is odd
while a pose is being written, and the child copies again when it changed under it). The child
copies out whatever pose is newest when it is free; a pose overwritten before the child took it is
counted as skipped. (``multiprocessing.Condition.notify`` waits until the woken process runs, which
made the real-time control thread wait for the simulator's process: underruns.)

Why a process and not a thread: pybullet's physics (several milliseconds per pose) then holds no
lock the control thread needs (the GIL), and its allocations no longer fragment the live process's
malloc arenas (a 10-minute soak grew 48-67 MiB with the simulator on a thread).

Failure and shutdown:

- an exception in the child (while opening, sending or closing) is sent to the parent and raised by
  the next :meth:`ProcessSink.send` or by :meth:`ProcessSink.close` as the same
  :class:`~mdot_live.errors.MdotError` subclass (others as ``MdotError``), the message naming the
  sink (``"simulator process (pid N): ..."``) with the child's traceback as a note;
- a child that dies without a word (a crash, a kill) is an ``MdotError`` with its exit code;
- the child ignores SIGINT, so Ctrl-C reaches only the parent, whose clean-up calls :meth:`close`:
  the child takes the last pose, closes its sink (the simulated robot eases to rest, a video file is
  finished) and exits, and the parent joins it. A child whose parent vanished closes itself.
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import os
import signal
import time
import traceback
from multiprocessing.connection import wait as wait_any
from typing import Callable

import numpy as np

from mdot_live.errors import MdotError
from mdot_live.skeleton import NUM_JOINTS

__all__ = ["ProcessSink"]

_ROT = NUM_JOINTS * 9
_ROW = _ROT + 3  # rotations then root translation, float32


def _error_message(exc: BaseException) -> tuple:
    cls = type(exc)
    return ("error", cls.__module__, cls.__qualname__, str(exc),
            "".join(traceback.format_exception(cls, exc, exc.__traceback__)))


# Shared counters (int64): the slot's sequence (2 per pose, odd while written), closing, poses
# sent by the child's sink, poses skipped (overwritten before the child took them).
_SEQ, _CLOSING, _SENT, _SKIPPED = range(4)


def _read_slot(slot: np.ndarray, time_s, state) -> tuple[int, np.ndarray, float]:
    """(sequence, pose, time) of the newest complete pose in the slot (retried while being written)."""
    while True:
        seq = int(state[_SEQ])
        if seq % 2 == 0:
            pose, t = slot.copy(), float(time_s.value)
            if int(state[_SEQ]) == seq:
                return seq, pose, t
        time.sleep(0.0001)


def _child(factory: Callable, kwargs: dict, row, time_s, state, bell, conn) -> None:
    """The child process: build and open the sink, send the newest pose until told to close."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it closes us
    parent_pid = os.getppid()
    slot = np.frombuffer(row, dtype=np.float32)
    try:
        sink = factory(**kwargs)
        sink.open()
    except BaseException as exc:
        conn.send(_error_message(exc))
        return
    conn.send(("ready", os.getpid()))
    message: tuple = ("closed",)
    taken = 0  # sequence of the last pose sent (0: none yet)
    try:
        while True:
            closing = bool(state[_CLOSING])  # read before the slot: a pose written before close is sent
            if int(state[_SEQ]) == taken:
                if closing:
                    break
                bell.acquire(timeout=0.5)
                while bell.acquire(block=False):  # one wake-up for however many rings
                    pass
                if os.getppid() != parent_pid:  # the parent is gone: close and leave
                    break
                continue
            seq, pose, t = _read_slot(slot, time_s, state)
            state[_SKIPPED] += (seq - taken) // 2 - 1
            taken = seq
            sink.send(pose[:_ROT].reshape(NUM_JOINTS, 3, 3), pose[_ROT:], t)
            state[_SENT] += 1
    except BaseException as exc:
        message = _error_message(exc)
    finally:
        try:
            sink.close()
        except BaseException as exc:
            if message[0] == "closed":
                message = _error_message(exc)
    conn.send(message)


class ProcessSink:
    """A pose sink built and driven in a child process, always with the newest pose.

    Parameters
    ----------
    factory : callable
        Module-level function (picklable by name) returning the sink; called in the child as
        ``factory(**kwargs)``, then ``open()``, ``send(rotations, root_translation, time_s)`` per
        pose and ``close()``.
    kwargs : dict, optional
        Its keyword arguments (picklable).
    name : str
        What the sink is, for error messages ("simulator").
    open_timeout_s, close_timeout_s : float
        How long the child may take to open (imports, loading the robot) and to close (easing to
        rest, finishing a video) before it is an error.

    Attributes
    ----------
    sent, skipped : int
        Poses the child's sink received; poses overwritten by a newer one before the child was free.
    pid : int or None
        The child's process id while it runs.
    """

    def __init__(self, factory: Callable, kwargs: dict | None = None, *, name: str = "sink",
                 open_timeout_s: float = 120.0, close_timeout_s: float = 60.0) -> None:
        self.factory = factory
        self.kwargs = dict(kwargs or {})
        self.name = name
        self.open_timeout_s = float(open_timeout_s)
        self.close_timeout_s = float(close_timeout_s)
        self.pid: int | None = None
        self._proc = None
        self._conn = None
        self._final: list[int] | None = None  # the shared counters once the child is gone

    @property
    def sent(self) -> int:
        """Poses the child's sink received."""
        return self._count(_SENT)

    @property
    def skipped(self) -> int:
        """Poses overwritten by a newer one before the child was free."""
        return self._count(_SKIPPED)

    def _count(self, which: int) -> int:
        if self._final is not None:
            return self._final[which]
        return int(self._state[which]) if self._proc is not None else 0

    def _label(self) -> str:
        return f"{self.name} process" + (f" (pid {self.pid})" if self.pid else "")

    def _raise_from(self, message: tuple) -> None:
        _, module, qualname, text, tb = message
        cls = MdotError
        try:
            found = getattr(importlib.import_module(module), qualname)
            if isinstance(found, type) and issubclass(found, MdotError):
                cls = found
        except (ImportError, AttributeError):
            pass
        what = text if cls is not MdotError or qualname == "MdotError" else f"{qualname}: {text}"
        err = cls(f"{self._label()}: {what}")
        err.add_note(f"in the {self.name} process:\n{tb}")
        raise err

    def _message(self) -> tuple | None:
        """The child's message, if one is waiting (None when there is none or the pipe closed)."""
        try:
            return self._conn.recv() if self._conn.poll() else None
        except (EOFError, OSError):
            return None

    def _died(self) -> MdotError:
        return MdotError(f"{self._label()} died (exit code {self._proc.exitcode}) without reporting an error")

    def _check(self) -> None:
        """Raise the child's error, or its death, if either happened."""
        message = self._message()
        if message is None and self._proc.exitcode is not None:
            message = self._message()  # it may have reported, then exited, since the first look
            if message is None:
                err = self._died()
                self._shutdown()
                raise err
        if message is not None:
            self._shutdown()
            if message[0] == "error":
                self._raise_from(message)
            raise MdotError(f"{self._label()} stopped unexpectedly ({message[0]})")

    def open(self) -> "ProcessSink":
        """Start the child and wait until its sink is open; its error is raised here."""
        if self._proc is not None:
            return self
        ctx = mp.get_context("spawn")
        self._row = ctx.RawArray("f", _ROW)
        self._time = ctx.RawValue("d", 0.0)
        self._state = ctx.RawArray("q", 4)  # _SEQ, _CLOSING, _SENT, _SKIPPED
        self._bell = ctx.Semaphore(0)
        self._slot = np.frombuffer(self._row, dtype=np.float32)
        self._seq = 0
        self._conn, child_conn = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_child, name=f"mdot-{self.name}", daemon=True,
                                 args=(self.factory, self.kwargs, self._row, self._time, self._state, self._bell,
                                       child_conn))
        self._proc.start()
        child_conn.close()
        self.pid = self._proc.pid
        self._final = None
        if not wait_any([self._conn, self._proc.sentinel], timeout=self.open_timeout_s):
            self._kill()
            raise MdotError(f"{self._label()} did not open within {self.open_timeout_s:g} s")
        message = self._message()
        if message is not None:
            if message[0] == "ready":
                return self
            self._shutdown()
            self._raise_from(message)
        self._proc.join(1.0)
        err = self._died()
        self._shutdown()
        raise err

    def send(self, rotations: np.ndarray, root_translation: np.ndarray, time_s: float) -> None:
        """Hand the newest pose to the child (returns at once); raises the child's error, if any."""
        if self._proc is None:
            self.open()
        self._check()
        rotations = np.asarray(rotations, dtype=np.float32).reshape(-1)
        root_translation = np.asarray(root_translation, dtype=np.float32).reshape(-1)
        self._state[_SEQ] = self._seq + 1  # odd: being written
        self._slot[:_ROT] = rotations
        self._slot[_ROT:] = root_translation
        self._time.value = float(time_s)
        self._seq += 2
        self._state[_SEQ] = self._seq
        self._bell.release()

    def close(self) -> None:
        """The child sends the last pose, closes its sink and exits; raises its error, if any.

        Safe to call twice.
        """
        if self._proc is None:
            return
        self._state[_CLOSING] = 1
        self._bell.release()
        deadline = time.monotonic() + self.close_timeout_s
        ready = wait_any([self._conn, self._proc.sentinel], timeout=self.close_timeout_s)
        message = self._message() if ready else None
        self._proc.join(max(0.0, min(5.0, deadline - time.monotonic())))
        if message is None and self._proc.exitcode is None:
            self._kill()
            raise MdotError(f"{self._label()} did not close within {self.close_timeout_s:g} s; terminated")
        if message is None:
            err = self._died()
            self._shutdown()
            raise err
        self._shutdown()
        if message[0] == "error":
            self._raise_from(message)

    def _kill(self) -> None:
        self._proc.terminate()
        self._proc.join(5.0)
        if self._proc.exitcode is None:
            self._proc.kill()
            self._proc.join(5.0)
        self._shutdown()

    def _shutdown(self) -> None:
        """Forget the child (already exited or told to), keeping its final count."""
        self._final = [int(v) for v in self._state]
        self._proc.join(5.0)
        self._conn.close()
        self._proc = None

    def __enter__(self) -> "ProcessSink":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()
