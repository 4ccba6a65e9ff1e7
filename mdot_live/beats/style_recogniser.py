"""A causal dance-style recogniser: waltz, tango, cha-cha or rumba from the first seconds of music.

It reads what the online tracker already computes (tempo, the meter's graded evidence) and cheap
summaries of the feature frames of the last :data:`WINDOW_S` seconds (onset-strength periodicity at
beat multiples, onset peakiness, timbre, chroma repetition at bar lags, and the bar-periodicity
evidence of :func:`~mdot_live.beats.meter.meter_features` at the tempo folded into the ballroom
range, :func:`fold_tempo`) as :data:`FEATURES`; a linear model (:class:`StyleModel`, weights in
``mdot_live/assets/style_recogniser.npz``, trained by ``python -m training.train_style``) turns them
into per-style probabilities. The shipped model is meter first: ``P(3/4)`` (the waltz) from a
logistic score, then the 4/4 styles' shares of the rest from a softmax.

Decision (:class:`StyleRecogniser`): undecided until one style's probability reaches ``p_decide``
(after ``min_s`` of music); at ``decide_by_s`` (8 s) it decides in any case: the most probable style
if its probability is at least ``p_floor``, else "unsure" and the stated fallback (the most probable
style, or with ``fallback="rule"`` :func:`~mdot_live.beats.style.style_guess` from the tracker's
meter, 4/4 when none, and tempo); the note says which. After
the decision it revises at most once, and only when another style has been at least ``revise_p``
probable, and ``revise_margin`` ahead of the current one, for ``revise_hold_s`` without a break
(hysteresis): one contrary stretch shorter than that does not flip it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mdot_live.beats.meter import METER_FEATURES, meter_features
from mdot_live.beats.style import style_guess
from mdot_live.core.errors import CheckpointError, ConfigError, DataError
from mdot_live.core.paths import ASSET_DIR

__all__ = [
    "DEFAULT_STYLE_MODEL",
    "FEATURES",
    "STYLE_DECIDE_BY_S",
    "TEMPO_FOLD_BPM",
    "UNSURE",
    "StyleDecision",
    "StyleModel",
    "StyleRecogniser",
    "fold_tempo",
    "style_features",
]

DEFAULT_STYLE_MODEL = ASSET_DIR / "style_recogniser.npz"
STYLE_DECIDE_BY_S = 8.0
"""Seconds of music by which the recogniser has decided (a style, or "unsure" and its fallback)."""
WINDOW_S = 8.0
"""The frame summaries are taken over the last this many seconds."""
UNSURE = "unsure"

FEATURES = ("log2_tempo", "meter_evidence", "onset_ac_3v4", "onset_ac_half", "onset_ac_2",
            "onset_peakiness", "mfcc1", "chroma_bar_3v4", "log2_tempo_folded") + METER_FEATURES
"""The recogniser's inputs, in order (see :func:`style_features`)."""
TEMPO_FOLD_BPM = (70.0, 140.0)
"""The four styles' competition tempi (WDSF: 84-132 BPM) lie inside; a tracker tempo outside is an
octave error (a slow waltz tracked at its eighth notes, about 170 BPM) and is halved or doubled."""


def fold_tempo(bpm: float) -> float:
    """``bpm`` (> 0) halved or doubled into :data:`TEMPO_FOLD_BPM` (``[lo, hi)``)."""
    lo, hi = TEMPO_FOLD_BPM
    bpm = float(bpm)
    if not 0.0 < bpm < np.inf:
        raise DataError(f"tempo must be a positive number of BPM, got {bpm}")
    while bpm >= hi:
        bpm /= 2.0
    while bpm < lo:
        bpm *= 2.0
    return bpm


def _ac(x: np.ndarray, lag: float) -> float:
    """Normalised autocorrelation of ``x`` (mean removed) at ``lag`` frames, best of lag +-1."""
    best = 0.0
    n = len(x)
    for L in (int(np.floor(lag)) - 1, int(np.floor(lag)), int(np.ceil(lag)), int(np.ceil(lag)) + 1):
        if L < 1 or L >= n - 8:
            continue
        a, b = x[L:], x[:-L]
        best = max(best, float(a @ b) / (np.sqrt(float(a @ a) * float(b @ b)) + 1e-9))
    return best


def _chroma_sim(c: np.ndarray, lag: float) -> float:
    L = int(round(lag))
    if L < 1 or L >= len(c) - 8:
        return 0.0
    a, b = c[L:], c[:-L]
    num = np.sum(a * b, axis=1)
    den = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1) + 1e-9
    return float(np.mean(num / den))


