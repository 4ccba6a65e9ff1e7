"""A pose sink run in its own process: the simulator off the live process's interpreter and heap.

:class:`ProcessSink` builds a sink in a child process (``multiprocessing``, spawn context) from a
picklable factory and drives it there with the newest pose, like :class:`mdot_live.live.sinks.BackgroundSink`
does on a thread. The writer puts each pose into one shared-memory slot and rings a semaphore; it
never waits for the child (no lock is shared: the slot is a sequence lock, whose counter is odd
while a pose is being written, and the child copies again when it changed under it). The child
copies out whatever pose is newest when it is free; a pose overwritten before the child took it is
counted as skipped. (``multiprocessing.Condition.notify`` waits until the woken process runs, which
made the real-time control thread wait for the simulator's process: underruns.)

Clocked (``clocked=True``): the writer of that slot is a second, light child, the *clock process*.
The live process queues each tick's pose ahead of its time in a shared ring; the clock process
sleeps until each tick is due (``start_wall_s + k * period`` on ``time.perf_counter``, the same
clock in every process) and hands the pose over then. A stall of the live process (its GIL held by
a thread the machine pre-empted) then costs nothing unless it outlasts the lead, and the clock
does no work that delays its own wake-ups (the simulator's physics, several milliseconds per pose,
runs in the sink's process; when it ran in the clock's, the busy process woke up to 20 ms late).

Look-ahead (``look_ahead_s`` > 0, for a child sink that asks for it, :class:`mdot_live.live.sinks.PoseSink`):
each tick's row carries, after the pose, the look-ahead poses the control loop handed over with it
(a count, then per pose its time after the tick's, float32, and the pose), through the same ring
and the same sequence-locked slot; the child's sink is called with ``ahead=``. The frames of a pose
the child had no time for are lost with it (:class:`~mdot_live.live.sinks.LookAheadBuffer` fills
the gap).

Why a process and not a thread: pybullet's physics then holds no lock the control thread needs
(the GIL), and its allocations no longer fragment the live process's malloc arenas (a 10-minute
soak grew 48-67 MiB with the simulator on a thread).

Failure and shutdown:

- an exception in a child (while opening, sending or closing) is sent to the parent and raised by
  the next :meth:`ProcessSink.send` or by :meth:`ProcessSink.close` as the same
  :class:`~mdot_live.core.errors.MdotError` subclass (others as ``MdotError``), the message naming the
  sink (``"simulator process (pid N): ..."``) with the child's traceback as a note;
- a child that dies without a word (a crash, a kill) is an ``MdotError`` with its exit code;
- the children ignore SIGINT and SIGTERM, so Ctrl-C or a stop sent to the whole process group
  reaches only the parent (which turns SIGTERM into the same clean stop), whose clean-up calls
  :meth:`close`: the clock process hands over every pose still queued, on time, and exits; the
  sink's process takes the last pose, closes its sink (the simulated robot eases to rest, a video
  file is finished) and exits, and the parent joins them. A child whose parent vanished closes
  itself;
- the parent's stops reach the sink's process while it opens or closes (``STOPS``, requested there
  too): in :meth:`ProcessSink.open_unless` of a sink that ``holds_hardware`` one stops the robot's
  ease at open (held, torque off, ``StopRequested``); one while :meth:`ProcessSink.close` waits ends
  the ease to rest where it is (held, torque off).
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import os
import threading
import time
from contextlib import contextmanager
from multiprocessing.connection import wait as wait_any
from typing import Callable

import numpy as np

from mdot_live.core import shutdown
from mdot_live.live.clock import (CLOCK, CLOSING, DRY, DUE, FIRST, LAST, LATE, N_COUNTERS, SENT, SEQ, SKIPPED, STOPS,
                                     TARDY, SlotWriter, clock_main, error_message, ignore_stop_signals, wait_for_bell)
from mdot_live.core.errors import ConfigError, MdotError
from mdot_live.core.motion import POSE_ROW
from mdot_live.core.skeleton import NUM_JOINTS
from mdot_live.live.sinks import look_ahead_ticks

__all__ = ["ProcessSink", "pack_row", "row_length", "unpack_row"]

_ROT = NUM_JOINTS * 9
_FRAME = 1 + POSE_ROW  # a look-ahead pose in a row: its time after the tick's, then the pose
STOP_POLL_S = 0.02  # how often stops are looked for while a sink opens or closes


def row_length(ahead: int) -> int:
    """Floats in a shared row carrying a pose and up to ``ahead`` look-ahead poses."""
    return POSE_ROW + 1 + ahead * _FRAME


def pack_row(row: np.ndarray, rotations: np.ndarray, root_translation: np.ndarray, time_s: float,
             ahead=()) -> None:
    """Write a pose and its look-ahead frames ``(rotations, root_translation, time_s)`` into ``row``
    (float32, :func:`row_length`; ConfigError when they do not fit)."""
    capacity = (len(row) - POSE_ROW - 1) // _FRAME
    if len(ahead) > capacity:
        raise ConfigError(f"{len(ahead)} look-ahead poses in one tick, the shared row holds {capacity}")
    row[:_ROT] = np.asarray(rotations, dtype=np.float32).reshape(-1)
    row[_ROT:POSE_ROW] = np.asarray(root_translation, dtype=np.float32).reshape(-1)
    row[POSE_ROW] = len(ahead)
    for i, (rot, root, t) in enumerate(ahead):
        base = POSE_ROW + 1 + i * _FRAME
        row[base] = float(t) - float(time_s)
        row[base + 1:base + 1 + _ROT] = np.asarray(rot, dtype=np.float32).reshape(-1)
        row[base + 1 + _ROT:base + _FRAME] = np.asarray(root, dtype=np.float32).reshape(-1)


def unpack_row(row: np.ndarray, time_s: float) -> tuple[np.ndarray, np.ndarray, list]:
    """:func:`pack_row`'s pose ``(24, 3, 3)``, root translation ``(3,)`` and look-ahead frames."""
    frames = []
    for i in range(int(row[POSE_ROW])):
        base = POSE_ROW + 1 + i * _FRAME
        frames.append((row[base + 1:base + 1 + _ROT].reshape(NUM_JOINTS, 3, 3), row[base + 1 + _ROT:base + _FRAME],
                       float(time_s) + float(row[base])))
    return row[:_ROT].reshape(NUM_JOINTS, 3, 3), row[_ROT:POSE_ROW], frames


