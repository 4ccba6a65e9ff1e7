"""Online beat tracking: a causal beat-activation network and a tempo/phase filter that predicts beats.

Pipeline, one feature frame (50 fps) at a time, never looking ahead:

1. Beat activation ``a_t`` in [0, 1]: the mean of an ensemble of small GRU networks
   (:class:`BeatActivationEnsemble` of :class:`BeatActivationNet`, weights in
   ``mdot_live/assets/beat_net_seed*.npz`` and ``beat_net_flux_seed*.npz``, trained by
   ``training/train_beat_net.py``) reads the shared feature frames (MFCC, delta, chroma, onset
   strength; the "flux" nets also a band-wise spectral flux rebuilt from the MFCC, see
   :func:`beat_net_inputs`). When only onset strength is available the
   tracker normalises it adaptively instead.
2. Tempo and phase: a forward (filtering) pass of the bar-pointer hidden Markov model of
   Krebs, Böck & Widmer [1]_: hidden state = (beat interval ``T`` in frames, position ``p`` in
   ``0..T-1``); ``p`` advances one step per frame, tempo may change only at the beat with
   probability ``∝ exp(-λ |T'/T - 1|)``, and a small uniform jump ``ε``, applied only in frames
   where an activation peak comes where the prediction expects no beat, lets the filter follow an
   abrupt tempo change. Beat states (``p`` near 0) emit ``a_t``, the others ``(1 - a_t)/(λ_obs - 1)``
   (with a missed-beat probability ``m``, beat states emit ``(1 - m) a_t + m (1 - a_t)/(λ_obs - 1)``;
   ``m`` rises in weak passages, where the activation has not peaked for 2 s).
3. Prediction: the most probable state gives the frames until its next beat and the interval;
   when the beat is ``lead_frames`` or fewer frames away (0: it falls in the current frame) the
   tracker commits to it and emits a :class:`BeatEvent` with the predicted time, the stream time at
   emission, the predicted interval to the following beat and a confidence. The time and interval
   are posterior means over the states near the most probable one, so they are not held to the
   frame grid (a 34.5-frame beat is not announced 34 and 35 frames apart in turn). A beat the most
   probable state jumped across (it is now at most ``late_frames`` past it) is announced late.
   For music of a known style, :func:`style_tracker_settings` narrows the tempo prior to the
   style's beat interval.
4. "No beat": a predicted beat counts as heard when the activation near it peaks above
   ``min_peak``; events are emitted only while at least 2 of the last 3 predicted beats were heard
   and the input is not silent for more than 1.1 beat intervals. So one missed beat is ridden
   through, while noise, silence or a break stop the beats within about two beats. The
   confidence reported is a running average of those peaks.

Meter (3 or 4 beats a bar) is guessed from beat-synchronous accents and harmonic change, and with
it a dance-style guess.

References
----------
.. [1] F. Krebs, S. Böck and G. Widmer, "An Efficient State Space Model for Joint Tempo and Meter
   Tracking", Proc. ISMIR, 2015.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from mdot_live.audio.features import FeatureConfig, StreamingFeatures
from mdot_live.beats.activation import BeatActivationEnsemble, BeatActivationNet, OnsetActivation
from mdot_live.beats.meter import MeterGuess
from mdot_live.beats.style import style_guess
from mdot_live.beats.tempo import TempoPhaseFilter
from mdot_live.core.errors import ConfigError, DataError

__all__ = ["BeatEvent", "MIN_MUSIC_BEATS", "OnlineBeatTracker", "heard_beats"]

WEAK_MISS_PROBABILITY = 0.8
"""Missed-beat probability the tracker's filter rises towards in a weak passage (see ``weak_peak``)."""


@dataclass(frozen=True)
class BeatEvent:
    """One beat, as the online tracker announces it.

    Attributes
    ----------
    time_s : float
        Predicted time of the beat on the stream clock, in seconds.
    emitted_s : float
        Stream time at which the tracker announced it (the end of the latest frame it had read).
        A live consumer can act at ``max(time_s, emitted_s)`` at the earliest.
    interval_s : float
        Predicted interval to the following beat, in seconds.
    confidence : float
        0..1: running average of the beat activation found at the last predicted beats.
    beat_in_bar : int or None
        1 for a downbeat, 2.. for the others, None while the meter is unknown.
    """

    time_s: float
    emitted_s: float
    interval_s: float
    confidence: float
    beat_in_bar: int | None = None