def style_features(frames: np.ndarray, *, fps: float, feature_config, tempo_bpm: float | None,
                   meter_evidence: float) -> np.ndarray:
    """The :data:`FEATURES` of a window of feature frames, given the tracker's tempo and meter evidence.

    ``frames`` are the last (up to :data:`WINDOW_S` s of) frames of
    :class:`~mdot_live.audio.features.StreamingFeatures`; a missing tempo reads as 120 BPM. The
    meter features are read at the folded tempo's beat period (:func:`fold_tempo`).
    """
    c = feature_config
    bpm = float(tempo_bpm) if tempo_bpm else 120.0
    T = 60.0 * fps / bpm  # beat interval, frames
    onset = np.asarray(frames[:, c.onset_column], dtype=np.float64)
    o = onset - onset.mean()
    chroma = np.asarray(frames[:, 2 * c.n_mfcc: 2 * c.n_mfcc + c.n_chroma], dtype=np.float64)
    chroma = chroma - chroma.mean(axis=0)
    ac1 = _ac(o, T)
    folded = fold_tempo(bpm)
    meter = meter_features(frames, period_frames=60.0 * fps / folded, feature_config=c)
    return np.array([
        np.log2(bpm / 120.0),
        float(meter_evidence),
        _ac(o, 3 * T) - _ac(o, 4 * T),
        _ac(o, T / 2) - ac1,
        _ac(o, 2 * T) - ac1,
        float(onset.std() / (onset.mean() + 1e-6)),
        float(np.mean(frames[:, 1])) / 10.0,
        _chroma_sim(chroma, 3 * T) - _chroma_sim(chroma, 4 * T),
        np.log2(folded / 120.0),
        *meter,
    ], dtype=np.float64)


@dataclass(frozen=True)
class StyleModel:
    """Standardisation and linear weights over ``z = (x - mean) / scale``.

    Without ``meter_coef``: ``p = softmax(coef @ z + intercept)``. Meter first (``meter_coef``
    given): ``p[meter_style] = sigmoid(meter_coef @ z + meter_intercept)`` (the 3/4 style), and the
    other styles share the rest by ``softmax(coef @ z + intercept)`` over their rows.
    """

    styles: tuple[str, ...]
    mean: np.ndarray
    scale: np.ndarray
    coef: np.ndarray
    intercept: np.ndarray
    info: str = ""
    meter_coef: np.ndarray | None = None
    meter_intercept: float = 0.0
    meter_style: str = "waltz"

    def __post_init__(self) -> None:
        k, f = len(self.styles), len(FEATURES)
        shapes = {"mean": (f,), "scale": (f,), "coef": (k, f), "intercept": (k,)}
        if self.meter_coef is not None:
            shapes["meter_coef"] = (f,)
            if self.meter_style not in self.styles or not np.isfinite(self.meter_intercept):
                raise DataError(f"style model meter stage needs a finite intercept and meter_style among "
                                f"the styles, got {self.meter_style!r}")
        for name, shape in shapes.items():
            arr = np.asarray(getattr(self, name))
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise DataError(f"style model {name} must be finite with shape {shape}, got {arr.shape}")
        if np.any(np.asarray(self.scale) <= 0):
            raise DataError("style model scale must be positive")

    @property
    def meter_first(self) -> bool:
        return self.meter_coef is not None

    def probabilities(self, x: np.ndarray) -> np.ndarray:
        z = (np.asarray(x, dtype=np.float64) - self.mean) / self.scale
        s = self.coef @ z + self.intercept
        if not self.meter_first:
            e = np.exp(s - s.max())
            return e / e.sum()
        i3 = self.styles.index(self.meter_style)
        p3 = 1.0 / (1.0 + np.exp(-float(np.clip(self.meter_coef @ z + self.meter_intercept, -50, 50))))
        rest = np.arange(len(s)) != i3
        e = np.exp(s[rest] - s[rest].max())
        p = np.empty(len(s))
        p[rest] = (1.0 - p3) * e / e.sum()
        p[i3] = p3
        return p

    def save(self, path: str | Path) -> None:
        extra = {} if not self.meter_first else {
            "meter_coef": self.meter_coef, "meter_intercept": np.array(self.meter_intercept),
            "meter_style": np.array(self.meter_style)}
        np.savez(path, styles=np.array(self.styles), features=np.array(FEATURES), mean=self.mean,
                 scale=self.scale, coef=self.coef, intercept=self.intercept, info=np.array(self.info), **extra)

    @classmethod
    def load(cls, path: str | Path | None = None) -> "StyleModel":
        """Load the weights; :class:`CheckpointError` naming the file when missing, damaged or of other features."""
        path = Path(path) if path is not None else DEFAULT_STYLE_MODEL
        if not path.is_file():
            raise CheckpointError(f"{path}: style recogniser weights not found (python -m training.train_style writes them)")
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except Exception as exc:  # zip, header and value errors alike: name the file once
            raise CheckpointError(f"{path}: not a readable style recogniser file (truncated or damaged: "
                                  f"{type(exc).__name__})") from None
        need = {"styles", "features", "mean", "scale", "coef", "intercept"}
        if not need <= set(data):
            raise CheckpointError(f"{path}: style recogniser file lacks {', '.join(sorted(need - set(data)))}")
        if tuple(str(s) for s in data["features"]) != FEATURES:
            raise CheckpointError(f"{path}: style recogniser trained on other features "
                                  f"({', '.join(map(str, data['features']))}); retrain it")
        try:
            meter = {} if "meter_coef" not in data else {
                "meter_coef": data["meter_coef"].astype(np.float64),
                "meter_intercept": float(data["meter_intercept"]), "meter_style": str(data["meter_style"])}
            return cls(styles=tuple(str(s) for s in data["styles"]), mean=data["mean"].astype(np.float64),
                       scale=data["scale"].astype(np.float64), coef=data["coef"].astype(np.float64),
                       intercept=data["intercept"].astype(np.float64), info=str(data.get("info", "")), **meter)
        except (ValueError, TypeError, KeyError) as exc:
            raise CheckpointError(f"{path}: style recogniser weights are malformed ({exc})") from None


