"""The fixed-rate control loop: one pose from the scheduler to every sink per tick.

Tick ``k`` belongs to stream time ``k / rate_hz`` and is due at ``start_wall_s + k / rate_hz`` on
``time.perf_counter``. In real time a thread computes each tick's pose ``lead_s`` before it is due
and hands it to every sink. A *clocked* sink (``sink.clocked``: a
:class:`~mdot_live.live.process_sink.ProcessSink` on its own clock in its own process) queues it and
sends it at its due time there, so a stall of this process (its GIL held by another thread that
the machine pre-empted) costs nothing unless it outlasts the lead. Other sinks get the pose when it
is computed (``lead_s`` early: a recorder files it by its time).

Underruns: the thread counts a tick it reached a whole period or more after the tick was due (the
tick is skipped rather than bunched; :attr:`ControlStats.underruns`); a clocked sink counts the
ticks whose pose did not leave on time there. Jitter: how late the thread woke for each tick.
Without a clock (``--fast``), :meth:`ControlLoop.run_until` emits the ticks up to a stream time on
the caller's thread, so a file-driven run is deterministic.

Look-ahead: a sink whose ``look_ahead_s`` is above 0 (the robot's dance mode plans its steps and
balance over the coming poses) is also handed, with each tick's pose, the poses playback will
produce at coming ticks if no new beat arrives (:class:`LookAhead`, from a
:class:`~mdot_live.live.scheduler.Forecast`): each coming tick once, as soon as its content is
known, up to ``round(look_ahead_s * rate_hz)`` ticks ahead (:mod:`mdot_live.live.sinks`). Other
sinks are called with the pose alone.

Beat markers: the stream registers the content phase at which each beat's pose is due; the loop
records the stream time at which the first pose at or past it leaves, for the latency figures.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from mdot_live.live.clock import set_realtime_priority
from mdot_live.core.errors import ConfigError
from mdot_live.live.scheduler import Forecast, Scheduler, ScheduledPose
from mdot_live.live.sinks import look_ahead_ticks

__all__ = ["ControlLoop", "ControlStats", "DEFAULT_REALTIME_PRIORITY", "LookAhead", "MAX_RATE_HZ", "clock_priority",
           "realtime_refusal", "wake_delay_s"]

MAX_RATE_HZ = 200.0
DEFAULT_REALTIME_PRIORITY = 50
"""``SCHED_FIFO`` priority ``mdot perform`` asks for in real time unless told otherwise."""


def clock_priority(priority: int | None) -> int | None:
    """``SCHED_FIFO`` priority of the clocked sinks' clock processes for a control thread at
    ``priority``: one above it (at most 99), so a clock that wakes for a deadline pre-empts the
    live process's real-time threads instead of waiting for them (two threads at one ``SCHED_FIFO``
    priority never pre-empt each other; a clock waited 71 ms once, both CPUs running threads of the
    live process at its own priority). None: ordinary priority."""
    return None if priority is None else min(int(priority) + 1, 99)


def wake_delay_s(now_s: float, due_s: float, lead_s: float, started_s: float) -> float:
    """How late the control thread woke for a tick due at ``due_s``: after ``due_s - lead_s``, when
    it was to compute the pose, or after its own start (``started_s``) for the first ticks, whose
    time to compute came before the thread existed (with an 80 ms lead the first one or two; they
    are not stalls). All on ``time.perf_counter``, seconds."""
    return now_s - max(due_s - lead_s, started_s)


def realtime_refusal(priority: int) -> str | None:
    """Why a thread of this process may not run under ``SCHED_FIFO`` at ``priority``; None if it may.

    Tried on a short-lived thread of its own (the policy ends with it), so nothing else changes.
    """
    refused: list[str] = []

    def attempt() -> None:
        try:
            set_realtime_priority(priority, "a probe thread")
        except ConfigError as exc:
            refused.append(f"{type(exc.__cause__).__name__}: {exc.__cause__}")  # the OS's reason

    probe = threading.Thread(target=attempt, name="mdot-rt-probe")
    probe.start()
    probe.join()
    return refused[0] if refused else None


@dataclass
class ControlStats:
    """Counters of the control loop; ``jitter_s`` holds the most recent ``capacity`` wake-up delays,
    ``stalls_s`` those of a period or more (hidden from a clocked sink while under the lead) and
    ``stall_at_s`` when each of them woke (``time.perf_counter``); ``behind_s`` how long after its
    time to compute (the lead before it was due) each pose that was a period or more behind was
    queued, wake-up and computing together (a clocked sink hands it over late beyond the lead, loses
    it beyond the lead plus a period), and ``behind_at_s`` when."""

    ticks: int = 0
    underruns: int = 0
    capacity: int = 60_000
    jitter_s: deque = field(default_factory=deque)
    stalls_s: deque = field(default_factory=deque)
    stall_at_s: deque = field(default_factory=deque)
    behind_s: deque = field(default_factory=deque)
    behind_at_s: deque = field(default_factory=deque)

    def __post_init__(self) -> None:
        self.jitter_s = deque(maxlen=self.capacity)
        self.stalls_s = deque(maxlen=self.capacity)
        self.stall_at_s = deque(maxlen=self.capacity)
        self.behind_s = deque(maxlen=self.capacity)
        self.behind_at_s = deque(maxlen=self.capacity)

    def jitter_percentile_ms(self, q: float) -> float:
        """``q``-th percentile of the recorded wake-up delays, in milliseconds (nan when none)."""
        if not self.jitter_s:
            return float("nan")
        return float(np.percentile(np.fromiter(self.jitter_s, dtype=np.float64), q) * 1e3)


class LookAhead:
    """The scheduler's predictions of the coming ticks, each handed once to each sink that asks.

    After tick ``k``'s pose, :meth:`update` extends the *horizon* (the last tick predicted) towards
    ``k + ticks`` by stepping a :class:`~mdot_live.live.scheduler.Forecast` one control period at a
    time, while its poses are known (the content reaches them). In steady state that is one new
    pose a tick, or none while the content ends sooner (the next beat not announced yet); after a
    push the forecast is taken again from the present and the newly known ticks come at once.
    Ticks predicted before a push are not predicted again (a sink has them already).

    Parameters
    ----------
    scheduler : Scheduler
    period_s : float
        The control period.
    ticks : list of int
        Per asking sink, how many ticks ahead it looks.
    """

    def __init__(self, scheduler: Scheduler, period_s: float, ticks: list[int]) -> None:
        self.scheduler = scheduler
        self.period_s = float(period_s)
        self.ticks = [int(n) for n in ticks]
        self.horizon = -1
        self.frames: deque = deque()  # (tick, ScheduledPose) for the ticks after the present, in order
        self._forecast: Forecast | None = None  # at the horizon
        self._segments = -1  # the scheduler's segments when the forecast was taken
        self._blocked = False  # the tick after the horizon is not known (until the next push)
        self._sent = [-1] * len(self.ticks)  # per sink: the last tick handed to it

    def update(self, k: int) -> None:
        """Predict what became known since the last tick; call right after tick ``k``'s pose."""
        while self.frames and self.frames[0][0] <= k:
            self.frames.popleft()
        pushed = self._segments != self.scheduler.n_segments
        if self._blocked and not pushed:
            return  # without a new beat nothing more becomes known
        if (pushed or self._forecast is None or self.horizon < k) and not self._take(k):
            return
        fc, end = self._forecast, k + max(self.ticks)
        while self.horizon < end:
            probe = fc.copy()
            pose = probe.pose_at((self.horizon + 1) * self.period_s)
            if not pose.known:
                self._blocked = True
                break
            fc = probe
            self.horizon += 1
            self.frames.append((self.horizon, pose))
        self._forecast = fc

    def _take(self, k: int) -> bool:
        """A new forecast from the present (tick ``k``), stepped through the ticks predicted
        already; False when one of them is no longer known."""
        fc = Forecast(self.scheduler)
        self._segments, self._blocked, self._forecast = fc.segments, False, None
        for j in range(k + 1, self.horizon + 1):
            if not fc.pose_at(j * self.period_s).known:
                self._blocked = True
                return False
        self.horizon = max(self.horizon, k)
        self._forecast = fc
        return True

    def frames_for(self, i: int, k: int) -> list[tuple[np.ndarray, np.ndarray, float]]:
        """``(rotations, root_translation, time_s)`` of the ticks sink ``i`` has not had yet, up to
        ``k`` plus its own look-ahead, in order."""
        last, out = k + self.ticks[i], []
        for j, p in self.frames:
            if self._sent[i] < j <= last:
                out.append((p.rotations, p.root_translation, p.time_s))
                self._sent[i] = j
        return out


