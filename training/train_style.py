"""Train the live style recogniser (``mdot_live/assets/style_recogniser.npz``) with song-level cross-validation.

``python -m training.train_style [--out PATH] [--no-write] [--no-cv] [--quiet] [--augment K] [--windows N]``

Data (:mod:`training.style_data`): the dance songs of ``../shared/dance_dataset`` that have audio (one folder = one song; style
from the folder name), listened to from the start of their danced span, as a live performance
would. Each song gives training windows of 8 s starting 0, 10, 20, 30, 40 s into its danced span (a
fresh tracker each), with the recogniser's features read at 4, 6 and 8 s of each window.

More training data (both off by default, which builds the model as before them): ``--windows N`` takes
N windows 10 s apart (while they fit in the span's first 100 s, the frames loaded); ``--augment K``
adds K augmented copies of every song (:data:`STYLE_AUGMENT` of :func:`training.augment.augment`:
pitch, reverb, laptop-microphone band-pass, noise, gain, no tempo change; seeded by
:func:`training.augment.augment_seed` of song and copy, frames cached), each giving the same
windows. A copy belongs to its song (:func:`training.folds.copy_item`): its windows are filed under
the song, weigh with it as one song in the style means, and are never scored; :func:`check_split`
refuses any split, outer or inner, that puts a song's copies on the other side of it. Tried with
``--augment 4 --windows 10`` (18 Dec 2026): the same 35/39 songs right, not shipped
(docs/experiments.md, "Style recogniser with more training data").

Meter score (fixed before any dance song is used): a two-class shrinkage LDA over the
:data:`~mdot_live.beats.meter.METER_FEATURES`, fitted on ``../shared/beat_dataset/gtzan_dev``: the
40 excerpts, a 3/4 version of each 4/4 one (one beat of every annotated bar cut out) and a spliced
4/4 control (every third bar cut out, so that splices alone do not read as 3/4); its shrinkage by
leave-one-excerpt-out CV there (all versions of an excerpt in one fold).

Model (meter first, :class:`~mdot_live.beats.style_recogniser.StyleModel`): ``P(3/4)`` = the waltz,
a two-class LDA (equal priors) on the meter score, optionally with the folded tempo, or on the raw
meter features and the folded tempo; then the 4/4 styles by a shrinkage LDA (uniform priors) on
the folded tempo, optionally with onset and timbre features. There each style's mean is shrunk
towards a prior mean, ``kappa`` pseudo-songs strong: for the tempo, the centre of the style's
competition tempo (WDSF: waltz 28-30 bars/min at 3 beats, tango 31-33, cha-cha 30-32, rumba 25-27
at 4), for the other features the mean of the 4/4 training songs; so a style with one song (tango)
or none in a training fold still has a place. Covariances are shrunk towards a scaled identity
(``shrink``). Each stage's feature set and shrinkage (and ``kappa``) are chosen by leave-one-song-out
CV *inside* the training songs of each outer fold (balanced accuracy, then log loss).
``kind="lda8"`` is the recogniser before it (shipped until 18 Dec 2026): one shrinkage LDA over the
first eight features, for the same-run comparison of ``benchmarks/style_recognition.py``.

Cross-validation: leave one song out. The scored song is never in the training fold nor in the
inner CV that chose the fold's hyperparameters; its whole danced span is run through the live
recogniser (the tracker, the features, the decision rule and its one revision) built from the
fold's model. Meter: the recogniser's (waltz = 3/4) at its first decision, and the tracker's at
that moment (4/4 when it has none; not trained here). GTZAN meter = the largest beat-in-bar of an
excerpt's ``.beats`` file (38 are 4/4, one 3/4, one 2/4 counted as not 3/4); the tracker's beat
networks were trained on those excerpts and on 27 of the 39 dance songs (docs/beats.md). Finally
the model is trained on all songs, its choices by LOSO CV over them.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mdot_live.audio.features import FeatureConfig
from mdot_live.beats.meter import METER_FEATURES
from mdot_live.beats.style_recogniser import (
    DEFAULT_STYLE_MODEL,
    FEATURES,
    STYLE_DECIDE_BY_S,
    StyleModel,
    StyleRecogniser,
)
from mdot_live.beats.tracker import OnlineBeatTracker
from training.style_data import (
    LISTEN_S,
    METER,
    N_WINDOWS,
    SNAPSHOTS_S,
    STEP_FRAMES,
    STYLES,
    WINDOW_STEP_S,
    Song,
    build_examples,
    check_loso,
    check_split,
    gtzan_meter_set,
    load_songs,
    window_trace,
)

#: centre of each style's competition tempo (WDSF), beats per minute: the prior of the tempo feature.
WDSF_BPM = {"waltz": 29 * 3, "tango": 32 * 4, "cha-cha": 31 * 4, "rumba": 26 * 4}
KAPPAS = (0.5, 2.0, 8.0)
SHRINKS = (0.1, 0.4, 0.8)
OLD_FEATURES = FEATURES[:8]  # the inputs of the recogniser before the meter-first one (kind "lda8")
FOLDED = "log2_tempo_folded"
#: stage 1 (3/4 or not) candidates: names of FEATURES, or "meter_score" (the GTZAN-fitted meter LDA)
METER_SETS = (("meter_score",), ("meter_score", FOLDED), METER_FEATURES + (FOLDED,))
#: stage 2 (which 4/4 style) candidates
FOUR_SETS = ((FOLDED,), (FOLDED, "onset_ac_half", "onset_ac_2", "onset_peakiness", "mfcc1"))
GTZAN_SHRINKS = (0.1, 0.3, 0.6)
GTZAN_WINDOWS_S = (0.0, 10.0)


# --------------------------------------------------------------------------- the model


def _col(names) -> list[int]:
    return [FEATURES.index(n) for n in names]


def _lda2(D: np.ndarray, pos: np.ndarray, song: np.ndarray, shrink: float) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """Two-class shrinkage LDA with equal priors on the columns of ``D`` (standardised here); class means
    from song means. Returns (v, b, mean, scale): score = ((D - mean) / scale) @ v + b, > 0 for ``pos``."""
    m, sd = D.mean(axis=0), D.std(axis=0) + 1e-6
    Z = (D - m) / sd
    means, resid = [], []
    for cls in (True, False):
        rows = pos == cls
        songs = np.unique(song[rows])
        means.append(np.mean([Z[rows & (song == s)].mean(axis=0) for s in songs], axis=0))
        resid.append(Z[rows] - Z[rows].mean(axis=0))
    R = np.concatenate(resid)
    F = Z.shape[1]
    S = R.T @ R / max(1, len(R) - 2)
    S = (1 - shrink) * S + shrink * np.trace(S) / F * np.eye(F)
    v = np.linalg.solve(S, means[0] - means[1])
    return v, float(-v @ (means[0] + means[1]) / 2), m, sd


@dataclass(frozen=True)
class MeterScore:
    """The GTZAN-fitted meter LDA: ``score = ((x[METER_FEATURES] - mean) / scale) @ coef + intercept``."""

    mean: np.ndarray
    scale: np.ndarray
    coef: np.ndarray
    intercept: float
    info: str = ""

    def affine(self) -> tuple[np.ndarray, float]:
        """(a over FEATURES, c): score = x @ a + c."""
        a = np.zeros(len(FEATURES))
        a[_col(METER_FEATURES)] = self.coef / self.scale
        return a, float(self.intercept - (self.mean / self.scale) @ self.coef)


def fit_meter_score(X: np.ndarray, triple: np.ndarray, group: np.ndarray, verbose: bool = True) -> MeterScore:
    """The meter LDA on GTZAN rows, its shrinkage by leave-one-excerpt-out CV (balanced accuracy)."""
    Xm = X[:, _col(METER_FEATURES)]
    best = None
    for shrink in GTZAN_SHRINKS:
        sc = np.zeros(len(Xm))
        for g in np.unique(group):
            tr = group != g
            v, b, m, sd = _lda2(Xm[tr], triple[tr], group[tr], shrink)
            sc[~tr] = ((Xm[~tr] - m) / sd) @ v + b
        bal = 0.5 * (np.mean(sc[triple] > 0) + np.mean(sc[~triple] <= 0))
        auc = float(np.mean(sc[triple][:, None] > sc[~triple][None, :]))
        if verbose:
            print(f"  meter score on GTZAN, shrink {shrink}: leave-one-excerpt-out balanced accuracy {bal:.3f}, AUC {auc:.3f}")
        if best is None or bal > best[0]:
            best = (bal, auc, shrink)
    v, b, m, sd = _lda2(Xm, triple, group, best[2])
    return MeterScore(m, sd, v, b, info=f"GTZAN meter LDA, shrink {best[2]}, CV balanced accuracy {best[0]:.3f}, "
                                       f"AUC {best[1]:.3f}, {len(np.unique(group))} excerpts")


def fit_lda(X: np.ndarray, y: np.ndarray, song: np.ndarray, *, kappa: float, shrink: float,
            cols=OLD_FEATURES, styles=STYLES) -> StyleModel:
    """Shrinkage LDA over ``cols`` among ``styles`` with prior-shrunk style means (module docstring); rows of
    one song weigh one song together. Weights of other columns and styles are 0."""
    mean, scale = X.mean(axis=0), X.std(axis=0) + 1e-6
    ci = _col(cols)
    keep = np.isin(y, styles)
    Z = ((X - mean) / scale)[keep][:, ci]
    y, song = y[keep], song[keep]
    F = Z.shape[1]
    songs = np.unique(song)
    S_mean = np.array([Z[song == s].mean(axis=0) for s in songs])
    S_style = np.array([y[song == s][0] for s in songs])
    tempo = FOLDED if FOLDED in cols else "log2_tempo" if "log2_tempo" in cols else None
    mus, resid = [], []
    for st in styles:
        same_meter = S_mean[[METER[s] == METER[st] for s in S_style]]
        mu0 = (same_meter.mean(axis=0) if len(same_meter) else np.zeros(F)).copy()
        if tempo is not None:
            j, t = list(cols).index(tempo), FEATURES.index(tempo)
            mu0[j] = (np.log2(WDSF_BPM[st] / 120.0) - mean[t]) / scale[t]
        own = S_mean[S_style == st]
        mus.append((own.sum(axis=0) + kappa * mu0) / (len(own) + kappa))
        rows = Z[y == st]
        if len(rows):
            resid.append(rows - rows.mean(axis=0))
    R = np.concatenate(resid)
    S = R.T @ R / max(1, len(R) - len(resid))
    S = (1 - shrink) * S + shrink * np.trace(S) / F * np.eye(F)
    M = np.array(mus)
    c = M @ np.linalg.inv(S)
    coef, intercept = np.zeros((len(STYLES), len(FEATURES))), np.zeros(len(STYLES))
    for k, st in enumerate(styles):
        coef[STYLES.index(st), ci] = c[k]
        intercept[STYLES.index(st)] = -0.5 * c[k] @ M[k]
    return StyleModel(styles=STYLES, mean=mean, scale=scale, coef=coef, intercept=intercept,
                      info=f"shrinkage LDA, kappa={kappa}, shrink={shrink}, {len(songs)} songs")


def fit_meter_stage(X, y, song, *, meter: MeterScore, cols, shrink: float) -> tuple[np.ndarray, float]:
    """Stage 1 (3/4 or not) as weights over ``z = (x - mean) / scale`` of the model's standardisation."""
    A, c = [], []
    for n in cols:
        if n == "meter_score":
            a, c0 = meter.affine()
        else:
            a, c0 = np.eye(len(FEATURES))[FEATURES.index(n)], 0.0
        A.append(a)
        c.append(c0)
    A, c = np.array(A).T, np.array(c)
    v, b, m, sd = _lda2(X @ A + c, np.array([METER[s] == 3 for s in y]), song, shrink)
    w = A @ (v / sd)  # score = x @ w + b0
    mean, scale = X.mean(axis=0), X.std(axis=0) + 1e-6
    return w * scale, float((c - m) @ (v / sd) + b + mean @ w)


