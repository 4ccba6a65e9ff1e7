"""The live performance: audio blocks in, a dance out, one generated beat at a time.

::

    source block -> StreamingFeatures.push -> OnlineBeatTracker.push -> beat event
      -> music of the interval that just ended (beat_features of the heard frames)
      -> Generator.step -> Scheduler.push (10 key poses on the predicted interval)
    ControlLoop (fixed rate) -> Scheduler.pose_at -> sinks

Threads: the audio device (or the paced file's producer) only posts blocks; the calling thread
runs features, tracker and model (torch on one intra-op thread); the control loop has its own
thread and computes each pose ``queue_lead_s`` before it is due; the simulator and the robot
(clocked process sinks) send it at its time from their own processes, so a stall of the live
process shorter than the lead costs no tick (in real time the interpreter's switch interval is
also lowered and the objects alive at the start are frozen out of garbage collection). With a
``fast`` source there is no thread at all: after each block the control loop emits the ticks up
to the audio heard so far plus the same lead, so a file-driven run is deterministic and dances
as a real-time one.

Causality: the music slice for beat ``i`` covers ``[b_{i-1}, b_i)`` from the frames heard when the
tracker announces ``b_i`` (a little before it: the part not yet heard holds the last frame, as
:func:`mdot_live.audio.features.beat_features` does at an edge).
"""

from __future__ import annotations

import gc
import sys
import time
from contextlib import ExitStack
from dataclasses import dataclass, field, replace

import numpy as np

from mdot_live.core import shutdown
from mdot_live.audio.sources import AudioSource
from mdot_live.live.control_loop import ControlLoop
from mdot_live.core.errors import AudioError, ConfigError
from mdot_live.live.scheduler import Scheduler
from mdot_live.live.timing import BeatTiming, lead_frames

__all__ = ["BEAT_TIMES_COLUMNS", "BeatRecord", "FeatureHistory", "Performance", "PerformanceConfig",
           "PerformanceReport", "beat_times"]


@dataclass(frozen=True)
class PerformanceConfig:
    """Knobs of a performance.

    Attributes
    ----------
    style : str
        A style the generator knows, or "auto" (the live style recogniser, docs/beats.md "Style").
    seed : int
        Generator seed (start pose and per-beat noise).
    control_rate_hz : float
        Control loop rate, up to 200 Hz.
    beat_lock : bool
        Land each beat's kinematic accent on the beat (:class:`~mdot_live.live.scheduler.Scheduler`).
    lead_s : float
        How long before a predicted beat the tracker announces it (rounded to feature frames). The
        scheduler gets the beat ``lead_s - queue_lead_s`` (80 ms) before playback reaches it, as
        ``mdot generate`` does (:func:`mdot_live.live.offline.dance_to_beats`); beat lock needs that
        slack to aim at accents on or just after the beat.
    history_s : float
        Feature frames kept for the beat slices.
    realtime_priority : int or None
        ``SCHED_FIFO`` priority of the control thread (and of the clocked sinks' processes) in real
        time (None: ordinary).
    queue_lead_s : float
        How far ahead of the audio heard the control loop computes poses (real time: before they
        are due; a clocked sink sends each at its time, so a stall of the live process shorter
        than this costs no tick, one up to a period longer a pose handed over late). The same in
        fast mode, so both dance alike. Its cost: what the audio tells (an early or late beat, a
        tempo change, beats resuming) reaches the poses this long after it is heard (the fade to
        idle when beats stop is timed on the stream clock: unchanged). 80 ms: at 40 the live
        process's 42-89 ms stalls cost ticks (docs/experiments.md).
    beat_grid : int
        Announced beats a least-squares beat grid is fitted through (:class:`~mdot_live.beats.grid.
        BeatGrid`); the model, the music slices and the scheduler get the grid's times and
        intervals, steadier than the tracker's own (docs/live.md). 0: the tracker's beats as
        announced.
    """

    style: str = "auto"
    seed: int = 0
    control_rate_hz: float = 50.0
    beat_lock: bool = True
    lead_s: float = 0.16
    history_s: float = 8.0
    realtime_priority: int | None = None
    queue_lead_s: float = 0.08
    beat_grid: int = 8

    def __post_init__(self) -> None:
        if self.beat_grid < 0:
            raise ConfigError(f"beat_grid {self.beat_grid} must be 0 (off) or a number of beats")
        if not 0.0 <= self.queue_lead_s < self.lead_s:
            raise ConfigError(f"queue_lead_s {self.queue_lead_s:g} s must be at least 0 and below the announcement "
                              f"lead_s {self.lead_s:g} s (a beat's poses are queued after it is announced)")

    def tracker(self, feature_config, **kwargs):
        """The online beat tracker of a performance with these settings: it announces each beat
        ``lead_s`` ahead (:func:`mdot_live.live.timing.lead_frames`); ``kwargs`` go to
        :class:`~mdot_live.beats.tracker.OnlineBeatTracker` (``activation=``, say)."""
        from mdot_live.beats.tracker import OnlineBeatTracker

        return OnlineBeatTracker(feature_config, lead_frames=lead_frames(self.lead_s, feature_config.fps), **kwargs)


