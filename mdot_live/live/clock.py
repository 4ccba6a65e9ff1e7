"""The clock process of a clocked :class:`mdot_live.live.process_sink.ProcessSink`: light on purpose.

It sleeps until each queued tick is due and hands the pose over to the sink's process; it imports
only the standard library and numpy (not torch, which ``mdot_live.core.skeleton`` pulls in), so it
starts quickly, stays small and has no other work that could delay its wake-ups. It does not read
the rows it hands over (a pose, and the look-ahead poses that travel with it: their layout is
:mod:`mdot_live.live.process_sink`'s); their size is read from the shared arrays it is given.
"""

from __future__ import annotations

import os
import signal
import time
import traceback
from collections import deque

import numpy as np

from mdot_live.core.errors import ConfigError

__all__ = ["N_COUNTERS", "SlotWriter", "clock_main", "error_message", "run_clock", "set_realtime_priority",
           "wait_for_bell"]

# Shared counters (int64). The sink's: the slot's sequence (2 per pose, odd while written),
# closing, poses sent by the sink, poses skipped (overwritten before the sink's process took them).
# The clock's: closing, poses handed over, ticks skipped because a hand-over ran past the next
# deadline, the clock is set, the first and the last tick queued (-1: none), ticks due, ticks the
# clock woke a whole period or more late for, ticks whose pose was not queued within a period of
# their deadline, poses handed over late because they were queued after their deadline (within the
# period: the live process was behind its lead, the sink still got them). The sink's: the parent's
# stop requests passed on while it opens or closes (a robot's eases heed them, process_sink.py).
SEQ, CLOSING, SENT, SKIPPED, CLOCK, FIRST, LAST, DUE, LATE, DRY, TARDY, STOPS = range(12)
N_COUNTERS = 12
QUEUE_POLL_S = 0.0005
"""How often the clock looks for a pose not queued by its deadline (until a period after it)."""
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

    def send(self, row: np.ndarray, time_s: float) -> None:
        """Write one packed row (as long as the slot) and its stream time, then ring."""
        self.state[SEQ] = self.seq + 1  # odd: being written
        self.slot[:] = row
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


def ignore_stop_signals() -> None:
    """In a child process: leave Ctrl-C (SIGINT) and SIGTERM to the parent, which closes its children.

    A stop signal sent to the whole process group (Ctrl-C, ``kill -- -PGID``, systemd or ``docker
    stop``) would otherwise kill a robot child where it stands, servos torqued in the pose of the
    moment, before the parent could ease them to rest.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def clock_main(ring, cstate, cbell, slot_args, conn) -> None:
    """The clock process: hand each queued pose to the sink's slot when it is due."""
    ignore_stop_signals()
    jitter: deque = deque(maxlen=JITTER_CAPACITY)
    misses: deque = deque(maxlen=JITTER_CAPACITY)
    conn.send(("ready", os.getpid()))
    try:
        run_clock(SlotWriter(*slot_args), ring, cstate, cbell, os.getppid(), jitter, misses)
        message: tuple = ("closed", list(jitter), list(misses))
    except BaseException as exc:
        message = error_message(exc)
    conn.send(message)


def _wait_queued(state, k: int, until_s: float, parent_pid: int, clock, sleep) -> bool:
    """Look every QUEUE_POLL_S for tick ``k`` to be queued, until ``until_s``; False when it was
    not (time up, closing, or the parent gone)."""
    while int(state[LAST]) < k:
        left = until_s - clock()
        if left <= 0 or state[CLOSING] or os.getppid() != parent_pid:
            return int(state[LAST]) >= k
        sleep(min(left, QUEUE_POLL_S))
    return True


def run_clock(writer: SlotWriter, ring, state, bell, parent_pid: int, jitter: deque,
              misses: deque | None = None, *, clock=time.perf_counter, sleep=time.sleep) -> None:
    """Hand tick ``k``'s queued pose over at ``start + k * period`` from the first tick queued
    until closing and nothing is left.

    ``ring = (poses, tags, times, clock)``: slot ``k % n`` holds tick ``k``'s row when its tag is
    ``k`` (the parent writes the tag last, after -1 while it writes); ``clock`` is ``(start_wall_s,
    period_s, realtime priority or 0)``. A pose not queued by its deadline (the live process more
    than its lead behind) is waited for until the next deadline and handed over as soon as it is
    queued: the sink (a servo) gets it late but within the period, as it would have from a live
    process sending it itself. Counted per tick: due; late (woke a whole period or more after the
    deadline: skipped, not bunched); dry (no pose queued for it within the period); tardy (handed
    over late because it was queued late); skipped (the previous hand-over ran past this
    deadline). ``jitter`` gets each hand-over's delay after its deadline; ``misses`` (optional)
    ``(tick, "late" | "dry" | "skipped", seconds after its deadline)`` for each tick not handed
    over (a late wake-up's first missed tick, with how late it woke). ``clock`` and ``sleep`` are
    ``time.perf_counter`` and ``time.sleep`` (replaceable for tests).
    """
    poses, tags, times, clock_values = ring
    poses = np.frombuffer(poses, dtype=np.float32).reshape(len(tags), -1)
    tags = np.frombuffer(tags, dtype=np.int64)
    times = np.frombuffer(times, dtype=np.float64)
    n = len(tags)
    while not (state[CLOCK] and state[FIRST] >= 0):
        if state[CLOSING] or not wait_for_bell(bell, parent_pid):
            return
    start, period, priority = float(clock_values[0]), float(clock_values[1]), int(clock_values[2])
    if priority:
        set_realtime_priority(priority, "the clock process")
    k = int(state[FIRST])
    while True:
        deadline = start + k * period
        left = deadline - clock()
        slept = left > 0
        while left > 0:
            sleep(min(left, 0.25))
            if os.getppid() != parent_pid:
                return
            left = deadline - clock()
        late = clock() - deadline
        if late >= period:  # missed at least one deadline: skip, don't bunch
            missed = int(late // period)
            if misses is not None:
                misses.append((k, "late" if slept else "skipped", late))
            state[LATE if slept else SKIPPED] += missed
            state[DUE] += missed
            k += missed
            deadline += missed * period
            late -= missed * period
        closing = bool(state[CLOSING])  # read before the queue: a pose queued before close is sent
        tardy = False
        if k > int(state[LAST]):
            if closing:
                return
            if not _wait_queued(state, k, deadline + period, parent_pid, clock, sleep):
                if state[CLOSING] or os.getppid() != parent_pid:
                    return
                state[DUE] += 1
                state[DRY] += 1
                if misses is not None:
                    misses.append((k, "dry", clock() - deadline))
                k += 1
                continue
            tardy, late = True, clock() - deadline
        state[DUE] += 1
        slot = k % n
        if int(tags[slot]) == k:
            pose, t = poses[slot].copy(), float(times[slot])
            if int(tags[slot]) == k:  # not overwritten while copied
                writer.send(pose, t)
                state[SENT] += 1
                state[TARDY] += tardy
                jitter.append(max(late, 0.0))
                k += 1
                continue
        state[DRY] += 1  # the parent was too late for this tick (it skipped it)
        if misses is not None:
            misses.append((k, "dry", late))
        k += 1