@dataclass(frozen=True)
class Choice:
    """One fold's choices: stage 1 (meter_cols, meter_shrink), stage 2 (four_cols, kappa, shrink)."""

    meter_cols: tuple
    meter_shrink: float
    four_cols: tuple
    kappa: float
    shrink: float

    def __str__(self) -> str:
        m = {1: "score", 2: "score+tempo"}.get(len(self.meter_cols), "features+tempo")
        return (f"3/4: {m} (shrink {self.meter_shrink}), 4/4: {'tempo' if len(self.four_cols) == 1 else 'tempo+4'} "
                f"(kappa {self.kappa}, shrink {self.shrink})")


def fit_meter_first(X, y, song, choice: Choice, meter: MeterScore) -> StyleModel:
    four = fit_lda(X, y, song, kappa=choice.kappa, shrink=choice.shrink, cols=choice.four_cols,
                   styles=tuple(s for s in STYLES if METER[s] == 4))
    w, b = fit_meter_stage(X, y, song, meter=meter, cols=choice.meter_cols, shrink=choice.meter_shrink)
    return StyleModel(styles=STYLES, mean=four.mean, scale=four.scale, coef=four.coef, intercept=four.intercept,
                      meter_coef=w, meter_intercept=b, meter_style="waltz",
                      info=f"meter first: {choice}; {len(np.unique(song))} songs; {meter.info}")


