"""Train the live style recogniser (``mdot_live/assets/style_recogniser.npz``) with song-level cross-validation.

``python -m training.train_style [--out PATH] [--no-write] [--quiet]``

Data: the dance songs of ``../shared/dance_dataset`` that have audio (one folder = one song; style
from the folder name), listened to from the start of their danced span, as a live performance
would. Each song gives training windows of 8 s starting 0, 10, 20, ... s into its danced span (a
fresh tracker each), with the recogniser's features read at 4, 6 and 8 s of each window.

Model: shrinkage LDA over the few standardised :data:`~mdot_live.beats.style_recogniser.FEATURES`
with uniform style priors. Each style's mean is shrunk towards a prior mean, ``kappa`` pseudo-songs
strong: for the tempo, the centre of the style's competition tempo (WDSF: waltz 28-30 bars/min at 3
beats, tango 31-33, cha-cha 30-32, rumba 25-27 at 4), for the other features the mean of the
training songs of the same meter; so a style with one song (tango) or none in a training fold still
has a place. The covariance is shrunk towards a scaled identity (``shrink``). ``kappa`` and
``shrink`` are chosen by leave-one-song-out CV *inside* the training songs of each outer fold.

Cross-validation: leave one song out. The scored song is never in the training fold nor in the
inner CV that chose the fold's hyperparameters; its whole danced span is run through the live
recogniser (the tracker, the features, the decision rule and its one revision) built from the
fold's model. Meter: the tracker's meter at the decision (4/4 when it has none; it is not trained
here) and the recogniser's (waltz = 3/4) on the dance songs, and on the 40 GTZAN excerpts of
``../shared/beat_dataset/gtzan_dev`` (meter = the largest beat-in-bar of their ``.beats`` file; a
2 counts as "not 3/4") with the model trained on all dance songs (no GTZAN excerpt is trained on
here; the tracker's beat networks were trained on them and on 27 of the 39 dance songs:
docs/beats.md). Finally the model is trained on all songs, hyperparameters by LOSO CV over them.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mdot_live.audio.features import FeatureConfig, extract_features, load_audio
from mdot_live.beats.style import style_guess
from mdot_live.beats.style_recogniser import (DEFAULT_STYLE_MODEL, FEATURES, STYLE_DECIDE_BY_S, WINDOW_S,
                                              StyleModel, StyleRecogniser, style_features)
from mdot_live.beats.tracker import OnlineBeatTracker
from mdot_live.core.paths import cache_dir, shared_beat_dataset, shared_dance_dataset
from training.folds import check_folds

STYLES = ("waltz", "tango", "cha-cha", "rumba")
METER = {"waltz": 3, "tango": 4, "cha-cha": 4, "rumba": 4}
#: centre of each style's competition tempo (WDSF), beats per minute: the prior of the tempo feature.
WDSF_BPM = {"waltz": 29 * 3, "tango": 32 * 4, "cha-cha": 31 * 4, "rumba": 26 * 4}
WINDOW_STARTS_S = (0.0, 10.0, 20.0, 30.0, 40.0)
SNAPSHOTS_S = (4.0, 6.0, 8.0)
LISTEN_S = 60.0  # of each song's danced span run through the live recogniser when scoring
KAPPAS = (0.5, 2.0, 8.0)
SHRINKS = (0.1, 0.4, 0.8)
STEP_FRAMES = 10  # frames fed per tracker call (0.2 s)


@dataclass
class Song:
    name: str
    style: str
    audio: Path
    start_s: float
    end_s: float
    frames: np.ndarray = field(repr=False, default=None)  # from start_s, up to LISTEN_S + 40 s


def dance_songs(root: Path | None = None) -> list[Song]:
    """The dance songs with audio (:func:`training.folds.tang_items`), each with its danced span."""
    from training.data.dataset import danced_span_s, style_of
    from training.folds import tang_items

    root = root or shared_dance_dataset()
    if root is None:
        raise SystemExit("no dance dataset (../shared/dance_dataset or $MDOT_DANCE_DATA)")
    out = []
    for folder in map(Path, tang_items(root)):
        s, e = danced_span_s(folder)
        out.append(Song(folder.name, style_of(folder.name), folder / "audio.mp3", s, e))
    return out


def cached_frames(audio: Path, start_s: float, duration_s: float | None, config: FeatureConfig) -> np.ndarray:
    """Feature frames of ``audio`` from ``start_s`` (cached under ``cache_dir('style')``, never beside the data)."""
    st = audio.stat()
    key = json.dumps([str(audio.resolve()), st.st_size, int(st.st_mtime), start_s, duration_s,
                      config.to_dict()], sort_keys=True)
    f = cache_dir("style") / f"{hashlib.sha1(key.encode()).hexdigest()[:16]}.npy"
    if f.is_file():
        return np.load(f)
    y = load_audio(audio, sr=config.sr, offset_s=start_s, duration_s=duration_s)
    frames, _ = extract_features(y=y, sr=config.sr, config=config)
    np.save(f, frames)
    return frames


def load_songs(config: FeatureConfig, verbose: bool = True) -> list[Song]:
    songs = dance_songs()
    for s in songs:
        s.frames = cached_frames(s.audio, s.start_s, min(s.end_s - s.start_s, LISTEN_S + 40.0), config)
    if verbose:
        counts = {st: sum(s.style == st for s in songs) for st in STYLES}
        print(f"{len(songs)} dance songs with audio: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    return songs


def gtzan_clips(config: FeatureConfig) -> list[tuple[str, int, np.ndarray]]:
    """(name, meter, frames) of the annotated GTZAN excerpts; meter = the largest beat-in-bar."""
    root = shared_beat_dataset()
    if root is None or not (root / "gtzan_dev").is_dir():
        return []
    out = []
    for audio in sorted((root / "gtzan_dev").glob("*.flac")):
        beats = np.loadtxt(audio.with_suffix(".beats"), ndmin=2)
        out.append((audio.stem, int(beats[:, 1].max()), cached_frames(audio, 0.0, None, config)))
    return out


# --------------------------------------------------------------------------- features of windows


def window_trace(frames: np.ndarray, config: FeatureConfig, snapshots_s=SNAPSHOTS_S) -> dict:
    """Run a fresh tracker over ``frames`` and read the features at ``snapshots_s`` s, plus today's rule.

    Returns ``x`` (len(snapshots), F) and ``rule`` = (style, decision time s, meter at 8 s) of the rule
    ``Performance`` used before the recogniser: the tracker's style guess once it has a meter, else
    after 8 beats 4/4 and the tempo rule.
    """
    tracker = OnlineBeatTracker(config)
    fps = config.fps
    window = int(round(WINDOW_S * fps))
    xs, rule, events, meter8 = [], None, 0, None
    want = [int(round(t * fps)) for t in snapshots_s]
    n = 0
    for i in range(0, len(frames), STEP_FRAMES):
        chunk = frames[i:i + STEP_FRAMES]
        evs = tracker.push(chunk)
        n += len(chunk)
        for _ in evs:
            events += 1
            if rule is None:
                g = tracker.style
                if g is not None:
                    rule = (g, n / fps, f"meter {tracker.meter}")
                elif events >= 8:
                    rule = (style_guess(meter=4, tempo_bpm=tracker.tempo_bpm or 120.0), n / fps, "4/4 assumed")
        while want and n >= want[0]:
            want.pop(0)
            xs.append(style_features(frames[max(0, n - window):n], fps=fps, feature_config=config,
                                     tempo_bpm=tracker.tempo_bpm, meter_evidence=tracker.meter_evidence))
        if n >= int(STYLE_DECIDE_BY_S * fps) and meter8 is None:
            meter8 = tracker.meter
        if not want and n >= 8 * fps and rule is not None:
            break
    return {"x": np.array(xs), "rule": rule, "meter8": meter8}


def song_examples(song: Song, config: FeatureConfig) -> list[dict]:
    """The training windows of one song (never split across folds)."""
    out = []
    span = song.end_s - song.start_s
    fps = config.fps
    for w in WINDOW_STARTS_S:
        if w + 8.0 > span or int((w + 8.0) * fps) > len(song.frames):
            break
        out.append(window_trace(song.frames[int(w * fps):int((w + 8.0) * fps) + 50], config))
    return out


# --------------------------------------------------------------------------- the model


def fit_lda(X: np.ndarray, y: np.ndarray, song: np.ndarray, *, kappa: float, shrink: float) -> StyleModel:
    """Shrinkage LDA with prior-shrunk style means (module docstring); rows of one song weigh one song together."""
    mean, scale = X.mean(axis=0), X.std(axis=0) + 1e-6
    Z = (X - mean) / scale
    F = Z.shape[1]
    # one point per song (its rows averaged) for the means; all rows for the covariance
    songs = np.unique(song)
    S_mean = np.array([Z[song == s].mean(axis=0) for s in songs])
    S_style = np.array([y[song == s][0] for s in songs])
    tempo_col = FEATURES.index("log2_tempo")
    mus, resid = [], []
    for st in STYLES:
        same_meter = S_mean[[METER[s] == METER[st] for s in S_style]]
        mu0 = same_meter.mean(axis=0) if len(same_meter) else np.zeros(F)
        mu0 = mu0.copy()
        mu0[tempo_col] = (np.log2(WDSF_BPM[st] / 120.0) - mean[tempo_col]) / scale[tempo_col]
        own = S_mean[S_style == st]
        n = len(own)
        mu = (own.sum(axis=0) + kappa * mu0) / (n + kappa)
        mus.append(mu)
        rows = Z[y == st]
        if len(rows):
            resid.append(rows - rows.mean(axis=0))
    R = np.concatenate(resid)
    S = R.T @ R / max(1, len(R) - len(resid))
    S = (1 - shrink) * S + shrink * np.trace(S) / F * np.eye(F)
    P = np.linalg.inv(S)
    M = np.array(mus)
    coef = M @ P
    intercept = -0.5 * np.sum(coef * M, axis=1)
    return StyleModel(styles=STYLES, mean=mean, scale=scale, coef=coef, intercept=intercept,
                      info=f"shrinkage LDA, kappa={kappa}, shrink={shrink}, {len(songs)} songs")


def _design(examples: dict[str, list[dict]], styles: dict[str, str], names) -> tuple:
    X, y, g = [], [], []
    for n in names:
        for ex in examples[n]:
            X.extend(ex["x"])
            y.extend([styles[n]] * len(ex["x"]))
            g.extend([n] * len(ex["x"]))
    return np.array(X), np.array(y), np.array(g)


def choose_hyper(examples, styles, names) -> tuple[float, float, float]:
    """(kappa, shrink, inner accuracy) by leave-one-song-out CV over ``names`` only (8 s of window 0)."""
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


def train_model(examples, styles, names) -> StyleModel:
    kappa, shrink, _ = choose_hyper(examples, styles, names)
    return fit_lda(*_design(examples, styles, names), kappa=kappa, shrink=shrink)


# --------------------------------------------------------------------------- live scoring


RECOGNISER_SETTINGS: dict = {}  # keyword arguments of StyleRecogniser in the CV (its defaults when empty)


def listen(frames: np.ndarray, model: StyleModel, config: FeatureConfig, *, listen_s: float = LISTEN_S) -> dict:
    """Run the tracker and the live recogniser over ``frames``: first decision, revision, final style."""
    tracker = OnlineBeatTracker(config)
    rec = StyleRecogniser(model, feature_config=config, **RECOGNISER_SETTINGS)
    meter_at = None
    for i in range(0, min(len(frames), int(listen_s * config.fps)), STEP_FRAMES):
        chunk = frames[i:i + STEP_FRAMES]
        tracker.push(chunk)
        d = rec.update(chunk, tracker)
        if d is not None and meter_at is None:
            meter_at = tracker.meter
    first = rec.decisions[0] if rec.decisions else None
    return {"first": first, "final": rec.decision, "revised": rec.revised, "meter": meter_at,
            "decisions": rec.decisions}


def cross_validate(songs: list[Song], examples: dict, config: FeatureConfig, verbose: bool = True) -> list[dict]:
    """Leave-one-song-out: per song, the fold model's live decision (hyperparameters by inner CV)."""
    styles = {s.name: s.style for s in songs}
    names = [s.name for s in songs]
    rows = []
    audio = {o.name: str(o.audio) for o in songs}
    for s in songs:
        rest = [n for n in names if n != s.name]
        check_folds([[audio[s.name]], [audio[n] for n in rest]])  # the same recording never on both sides
        kappa, shrink, inner = choose_hyper(examples, styles, rest)
        model = fit_lda(*_design(examples, styles, rest), kappa=kappa, shrink=shrink)
        r = listen(s.frames, model, config)
        rule = examples[s.name][0]["rule"]
        row = {"song": s.name, "style": s.style, "kappa": kappa, "shrink": shrink, "inner_acc": inner,
               "first": r["first"], "final": r["final"], "revised": r["revised"], "meter": r["meter"],
               "rule": rule, "rule_meter": examples[s.name][0]["meter8"]}
        rows.append(row)
        if verbose:
            f = r["first"]
            print(f"  fold {s.name:11s} ({s.style:7s}) trained on the other {len(rest)} songs "
                  f"(kappa {kappa}, shrink {shrink}, inner CV {inner:.2f}): "
                  f"{f.style if f else None} [{f.recognised if f else '-'}] at {f.time_s if f else float('nan'):.1f} s"
                  f" p={f.probability if f else float('nan'):.2f}"
                  + (f"; revised to {r['final'].style} at {r['final'].time_s:.1f} s" if r["revised"] else "")
                  + f" | rule: {rule[0] if rule else None} at {rule[1] if rule else float('nan'):.1f} s")
    return rows