@dataclass
class StyleDecision:
    """One decision or revision: the style danced, when (seconds of music), its probability and why."""

    style: str
    time_s: float
    probability: float
    recognised: str  # the recogniser's own answer: a style or "unsure"
    note: str
    revision: bool = False


@dataclass
class _Pending:
    style: str | None = None
    since_s: float = 0.0


class StyleRecogniser:
    """Per-style probabilities and a decision, updated causally as frames and beats come in.

    Call :meth:`update` with each block of feature frames after the tracker has read them.

    Parameters
    ----------
    model : StyleModel or path, optional
        Default: :data:`DEFAULT_STYLE_MODEL`.
    feature_config : FeatureConfig, optional
        The frames' config (default config).
    decide_by_s, min_s, p_decide, p_floor : float
        Decide when a style reaches ``p_decide`` after ``min_s`` s, or at ``decide_by_s`` s in any
        case ("unsure" below ``p_floor``).
    revise_p, revise_margin, revise_hold_s : float
        The one revision's hysteresis (see the module docstring).
    every_s : float
        How often the probabilities are recomputed.
    fallback : "best" or "rule"
        When unsure at ``decide_by_s``: dance the most probable style anyway ("best", the default:
        better than the rule under cross-validation, docs/beats.md "Style"), or today's rule,
        :func:`~mdot_live.beats.style.style_guess` from the tracker's meter (4/4 when none) and tempo.
    """

    def __init__(self, model: StyleModel | str | Path | None = None, *, feature_config=None,
                 decide_by_s: float = STYLE_DECIDE_BY_S, min_s: float = 4.0, p_decide: float = 0.9,
                 p_floor: float = 0.5, revise_p: float = 0.8, revise_margin: float = 0.4,
                 revise_hold_s: float = 6.0, every_s: float = 0.5, fallback: str = "best") -> None:
        from mdot_live.audio.features import FeatureConfig

        self.model = model if isinstance(model, StyleModel) else StyleModel.load(model)
        self.feature_config = feature_config or FeatureConfig()
        self.fps = self.feature_config.fps
        if not 0 < min_s <= decide_by_s:
            raise ConfigError(f"need 0 < min_s <= decide_by_s, got {min_s}, {decide_by_s}")
        self.decide_by_s, self.min_s = float(decide_by_s), float(min_s)
        self.p_decide, self.p_floor = float(p_decide), float(p_floor)
        self.revise_p, self.revise_margin, self.revise_hold_s = float(revise_p), float(revise_margin), float(revise_hold_s)
        if fallback not in ("best", "rule"):
            raise ConfigError(f"fallback must be 'best' or 'rule', got {fallback!r}")
        self.fallback = fallback
        self.every = max(1, int(round(every_s * self.fps)))
        self.window = int(round(WINDOW_S * self.fps))
        self.reset()

    def reset(self) -> None:
        self._buf = np.zeros((0, self.feature_config.dim))
        self.n_frames = 0
        self._since_music = 0  # frames since the first sounding one (0: none yet)
        self.probs: dict[str, float] | None = None
        self.decisions: list[StyleDecision] = []
        self._pending = _Pending()

    # ------------------------------------------------------------------ reading
    @property
    def music_s(self) -> float:
        """Seconds of music heard (counted from the first frame that is not silent)."""
        return self._since_music / self.fps

    @property
    def style(self) -> str | None:
        """The style to dance now (the fallback's when unsure), or None while undecided."""
        return self.decisions[-1].style if self.decisions else None

    @property
    def decision(self) -> StyleDecision | None:
        return self.decisions[-1] if self.decisions else None

    @property
    def revised(self) -> bool:
        return any(d.revision for d in self.decisions)

    # ------------------------------------------------------------------ input
    def update(self, frames: np.ndarray, tracker) -> StyleDecision | None:
        """Read ``frames`` (the tracker has just read them); returns a new decision or revision, else None."""
        frames = np.asarray(frames, dtype=np.float64)
        if frames.ndim != 2 or len(frames) == 0:
            return None
        c = self.feature_config
        sounding = frames[:, 0] / np.sqrt(c.n_mels) >= c.log_floor_db + 3.0  # the tracker's silence rule
        new, i = None, 0
        while i < len(frames):
            take = min(len(frames) - i, self.every - self.n_frames % self.every)
            chunk = frames[i:i + take]
            if not self._since_music and sounding[i:i + take].any():
                first = int(np.argmax(sounding[i:i + take]))
                self._since_music = 1
                take_music = take - first - 1
            else:
                take_music = take if self._since_music else 0
            self._since_music += take_music
            i += take
            self._buf = np.concatenate([self._buf, chunk])[-self.window:]
            self.n_frames += take
            if self.n_frames % self.every == 0:
                new = self._evaluate(tracker) or new
        return new

    def _unsure(self, best: str, pb: float, t: float, tracker) -> StyleDecision:
        if self.fallback == "rule":
            meter = tracker.meter or 4
            fb = style_guess(meter=meter, tempo_bpm=tracker.tempo_bpm or 120.0)
            why = f"the tempo rule with meter {meter}/4{'' if tracker.meter else ' (assumed)'}"
        else:
            fb, why = best, "the most probable style"
        return StyleDecision(fb, t, pb, UNSURE, f"unsure after {t:.0f} s (best {best}, p={pb:.2f}): "
                                                f"{fb}, {why}, as the fallback")

    def _evaluate(self, tracker) -> StyleDecision | None:
        if not self._since_music or len(self._buf) < 2 * self.fps:
            return None
        x = style_features(self._buf, fps=self.fps, feature_config=self.feature_config,
                           tempo_bpm=tracker.tempo_bpm, meter_evidence=tracker.meter_evidence)
        p = self.model.probabilities(x)
        self.probs = {s: float(v) for s, v in zip(self.model.styles, p)}
        t = self.music_s
        best = max(self.probs, key=self.probs.get)
        pb = self.probs[best]
        if not self.decisions:
            if t >= self.min_s and pb >= self.p_decide:
                d = StyleDecision(best, t, pb, best, f"style recognised from the music (p={pb:.2f} after {t:.1f} s)")
            elif t >= self.decide_by_s - self.every / self.fps + 1e-9:  # the last look before the deadline
                if pb >= self.p_floor:
                    d = StyleDecision(best, t, pb, best, f"style recognised from the music (p={pb:.2f} after {t:.1f} s)")
                else:
                    d = self._unsure(best, pb, t, tracker)
            else:
                return None
            self.decisions.append(d)
            return d
        if self.revised:
            return None
        cur = self.decisions[-1]
        ok = (best != cur.style and pb >= self.revise_p and pb - self.probs.get(cur.style, 0.0) >= self.revise_margin)
        if not ok:
            self._pending = _Pending()
            return None
        if self._pending.style != best:
            self._pending = _Pending(best, t)
            return None
        if t - self._pending.since_s >= self.revise_hold_s:
            d = StyleDecision(best, t, pb, best, f"style revised to {best} after {t:.1f} s (p={pb:.2f}, "
                              f"{cur.style} before)", revision=True)
            self.decisions.append(d)
            return d
        return None