def _design(examples: dict[str, list[dict]], styles: dict[str, str], names) -> tuple:
    X, y, g = [], [], []
    for n in names:
        for ex in examples[n]:
            X.extend(ex["x"])
            y.extend([styles[n]] * len(ex["x"]))
            g.extend([n] * len(ex["x"]))
    return np.array(X), np.array(y), np.array(g)


def _balanced(hits: dict, nll: dict) -> tuple[float, float]:
    return (float(np.mean([np.mean(v) for v in hits.values()])), -float(np.mean([np.mean(v) for v in nll.values()])))


def choose_hyper(examples, styles, names) -> tuple[float, float, float]:
    """Kind "lda8": (kappa, shrink, inner accuracy) by leave-one-song-out CV over ``names`` only (8 s of window 0)."""
    check_loso(examples, names)
    best = None
    for kappa in KAPPAS:
        for shrink in SHRINKS:
            hits, nll = 0, 0.0
            for held in names:
                rest = [n for n in names if n != held]
                model = fit_lda(*_design(examples, styles, rest), kappa=kappa, shrink=shrink)
                p = model.probabilities(examples[held][0]["x"][-1])
                k = STYLES.index(styles[held])
                hits += int(np.argmax(p) == k)
                nll -= np.log(p[k] + 1e-9)
            score = (hits, -nll)
            if best is None or score > best[0]:
                best = (score, kappa, shrink)
    return best[1], best[2], best[0][0] / len(names)


