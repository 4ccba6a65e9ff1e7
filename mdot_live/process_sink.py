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
from collections import deque
from multiprocessing.connection import wait as wait_any
from typing import Callable

import numpy as np

from mdot_live.errors import ConfigError, MdotError
from mdot_live.sinks import POSE_ROW
from mdot_live.skeleton import NUM_JOINTS

__all__ = ["ProcessSink"]

_ROT = NUM_JOINTS * 9


def _error_message(exc: BaseException) -> tuple:
    cls = type(exc)
    return ("error", cls.__module__, cls.__qualname__, str(exc),
            "".join(traceback.format_exception(cls, exc, exc.__traceback__)))


# Shared counters (int64): the slot's sequence (2 per pose, odd while written), closing, poses
# sent by the child's sink, poses skipped (overwritten before the child took them, or, clocked,
# ticks a send that ran past the next deadline had no time for); clocked only: the clock is set,
# the first and the last tick queued (-1: none), ticks due, ticks the child woke a whole period
# late for, ticks whose pose was not queued by their deadline.
_SEQ, _CLOSING, _SENT, _SKIPPED, _CLOCK, _FIRST, _LAST, _DUE, _LATE, _DRY = range(10)
_JITTER_CAPACITY = 60_000


def _read_slot(slot: np.ndarray, time_s, state) -> tuple[int, np.ndarray, float]:
    """(sequence, pose, time) of the newest complete pose in the slot (retried while being written)."""
    while True:
        seq = int(state[_SEQ])
        if seq % 2 == 0:
            pose, t = slot.copy(), float(time_s.value)
            if int(state[_SEQ]) == seq:
                return seq, pose, t
        time.sleep(0.0001)