@dataclass
class BeatRecord:
    """Timing of one beat through the pipeline (stream seconds; compute times in milliseconds).

    ``arrival_s`` is when the block holding the announcement reached the worker (its end time
    in fast mode), ``ready_s`` when the poses were queued, ``pose_s`` when the first pose at the
    beat's phase left the control loop (None until it has).
    """

    index: int
    time_s: float
    emitted_s: float
    interval_s: float
    confidence: float
    block_end_s: float
    arrival_s: float
    features_ms: float
    tracker_ms: float
    step_ms: float
    ready_s: float
    phase: float
    tracked_s: float = float("nan")
    pose_s: float | None = None


BEAT_TIMES_COLUMNS = ("announced_at_s", "beat_s", "interval_s")
"""The columns of :func:`beat_times` (and of the recording's ``beat_times``)."""


def beat_times(beats: list[BeatRecord]) -> np.ndarray:
    """The danced beats as an array ``(n_beats, 3)``, columns :data:`BEAT_TIMES_COLUMNS`: when the
    tracker announced each (``emitted_s``), the time it was announced for as danced (``time_s``,
    on the beat grid) and its interval, stream seconds."""
    return np.array([[b.emitted_s, b.time_s, b.interval_s] for b in beats], dtype=np.float64).reshape(-1, 3)


@dataclass
class PerformanceReport:
    """What a performance did: its beats, the control loop's and the source's counters.

    ``underruns``, ``jitter_*``: where the poses leave, i.e. the clocked sinks' processes when
    there are any (the worst one's underruns, their jitter pooled), else the control thread.
    ``late_poses``: ticks the live process computed a whole period or more after they were due;
    ``stall_max_ms``: its longest wake-up delay (a clocked sink hides one shorter than the lead).
    ``meter``, ``tempo_bpm``: the tracker's last estimates while it heard a beat (0, NaN: none).
    """

    style: str | None
    style_note: str
    duration_s: float
    beats: list[BeatRecord]
    ticks: int
    underruns: int
    jitter_p50_ms: float
    jitter_p99_ms: float
    dropped_blocks: int
    overflows: int
    blocks: int
    interrupted: bool = False
    step_ms: list[float] = field(default_factory=list)
    late_poses: int = 0
    stall_max_ms: float = 0.0
    meter: int = 0
    tempo_bpm: float = float("nan")

    def beat_times(self) -> np.ndarray:
        """The danced beats, ``(n_beats, 3)``: :data:`BEAT_TIMES_COLUMNS` (as the recording keeps them)."""
        return beat_times(self.beats)

    def latency_ms(self, beat_times_s: np.ndarray | None = None) -> np.ndarray:
        """Beat-to-first-pose latency per beat, ms: ``pose_s`` minus the beat's time.

        Parameters
        ----------
        beat_times_s : array, optional
            The true beats of the audio (each record is matched to the nearest); the tracker's
            predicted times when omitted.
        """
        recs = [b for b in self.beats if b.pose_s is not None]
        if not recs:
            return np.zeros(0)
        pose = np.array([b.pose_s for b in recs])
        pred = np.array([b.time_s for b in recs])
        if beat_times_s is None:
            ref = pred
        else:
            truth = np.asarray(beat_times_s, dtype=np.float64)
            ref = truth[np.abs(pred[:, None] - truth[None, :]).argmin(axis=1)]
        return (pose - ref) * 1e3