class OnlineBeatTracker:
    """Causal beat tracker that announces each beat in the frame it falls in (or earlier).

    Parameters
    ----------
    feature_config : FeatureConfig, optional
        Frames passed to :meth:`push` come from :class:`~mdot_live.audio.features.StreamingFeatures`
        with this config (default config when both this and ``onset_fps`` are omitted).
    onset_fps : float, optional
        Instead of frames, :meth:`push` receives onset-strength values at this rate.
    activation : "net" or "onset" or BeatActivationNet or BeatActivationEnsemble, optional
        With frames, the shipped ensemble (default, :data:`~mdot_live.beats.activation.DEFAULT_BEAT_NETS`) or other networks
        (any object with their ``push(frames)``, ``reset()`` and ``feature_config``); "onset" uses
        the onset column alone. With ``onset_fps`` only "onset" applies.
    min_bpm, max_bpm : float
        Tempo range.
    lead_frames : int
        How many frames before the predicted beat it is announced: 0 (default) announces it in
        the first frame stamped after the beat, with the interval to the next one predicted;
        1 or more announce it ahead, at some cost in accuracy.
    min_peak : float
        Activation peak (0..1) for a predicted beat to count as heard; with fewer than 2 of the
        last 3 heard the tracker is in its "no beat" state and withholds events.
    late_frames : int
        A beat the most probable state passed at most this many frames ago without announcing it
        (it jumped across the beat), whatever the state before it, is announced late instead of
        dropped.
    miss_probability : float
        Probability that the activation misses a beat (beat states then emit like non-beat
        ones): above 0 a sparse activation, where only some beats are heard, pulls the tempo
        less towards the slowest period that fits the heard ones.
    surprise_threshold : float
        The uniform jump (``jump_probability``) applies only in frames whose activation is a
        surprise, ``a_t (1 - P(beat state | past)) > surprise_threshold`` (default 0.5): a tempo
        change is followed, a weak passage does not re-phase the filter.
    weak_peak : float
        In a weak passage the missed-beat probability rises towards :data:`WEAK_MISS_PROBABILITY`:
        ``m_t = max(miss_probability, WEAK_MISS_PROBABILITY * max(0, 1 - peak_t / weak_peak))``
        with ``peak_t`` the largest activation of the last 2 s (default 0.4).
    soft_window_frames : float
        An event's ``time_s`` and ``interval_s`` are the posterior means over the states whose
        nearest beat lies within this many frames of the most probable state's (default 4), so
        they are not quantised to the frame grid; when that would not come after the previous
        event's time, the most probable state's frame is used. Which frame announces a beat, and
        everything the tracker keeps, do not depend on it.

    How the filter settings were chosen: docs/experiments.md ("Beat tracker").

    Examples
    --------
    >>> tracker = OnlineBeatTracker()
    >>> events = tracker.push_audio(np.zeros(24000, dtype=np.float32))
    >>> events
    []
    """

    def __init__(
        self,
        feature_config: FeatureConfig | None = None,
        *,
        onset_fps: float | None = None,
        activation: str | BeatActivationNet | BeatActivationEnsemble = "net",
        min_bpm: float = 55.0,
        max_bpm: float = 215.0,
        transition_lambda: float = 100.0,
        observation_lambda: int = 12,
        jump_probability: float = 1e-5,
        miss_probability: float = 0.0,
        tempo_prior_bpm: float | None = 120.0,
        tempo_prior_octaves: float = 1.0,
        lead_frames: int = 0,
        min_peak: float = 0.05,
        late_frames: int = 3,
        latency_s: float | None = None,
        surprise_threshold: float = 0.5,
        weak_peak: float = 0.4,
        soft_window_frames: float = 4.0,
    ) -> None:
        if onset_fps is not None and feature_config is not None:
            raise ConfigError("give feature_config or onset_fps, not both")
        if lead_frames < 0:
            raise ConfigError(f"lead_frames must be >= 0, got {lead_frames}")
        if not 0.0 <= miss_probability < 1.0:
            raise ConfigError(f"miss_probability must be in [0, 1), got {miss_probability}")
        if surprise_threshold is None or not 0.0 <= surprise_threshold < 1.0:
            raise ConfigError(f"surprise_threshold must be in [0, 1), got {surprise_threshold}")
        if not weak_peak > 0.0:
            raise ConfigError(f"weak_peak must be > 0, got {weak_peak}")
        if soft_window_frames is None or not soft_window_frames >= 0.0:
            raise ConfigError(f"soft_window_frames must be >= 0, got {soft_window_frames}")
        self.feature_config = feature_config if onset_fps is None else None
        if onset_fps is None and self.feature_config is None:
            self.feature_config = FeatureConfig()
        self.fps = float(onset_fps) if onset_fps is not None else self.feature_config.fps
        if not isinstance(activation, str):
            self._net = copy.copy(activation)  # own streaming state, shared weights
        elif activation == "net" and onset_fps is None:
            self._net = BeatActivationEnsemble.load()
        elif activation == "onset":
            self._net = None
        else:
            raise ConfigError(f"unknown activation {activation!r} (use 'net' with frames, or 'onset')")
        if self._net is not None and self._net.feature_config != self.feature_config:
            raise ConfigError(f"the beat network was trained on a different feature config "
                              f"({self._net.feature_config}) than the tracker's ({self.feature_config})")
        self._onset = OnsetActivation(self.fps)
        self._filter = TempoPhaseFilter(
            fps=self.fps,
            min_bpm=min_bpm,
            max_bpm=max_bpm,
            transition_lambda=transition_lambda,
            observation_lambda=observation_lambda,
            jump_probability=jump_probability,
            miss_probability=miss_probability,
            tempo_prior_bpm=tempo_prior_bpm,
            tempo_prior_octaves=tempo_prior_octaves,
            surprise_threshold=float(surprise_threshold),
            weak_miss_probability=WEAK_MISS_PROBABILITY,
            weak_peak=weak_peak,
        )
        self.lead_frames = int(lead_frames)
        self.min_peak = float(min_peak)
        self.late_frames = int(late_frames)
        self.soft_window_frames = float(soft_window_frames)
        # Frame k is stamped at the end of its window: a beat first shows in the frame stamped up to
        # one hop after it, so on average half a frame earlier than the stamp.
        self.latency_s = 0.5 / self.fps if latency_s is None else float(latency_s)
        self._features: StreamingFeatures | None = None
        self._meter = MeterGuess()
        self.reset()

    # -- state ---------------------------------------------------------------------------------
    def reset(self) -> None:
        """Start a new stream."""
        self._filter.reset()
        self._onset.reset()
        if self._net is not None:
            self._net.reset()
        if self._features is not None:
            self._features = StreamingFeatures(self.feature_config)
        self._meter.reset()
        self.n_frames = 0
        self._act_hist = np.zeros(8)  # recent activations, newest last
        self._last_beat_frame = -(10**9)
        self._pending_check: list[int] = []  # internal beat frames awaiting their salience
        self._salience = 0.0
        self._heard: list[bool] = []  # of the last predicted beats
        self._silent_frames = 0
        self._interval_frames = float(np.mean(self._filter.intervals))
        self._beat_index = 0
        self._beat_chroma: np.ndarray | None = None  # chroma summed since the last passed beat
        self._last_time_s = -np.inf  # of the last event

    @property
    def time_s(self) -> float:
        """Stream time of the latest frame read."""
        return self.n_frames / self.fps

    @property
    def _in_silence(self) -> bool:
        """Silent for longer than 1.1 beat intervals (a click track's pauses are shorter)."""
        return self._silent_frames > max(self._silence_min_frames, 1.1 * self._interval_frames)

    @property
    def confidence(self) -> float:
        """Current confidence that there is a beat to follow (0 in silence)."""
        if self._in_silence:
            return 0.0
        return float(min(1.0, self._salience))

    @property
    def has_beat(self) -> bool:
        """False in the "no beat" state (silence, noise, a long break)."""
        return not self._in_silence and sum(self._heard[-3:]) >= 2

    @property
    def tempo_bpm(self) -> float | None:
        """Current tempo estimate, None while there is no beat."""
        return 60.0 * self.fps / self._interval_frames if self.has_beat else None

    @property
    def meter(self) -> int | None:
        """3 or 4 once guessed, else None."""
        return self._meter.meter if self.has_beat else None

    @property
    def meter_evidence(self) -> float:
        """Graded meter evidence: best downbeat contrast of 3/4 minus that of 4/4 (0 until 13 beats)."""
        return self._meter.evidence

    @property
    def interval_s(self) -> float:
        """The filter's current beat interval, seconds (also while there is no beat)."""
        return self._interval_frames / self.fps

    @property
    def style(self) -> str | None:
        """Dance-style guess from meter and tempo, or None."""
        return style_guess(meter=self.meter, tempo_bpm=self.tempo_bpm)

    _silence_min_frames = 10

    # -- input ---------------------------------------------------------------------------------
    def push_audio(self, block: np.ndarray) -> list[BeatEvent]:
        """Feed mono audio at ``feature_config.sr`` (any block size)."""
        if self.feature_config is None:
            raise ConfigError("push_audio needs a tracker built on feature frames, not onset values (onset_fps)")
        if self._features is None:
            self._features = StreamingFeatures(self.feature_config)
        return self.push(self._features.push(block))

    def push(self, values: np.ndarray) -> list[BeatEvent]:
        """Feed feature frames ``(n, dim)`` (or onset values ``(n,)`` with ``onset_fps``).

        Returns
        -------
        events : list of BeatEvent
            Beats announced while reading these frames (usually 0 or 1).
        """
        values = np.asarray(values, dtype=np.float64)
        if self.feature_config is not None:
            dim = self.feature_config.dim
            if values.ndim != 2 or (len(values) and values.shape[1] != dim):
                raise DataError(f"expected feature frames of shape (n, {dim}), got {values.shape}")
            if len(values) == 0:
                return []
            c = self.feature_config
            onset = values[:, c.onset_column]
            act = self._net.push(values) if self._net is not None else self._onset.push(onset)
            mean_db = values[:, 0] / np.sqrt(c.n_mels)  # ortho DCT: c0 = sum(dB) / sqrt(n_mels)
            silent = mean_db < c.log_floor_db + 3.0
            chroma = values[:, 2 * c.n_mfcc : 2 * c.n_mfcc + c.n_chroma]
        else:
            if values.ndim != 1:
                raise DataError(f"expected onset values of shape (n,), got {values.shape}")
            onset = values
            act = self._onset.push(onset)
            silent = onset <= 1e-6
            chroma = None
        events = []
        for i in range(len(act)):
            ev = self._step(act[i], bool(silent[i]), None if chroma is None else chroma[i])
            if ev is not None:
                events.append(ev)
        return events

    def _step(self, a: float, silent: bool, chroma: np.ndarray | None) -> BeatEvent | None:
        k = self.n_frames
        self.n_frames += 1
        self._act_hist = np.roll(self._act_hist, -1)
        self._act_hist[-1] = a
        self._silent_frames = self._silent_frames + 1 if silent else 0
        if chroma is not None:
            self._beat_chroma = chroma if self._beat_chroma is None else self._beat_chroma + chroma
        self._filter.step(a)
        # Salience of internal beats once their neighbourhood has been heard (2 frames later).
        while self._pending_check and k >= self._pending_check[0] + 2:
            kb = self._pending_check.pop(0)
            back = k - kb
            window = self._act_hist[-(back + 3) : len(self._act_hist) - back + 2]
            peak = float(window.max()) if window.size else 0.0
            self._salience = 0.7 * self._salience + 0.3 * peak
            self._heard = self._heard[-2:] + [peak >= self.min_peak]
            self._meter.add_beat(peak, self._beat_chroma)
            self._beat_chroma = None
            if self._in_silence:
                self._salience = 0.0
                self._heard = []
        to_go, interval = self._filter.next_beat()
        if to_go <= self.lead_frames:
            beat_frame = k + to_go  # the frame whose stamp first follows the beat
        elif interval - to_go <= self.late_frames:
            # The best state jumped across its beat without passing through the lead window:
            # announce that beat late rather than drop it.
            beat_frame = k - (interval - to_go)
        else:
            return None
        if beat_frame - self._last_beat_frame < 0.5 * interval:
            return None
        self._interval_frames = interval
        self._last_beat_frame = beat_frame
        self._pending_check.append(beat_frame)
        index = self._beat_index
        self._beat_index += 1
        conf = self.confidence
        if not self.has_beat:
            return None
        beat_at, interval_at = float(beat_frame), float(interval)
        to_beat, mean_interval = self._filter.mean_beat_near(beat_frame - k, self.soft_window_frames)
        if np.isfinite(mean_interval) and (k + to_beat + 1) / self.fps - self.latency_s > self._last_time_s:
            beat_at, interval_at = k + to_beat, mean_interval
        time_s = (beat_at + 1) / self.fps - self.latency_s
        self._last_time_s = time_s
        return BeatEvent(
            time_s=float(time_s),
            emitted_s=float((k + 1) / self.fps),
            interval_s=float(interval_at / self.fps),
            confidence=conf,
            beat_in_bar=self._meter.beat_in_bar(index),
        )


MIN_MUSIC_BEATS = 2
"""Beats the online tracker must announce for a recording to count as music (every command's rule)."""


def heard_beats(frames: np.ndarray, *, config, need: int = MIN_MUSIC_BEATS, chunk_frames: int = 50) -> int:
    """Beats the online tracker announces over a song's feature frames, counting up to ``need``.

    The one rule for "is this music" shared by ``mdot generate``, ``mdot beats`` and ``mdot
    perform``: the causal tracker they run (:class:`mdot_live.beats.tracker.OnlineBeatTracker`, its default
    settings) announces at least :data:`MIN_MUSIC_BEATS` beats. Silence and white noise get none.

    Parameters
    ----------
    frames : np.ndarray, shape (T, dim)
        :func:`mdot_live.audio.features.extract_features` of the song (the same frames the streaming
        features give).
    config : mdot_live.audio.features.FeatureConfig
    need : int
        Stop reading once this many beats are announced (music is found in the first seconds).
    chunk_frames : int
        Frames fed per call.
    """
    tracker = OnlineBeatTracker(config)
    found = 0
    for i in range(0, len(frames), chunk_frames):
        found += len(tracker.push(frames[i:i + chunk_frames]))
        if found >= need:
            break
    return found
