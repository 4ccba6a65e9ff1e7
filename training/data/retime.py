"""Re-timing: a smooth monotone time warp that puts a dance's own accents on the music's beats.

The copy of the Tang et al. data here has lost its beat-level sync (docs/data.md): the tempo of
dance and song agree, the phase does not. Preparation therefore warps each sequence's time
``tau(t)`` (raw song clock -> re-timed song clock) so that the dancer's kinematic accents (local
minima of the mean joint speed) land on the offline music beats, by dynamic programming over the
warp's shift with the local rate bounded (:func:`fit_warp`).

Choosing the warp this way maximises beat matching by construction: the re-timed ground truth is an
upper reference, not a measurement of the data. Its figures are reported next to the raw timing's
and next to chance (:func:`training.evaluation.metrics.beat_matching_chance`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from mdot_live.core import rotations as R
from training.evaluation.metrics import beat_matching, beat_matching_chance, nearest_distance

__all__ = ["TimeWarp", "fit_warp", "resample_motion_at", "timing_evidence"]


@dataclass
class TimeWarp:
    """A monotone map from raw times to re-timed times, sampled on a fine grid (seconds)."""

    raw_s: np.ndarray
    warped_s: np.ndarray
    pairs_raw_s: np.ndarray
    pairs_music_s: np.ndarray

    def __call__(self, t_s: np.ndarray) -> np.ndarray:
        """Re-timed time of raw times ``t_s`` (extrapolated with slope 1)."""
        t = np.asarray(t_s, dtype=np.float64)
        out = np.interp(t, self.raw_s, self.warped_s)
        out = np.where(t < self.raw_s[0], self.warped_s[0] + (t - self.raw_s[0]), out)
        return np.where(t > self.raw_s[-1], self.warped_s[-1] + (t - self.raw_s[-1]), out)

    def inverse(self, u_s: np.ndarray) -> np.ndarray:
        """Raw time of re-timed times ``u_s`` (extrapolated with slope 1)."""
        u = np.asarray(u_s, dtype=np.float64)
        out = np.interp(u, self.warped_s, self.raw_s)
        out = np.where(u < self.warped_s[0], self.raw_s[0] + (u - self.warped_s[0]), out)
        return np.where(u > self.warped_s[-1], self.raw_s[-1] + (u - self.warped_s[-1]), out)

    def rates(self) -> np.ndarray:
        """Local rate ``d tau / dt`` on the grid's intervals."""
        return np.diff(self.warped_s) / np.diff(self.raw_s)

    def rate_stats(self) -> dict:
        """Rate statistics for the report: min, max, mean, std, and the mean |shift| in seconds."""
        r = self.rates()
        shift = self.warped_s - self.raw_s
        return {"rate_min": float(r.min()), "rate_max": float(r.max()), "rate_mean": float(r.mean()),
                "rate_std": float(r.std()), "shift_mean_abs_s": float(np.abs(shift).mean()),
                "shift_min_s": float(shift.min()), "shift_max_s": float(shift.max()),
                "pairs": int(len(self.pairs_raw_s))}


def fit_warp(accents_s: np.ndarray, beats_s: np.ndarray, *, start_s: float, end_s: float,
             fps: float = 25.0, max_shift_s: float = 0.75, max_rate_dev: float = 0.1,
             match_sigma_s: float = 0.04, change_penalty: float = 0.03, shift_penalty: float = 1e-3,
             smooth_s: float = 0.25) -> TimeWarp:
    """The smooth monotone warp over raw times ``[start_s, end_s]`` that moves accents onto beats.

    Dynamic programming (Viterbi) over the shift ``delta(t) = tau(t) - t`` on the raw frame grid:
    the shift takes values on a grid of step ``h = max_rate_dev / fps`` within
    ``+-max_shift_s``, and moves by at most one step per frame, so the rate ``1 + d delta / dt``
    stays within ``1 +- max_rate_dev``. Each accent ``a`` earns
    ``exp(-d^2 / (2 match_sigma_s^2))`` with ``d`` the distance of ``a + delta(a)`` to the nearest
    beat; each step change costs ``change_penalty`` (prefers rate 1) and each frame
    ``shift_penalty * |delta|`` (per second of shift: among equal fits, the one nearest the raw
    timing). The best path's slope is then
    smoothed by a Gaussian of ``smooth_s`` seconds (a convex average: the bounds still hold).

    Parameters
    ----------
    accents_s : array, shape (n,)
        Accent times on the raw clock (seconds).
    beats_s : array, shape (m,)
        Music beat times on the song clock (seconds).
    start_s, end_s : float
        Raw time span of the motion.

    Returns
    -------
    TimeWarp
        The identity when there is no accent or no beat.
    """
    a = np.sort(np.asarray(accents_s, dtype=np.float64))
    b = np.sort(np.asarray(beats_s, dtype=np.float64))
    n = max(int(round((end_s - start_s) * fps)) + 1, 2)
    grid = start_s + np.arange(n) / fps
    if a.size == 0 or b.size == 0:
        return TimeWarp(grid, grid.copy(), np.zeros(0), np.zeros(0))
    step = max_rate_dev / fps
    k_max = int(np.floor(max_shift_s / step))
    shifts = np.arange(-k_max, k_max + 1) * step  # (D,)
    # Reward per frame and shift: accents falling in the frame (nearest frame of the grid).
    frame_of = np.clip(np.round((a - start_s) * fps).astype(int), 0, n - 1)
    reward = np.zeros((n, shifts.size))
    for f, t in zip(frame_of, a):
        d = nearest_distance(t + shifts, b)
        reward[f] += np.exp(-0.5 * (d / match_sigma_s) ** 2)
    reward -= shift_penalty * np.abs(shifts)[None, :]
    score = reward[0].copy()
    back = np.zeros((n, shifts.size), dtype=np.int8)
    neg = -np.inf
    for f in range(1, n):
        stay = score
        down = np.concatenate([[neg], score[:-1]]) - change_penalty  # from k-1 (delta grows)
        up = np.concatenate([score[1:], [neg]]) - change_penalty     # from k+1 (delta shrinks)
        choice = np.stack([stay, down, up])
        best = np.argmax(choice, axis=0)
        score = choice[best, np.arange(shifts.size)] + reward[f]
        back[f] = best
    k = int(np.argmax(score))
    path = np.empty(n, dtype=int)
    for f in range(n - 1, -1, -1):
        path[f] = k
        k = k + (-1 if back[f, k] == 1 else 1 if back[f, k] == 2 else 0)
    delta = shifts[path]
    slope = 1.0 + np.diff(delta) * fps
    if smooth_s > 0:
        slope = gaussian_filter1d(slope, smooth_s * fps, mode="nearest")
    tau = start_s + delta[0] + np.concatenate([[0.0], np.cumsum(slope / fps)])
    # Keep the smoothed path's mean shift equal to the DP path's (smoothing only rounds corners).
    tau += np.mean(grid + delta - tau)
    warped_a = np.interp(a, grid, tau)
    matched = nearest_distance(warped_a, b) <= 2.0 / fps + 1e-9
    idx = np.clip(np.searchsorted(b, warped_a), 1, max(b.size - 1, 1))
    near_b = np.where(np.abs(b[idx - 1] - warped_a) <= np.abs(b[np.minimum(idx, b.size - 1)] - warped_a),
                      b[idx - 1], b[np.minimum(idx, b.size - 1)]) if b.size > 1 else np.full_like(warped_a, b[0])
    return TimeWarp(grid, tau, a[matched], near_b[matched])