class FeatureHistory:
    """The latest feature frames, with the stream index of the first one kept."""

    def __init__(self, dim: int, capacity: int) -> None:
        self.capacity = int(capacity)
        self._buf = np.zeros((2 * self.capacity, dim), dtype=np.float32)
        self._n = 0
        self.first_index = 0  # stream index of self.frames[0]

    def append(self, frames: np.ndarray) -> None:
        if len(frames) > self.capacity:  # only the newest `capacity` frames are ever needed
            self.first_index += self._n + len(frames) - self.capacity
            self._n = 0
            frames = frames[-self.capacity:]
        if self._n + len(frames) > len(self._buf):
            keep = self.capacity - len(frames)
            self._buf[:keep] = self._buf[self._n - keep:self._n]
            self.first_index += self._n - keep
            self._n = keep
        self._buf[self._n:self._n + len(frames)] = frames
        self._n += len(frames)

    @property
    def frames(self) -> np.ndarray:
        return self._buf[:self._n]

    @property
    def end_index(self) -> int:
        return self.first_index + self._n


class Performance:
    """One live performance over an audio source; :meth:`run` blocks until the music ends.

    Parameters
    ----------
    source : AudioSource
        Blocks at the generator's feature sample rate.
    generator : mdot_live.dance.generator.Generator
    sinks : list
        Pose sinks (opened and closed here, closed even on Ctrl-C or an error).
    config : PerformanceConfig
    tracker : mdot_live.beats.tracker.OnlineBeatTracker, optional
        Built from the generator's feature config and ``config.lead_s`` when omitted.
    style_hint : str, optional
        With ``style="auto"``, the style the input is known to be in (the demo music's).
    status : mdot_live.live.status.StatusLine, optional
    """

    def __init__(self, source: AudioSource, generator, sinks: list, *, config: PerformanceConfig | None = None,
                 tracker=None, style_hint: str | None = None, status=None) -> None:
        self.source = source
        self.generator = generator
        self.sinks = list(sinks)
        self.config = config or PerformanceConfig()
        fc = generator.feature_config
        if source.sr != fc.sr:
            raise AudioError(f"{source.name} delivers {source.sr} Hz, the generator's features need {fc.sr} Hz")
        if self.config.style != "auto" and self.config.style not in generator.styles:
            raise ConfigError(f"unknown style {self.config.style!r}; the generator knows "
                              f"{', '.join(generator.styles)} (or auto)")
        if tracker is None:
            tracker = self.config.tracker(fc)
        self.tracker = tracker
        self.timing = BeatTiming(self.config.beat_grid)
        self.style_hint = style_hint
        self.status = status
        self.feature_fps = fc.fps
        start_rot, start_trans = self._start_pose(style_hint if style_hint in generator.styles else None)
        self.scheduler = Scheduler(beat_lock=self.config.beat_lock, idle_root_translation=start_trans,
                                   idle_rotations=start_rot)
        self.control = ControlLoop(self.scheduler, self.sinks, rate_hz=self.config.control_rate_hz,
                                   realtime_priority=self.config.realtime_priority,
                                   lead_s=self.config.queue_lead_s)
        self.beats: list[BeatRecord] = []
        self.step_ms: list[float] = []
        self.style: str | None = None
        self.style_note = ""
        self.meter: int | None = None  # the tracker's last estimates while it heard a beat
        self.tempo_bpm: float | None = None
        self._state = None
        self._events_seen = 0
        # style="auto" without a known input style: the live style recogniser (its weights are
        # checked here, before anything starts), fed every block's frames as the tracker is.
        self.recogniser = None
        if self.config.style == "auto" and style_hint is None:
            from mdot_live.beats.style_recogniser import StyleRecogniser

            self.recogniser = StyleRecogniser(feature_config=fc)

    def _start_pose(self, style: str | None):
        """The idle pose before the first beat: the generator's start pose for this seed
        (:meth:`~mdot_live.dance.generator.Generator.start_pose`, the pose the dance then starts
        from), of ``style`` or, while the style is not known yet, of the generator's first style."""
        rot, trans = self.generator.start_pose(style if style is not None else self.generator.styles[0],
                                               self.config.seed)
        return np.asarray(rot, dtype=np.float64), np.asarray(trans, dtype=np.float64)

    # ------------------------------------------------------------------ style

    def _choose_style(self) -> str | None:
        """The style to dance now.

        ``--style`` wins, then the input's known style (the demo's); else the live style recogniser
        (:class:`~mdot_live.beats.style_recogniser.StyleRecogniser`) decides within 8 s of music and
        may revise once (the caller restyles); until it decides, a provisional style."""
        cfg = self.config
        if cfg.style != "auto":
            self.style_note = "style given"
            return cfg.style
        if self.style_hint is not None:
            self.style_note = "style of the input (auto)"
            return self.style_hint
        decision = self.recogniser.decision
        if decision is None:
            return self._provisional_style()
        style = decision.style
        if style not in self.generator.styles:  # a generator without that style: the tempo rule's
            style = self._tempo_rule_style()
            self.style_note = f"{decision.note}; the generator has no {decision.style}: {style} (auto)"
            return style
        self.style_note = f"{decision.note} (auto)"
        return style

    def _provisional_style(self) -> str | None:
        """Before the recogniser decides: dance from the first beat (start fast) in the style it
        finds most probable so far, else the tempo rule's, and keep that one until the decision
        (which may change it once, then revise once)."""
        if self.style is not None:
            return self.style
        probs = self.recogniser.probs or {}
        probs = {s: p for s, p in probs.items() if s in self.generator.styles}
        if probs:
            style = max(probs, key=probs.get)
            why = f"p={probs[style]:.2f} so far"
        else:
            style, why = self._tempo_rule_style(), "from the tempo"
        self.style_note = f"provisional {style} ({why}) until the style recogniser decides, by 8 s (auto)"
        return style

    def _tempo_rule_style(self) -> str:
        """The tempo rule's style (:func:`~mdot_live.beats.style.style_guess`; 4/4 without a meter),
        or the generator's first style where it knows none of that name."""
        from mdot_live.beats.style import style_guess

        style = style_guess(meter=self.tracker.meter or 4, tempo_bpm=self.tracker.tempo_bpm or 120.0)
        return style if style in self.generator.styles else self.generator.styles[0]

    # ------------------------------------------------------------------ one block

    def _now_s(self, block_end_s: float) -> float:
        if self.source.realtime and self.source.start_wall_s is not None:
            return time.perf_counter() - self.source.start_wall_s
        return block_end_s

    def _process(self, block: np.ndarray, block_end_s: float, features, history: FeatureHistory) -> None:
        arrival = self._now_s(block_end_s)
        t0 = time.perf_counter()
        frames = features.push(block)
        t1 = time.perf_counter()
        events = self.tracker.push(frames)
        t2 = time.perf_counter()
        history.append(frames)
        if self.recogniser is not None and len(frames):
            self.recogniser.update(frames, self.tracker)  # after the tracker, as in its cross-validation
        self.meter = self.tracker.meter or self.meter
        self.tempo_bpm = self.tracker.tempo_bpm or self.tempo_bpm
        for ev in events:
            self._events_seen += 1
            beat_time = self.timing.announce(ev.time_s, ev.interval_s)
            ev = replace(ev, time_s=beat_time.time_s, interval_s=beat_time.interval_s)
            style = self._choose_style()
            if self._state is None:
                if style is None:
                    continue
                self.style = style
                self._state = self.generator.init(style, self.config.seed)
            elif style is not None and style != self.style:  # the recogniser's one revision
                self.style = style
                self._state = self.generator.restyle(self._state, style)
            music = self._music_slice(history)
            s0 = time.perf_counter()
            beat, self._state = self.generator.step(self._state, music, ev.interval_s)
            step_ms = (time.perf_counter() - s0) * 1e3
            self.step_ms.append(step_ms)
            now = self._now_s(block_end_s) + self.control.lead_s  # where playback stands
            j = self.scheduler.push(beat_time_s=ev.time_s, interval_s=ev.interval_s, rotations=beat.rotations,
                                    root_translation=beat.root_translation, now_s=now,
                                    positions=beat.positions)
            phase = self.scheduler.beat_phase(j)
            self.control.add_marker(len(self.beats), phase)
            self.beats.append(BeatRecord(
                index=len(self.beats), time_s=ev.time_s, emitted_s=ev.emitted_s, interval_s=ev.interval_s,
                confidence=ev.confidence, block_end_s=block_end_s, arrival_s=arrival,
                features_ms=(t1 - t0) * 1e3, tracker_ms=(t2 - t1) * 1e3, step_ms=step_ms,
                ready_s=self._now_s(block_end_s), phase=phase, tracked_s=beat_time.tracked_s))

    def _music_slice(self, history: FeatureHistory) -> np.ndarray:
        """Features of ``[the beat before, the latest beat)`` resampled to 10 rows (heard frames only)."""
        from mdot_live.audio.features import beat_features

        beat_s, prev = self.timing.latest.time_s, self.timing.music_start_s()
        offset_s = history.first_index / self.feature_fps
        frames = history.frames
        if len(frames) == 0:
            return np.zeros((10, self.generator.feature_config.dim), dtype=np.float32)
        seg = beat_features(frames, feature_fps=self.feature_fps,
                            beat_times_s=np.array([prev - offset_s, beat_s - offset_s]))
        return seg[0]

    # ------------------------------------------------------------------ the whole run

    def run(self) -> PerformanceReport:
        """Perform until the source ends, :meth:`stop` is called, or Ctrl-C (``report.interrupted``).

        The sinks are closed in every case (robot eased to rest, recording written).
        """
        import torch

        from mdot_live.audio.features import StreamingFeatures

        torch.set_num_threads(1)
        features = StreamingFeatures(self.generator.feature_config)
        history = FeatureHistory(self.generator.feature_config.dim,
                                 int(self.config.history_s * self.feature_fps) + 1)
        realtime = self.source.realtime
        switch = sys.getswitchinterval()
        interrupted = False
        samples = 0
        # From here a stop signal only sets the stop event (mdot_live.core.shutdown): it is checked while the
        # outputs open and after every block, and every way out runs the same shutdown below (servos
        # eased to rest, recording written), which no further signal cuts short.
        with shutdown.deferred(), ExitStack() as stack:
            try:
                for sink in self.sinks:
                    if hasattr(sink, "__enter__"):
                        _enter_sink(stack, sink)
                shutdown.check()
                stack.enter_context(self.source)
                if realtime:
                    sys.setswitchinterval(0.0005)  # the control thread gets the GIL back within 0.5 ms
                    stack.callback(sys.setswitchinterval, switch)
                    # A full garbage collection walks every object (the model, torch, the modules: about
                    # 45 ms here) holding the GIL, long enough to miss control ticks. Everything alive
                    # now lives for the whole run: freeze it, so collections only walk newer objects.
                    gc.collect()
                    gc.freeze()
                    stack.callback(gc.unfreeze)
                    stack.callback(self.control.stop)
                for block in self.source.blocks():
                    shutdown.check()
                    if realtime and not self.control.running:
                        if self.control.error is not None:
                            raise self.control.error
                        if self.control.stats.ticks == 0:
                            self.control.end_s = self.source.duration_s  # None: a microphone
                            self.control.start(self.source.start_wall_s)
                    samples += len(block)
                    end_s = samples / self.source.sr
                    self._process(block, end_s, features, history)
                    if not realtime:
                        self.control.run_until(min(end_s + self.control.lead_s, self.source.duration_s or end_s))
                    self._show_status(end_s)
                shutdown.check()
                if realtime and self.source.duration_s is not None and not self.source._stop.is_set():
                    left = self.source.start_wall_s + self.source.duration_s - time.perf_counter()
                    if left > 0 and shutdown.wait(left):
                        shutdown.check()
                if self.control.error is not None:
                    raise self.control.error
            except KeyboardInterrupt:  # Ctrl-C, SIGTERM or stop(): stop cleanly, sinks closed below, report kept
                interrupted = True
            finally:
                self.control.stop()
                if self.status is not None:
                    self.status.close()
        return self.report(samples / self.source.sr, interrupted)

    def stop(self) -> None:
        """End the performance after the current block (thread-safe)."""
        self.source.stop()

    def report(self, duration_s: float, interrupted: bool = False) -> PerformanceReport:
        for b in self.beats:
            b.pose_s = self.control.marker_times.get(b.index)
        st = self.control.stats
        underruns, jitter = st.underruns, np.fromiter(st.jitter_s, dtype=np.float64)
        clocked = self.control.clocked_sinks
        if clocked and self.control.stats.ticks:
            underruns = max(s.underruns for s in clocked)
            jitter = np.concatenate([s.jitter_s for s in clocked])
        p50, p99 = (float(np.percentile(jitter, q) * 1e3) if jitter.size else float("nan") for q in (50, 99))
        return PerformanceReport(
            style=self.style, style_note=self.style_note, duration_s=duration_s, beats=list(self.beats),
            ticks=st.ticks, underruns=underruns, jitter_p50_ms=p50, jitter_p99_ms=p99,
            dropped_blocks=self.source.stats.dropped_blocks, overflows=self.source.stats.overflows,
            blocks=self.source.stats.blocks, interrupted=interrupted, step_ms=list(self.step_ms),
            late_poses=st.underruns, stall_max_ms=max(st.jitter_s, default=0.0) * 1e3,
            meter=self.meter or 0, tempo_bpm=float(self.tempo_bpm or "nan"))

    def recording_keys(self) -> dict:
        """What the performance heard, as the recording keeps it beside the motion (docs/live.md):
        ``style``, ``style_note``, ``meter`` (0: unknown), ``tempo_bpm`` (NaN: none), ``beat_times``
        (:func:`beat_times`) and ``beat_times_columns``. What is known so far when asked mid-run
        (the :class:`~mdot_live.live.recorder.Recorder` asks as it closes, an interrupted run too)."""
        return {"style": self.style or "", "style_note": self.style_note, "meter": np.int64(self.meter or 0),
                "tempo_bpm": np.float64(self.tempo_bpm or "nan"), "beat_times": beat_times(self.beats),
                "beat_times_columns": np.array(BEAT_TIMES_COLUMNS)}

    def _show_status(self, time_s: float) -> None:
        if self.status is None:
            return
        from mdot_live.live.status import StatusLine

        lat = None  # the latest beat whose first pose has left (the newest is announced ahead of it)
        for beat in reversed(self.beats[-4:]):
            pose_s = self.control.marker_times.get(beat.index)
            if pose_s is not None:
                lat = (pose_s - beat.time_s) * 1e3
                break
        self.status.show(StatusLine.format(
            time_s=time_s, tempo_bpm=self.tracker.tempo_bpm, beats=len(self.beats), latency_ms=lat,
            dropped_blocks=self.source.stats.dropped_blocks + self.source.stats.overflows,
            underruns=self._underruns_now(), style=self.style))

    def _underruns_now(self) -> int:
        clocked = self.control.clocked_sinks
        return max(s.underruns for s in clocked) if clocked else self.control.stats.underruns


def _enter_sink(stack: ExitStack, sink) -> None:
    """Open ``sink`` into ``stack`` (closed with it), giving up promptly on a stop request
    (:meth:`ProcessSink.open_unless` for a sink in a process of its own, which takes seconds to
    open). Raises :class:`~mdot_live.core.shutdown.StopRequested` on a stop."""
    from mdot_live.live.process_sink import ProcessSink

    shutdown.check()
    if not isinstance(sink, ProcessSink):
        stack.enter_context(sink)
        return
    if sink.open_unless(shutdown.requested):
        stack.push(sink.__exit__)
    shutdown.check()