class ControlLoop:
    """Fixed-rate pose emission from a :class:`Scheduler` to sinks.

    Parameters
    ----------
    scheduler : Scheduler
    sinks : list
        Objects with ``send(rotations (24, 3, 3), root_translation (3,), time_s)``; one with
        ``look_ahead_s`` > 0 is called with ``ahead=`` too (:class:`LookAhead`).
    rate_hz : float
        Ticks per second, up to 200 (default 50).
    realtime_priority : int, optional
        Run the real-time thread under ``SCHED_FIFO`` at this priority (1-99; Linux, needs root or
        CAP_SYS_NICE), and the clocked sinks' clock processes one above it (:func:`clock_priority`). It sleeps between ticks, so it takes
        little CPU from anything else; on a loaded machine it keeps the ticks on time. A refusal
        stops the loop with ConfigError.
    lead_s : float
        How long before its due time each tick's pose is computed (real time, and
        :meth:`run_until`'s callers add it to the audio heard, so both see the same timing).
    """

    def __init__(self, scheduler: Scheduler, sinks: list, *, rate_hz: float = 50.0,
                 realtime_priority: int | None = None, lead_s: float = 0.0) -> None:
        if not 0 < rate_hz <= MAX_RATE_HZ:
            raise ConfigError(f"control rate (rate_hz) must be in (0, {MAX_RATE_HZ:g}] Hz, got {rate_hz}")
        self.scheduler = scheduler
        self.sinks = list(sinks)
        self.rate_hz = float(rate_hz)
        if realtime_priority is not None and not 1 <= realtime_priority <= 99:
            raise ConfigError(f"real-time priority (realtime_priority) must be 1..99, got {realtime_priority}")
        self.realtime_priority = realtime_priority
        self.period_s = 1.0 / self.rate_hz
        if not 0.0 <= lead_s <= 0.5:
            raise ConfigError(f"control lead (lead_s) must be in [0, 0.5] s, got {lead_s}")
        self.lead_s = float(lead_s)
        self.stats = ControlStats()
        asking = [(i, look_ahead_ticks(getattr(s, "look_ahead_s", 0.0) or 0.0, self.rate_hz))
                  for i, s in enumerate(self.sinks)]
        asking = [(i, n) for i, n in asking if n > 0]
        self._ahead_of = {i: j for j, (i, _) in enumerate(asking)}  # sink index -> its index in the look-ahead
        self.look_ahead = LookAhead(scheduler, self.period_s, [n for _, n in asking]) if asking else None
        self.end_s: float | None = None  # real time: no tick after this stream time (the music's end)
        self.next_tick = 0
        self.last_pose: ScheduledPose | None = None
        self._markers: deque = deque()  # (beat id, content phase) in increasing phase
        self.marker_times: dict = {}  # beat id -> stream time at which its pose left
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    # ------------------------------------------------------------------ shared

    def add_marker(self, beat_id, phase: float) -> None:
        """Record when the first pose at content phase >= ``phase`` leaves (thread-safe)."""
        with self._lock:
            self._markers.append((beat_id, float(phase)))

    def tick(self, time_s: float, *, emitted_s: float | None = None) -> ScheduledPose:
        """Emit the pose of stream time ``time_s`` to every sink.

        ``emitted_s`` is the stream time it actually leaves (``time_s`` when not given).
        """
        pose = self.scheduler.pose_at(time_s)
        ahead = self.look_ahead
        if ahead is not None:
            k = round(time_s / self.period_s)
            ahead.update(k)
        for i, sink in enumerate(self.sinks):
            if ahead is not None and i in self._ahead_of:
                sink.send(pose.rotations, pose.root_translation, pose.time_s,
                          ahead=ahead.frames_for(self._ahead_of[i], k))
            else:
                sink.send(pose.rotations, pose.root_translation, pose.time_s)
        self.stats.ticks += 1
        self.last_pose = pose
        with self._lock:
            while self._markers and pose.phase >= self._markers[0][1] - 1e-9 and pose.dance_weight > 0:
                beat_id, _ = self._markers.popleft()
                self.marker_times[beat_id] = time_s if emitted_s is None else emitted_s
        return pose

    # ------------------------------------------------------------------ fast (caller's thread)

    def run_until(self, time_s: float) -> int:
        """Emit every tick whose stream time is <= ``time_s``; returns how many were emitted."""
        n = 0
        while self.next_tick * self.period_s <= time_s + 1e-9:
            self.tick(self.next_tick * self.period_s)
            self.next_tick += 1
            n += 1
        return n

    # ------------------------------------------------------------------ real time (own thread)

    def start(self, start_wall_s: float) -> None:
        """Start the real-time thread; stream time 0 is ``start_wall_s`` on ``time.perf_counter``."""
        if self._thread is not None:
            raise RuntimeError("control loop already started")
        self.start_wall_s = float(start_wall_s)
        # Ticks already past when the loop starts are not underruns: begin at the next one.
        elapsed = time.perf_counter() - self.start_wall_s
        self.next_tick = max(self.next_tick, int(np.ceil(elapsed * self.rate_hz)))
        for sink in self.clocked_sinks:
            sink.start_clock(self.start_wall_s, self.period_s, clock_priority(self.realtime_priority))
        self._started_s = time.perf_counter()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="mdot-control", daemon=True)
        self._thread.start()

    @property
    def clocked_sinks(self) -> list:
        """The sinks that send each pose at its due time on their own clock."""
        return [s for s in self.sinks if getattr(s, "clocked", False)]

    def _run(self) -> None:
        try:
            if self.realtime_priority is not None:
                set_realtime_priority(self.realtime_priority, "the control loop")
            lead = self.lead_s
            while not self._stop.is_set():
                t_stream = self.next_tick * self.period_s
                if self._past_end(t_stream):
                    self._stop.wait()  # the music is over: nothing to compute ahead (the lead) past it
                    break
                due = self.start_wall_s + t_stream
                left = due - lead - time.perf_counter()
                if left > 0:
                    if self._stop.wait(left):
                        break
                now = time.perf_counter()
                delay = wake_delay_s(now, due, lead, self._started_s)
                if delay >= self.period_s:
                    self.stats.stalls_s.append(delay)
                    self.stats.stall_at_s.append(now)
                if now - due >= self.period_s:  # missed at least one due time: skip, don't bunch
                    missed = int((now - due) // self.period_s)
                    self.stats.underruns += missed
                    self.next_tick += missed
                    t_stream = self.next_tick * self.period_s
                    due = self.start_wall_s + t_stream
                    if self._past_end(t_stream):  # the skip went past the music's end
                        self._stop.wait()
                        break
                self.stats.jitter_s.append(max(wake_delay_s(now, due, lead, self._started_s), 0.0))
                # A queued pose leaves at its due time; one sent now leaves now.
                self.tick(t_stream, emitted_s=t_stream if lead > 0 else now - self.start_wall_s)
                done = time.perf_counter()
                behind = wake_delay_s(done, due, lead, self._started_s)
                if behind >= self.period_s:
                    self.stats.behind_s.append(behind)
                    self.stats.behind_at_s.append(done)
                self.next_tick += 1
        except BaseException as exc:  # a failing sink stops the loop; the stream re-raises it
            self.error = exc

    def _past_end(self, t_stream: float) -> bool:
        return self.end_s is not None and t_stream > self.end_s + 1e-9

    def stop(self) -> None:
        """Stop the thread (if running) and wait for it; the clocked sinks play out their queues."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
            for sink in self.clocked_sinks:
                sink.stop_clock()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()