def _child(factory: Callable, kwargs: dict, row, time_s, state, bell, conn, ring=None) -> None:
    """The child process: build and open the sink, then feed it until told to close.

    ``ring`` (clocked sinks): ``(poses, tags, times, clock)``, see :func:`_run_clocked`.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it closes us
    parent_pid = os.getppid()
    try:
        sink = factory(**kwargs)
        sink.open()
    except BaseException as exc:
        conn.send(_error_message(exc))
        return
    conn.send(("ready", os.getpid()))
    message: tuple = ("closed", [])
    jitter: deque = deque(maxlen=_JITTER_CAPACITY)
    try:
        if ring is None:
            _run_newest(sink, np.frombuffer(row, dtype=np.float32), time_s, state, bell, parent_pid)
        else:
            _run_clocked(sink, ring, state, bell, parent_pid, jitter)
        message = ("closed", list(jitter))
    except BaseException as exc:
        message = _error_message(exc)
    finally:
        try:
            sink.close()
        except BaseException as exc:
            if message[0] == "closed":
                message = _error_message(exc)
    conn.send(message)


def _wait_for_bell(bell, parent_pid: int) -> bool:
    """Sleep until the parent rings (at most 0.5 s); False when the parent is gone."""
    bell.acquire(timeout=0.5)
    while bell.acquire(block=False):  # one wake-up for however many rings
        pass
    return os.getppid() == parent_pid


def _run_newest(sink, slot: np.ndarray, time_s, state, bell, parent_pid: int) -> None:
    """Send the newest pose whenever there is a new one, until closing (or the parent is gone)."""
    taken = 0  # sequence of the last pose sent (0: none yet)
    while True:
        closing = bool(state[_CLOSING])  # read before the slot: a pose written before close is sent
        if int(state[_SEQ]) == taken:
            if closing or not _wait_for_bell(bell, parent_pid):
                return
            continue
        seq, pose, t = _read_slot(slot, time_s, state)
        state[_SKIPPED] += (seq - taken) // 2 - 1
        taken = seq
        sink.send(pose[:_ROT].reshape(NUM_JOINTS, 3, 3), pose[_ROT:], t)
        state[_SENT] += 1


def _run_clocked(sink, ring, state, bell, parent_pid: int, jitter: deque) -> None:
    """Send tick ``k``'s queued pose at ``start + k * period`` (``time.perf_counter``) from the first
    tick queued until closing and nothing is left.

    ``ring = (poses, tags, times, clock)``: slot ``k % n`` holds tick ``k``'s pose when its tag is
    ``k`` (the parent writes the tag last, after -1 while it writes); ``clock`` is ``(start_wall_s,
    period_s, realtime priority or 0)``. Counted per tick: due; late (the child woke a whole period
    or more after the deadline: skipped, not bunched); dry (no pose queued for it by then); skipped
    (the sink's previous send ran past this deadline). ``jitter`` gets each send's delay after
    its deadline.
    """
    poses, tags, times, clock = ring
    poses = np.frombuffer(poses, dtype=np.float32).reshape(len(tags), POSE_ROW)
    tags = np.frombuffer(tags, dtype=np.int64)
    times = np.frombuffer(times, dtype=np.float64)
    n = len(tags)
    while not (state[_CLOCK] and state[_FIRST] >= 0):
        if state[_CLOSING] or not _wait_for_bell(bell, parent_pid):
            return
    start, period, priority = float(clock[0]), float(clock[1]), int(clock[2])
    if priority:
        try:  # pid 0: this process
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (OSError, AttributeError) as exc:
            raise ConfigError(f"cannot run at real-time priority {priority} (needs Linux and root or "
                              f"CAP_SYS_NICE): {exc}") from exc
    k = int(state[_FIRST])
    while True:
        deadline = start + k * period
        left = deadline - time.perf_counter()
        slept = left > 0
        while left > 0:
            time.sleep(min(left, 0.25))
            if os.getppid() != parent_pid:
                return
            left = deadline - time.perf_counter()
        late = time.perf_counter() - deadline
        if late >= period:  # missed at least one deadline: skip, don't bunch
            missed = int(late // period)
            state[_LATE if slept else _SKIPPED] += missed
            state[_DUE] += missed
            k += missed
            late -= missed * period
        closing = bool(state[_CLOSING])  # read before the queue: a pose queued before close is sent
        if k > int(state[_LAST]):
            if closing:
                return
            state[_DUE] += 1
            state[_DRY] += 1
            k += 1
            continue
        state[_DUE] += 1
        slot = k % n
        if int(tags[slot]) == k:
            pose, t = poses[slot].copy(), float(times[slot])
            if int(tags[slot]) == k:  # not overwritten while copied
                sink.send(pose[:_ROT].reshape(NUM_JOINTS, 3, 3), pose[_ROT:], t)
                state[_SENT] += 1
                jitter.append(max(late, 0.0))
                k += 1
                continue
        state[_DRY] += 1  # the parent was too late for this tick (it skipped it)
        k += 1


class ProcessSink:
    """A pose sink built and driven in a child process: with the newest pose, or on its own clock.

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
    clocked : bool
        Emit on the child's own clock instead of the newest pose at once: the parent queues each
        pose ahead of its time (``send(..., time_s)`` with ``time_s = k * period``, after
        :meth:`start_clock`) and the child sends tick ``k`` at ``start_wall_s + k * period``. The
        live process's stalls then matter only when they outlast the lead: the control loop's
        timing no longer depends on the live process getting its GIL back in time.
    ring_slots : int
        Ticks the clocked queue holds (the lead must be well under this).

    Attributes
    ----------
    sent, skipped : int
        Poses the child's sink received; poses it had no time for (newest mode: overwritten by a
        newer one before the child was free; clocked: ticks a send that ran past the next deadline
        took).
    due, late_ticks, dry_ticks, underruns : int
        Clocked only: ticks due since the first pose queued; ticks the child woke a whole period or
        more late for (skipped); ticks whose pose was not queued by their deadline; the two together.
    jitter_s : np.ndarray
        Clocked only, after :meth:`close`: each sent pose's delay after its deadline, seconds.
    pid : int or None
        The child's process id while it runs.
    """

    clocked: bool

    def __init__(self, factory: Callable, kwargs: dict | None = None, *, name: str = "sink",
                 open_timeout_s: float = 120.0, close_timeout_s: float = 60.0, clocked: bool = False,
                 ring_slots: int = 64) -> None:
        if ring_slots < 4:
            raise ValueError(f"ring_slots must be at least 4, got {ring_slots}")
        self.clocked = bool(clocked)
        self.ring_slots = int(ring_slots)
        self.jitter_s = np.zeros(0)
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
        """Poses the child had no time for (see the class's attributes)."""
        return self._count(_SKIPPED)

    @property
    def due(self) -> int:
        return self._count(_DUE)

    @property
    def late_ticks(self) -> int:
        return self._count(_LATE)

    @property
    def dry_ticks(self) -> int:
        return self._count(_DRY)

    @property
    def underruns(self) -> int:
        """Clocked: ticks whose pose did not leave within a period of its deadline (late or dry)."""
        return self.late_ticks + self.dry_ticks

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
        self._row = ctx.RawArray("f", POSE_ROW)
        self._time = ctx.RawValue("d", 0.0)
        self._state = ctx.RawArray("q", _DRY + 1)
        self._state[_FIRST] = self._state[_LAST] = -1
        self._bell = ctx.Semaphore(0)
        self._slot = np.frombuffer(self._row, dtype=np.float32)
        self._seq = 0
        ring = None
        if self.clocked:
            n = self.ring_slots
            ring = (ctx.RawArray("f", n * POSE_ROW), ctx.RawArray("q", n), ctx.RawArray("d", n), ctx.RawArray("d", 3))
            self._ring_poses = np.frombuffer(ring[0], dtype=np.float32).reshape(n, POSE_ROW)
            self._ring_tags = np.frombuffer(ring[1], dtype=np.int64)
            self._ring_tags[:] = -1
            self._ring_times = np.frombuffer(ring[2], dtype=np.float64)
            self._clock = ring[3]
            self._period_s: float | None = None
        self._conn, child_conn = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_child, name=f"mdot-{self.name}", daemon=True,
                                 args=(self.factory, self.kwargs, self._row, self._time, self._state, self._bell,
                                       child_conn, ring))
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
        if self.clocked:
            self._queue(rotations, root_translation, float(time_s))
            return
        self._state[_SEQ] = self._seq + 1  # odd: being written
        self._slot[:_ROT] = rotations
        self._slot[_ROT:] = root_translation
        self._time.value = float(time_s)
        self._seq += 2
        self._state[_SEQ] = self._seq
        self._bell.release()

    def start_clock(self, start_wall_s: float, period_s: float, realtime_priority: int | None = None) -> None:
        """Clocked: stream time 0 is ``start_wall_s`` on ``time.perf_counter``, one tick per
        ``period_s``; the child runs under ``SCHED_FIFO`` at ``realtime_priority`` when given."""
        if not self.clocked:
            raise RuntimeError(f"{self._label()} is not clocked")
        if self._proc is None:
            self.open()
        self._clock[0], self._clock[1] = float(start_wall_s), float(period_s)
        self._clock[2] = float(realtime_priority or 0)
        self._period_s = float(period_s)
        self._state[_CLOCK] = 1
        self._bell.release()

    def _queue(self, rotations: np.ndarray, root_translation: np.ndarray, time_s: float) -> None:
        if self._period_s is None:
            raise RuntimeError(f"{self._label()}: start_clock() before queueing poses")
        tick = int(round(time_s / self._period_s))
        if tick <= int(self._state[_LAST]):
            return  # a tick already queued
        slot = tick % self.ring_slots
        self._ring_tags[slot] = -1  # being written
        self._ring_poses[slot, :_ROT] = rotations
        self._ring_poses[slot, _ROT:] = root_translation
        self._ring_times[slot] = time_s
        self._ring_tags[slot] = tick
        self._state[_LAST] = tick
        if self._state[_FIRST] < 0:
            self._state[_FIRST] = tick
            self._bell.release()  # the child waits for its first pose

    def close(self) -> None:
        """The child sends the last pose (clocked: every queued one, on time), closes its sink and
        exits; raises its error, if any.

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
        if self.clocked and len(message) > 1:
            self.jitter_s = np.asarray(message[1], dtype=np.float64)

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