def _read_slot(slot: np.ndarray, time_s, state) -> tuple[int, np.ndarray, float]:
    """(sequence, pose, time) of the newest complete pose in the slot (retried while being written)."""
    while True:
        seq = int(state[SEQ])
        if seq % 2 == 0:
            pose, t = slot.copy(), float(time_s.value)
            if int(state[SEQ]) == seq:
                return seq, pose, t
        time.sleep(0.0001)


@contextmanager
def _stops_passed_on(state, seen: list[int]):
    """Within: each stop the parent passed on (``state[STOPS]``) is requested in this process too
    (:func:`mdot_live.core.shutdown.request`, which a robot sink's eases ask every tick); the
    backlog at once. ``seen[0]``: how many were requested so far."""
    def catch_up() -> None:
        while seen[0] < int(state[STOPS]):
            seen[0] += 1
            shutdown.request()

    def watch() -> None:
        while not done.wait(STOP_POLL_S):
            catch_up()

    catch_up()
    done = threading.Event()
    watcher = threading.Thread(target=watch, name="mdot-stops", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        done.set()
        watcher.join()


def _sink_child(factory: Callable, kwargs: dict, row, time_s, state, bell, conn) -> None:
    """The sink's process: build and open the sink, send the newest pose until told to close."""
    ignore_stop_signals()  # Ctrl-C and SIGTERM are the parent's: it closes us, passing its stops on
    parent_pid = os.getppid()
    slot = np.frombuffer(row, dtype=np.float32)
    seen = [0]
    try:
        sink = factory(**kwargs)
        with _stops_passed_on(state, seen):
            sink.open()
    except BaseException as exc:
        conn.send(error_message(exc))
        return
    conn.send(("ready", os.getpid()))
    message: tuple = ("closed",)
    taken = 0  # sequence of the last pose sent (0: none yet)
    try:
        while True:
            closing = bool(state[CLOSING])  # read before the slot: a pose written before close is sent
            if int(state[SEQ]) == taken:
                if closing or not wait_for_bell(bell, parent_pid):
                    break
                continue
            seq, row, t = _read_slot(slot, time_s, state)
            state[SKIPPED] += (seq - taken) // 2 - 1
            taken = seq
            rot, root, ahead = unpack_row(row, t)
            if len(row) > row_length(0):  # the sink asked for a look-ahead
                sink.send(rot, root, t, ahead=ahead)
            else:
                sink.send(rot, root, t)
            state[SENT] += 1
    except BaseException as exc:
        message = error_message(exc)
    finally:
        try:
            with _stops_passed_on(state, seen):
                sink.close()
        except BaseException as exc:
            if message[0] == "closed":
                message = error_message(exc)
    conn.send(message)


class _Child:
    """One child process and the pipe it reports on."""

    def __init__(self, ctx, target, args, label: str, name: str) -> None:
        self.conn, child_conn = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=target, name=f"mdot-{name}", daemon=True, args=(*args, child_conn))
        self.proc.start()
        child_conn.close()
        self.pid = self.proc.pid
        self.label = f"{label} (pid {self.pid})"

    def message(self) -> tuple | None:
        """Its message, if one is waiting (None when there is none or the pipe closed)."""
        try:
            return self.conn.recv() if self.conn.poll() else None
        except (EOFError, OSError):
            return None

    def died(self) -> MdotError:
        return MdotError(f"{self.label} died (exit code {self.proc.exitcode}) without reporting an error")

    def wait(self, timeout_s: float) -> tuple | None:
        """Its next message, waiting up to ``timeout_s`` (None if none came, e.g. it died)."""
        ready = wait_any([self.conn, self.proc.sentinel], timeout=timeout_s)
        return self.message() if ready else None

    def kill(self) -> None:
        self.proc.terminate()
        self.proc.join(5.0)
        if self.proc.exitcode is None:
            self.proc.kill()
            self.proc.join(5.0)

    def end(self) -> None:
        self.proc.join(5.0)
        self.conn.close()


