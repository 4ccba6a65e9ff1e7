"""Benchmark the live style recogniser against today's rule, on the same dance songs, in one run.

(a) the recogniser, leave-one-song-out (each song scored by a model, and hyperparameters, that never
saw it: ``training.train_style.cross_validate``), its first decision (by 8 s of music) and its style
after the one allowed revision; (b) the rule ``Performance`` used before it: the tracker's
``style_guess`` from meter and tempo once it has a meter, else after 8 beats 4/4 and the tempo (it
is untrained, so it needs no folds). Both listen from the start of each song's danced span. The
paired comparison counts the songs only one of them gets right (exact two-sided sign test on those).

Usage::

    python benchmarks/style_recognition.py [--fallback best|rule]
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

import training.train_style as ts  # noqa: E402
from mdot_live.audio.features import FeatureConfig  # noqa: E402


def sign_test(b: int, c: int) -> float:
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    return min(1.0, 2 * sum(comb(n, i) for i in range(k + 1)) / 2**n)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fallback", choices=("best", "rule"), default="best", help="the recogniser's fallback when unsure")
    args = ap.parse_args(argv)
    ts.RECOGNISER_SETTINGS["fallback"] = args.fallback
    config = FeatureConfig()
    songs = ts.load_songs(config)
    examples = ts.build_examples(songs, config)
    rows = ts.cross_validate(songs, examples, config, verbose=False)
    s = ts.summarise(rows)
    n = s["n"]
    print(f"\n{'song':11s} {'style':8s} {'recogniser (t s)':24s} {'after revision':15s} {'rule (t s)':18s}")
    for r in rows:
        f, rule = r["first"], r["rule"]
        print(f"{r['song']:11s} {r['style']:8s} {f.style + (' [unsure]' if f.recognised == 'unsure' else ''):15s} "
              f"{f.time_s:5.1f}   {r['final'].style:15s} {(rule[0] if rule else '-'):9s} "
              f"{(rule[1] if rule else float('nan')):5.1f}")
    print()
    ts.print_summary(s)
    rt = s["rule_times"]
    print(f"today's rule: {s['rule']}/{n} = {s['rule'] / n:.1%}, decided in {len(rt)}/{n} songs by the end of "
          f"the 9 s looked at, median {np.median(rt):.1f} s, max {rt.max():.1f} s; its meter at 8 s "
          f"(4/4 when none) {s['rule_meter']}/{n}")
    rec_ok = [r["first"].style == r["style"] for r in rows]
    rule_ok = [r["rule"] is not None and r["rule"][0] == r["style"] for r in rows]
    b = sum(a and not c for a, c in zip(rec_ok, rule_ok))
    c = sum(c and not a for a, c in zip(rec_ok, rule_ok))
    print(f"paired (first decision vs rule, same {n} songs): recogniser alone right {b}, rule alone right {c}, "
          f"sign test p = {sign_test(b, c):.2g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
