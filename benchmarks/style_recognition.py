"""Benchmark the live style recogniser against the one before it and today's rule, on the same dance songs, in one run.

(a) the meter-first recogniser (shipped) and (b) the recogniser before it (one shrinkage LDA over
eight features, ``kind="lda8"``), each leave-one-song-out: every song is scored by a model, and
choices made by an inner CV, that never saw it (``training.train_style.cross_validate``); their
first decision (by 8 s of music) and their style after the one allowed revision; (c) the rule
``Performance`` used before both: the tracker's ``style_guess`` from meter and tempo once it has a
meter, else after 8 beats 4/4 and the tempo (untrained, so it needs no folds); (d) "always waltz",
the majority class. All listen from the start of each song's danced span. Per class: recall of the
first decision, balanced accuracy, confusion matrix; meter: waltz = 3/4. The paired comparisons
count the songs only one of two gets right (exact two-sided sign test on those). CPU: the
recogniser's own updates (process time), per second of audio.

``--augment K`` / ``--windows N`` add (e) the meter-first recogniser trained on more data (the
options of ``python -m training.train_style``: K augmented copies of every song, N windows per
song), leave-one-song-out in the same run, beside (a) and paired with it.

Usage::

    python benchmarks/style_recognition.py [--fallback best|rule] [--augment K] [--windows N]
"""

from __future__ import annotations

import argparse
import sys
from math import comb
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import training.style_data as sd
import training.train_style as ts
from mdot_live.audio.features import FeatureConfig

STYLES = sd.STYLES


def sign_test(b: int, c: int) -> float:
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    return min(1.0, 2 * sum(comb(n, i) for i in range(k + 1)) / 2**n)


def scores(truth: list[str], said: list[str | None]) -> dict:
    """Right count, per-class recall, balanced accuracy, confusion, meter right (waltz = 3/4)."""
    conf = {a: {b: 0 for b in STYLES} for a in STYLES}
    for t, s in zip(truth, said):
        if s is not None:
            conf[t][s] += 1
    present = [st for st in STYLES if st in truth]
    recall = {st: (conf[st][st], truth.count(st)) for st in present}
    meter = [s is not None and sd.METER[s] == sd.METER[t] for t, s in zip(truth, said)]
    m3 = [m for m, t in zip(meter, truth) if sd.METER[t] == 3]
    m4 = [m for m, t in zip(meter, truth) if sd.METER[t] == 4]
    return {"right": [s == t for t, s in zip(truth, said)], "recall": recall,
            "balanced": float(np.mean([a / n for a, n in recall.values()])), "confusion": conf,
            "meter": meter, "meter_balanced": 0.5 * (np.mean(m3) + np.mean(m4)), "m3": (sum(m3), len(m3)),
            "m4": (sum(m4), len(m4))}


def report(name: str, truth: list[str], said: list[str | None]) -> dict:
    s = scores(truth, said)
    n = len(truth)
    print(f"{name}: style {sum(s['right'])}/{n} = {sum(s['right']) / n:.1%}, balanced accuracy {s['balanced']:.1%} "
          f"(" + ", ".join(f"{st} {a}/{k}" for st, (a, k) in s["recall"].items()) + f"); meter {sum(s['meter'])}/{n}"
          f" = {sum(s['meter']) / n:.1%} (3/4 {s['m3'][0]}/{s['m3'][1]}, 4/4 {s['m4'][0]}/{s['m4'][1]}, "
          f"balanced {s['meter_balanced']:.1%})")
    print("    confusion (rows true, columns decided): " + "; ".join(
        f"{a}: " + " ".join(f"{b}={v}" for b, v in row.items() if v) for a, row in s["confusion"].items() if a in truth))
    return s


def paired(a_name: str, a: list[bool], b_name: str, b: list[bool], what: str = "style") -> None:
    only_a = sum(x and not y for x, y in zip(a, b))
    only_b = sum(y and not x for x, y in zip(a, b))
    print(f"  paired {what}, {a_name} vs {b_name} (same {len(a)} songs): {a_name} alone right {only_a}, "
          f"{b_name} alone right {only_b}, sign test p = {sign_test(only_a, only_b):.2g}")