def choose_meter_first(examples, styles, names, meter: MeterScore) -> tuple[Choice, float, float]:
    """Each stage's choice by leave-one-song-out CV over ``names`` only (8 s of window 0, balanced accuracy
    then log loss): stage 1 over all songs (3/4 or not), stage 2 over the 4/4 songs. Returns (choice,
    stage-1 inner balanced accuracy, stage-2 inner balanced accuracy)."""
    check_loso(examples, names)
    X, y, g = _design(examples, styles, names)
    x8 = {n: examples[n][0]["x"][-1] for n in names}
    best1 = None
    for cols in METER_SETS:
        for shrink in SHRINKS:
            hits, nll = {}, {}
            for held in names:
                tr = g != held
                w, b = fit_meter_stage(X[tr], y[tr], g[tr], meter=meter, cols=cols, shrink=shrink)
                mean, scale = X[tr].mean(axis=0), X[tr].std(axis=0) + 1e-6
                s = float(((x8[held] - mean) / scale) @ w + b)
                three = METER[styles[held]] == 3
                hits.setdefault(three, []).append(float((s > 0) == three))
                nll.setdefault(three, []).append(float(np.logaddexp(0.0, -s if three else s)))
            score = _balanced(hits, nll)
            if best1 is None or score > best1[0]:
                best1 = (score, cols, shrink)
    four = [n for n in names if METER[styles[n]] == 4]
    four_styles = tuple(s for s in STYLES if METER[s] == 4)
    best2 = None
    for cols in FOUR_SETS:
        for kappa in KAPPAS:
            for shrink in SHRINKS:
                hits, nll = {}, {}
                for held in four:
                    tr = g != held
                    m = fit_lda(X[tr], y[tr], g[tr], kappa=kappa, shrink=shrink, cols=cols, styles=four_styles)
                    s = m.coef @ ((x8[held] - m.mean) / m.scale) + m.intercept
                    idx = [STYLES.index(t) for t in four_styles]
                    p = np.exp(s[idx] - s[idx].max())
                    p /= p.sum()
                    k = four_styles.index(styles[held])
                    hits.setdefault(styles[held], []).append(float(np.argmax(p) == k))
                    nll.setdefault(styles[held], []).append(float(-np.log(p[k] + 1e-9)))
                score = _balanced(hits, nll)
                if best2 is None or score > best2[0]:
                    best2 = (score, cols, kappa, shrink)
    choice = Choice(best1[1], best1[2], best2[1], best2[2], best2[3])
    return choice, best1[0][0], best2[0][0]