def summarise(rows: list[dict]) -> dict:
    n = len(rows)
    first = sum(r["first"] is not None and r["first"].style == r["style"] for r in rows)
    final = sum(r["final"] is not None and r["final"].style == r["style"] for r in rows)
    rule = sum(r["rule"] is not None and r["rule"][0] == r["style"] for r in rows)
    meter_tr = sum((r["meter"] or 4) == METER[r["style"]] for r in rows)
    meter_rec = sum(r["first"] is not None and (3 if r["first"].style == "waltz" else 4) == METER[r["style"]]
                    for r in rows)
    rule_meter = sum((r["rule_meter"] or 4) == METER[r["style"]] for r in rows)
    times = np.array([r["first"].time_s for r in rows if r["first"] is not None])
    rtimes = np.array([r["rule"][1] for r in rows if r["rule"] is not None])
    conf = {a: {b: 0 for b in STYLES} for a in STYLES}
    for r in rows:
        if r["first"] is not None:
            conf[r["style"]][r["first"].style] += 1
    return {"n": n, "first": first, "final": final, "rule": rule, "meter_tracker": meter_tr, "meter_rec": meter_rec,
            "rule_meter": rule_meter, "times": times, "rule_times": rtimes, "confusion": conf,
            "unsure": sum(r["first"] is not None and r["first"].recognised == "unsure" for r in rows),
            "revised": sum(r["revised"] for r in rows)}