def _cell(row: dict) -> str:
    """A recogniser's first decision (and time) and its style after the revision, for the per-song table."""
    f = row["first"]
    return f"{f.style + (' [unsure]' if f.recognised == 'unsure' else ''):16s}{f.time_s:4.1f}  {row['final'].style:9s} "


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fallback", choices=("best", "rule"), default="best", help="the recognisers' fallback when unsure")
    ap.add_argument("--augment", type=int, default=0, metavar="K", help="(e): K augmented copies of every song")
    ap.add_argument("--windows", type=int, default=sd.N_WINDOWS, metavar="N", help="(e): N training windows per song")
    args = ap.parse_args(argv)
    ts.RECOGNISER_SETTINGS["fallback"] = args.fallback
    config = FeatureConfig()
    meter = ts.gtzan_meter_score(config)
    songs = sd.load_songs(config)
    examples = sd.build_examples(songs, config)
    new = ts.cross_validate(songs, examples, config, verbose=False, meter=meter)
    old = ts.cross_validate(songs, examples, config, verbose=False, kind="lda8")
    more, more_name = None, f"more data (--augment {args.augment} --windows {args.windows})"
    if args.augment or args.windows != sd.N_WINDOWS:
        more_examples = sd.build_examples(songs, config, n_augment=args.augment, n_windows=args.windows)
        print(f"{more_name}: {sum(len(e) for e in more_examples.values())} training windows "
              f"(the shipped recogniser's: {sum(len(e) for e in examples.values())})")
        more = ts.cross_validate(songs, more_examples, config, verbose=False, meter=meter)
    print(f"\n{'song':11s} {'style':8s} {'meter first (t s)':22s} {'revised':9s} {'before it (t s)':22s} "
          f"{'revised':9s} {'rule':8s}" + (f" {'more data (t s)':22s} {'revised':9s}" if more else ""))
    for i, (r, o) in enumerate(zip(new, old)):
        rule = r["rule"]
        print(f"{r['song']:11s} {r['style']:8s} {_cell(r)}{_cell(o)}{rule[0] if rule else '-':8s}"
              + (f" {_cell(more[i])}" if more else ""))
    truth = [r["style"] for r in new]
    n = len(truth)
    print(f"\nleave-one-song-out, {n} folds of one song; first decision by {ts.STYLE_DECIDE_BY_S:.0f} s of music:")
    s_new = report("meter first, first decision", truth, [r["first"].style for r in new])
    report("meter first, after its one revision", truth, [r["final"].style for r in new])
    s_old = report("before it (lda8), first decision", truth, [r["first"].style for r in old])
    report("before it (lda8), after its one revision", truth, [r["final"].style for r in old])
    s_rule = report("today's rule (tracker's meter and tempo)", truth, [r["rule"][0] if r["rule"] else None for r in new])
    s_maj = report("always waltz (majority)", truth, ["waltz"] * n)
    if more:
        s_more = report(f"{more_name}, first decision", truth, [r["first"].style for r in more])
        report(f"{more_name}, after its one revision", truth, [r["final"].style for r in more])
    for name, rows in [("meter first", new), ("before it", old)] + ([(more_name, more)] if more else []):
        t = np.array([r["first"].time_s for r in rows])
        cpu = sum(r["cpu_s"] for r in rows) / sum(r["audio_s"] for r in rows)
        print(f"{name}: decided at median {np.median(t):.1f} s, max {t.max():.1f} s; "
              f"{sum(r['first'].recognised == 'unsure' for r in rows)} unsure -> fallback, "
              f"{sum(r['revised'] for r in rows)} revised; CPU {1000 * cpu:.2f} ms per s of audio")
    paired("meter first", s_new["right"], "before it", s_old["right"])
    paired("meter first", s_new["meter"], "before it", s_old["meter"], "meter")
    paired("meter first", s_new["right"], "always waltz", s_maj["right"])
    paired("meter first", s_new["right"], "rule", s_rule["right"])
    if more:
        paired("more data", s_more["right"], "meter first", s_new["right"])
        paired("more data", s_more["meter"], "meter first", s_new["meter"], "meter")
    return 0


if __name__ == "__main__":
    sys.exit(main())