def train_model(examples, styles, names, meter: MeterScore | None = None, kind: str = "meter_first") -> StyleModel:
    """The model of ``kind`` ("meter_first" or "lda8") on ``names``, its choices by LOSO CV over them."""
    if kind == "lda8":
        kappa, shrink, _ = choose_hyper(examples, styles, names)
        return fit_lda(*_design(examples, styles, names), kappa=kappa, shrink=shrink)
    choice, _, _ = choose_meter_first(examples, styles, names, meter)
    return fit_meter_first(*_design(examples, styles, names), choice, meter)


def gtzan_meter_score(config: FeatureConfig, verbose: bool = True) -> MeterScore | None:
    """The meter LDA fitted on the GTZAN meter set (:func:`gtzan_meter_set`), windows at 0 and 10 s."""
    X, triple, group = [], [], []
    for clip, _, three, frames in gtzan_meter_set(config):
        for w in GTZAN_WINDOWS_S:
            a = int(w * config.fps)
            if a + int(8.0 * config.fps) > len(frames):
                continue
            x = window_trace(frames[a:a + int(8.0 * config.fps) + 50], config)["x"]
            X.extend(x)
            triple += [three] * len(x)
            group += [clip] * len(x)
    if not X:
        return None
    if verbose:
        print(f"GTZAN meter set: {len(set(group))} excerpts, {sum(triple)} 3/4 and {len(triple) - sum(triple)} "
              f"4/4 rows (originals, 3/4 cuts, spliced 4/4 controls)")
    return fit_meter_score(np.array(X), np.array(triple), np.array(group), verbose=verbose)


# --------------------------------------------------------------------------- live scoring


RECOGNISER_SETTINGS: dict = {}  # keyword arguments of StyleRecogniser in the CV (its defaults when empty)


def listen(frames: np.ndarray, model: StyleModel, config: FeatureConfig, *, listen_s: float = LISTEN_S) -> dict:
    """Run the tracker and the live recogniser over ``frames``: first decision, revision, final style, and
    the recogniser's own CPU time (``cpu_s``, its updates only) for ``audio_s`` of music."""
    tracker = OnlineBeatTracker(config)
    rec = StyleRecogniser(model, feature_config=config, **RECOGNISER_SETTINGS)
    meter_at, cpu, n = None, 0.0, min(len(frames), int(listen_s * config.fps))
    for i in range(0, n, STEP_FRAMES):
        chunk = frames[i:i + STEP_FRAMES]
        tracker.push(chunk)
        t0 = time.process_time()
        d = rec.update(chunk, tracker)
        cpu += time.process_time() - t0
        if d is not None and meter_at is None:
            meter_at = tracker.meter
    first = rec.decisions[0] if rec.decisions else None
    return {"first": first, "final": rec.decision, "revised": rec.revised, "meter": meter_at,
            "decisions": rec.decisions, "cpu_s": cpu, "audio_s": n / config.fps}