def print_summary(s: dict) -> None:
    n = s["n"]
    print(f"style, decided by {STYLE_DECIDE_BY_S:.0f} s (leave-one-song-out, {n} folds of one song): "
          f"{s['first']}/{n} = {s['first'] / n:.1%}; after the one revision {s['final']}/{n} = {s['final'] / n:.1%} "
          f"({s['revised']} revised, {s['unsure']} unsure -> fallback)")
    t = s["times"]
    print(f"  decision time: median {np.median(t):.1f} s, max {t.max():.1f} s (s of music)")
    print("  confusion (rows true, columns decided): " + "; ".join(
        f"{a}: " + " ".join(f"{b}={v}" for b, v in row.items() if v) for a, row in s["confusion"].items()))
    print(f"meter on dance songs: tracker's at the decision (4/4 when none) {s['meter_tracker']}/{n}; "
          f"recogniser's (waltz = 3/4) {s['meter_rec']}/{n}")


def gtzan_meter(model: StyleModel, config: FeatureConfig) -> tuple[int, int, int]:
    """(tracker's meter right, recogniser's meter right, clips) at the decision, on GTZAN (never trained on here)."""
    right_tr = right_rec = total = 0
    for _, meter, frames in gtzan_clips(config):
        r = listen(frames, model, config, listen_s=STYLE_DECIDE_BY_S + 1.0)
        truth3 = meter == 3
        right_tr += int(((r["meter"] or 4) == 3) == truth3)
        right_rec += int((r["first"] is not None and r["first"].style == "waltz") == truth3)
        total += 1
    return right_tr, right_rec, total


