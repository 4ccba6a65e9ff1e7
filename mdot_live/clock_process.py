"""The clock process of a clocked :class:`mdot_live.process_sink.ProcessSink`: light on purpose.

It sleeps until each queued tick is due and hands the pose over to the sink's process; it imports
only the standard library and numpy (not torch, which ``mdot_live.skeleton`` pulls in), so it
starts quickly, stays small and has no other work that could delay its wake-ups. The row size is
read from the shared arrays it is given.
"""

from __future__ import annotations

import os
import signal
import time
import traceback
from collections import deque

import numpy as np

from mdot_live.errors import ConfigError

__all__ = ["SlotWriter", "clock_main", "error_message", "run_clock", "set_realtime_priority", "wait_for_bell"]

# Shared counters (int64). The sink's: the slot's sequence (2 per pose, odd while written),
# closing, poses sent by the sink, poses skipped (overwritten before the sink's process took them).
# The clock's: closing, poses handed over, ticks skipped because a hand-over ran past the next
# deadline, the clock is set, the first and the last tick queued (-1: none), ticks due, ticks the
# clock woke a whole period or more late for, ticks whose pose was not queued by their deadline.
SEQ, CLOSING, SENT, SKIPPED, CLOCK, FIRST, LAST, DUE, LATE, DRY = range(10)
JITTER_CAPACITY = 60_000


def set_realtime_priority(priority: int, what: str) -> None:
    """Run the calling thread (Linux: pid 0) under ``SCHED_FIFO`` at ``priority``.

    Raises
    ------
    ConfigError
        When the system refuses (not Linux, or neither root nor CAP_SYS_NICE); names ``what``.
    """
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        raise ConfigError(f"cannot run {what} at real-time priority {priority} (needs Linux and root or "
                          f"CAP_SYS_NICE): {type(exc).__name__}: {exc}") from exc


def error_message(exc: BaseException) -> tuple:
    cls = type(exc)
    return ("error", cls.__module__, cls.__qualname__, str(exc),
            "".join(traceback.format_exception(cls, exc, exc.__traceback__)))


class SlotWriter:
    """The writing side of the newest-pose slot (the live process's, or the clock process's)."""

    def __init__(self, row, time_s, state, bell) -> None:
        self.slot = np.frombuffer(row, dtype=np.float32)
        self.time_s, self.state, self.bell = time_s, state, bell
        self.seq = int(state[SEQ])

    def send(self, rotations: np.ndarray, root_translation: np.ndarray, time_s: float) -> None:
        self.state[SEQ] = self.seq + 1  # odd: being written
        rot = len(self.slot) - 3  # rotations, then the root translation
        self.slot[:rot] = np.asarray(rotations, dtype=np.float32).reshape(-1)
        self.slot[rot:] = np.asarray(root_translation, dtype=np.float32).reshape(-1)
        self.time_s.value = float(time_s)
        self.seq += 2
        self.state[SEQ] = self.seq
        self.bell.release()


def wait_for_bell(bell, parent_pid: int) -> bool:
    """Sleep until rung (at most 0.5 s); False when the parent is gone."""
    bell.acquire(timeout=0.5)
    while bell.acquire(block=False):  # one wake-up for however many rings
        pass
    return os.getppid() == parent_pid


def clock_main(ring, cstate, cbell, slot_args, conn) -> None:
    """The clock process: hand each queued pose to the sink's slot when it is due."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    jitter: deque = deque(maxlen=JITTER_CAPACITY)
    conn.send(("ready", os.getpid()))
    try:
        run_clock(SlotWriter(*slot_args), ring, cstate, cbell, os.getppid(), jitter)
        message: tuple = ("closed", list(jitter))
    except BaseException as exc:
        message = error_message(exc)
    conn.send(message)


def run_clock(writer: SlotWriter, ring, state, bell, parent_pid: int, jitter: deque) -> None:
    """Hand tick ``k``'s queued pose over at ``start + k * period`` from the first tick queued
    until closing and nothing is left.

    ``ring = (poses, tags, times, clock)``: slot ``k % n`` holds tick ``k``'s pose when its tag is
    ``k`` (the parent writes the tag last, after -1 while it writes); ``clock`` is ``(start_wall_s,
    period_s, realtime priority or 0)``. Counted per tick: due; late (woke a whole period or more
    after the deadline: skipped, not bunched); dry (no pose queued for it by then); skipped (the
    previous hand-over ran past this deadline). ``jitter`` gets each hand-over's delay after its
    deadline.
    """
    poses, tags, times, clock = ring
    poses = np.frombuffer(poses, dtype=np.float32).reshape(len(tags), -1)
    rot = poses.shape[1] - 3
    tags = np.frombuffer(tags, dtype=np.int64)
    times = np.frombuffer(times, dtype=np.float64)
    n = len(tags)
    while not (state[CLOCK] and state[FIRST] >= 0):
        if state[CLOSING] or not wait_for_bell(bell, parent_pid):
            return
    start, period, priority = float(clock[0]), float(clock[1]), int(clock[2])
    if priority:
        set_realtime_priority(priority, "the clock process")
    k = int(state[FIRST])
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
            state[LATE if slept else SKIPPED] += missed
            state[DUE] += missed
            k += missed
            late -= missed * period
        closing = bool(state[CLOSING])  # read before the queue: a pose queued before close is sent
        if k > int(state[LAST]):
            if closing:
                return
            state[DUE] += 1
            state[DRY] += 1
            k += 1
            continue
        state[DUE] += 1
        slot = k % n
        if int(tags[slot]) == k:
            pose, t = poses[slot].copy(), float(times[slot])
            if int(tags[slot]) == k:  # not overwritten while copied
                writer.send(pose[:rot], pose[rot:], t)
                state[SENT] += 1
                jitter.append(max(late, 0.0))
                k += 1
                continue
        state[DRY] += 1  # the parent was too late for this tick (it skipped it)
        k += 1