def cross_validate(songs: list[Song], examples: dict, config: FeatureConfig, verbose: bool = True, *,
                   kind: str = "meter_first", meter: MeterScore | None = None) -> list[dict]:
    """Leave-one-song-out: per song, the live decision of a model of ``kind`` fitted, and its choices made
    by inner CV, on the other songs only."""
    styles = {s.name: s.style for s in songs}
    names = [s.name for s in songs]
    rows = []
    for s in songs:
        rest = [n for n in names if n != s.name]
        check_split(examples, [s.name], rest)  # the same recording, or a copy of it, never on both sides
        if kind == "lda8":
            kappa, shrink, inner = choose_hyper(examples, styles, rest)
            model, how = fit_lda(*_design(examples, styles, rest), kappa=kappa, shrink=shrink), \
                f"kappa {kappa}, shrink {shrink}, inner CV {inner:.2f}"
        else:
            choice, in1, in2 = choose_meter_first(examples, styles, rest, meter)
            model, how = fit_meter_first(*_design(examples, styles, rest), choice, meter), \
                f"{choice}; inner CV balanced {in1:.2f} / {in2:.2f}"
        r = listen(s.frames, model, config)
        rows.append({"song": s.name, "style": s.style, "how": how, "rule": examples[s.name][0]["rule"],
                     "rule_meter": examples[s.name][0]["meter8"], **r})
        if verbose:
            f = r["first"]
            print(f"  fold {s.name:11s} ({s.style:7s}) {how}: {f.style if f else None} "
                  f"[{f.recognised if f else '-'}] at {f.time_s if f else float('nan'):.1f} s"
                  f" p={f.probability if f else float('nan'):.2f}"
                  + (f"; revised to {r['final'].style} at {r['final'].time_s:.1f} s" if r["revised"] else ""))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training.train_style", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_STYLE_MODEL)
    ap.add_argument("--no-write", action="store_true", help="cross-validate only")
    ap.add_argument("--no-cv", action="store_true", help="train the shipped model only")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--augment", type=int, default=0, metavar="K", help="add K augmented copies of every song")
    ap.add_argument("--windows", type=int, default=N_WINDOWS, metavar="N",
                    help=f"training windows per song, {WINDOW_STEP_S:g} s apart (default {N_WINDOWS})")
    args = ap.parse_args(argv)
    config = FeatureConfig()
    meter = gtzan_meter_score(config)
    if meter is None:
        raise SystemExit("no GTZAN excerpts with bar positions (../shared/beat_dataset/gtzan_dev or $MDOT_BEAT_DATA)")
    songs = load_songs(config)
    examples = build_examples(songs, config, n_augment=args.augment, n_windows=args.windows)
    print(f"features: {', '.join(FEATURES)}; {sum(len(e) for e in examples.values())} windows of 8 s, "
          f"read at {', '.join(f'{t:g}' for t in SNAPSHOTS_S)} s")
    if not args.no_cv:
        print("leave-one-song-out CV (each fold: the model and its inner-CV choices saw only the other songs):")
        rows = cross_validate(songs, examples, config, verbose=not args.quiet, meter=meter)
        n = len(rows)
        first = sum(r["first"] is not None and r["first"].style == r["style"] for r in rows)
        final = sum(r["final"] is not None and r["final"].style == r["style"] for r in rows)
        met = sum(r["first"] is not None and METER[r["first"].style] == METER[r["style"]] for r in rows)
        print(f"style by {STYLE_DECIDE_BY_S:.0f} s: {first}/{n}, after the one revision {final}/{n}; meter (waltz = 3/4) "
              f"{met}/{n} (per class and the comparison: python benchmarks/style_recognition.py)")
    styles = {x.name: x.style for x in songs}
    names = [x.name for x in songs]
    model = train_model(examples, styles, names, meter)
    print(f"final model: {model.info}")
    if not args.no_write:
        model.save(args.out)
        print(f"wrote {args.out} ({args.out.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
