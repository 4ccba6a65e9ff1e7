"""Tempo and phase: the forward filter of the bar-pointer hidden Markov model (Krebs, Böck & Widmer [1]_).

Hidden state = (beat interval ``T`` in frames, position ``p`` in ``0..T-1``); ``p`` advances one
step per frame, tempo may change only at the beat. See :mod:`mdot_live.beats.tracker` for how the
tracker reads it.

References
----------
.. [1] F. Krebs, S. Böck and G. Widmer, "An Efficient State Space Model for Joint Tempo and Meter
   Tracking", Proc. ISMIR, 2015.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TempoPhaseFilter"]


class TempoPhaseFilter:
    """Forward filter of the bar-pointer HMM (one beat per cycle), vectorised over states."""

    def __init__(
        self,
        *,
        fps: float,
        min_bpm: float,
        max_bpm: float,
        transition_lambda: float,
        observation_lambda: int,
        jump_probability: float,
        tempo_prior_bpm: float | None = None,
        tempo_prior_octaves: float = 1.0,
        miss_probability: float = 0.0,
        surprise_threshold: float = 0.5,
        weak_miss_probability: float = 0.0,
        weak_peak: float = 0.4,
        weak_window_s: float = 2.0,
    ) -> None:
        t_min = max(2, int(np.floor(60.0 * fps / max_bpm)))
        t_max = int(np.ceil(60.0 * fps / min_bpm))
        self.intervals = np.arange(t_min, t_max + 1)
        sizes = self.intervals
        self.first = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        self.last = self.first + sizes - 1
        n = int(sizes.sum())
        self.n_states = n
        self.position = np.concatenate([np.arange(s) for s in sizes])
        self.interval_of = np.repeat(sizes, sizes)
        self._to_go = ((self.interval_of - self.position) % self.interval_of).astype(np.float64)
        # Beat membership of each position: the first T/λ_obs positions (fractional at the edge),
        # so every tempo has the same share of beat states and none is favoured in quiet passages.
        self.beat_weight = np.clip(self.interval_of / observation_lambda - self.position, 0.0, 1.0)
        # Tempo change penalty on the ratio of intervals, less half a frame of slack: on a 50 fps
        # grid, alternating between neighbouring intervals is how a non-integer period is followed.
        ratio = sizes[None, :] / sizes[:, None]
        change = np.maximum(0.0, np.abs(ratio - 1.0) - 0.5 / sizes[:, None])
        trans = np.exp(-transition_lambda * change)
        bpm = 60.0 * fps / sizes
        if tempo_prior_bpm is None:
            prior = np.ones(len(sizes))
        else:
            prior = np.exp(-0.5 * (np.log2(bpm / tempo_prior_bpm) / tempo_prior_octaves) ** 2)
        trans[trans < 1e-12] = 0.0
        # Rows sum to the prior of the tempo left: the prior acts once per beat, as evidence.
        self.trans = trans / trans.sum(axis=1, keepdims=True) * prior[None, :] / prior.max()
        init = np.repeat(prior / prior.sum() / sizes, sizes)
        self._init = init / init.sum()
        self.obs_lambda = observation_lambda
        self.jump = jump_probability
        self.miss = miss_probability
        self.surprise_threshold = surprise_threshold
        self.weak_miss = weak_miss_probability
        self.weak_peak = weak_peak
        self._recent = np.zeros(max(1, int(round(weak_window_s * fps))))
        self.reset()

    def reset(self) -> None:
        self.alpha = self._init.copy()
        self._recent[:] = 0.0
        self._n = 0

    def step(self, activation: float) -> None:
        a = self.alpha
        new = np.roll(a, 1)
        new[self.first] = a[self.last] @ self.trans
        act = min(max(activation, 1e-4), 1.0 - 1e-4)
        # The uniform jump re-phases the filter. Gated by surprise (an activation peak where the
        # prediction puts little beat probability), it follows a tempo change but does not let a
        # weak, sparse passage pull the filter to another period (the bar's, 3/2 of the beat).
        if act * (1.0 - float(new @ self.beat_weight)) > self.surprise_threshold:
            new = (1.0 - self.jump) * new + self.jump / self.n_states
        self._recent[self._n % len(self._recent)] = act
        self._n += 1
        # A beat the activation misses (probability m) looks like a non-beat frame: beat states emit
        # (1 - m) a + m off, so a sparse activation (only some beats heard) costs a tempo less. In a
        # weak passage (recent peak below weak_peak) m rises towards weak_miss_probability.
        weakness = max(0.0, 1.0 - float(self._recent.max()) / self.weak_peak)
        miss = max(self.miss, self.weak_miss * weakness)
        off = (1.0 - act) / (self.obs_lambda - 1)
        on = (1.0 - miss) * act + miss * off
        new *= off + self.beat_weight * (on - off)
        self.alpha = new / new.sum()

    def next_beat(self) -> tuple[int, int]:
        """Most probable state as (frames until its next beat, 0 = now; its interval in frames)."""
        s = int(np.argmax(self.alpha))
        interval = int(self.interval_of[s])
        return (interval - int(self.position[s])) % interval, interval

    def mean_beat_near(self, frames_to_beat: int, window_frames: float) -> tuple[float, float]:
        """Posterior mean of (frames to the beat, interval in frames) over the states whose nearest
        beat (the next one, or the one just passed, as a negative count) is within ``window_frames``
        of ``frames_to_beat``; ``(frames_to_beat, nan)`` when no state is (cannot happen for the
        most probable state's own value)."""
        ahead = self._to_go
        behind = ahead - self.interval_of
        d = np.where(np.abs(ahead - frames_to_beat) <= np.abs(behind - frames_to_beat), ahead, behind)
        w = self.alpha * (np.abs(d - frames_to_beat) <= window_frames)
        total = float(w.sum())
        if total <= 0.0:
            return float(frames_to_beat), float("nan")
        return float(w @ d) / total, float(w @ self.interval_of) / total