def build_examples(songs, config) -> dict:
    return {s.name: song_examples(s, config) for s in songs}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training.train_style", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_STYLE_MODEL)
    ap.add_argument("--no-write", action="store_true", help="cross-validate only")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    config = FeatureConfig()
    songs = load_songs(config)
    examples = build_examples(songs, config)
    print(f"features: {', '.join(FEATURES)}; {sum(len(e) for e in examples.values())} windows of 8 s, "
          f"read at {', '.join(f'{t:g}' for t in SNAPSHOTS_S)} s")
    print("leave-one-song-out CV (each fold: the model and its inner-CV hyperparameters saw only the other songs):")
    rows = cross_validate(songs, examples, config, verbose=not args.quiet)
    s = summarise(rows)
    print_summary(s)
    print(f"today's rule (tracker's meter and tempo, 4/4 after 8 beats): {s['rule']}/{s['n']} "
          f"(untrained: it saw no song's style)")
    styles = {x.name: x.style for x in songs}
    names = [x.name for x in songs]
    kappa, shrink, inner = choose_hyper(examples, styles, names)
    model = fit_lda(*_design(examples, styles, names), kappa=kappa, shrink=shrink)
    print(f"final model: all {len(names)} songs, kappa {kappa}, shrink {shrink} (LOSO CV over them {inner:.1%}, "
          f"in-sample for the choice)")
    tr, rec, total = gtzan_meter(model, config)
    if total:
        print(f"meter on {total} GTZAN excerpts (not trained on here; the beat networks saw them): "
              f"tracker's {tr}/{total}, recogniser's {rec}/{total}")
    if not args.no_write:
        model.save(args.out)
        print(f"wrote {args.out} ({args.out.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