def resample_motion_at(rotations: np.ndarray, root_translation: np.ndarray, frames: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Poses at fractional frame indices ``frames`` (slerp for rotations, linear for translation).

    Indices are clipped to the motion's range.
    """
    t = rotations.shape[0]
    f = np.clip(np.asarray(frames, dtype=np.float64), 0.0, t - 1)
    i0 = np.floor(f).astype(int)
    i1 = np.minimum(i0 + 1, t - 1)
    w = f - i0
    r0 = rotations[i0].astype(np.float64)
    r1 = rotations[i1].astype(np.float64)
    rot = R.slerp_matrix(r0, r1, np.broadcast_to(w[:, None], (len(w), rotations.shape[1])))
    trans = root_translation[i0] * (1 - w[:, None]) + root_translation[i1] * w[:, None]
    return rot.astype(np.float32), trans.astype(np.float32)


def timing_evidence(dance_beat_frames: np.ndarray, speed: np.ndarray, *, fps: float, n_frames: int,
                    start_s: float, end_s: float, song_beats_s: np.ndarray, onset: np.ndarray,
                    onset_fps: float, max_lag_s: float = 1.0) -> dict:
    """How well three readings of the files' timing put the dance on its music.

    Readings of frame ``k``'s song time: ``contiguous`` from ``start_s`` (``start_s + k / fps``),
    ``spread`` evenly over ``[start_s, end_s]``, and ``to_end`` (contiguous, ending at ``end_s``).
    For each: beat matching of the dance beats against the song beats and its chance level, and
    the normalised cross-correlation of the song's onset strength with the negated joint speed
    (accents are speed minima) at lag 0 and at its best lag within ``+-max_lag_s``.
    """
    k = np.arange(n_frames, dtype=np.float64)
    readings = {
        "contiguous": start_s + k / fps,
        "spread": start_s + k * (end_s - start_s) / max(n_frames, 1),
        "to_end": end_s - (n_frames - k) / fps,
    }
    t_onset = (np.arange(len(onset)) + 1) / onset_fps
    z = lambda x: (x - x.mean()) / (x.std() + 1e-12)
    out = {}
    for name, times in readings.items():
        beats = times[np.asarray(dance_beat_frames, dtype=int)]
        inside = song_beats_s[(song_beats_s >= times[0]) & (song_beats_s <= times[-1])]
        bm = beat_matching(beats, inside)
        ch = beat_matching_chance(beats, inside) if inside.size >= 2 else None
        lags = np.arange(-int(max_lag_s * fps), int(max_lag_s * fps) + 1)
        acc = z(-speed)
        corr = []
        for lag in lags:
            env = np.interp(times + lag / fps, t_onset, onset, left=0.0, right=0.0)
            corr.append(float(np.mean(z(env) * acc)))
        corr = np.array(corr)
        best = int(np.argmax(corr))
        out[name] = {"matched": bm.matched, "dance_beats": bm.total, "ratio": bm.ratio,
                     "chance_matched": ch.matched if ch else float("nan"),
                     "xcorr_lag0": float(corr[lags == 0][0]), "xcorr_best": float(corr[best]),
                     "xcorr_best_lag_s": float(lags[best] / fps)}
    return out