class ProcessSink:
    """A pose sink built and driven in a child process: with the newest pose, or on a clock.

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
        Hand each pose over at its time from a clock process of its own instead of at once: the
        parent queues each pose ahead (``send(..., time_s)`` with ``time_s = k * period``, after
        :meth:`start_clock`) and tick ``k`` reaches the sink's process at ``start_wall_s + k *
        period``.
    ring_slots : int
        Ticks the clocked queue holds (the lead must be well under this).

    Attributes
    ----------
    sent, skipped : int
        Poses the child's sink received; poses it had no time for (overwritten by a newer one
        before the sink's process was free, or, clocked, ticks the clock skipped because a
        hand-over ran past the next deadline).
    due, late_ticks, dry_ticks, underruns, tardy : int
        Clocked only: ticks due since the first pose queued; ticks the clock woke a whole period or
        more late for (skipped); ticks whose pose was not queued within a period of their deadline;
        the two together; poses queued after their deadline but within the period, handed over
        then (late, not lost).
    jitter_s : np.ndarray
        Clocked only, after :meth:`close`: each hand-over's delay after its deadline, seconds.
    misses : list of (int, str, float)
        Clocked only, after :meth:`close`: ``(tick, "late" | "dry" | "skipped", seconds after its
        deadline)`` for each tick not handed over on time (a late wake-up: its first tick).
    pid, clock_pid : int or None
        The sink's and the clock's process ids while they run.
    holds_hardware : bool
        The child drives hardware (a robot): an open interrupted by a stop (:meth:`open_unless`) is
        finished and then closed the safe way (eased to rest, torque off), never killed.
    """

    def __init__(self, factory: Callable, kwargs: dict | None = None, *, name: str = "sink",
                 open_timeout_s: float = 120.0, close_timeout_s: float = 60.0, clocked: bool = False,
                 ring_slots: int = 64, holds_hardware: bool = False, look_ahead_s: float = 0.0,
                 rate_hz: float | None = None) -> None:
        if ring_slots < 4:
            raise ConfigError(f"{name} process: ring_slots must be at least 4, got {ring_slots}")
        if look_ahead_s > 0 and not (rate_hz or 0) > 0:
            raise ConfigError(f"{name} process: a look-ahead needs the control rate (rate_hz)")
        self.look_ahead_s = float(look_ahead_s)
        self.ahead_capacity = look_ahead_ticks(look_ahead_s, rate_hz) if look_ahead_s > 0 else 0
        self.factory = factory
        self.kwargs = dict(kwargs or {})
        self.name = name
        self.open_timeout_s = float(open_timeout_s)
        self.close_timeout_s = float(close_timeout_s)
        self.clocked = bool(clocked)
        self.ring_slots = int(ring_slots)
        self.holds_hardware = bool(holds_hardware)
        self.jitter_s = np.zeros(0)
        self.misses: list[tuple[int, str, float]] = []
        self.pid: int | None = None
        self.clock_pid: int | None = None
        self._sink: _Child | None = None
        self._clock: _Child | None = None
        self._final: tuple[list[int], list[int]] | None = None  # the shared counters once the children are gone

    # ------------------------------------------------------------------ counters

    def _count(self, which: int, clock: bool = False) -> int:
        if self._final is not None:
            return self._final[1 if clock else 0][which]
        if self._sink is None:
            return 0
        return int((self._cstate if clock else self._state)[which])

    @property
    def sent(self) -> int:
        """Poses the child's sink received."""
        return self._count(SENT)

    @property
    def skipped(self) -> int:
        """Poses the sink had no time for (see the class's attributes)."""
        return self._count(SKIPPED) + (self._count(SKIPPED, clock=True) if self.clocked else 0)

    @property
    def due(self) -> int:
        return self._count(DUE, clock=True) if self.clocked else 0

    @property
    def late_ticks(self) -> int:
        return self._count(LATE, clock=True) if self.clocked else 0

    @property
    def dry_ticks(self) -> int:
        return self._count(DRY, clock=True) if self.clocked else 0

    @property
    def tardy(self) -> int:
        """Clocked: poses handed over after their deadline, within the period, because the live
        process queued them late (not underruns: the sink got them)."""
        return self._count(TARDY, clock=True) if self.clocked else 0

    @property
    def underruns(self) -> int:
        """Clocked: ticks whose pose was not handed over within a period of its deadline (late or dry)."""
        return self.late_ticks + self.dry_ticks

    # ------------------------------------------------------------------ errors

    def _label(self) -> str:
        return self._sink.label if self._sink is not None else f"{self.name} process"

    def _raise_from(self, message: tuple, label: str) -> None:
        _, module, qualname, text, tb = message
        cls = MdotError
        try:
            found = getattr(importlib.import_module(module), qualname)
            if isinstance(found, type) and issubclass(found, (MdotError, shutdown.StopRequested)):
                cls = found  # a stop passed on (a robot's open given up) stays a stop
        except (ImportError, AttributeError):
            pass
        what = text if cls is not MdotError or qualname == "MdotError" else f"{qualname}: {text}"
        err = cls(f"{label}: {what}")
        err.add_note(f"in the {label}:\n{tb}")
        raise err

    def _check(self) -> None:
        """Raise a child's error, or its death, if either happened."""
        for child in (self._sink, self._clock):
            if child is None:
                continue
            message = child.message()
            if message is None and child.proc.exitcode is not None:
                message = child.message()  # it may have reported, then exited, since the first look
                if message is None:
                    err = child.died()
                    self._abort()
                    raise err
            if message is not None:
                self._abort()
                if message[0] == "error":
                    self._raise_from(message, child.label)
                raise MdotError(f"{child.label} stopped unexpectedly ({message[0]})")

    # ------------------------------------------------------------------ life cycle

    def _start(self, ctx, target, args, label: str, name: str) -> _Child:
        """Start a child and wait for its "ready"; its error (or death) is raised here."""
        child = _Child(ctx, target, args, label, name)
        message = child.wait(self.open_timeout_s)
        if message is not None and message[0] == "ready":
            return child
        child.proc.join(1.0)  # its pipe closes as it exits: the exit code follows a moment later
        if message is None and child.proc.exitcode is None:
            child.kill()
            child.end()
            raise MdotError(f"{child.label} did not open within {self.open_timeout_s:g} s")
        child.end()
        if message is None:
            raise child.died()
        self._raise_from(message, child.label)

    def open(self) -> "ProcessSink":
        """Start the child(ren) and wait until the sink is open; its error is raised here."""
        if self._sink is not None:
            return self
        ctx = mp.get_context("spawn")
        width = row_length(self.ahead_capacity)
        row, time_s = ctx.RawArray("f", width), ctx.RawValue("d", 0.0)
        self._state = ctx.RawArray("q", N_COUNTERS)
        self._bell = ctx.Semaphore(0)
        self._final = None
        self._sink = self._start(ctx, _sink_child, (self.factory, self.kwargs, row, time_s, self._state, self._bell),
                                 f"{self.name} process", self.name)
        self.pid = self._sink.pid
        if not self.clocked:
            self._writer = SlotWriter(row, time_s, self._state, self._bell)
            self._scratch = np.zeros(width, np.float32)
            return self
        n = self.ring_slots
        ring = (ctx.RawArray("f", n * width), ctx.RawArray("q", n), ctx.RawArray("d", n), ctx.RawArray("d", 3))
        self._ring_poses = np.frombuffer(ring[0], dtype=np.float32).reshape(n, width)
        self._ring_tags = np.frombuffer(ring[1], dtype=np.int64)
        self._ring_tags[:] = -1
        self._ring_times = np.frombuffer(ring[2], dtype=np.float64)
        self._clock_values = ring[3]
        self._period_s: float | None = None
        self._cstate = ctx.RawArray("q", N_COUNTERS)
        self._cstate[FIRST] = self._cstate[LAST] = -1
        self._cbell = ctx.Semaphore(0)
        try:
            self._clock = self._start(ctx, clock_main, (ring, self._cstate, self._cbell,
                                                          (row, time_s, self._state, self._bell)),
                                      f"{self.name} clock process", f"{self.name}-clock")
        except BaseException:
            self._shutdown(kill=True)
            raise
        self.clock_pid = self._clock.pid
        return self

    def open_unless(self, stop: Callable[[], bool], poll_s: float = 0.02) -> bool:
        """:meth:`open`, given up promptly once ``stop()`` is true; True when the sink is open.

        Opening takes seconds (a process started, pybullet loaded), so it runs on a helper thread
        while this one polls ``stop``. On a stop a sink without hardware has its half-started
        processes killed and returns False; one with hardware (``holds_hardware``) is passed the stop
        (its robot stops easing, is held, lets go: ``StopRequested``) or, if open first, returns True,
        so the caller closes it the safe way. An error while opening is raised here.
        """
        before = {c.pid for c in mp.active_children()}
        outcome: dict = {}

        def open_it() -> None:
            try:
                self.open()
                outcome["open"] = True
            except BaseException as exc:  # handed to the calling thread below
                outcome["error"] = exc

        opener = threading.Thread(target=open_it, name=f"mdot-open-{self.name}", daemon=True)
        opener.start()
        killed = False
        while opener.is_alive():
            if self.holds_hardware and stop():
                self._pass_stop_on(1)
            elif stop():
                killed = True
                for child in mp.active_children():
                    if child.pid not in before:
                        child.kill()
            opener.join(poll_s)
        if outcome.get("open"):
            return True
        if killed:
            self._shutdown(kill=True)
            return False
        raise outcome["error"]

    def send(self, rotations: np.ndarray, root_translation: np.ndarray, time_s: float, ahead=()) -> None:
        """Hand the newest pose to the child, or queue it for its time (clocked); returns at once
        and raises a child's error, if any. ``ahead``: its look-ahead frames (``look_ahead_s``)."""
        if self._sink is None:
            self.open()
        self._check()
        ahead = () if ahead is None else ahead
        if not self.clocked:
            pack_row(self._scratch, rotations, root_translation, time_s, ahead)
            self._writer.send(self._scratch, time_s)
            return
        if self._period_s is None:
            raise RuntimeError(f"{self._label()}: start_clock() before queueing poses")
        tick = int(round(time_s / self._period_s))
        if tick <= int(self._cstate[LAST]):
            return  # a tick already queued
        slot = tick % self.ring_slots
        self._ring_tags[slot] = -1  # being written
        pack_row(self._ring_poses[slot], rotations, root_translation, time_s, ahead)
        self._ring_times[slot] = time_s
        self._ring_tags[slot] = tick
        self._cstate[LAST] = tick
        if self._cstate[FIRST] < 0:
            self._cstate[FIRST] = tick
            self._cbell.release()  # the clock waits for its first pose

    def start_clock(self, start_wall_s: float, period_s: float, realtime_priority: int | None = None) -> None:
        """Clocked: stream time 0 is ``start_wall_s`` on ``time.perf_counter``, one tick per
        ``period_s``; the clock runs under ``SCHED_FIFO`` at ``realtime_priority`` when given."""
        if not self.clocked:
            raise RuntimeError(f"{self._label()} is not clocked")
        if self._sink is None:
            self.open()
        if look_ahead_ticks(self.look_ahead_s, 1.0 / period_s) > self.ahead_capacity:
            raise ConfigError(f"{self._label()}: its rows hold {self.ahead_capacity} look-ahead poses, a "
                              f"{self.look_ahead_s:g} s look-ahead at {1.0 / period_s:g} Hz needs more (rate_hz)")
        self._clock_values[0], self._clock_values[1] = float(start_wall_s), float(period_s)
        self._clock_values[2] = float(realtime_priority or 0)
        self._period_s = float(period_s)
        self._cstate[CLOCK] = 1
        self._cbell.release()

    def stop_clock(self) -> None:
        """Clocked: no more poses will be queued; the clock hands over the queued ones, on time, and
        exits (ticks after the last queued pose are then not counted as dry)."""
        if self.clocked and self._clock is not None:
            self._cstate[CLOSING] = 1
            self._cbell.release()

    def close(self) -> None:
        """Clocked: the clock hands over every queued pose, on time, and exits; then the sink's
        process sends the last pose, closes its sink and exits. Raises a child's error, if any.

        Safe to call twice.
        """
        if self._sink is None:
            return
        errors = {}  # child label -> its error (an error message or an MdotError)
        hurry, stops = shutdown.since(), int(self._state[STOPS]) + 1  # a stop from now on: passed on
        for child, state, bell in ((self._clock, getattr(self, "_cstate", None), getattr(self, "_cbell", None)),
                                   (self._sink, self._state, self._bell)):
            if child is None:
                continue
            state[CLOSING] = 1
            bell.release()
            deadline = time.monotonic() + self.close_timeout_s
            while (left := deadline - time.monotonic()) > 0 and not wait_any(
                    [child.conn, child.proc.sentinel], timeout=min(STOP_POLL_S, left)):
                if hurry():
                    self._pass_stop_on(stops)  # the robot's ease to rest ends where it is
            message = child.message()
            child.proc.join(5.0)
            if message is None and child.proc.exitcode is None:
                child.kill()
                errors[child.label] = MdotError(f"{child.label} did not close within {self.close_timeout_s:g} s; "
                                                f"terminated")
            elif message is None:
                errors[child.label] = child.died()
            elif message[0] == "error":
                errors[child.label] = message
            elif child is self._clock:
                self.jitter_s = np.asarray(message[1], dtype=np.float64)
                self.misses = [(int(k), str(kind), float(late)) for k, kind, late in message[2]]
        sink_label = self._sink.label
        self._shutdown(kill=False)
        if errors:  # the sink's own error first: it says what went wrong
            label = sink_label if sink_label in errors else next(iter(errors))
            err = errors[label]
            if isinstance(err, tuple):
                self._raise_from(err, label)
            raise err

    def _pass_stop_on(self, stops: int) -> None:
        """Have the sink's process seen ``stops`` stops (``STOPS``, see :func:`_stops_passed_on`)."""
        state = getattr(self, "_state", None)  # made by open(), maybe still on the opener thread
        if state is not None and state[STOPS] < stops:
            state[STOPS] = stops

    def _abort(self) -> None:
        """After one child failed: ask the others to close their end (a robot eases to rest), then
        forget them all."""
        for child, state, bell in ((self._clock, getattr(self, "_cstate", None), getattr(self, "_cbell", None)),
                                   (self._sink, self._state, self._bell)):
            if child is not None and child.proc.exitcode is None:
                state[CLOSING] = 1
                bell.release()
                child.wait(self.close_timeout_s)
        self._shutdown(kill=True)

    def _shutdown(self, *, kill: bool) -> None:
        """Forget the children (exited, or killed when ``kill``), keeping their final counts."""
        self._final = ([int(v) for v in self._state],
                       [int(v) for v in self._cstate] if self.clocked and hasattr(self, "_cstate") else [0] * N_COUNTERS)
        for child in (self._clock, self._sink):
            if child is not None:
                if kill and child.proc.exitcode is None:
                    child.kill()
                child.end()
        self._sink = self._clock = None

    def __enter__(self) -> "ProcessSink":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()
