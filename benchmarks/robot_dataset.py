"""Play dances in the simulator, per retargeting mode, and summarise them against issue 17's targets.

    python benchmarks/robot_dataset.py [--sets dataset,generated,random] [--modes dance] \
        [--seconds 60] [--limit 8] [--per-style 2] [--jobs 2] [--out /tmp/robot_dance.json] [--push]

Sets of dances (``--sets``, all three by default; ``none`` with ``--push`` runs the push test alone):

- ``dataset``: every prepared dance ``DANCE_*.npz`` in ``--cache``;
- ``generated``: what the shipped generator makes for ``--generated`` gtzan_dev clips of the beat
  dataset, music it was not trained on (:func:`mdot_live.live.offline.dance_to_audio`, as ``mdot
  generate``, seed ``--gen-seed``); generated once into ``--gen-cache`` (a folder per checkpoint)
  and reused from there;
- ``random``: ``--random`` seeded random smooth dances (:func:`sim.play.random_dance`, 30 s).

Every dance goes through retarget -> DynamixelDriver -> dynamixel-sdk -> in-process virtual bus
-> pybullet, free-standing unless ``--fixed-base`` (which ``full`` mode needs), in ``--jobs``
worker processes. Prints a line per dance, then per mode and set: dances, minutes, falls,
self-collisions, limit/velocity violations, bus errors, time-weighted direction errors (the issue's
pelvis-frame ones, the legs as seen, and the upright-torso floor under the first:
:func:`robot.retarget.leg_errors_seen_deg`), the step F-measure pooled over dances and the
robot/human lift-off ratio, as JSON and a markdown table.

``--push``: per push dance and mode (``--push-modes``), the largest horizontal impulse on the torso,
forward and sideways, survived at all ``--push-trials`` seeded push times (bisection, see
:func:`largest_impulse`); each trial plays a window of the dance around its push.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import multiprocessing
import sys
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SETS = ("dataset", "generated", "random")
STYLES = ("waltz", "tango", "cha-cha", "rumba")
"""The styles given to the generated dances, in turn."""
DIRECTIONS = {"forward": (1.0, 0.0, 0.0), "sideways": (0.0, 1.0, 0.0)}
"""Push directions (world frame: x forward, y left, as the robot stands at the start)."""
LINE_KEYS = ("set", "dance", "mode", "seconds", "falls", "self_collisions", "max_tilt_deg", "tracking_rms_deg",
             "limit_violations", "velocity_violations", "bus_errors", "wall_s")


@dataclass(frozen=True)
class DanceSpec:
    """One dance to play: its set, its name, and a file to load or a seed of :func:`sim.play.random_dance`."""

    set: str
    name: str
    path: str | None = None
    seed: int | None = None

    def load(self):
        from sim.play import load_dance, random_dance

        return random_dance(self.seed) if self.path is None else load_dance(self.path)


# -- the sets of dances ---------------------------------------------------------------------------
def dataset_dances(cache: str | Path, *, per_style: int | None = None, only: str | None = None) -> list[DanceSpec]:
    """The prepared dances ``DANCE_*.npz`` in ``cache``, at most ``per_style`` per style, or the ``only`` ones."""
    files = sorted(Path(cache).glob("DANCE_*.npz"))
    if per_style:
        by_style = defaultdict(list)
        for f in files:
            by_style[f.stem.split("_")[1]].append(f)
        files = [f for fs in by_style.values() for f in fs[:per_style]]
    if only:
        keep = set(only.split(","))
        files = [f for f in files if f.stem in keep]
    return [DanceSpec("dataset", f.stem, path=str(f)) for f in files]


def generated_dances(n: int, gen_cache: str | Path | None = None, *, seed: int = 0, limit: int | None = None,
                     beat_data: str | Path | None = None, log=print) -> list[DanceSpec]:
    """Dances the shipped generator makes for ``n`` gtzan_dev clips (music it was not trained on).

    The clips are spread evenly over the sorted clip list; the styles go round :data:`STYLES`;
    ``limit``: only the first that many of them.
    Each dance is :func:`mdot_live.live.offline.dance_to_audio` (what ``mdot generate --audio CLIP --style
    STYLE --seed SEED`` runs), written once to ``gen_cache/<checkpoint hash>/`` and reused from there.
    """
    from mdot_live.core.errors import ConfigError
    from mdot_live.dance.generator import DEFAULT_CHECKPOINT
    from mdot_live.core.paths import cache_dir, shared_beat_dataset

    root = Path(beat_data) if beat_data else shared_beat_dataset()
    clips = sorted((Path(root) / "gtzan_dev").glob("*.flac")) if root else []
    if not clips:
        raise ConfigError(f"no gtzan_dev clips under {root} (the beat dataset, ../shared/beat_dataset; "
                          "pass --beat-data or leave 'generated' out of --sets)")
    picked = [clips[i * len(clips) // n] for i in range(min(n, len(clips)))][:limit]
    tag = hashlib.sha1(Path(DEFAULT_CHECKPOINT).read_bytes()).hexdigest()[:12]
    folder = (Path(gen_cache) if gen_cache else cache_dir("robot_benchmark", "generated")) / tag
    folder.mkdir(parents=True, exist_ok=True)
    out, generator = [], None
    for i, clip in enumerate(picked):
        style = STYLES[i % len(STYLES)]
        name = f"{clip.stem}_{style}_seed{seed}"
        path = folder / f"{name}.npz"
        if not path.exists():
            from mdot_live.dance.generator import Generator
            from mdot_live.live.offline import dance_to_audio
            from mdot_live.export.npz import save_npz

            generator = generator or Generator.load()
            t = time.perf_counter()
            motion, _ = dance_to_audio(clip, generator=generator, style=style, seed=seed)
            save_npz(path, motion)
            log(f"generated {path} ({motion.duration_s:.1f} s, {time.perf_counter() - t:.1f} s)")
        out.append(DanceSpec("generated", name, path=str(path)))
    return out


def random_dances(n: int, first_seed: int = 0) -> list[DanceSpec]:
    """``n`` random smooth dances (:func:`sim.play.random_dance`), seeds ``first_seed`` onward."""
    return [DanceSpec("random", f"random_{s}", seed=s) for s in range(first_seed, first_seed + n)]


# -- running ---------------------------------------------------------------------------------------
def _init_worker() -> None:
    import torch

    torch.set_num_threads(1)


def _play_task(task: tuple) -> dict:
    spec, mode, seconds, profile, fixed_base = task
    from sim.play import play

    t = time.perf_counter()
    r = play(spec.load(), profile=profile, mode=mode, duration_s=seconds, fixed_base=fixed_base, fidelity_every=10)
    r["dance"], r["set"] = spec.name, spec.set
    r["wall_s"] = round(time.perf_counter() - t, 1)
    return r


def run_tasks(fn, tasks: list, jobs: int = 1):
    """``fn`` over ``tasks``, in ``jobs`` worker processes (each with one torch thread); yields
    ``(index, result)`` as results come."""
    if jobs <= 1:
        for i, task in enumerate(tasks):
            yield i, fn(task)
        return
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(jobs, initializer=_init_worker) as pool:
        yield from pool.imap_unordered(_indexed, [(fn, i, t) for i, t in enumerate(tasks)])


def _indexed(item: tuple) -> tuple[int, object]:
    fn, i, task = item
    return i, fn(task)


# -- the summary -----------------------------------------------------------------------------------
def pooled_steps(reports: list[dict]) -> dict | None:
    """The lift-off F-measure pooled over dances (from each report's ``steps``: hits are
    ``precision * estimate``), and the robot/human lift-off ratio; None when no report has steps."""
    steps = [r["steps"] for r in reports if r.get("steps")]
    if not steps:
        return None
    hits = sum(int(round(s["precision"] * s["estimate"])) for s in steps)
    n_ref = sum(int(s["reference"]) for s in steps)
    n_est = sum(int(s["estimate"]) for s in steps)
    p = hits / n_est if n_est else 0.0
    r = hits / n_ref if n_ref else 0.0
    return {"f": 2 * p * r / (p + r) if p + r else 0.0, "precision": p, "recall": r, "hits": hits,
            "reference": n_ref, "estimate": n_est, "ratio": n_est / n_ref if n_ref else None}


def _time_weighted(rs: list[dict], key: str) -> dict[str, float | None]:
    """Per entry of the reports' ``key`` dict (e.g. a segment's error): the mean of the per-dance
    means weighted by each dance's seconds, over the reports that have it."""
    out = {}
    for k in sorted({k for r in rs for k in r.get(key, {})}):
        have = [r for r in rs if k in r.get(key, {})]
        w = sum(r["seconds"] for r in have)
        out[k] = sum(r[key][k] * r["seconds"] for r in have) / w if w else None
    return out


def _stats(rs: list[dict]) -> dict:
    seconds = sum(r["seconds"] for r in rs)
    minutes = seconds / 60.0
    falls = sum(r["falls"] for r in rs)
    collisions = sum(r["self_collisions"] for r in rs)
    sq = sum(r["tracking_rms_deg"] ** 2 * r["seconds"] for r in rs) / seconds if seconds else math.nan
    return {
        "dances": len(rs), "minutes": round(minutes, 2),
        "falls": falls, "falls_per_min": falls / minutes if minutes else None,
        "dances_with_a_fall": sum(r["falls"] > 0 for r in rs),
        "self_collisions": collisions, "self_collisions_per_min": collisions / minutes if minutes else None,
        "max_tilt_deg": max(r["max_tilt_deg"] for r in rs),
        "tracking_rms_deg": float(math.sqrt(sq)),
        "limit_violations": sum(r["limit_violations"] for r in rs),
        "velocity_violations": sum(r["velocity_violations"] for r in rs),
        "bus_errors": sum(r["bus_errors"] for r in rs),
        "direction_error_deg": _time_weighted(rs, "direction_error_deg"),
        "leg_error_seen_deg": _time_weighted(rs, "leg_error_seen_deg"),
        "leg_floor_upright_deg": _time_weighted(rs, "leg_floor_upright_deg"),
        "steps": pooled_steps(rs),
    }


def summarise(results: list[dict]) -> dict:
    """Per mode, per set (a report's ``set``; ``"dataset"`` when it has none) and ``"all"``:
    totals (dances, minutes, falls, self-collisions, violations, bus errors, dances with a fall),
    rates per minute, worst tilt, tracking RMS, time-weighted direction errors, pooled steps."""
    out = {}
    for mode in sorted({r["mode"] for r in results}):
        rs = [r for r in results if r["mode"] == mode]
        sets = [s for s in SETS if any(r.get("set", "dataset") == s for r in rs)]
        sets += sorted({r.get("set", "dataset") for r in rs} - set(sets))
        out[mode] = {s: _stats([r for r in rs if r.get("set", "dataset") == s]) for s in sets}
        out[mode]["all"] = _stats(rs)
    return out


def _num(x, fmt: str = ".1f") -> str:
    return "-" if x is None else format(x, fmt)


def markdown_table(summary: dict) -> str:
    """The summary (:func:`summarise`) as a markdown table, a row per mode and set."""
    rows = [("| mode | set | dances | minutes | falls (per min) | dances with a fall | self-collisions | "
             "limit / velocity violations | bus errors | direction error thigh / shank (deg) | "
             "as seen | upright-torso floor | step F (P / R) | robot / human lift-offs |"),
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for mode, sets in summary.items():
        for name, s in sets.items():
            d, st = s["direction_error_deg"], s["steps"]
            seen, floor = s.get("leg_error_seen_deg", {}), s.get("leg_floor_upright_deg", {})
            steps = "-" if st is None else f"{st['f']:.2f} ({st['precision']:.2f} / {st['recall']:.2f})"
            ratio = "-" if st is None else f"{st['estimate']} / {st['reference']} ({_num(st['ratio'], '.2f')})"
            label = f"**{name}**" if name == "all" else name
            rows.append(f"| {mode} | {label} | {s['dances']} | {s['minutes']:.1f} | {s['falls']} "
                        f"({_num(s['falls_per_min'], '.2f')}) | {s['dances_with_a_fall']} | {s['self_collisions']} | "
                        f"{s['limit_violations']} / {s['velocity_violations']} | {s['bus_errors']} | "
                        f"{_num(d.get('thigh'))} / {_num(d.get('shank'))} | "
                        f"{_num(seen.get('thigh'))} / {_num(seen.get('shank'))} | "
                        f"{_num(floor.get('thigh'))} / {_num(floor.get('shank'))} | {steps} | {ratio} |")
    return "\n".join(rows)


# -- pushes ----------------------------------------------------------------------------------------
def window(motion, time_s: float, before_s: float, after_s: float):
    """The part of ``motion`` from ``before_s`` before ``time_s`` to ``after_s`` after it (its arrays
    sliced), and where ``time_s`` falls in it (s)."""
    from mdot_live.core.motion import Motion

    a = max(0, int(math.floor((time_s - before_s) * motion.fps)))
    b = min(motion.num_frames, int(math.ceil((time_s + after_s) * motion.fps)) + 1)
    part = Motion(motion.rotations[a:b], motion.root_translation[a:b], motion.fps, meta=dict(motion.meta))
    return part, time_s - a / motion.fps


def largest_impulse(motion, *, mode: str, direction: str, profile: str = "op3", trials: int = 10,
                    before_s: float = 3.0, after_s: float = 2.0, seed: int = 0, start_ns: float = 0.8,
                    max_ns: float = 6.4, steps: int = 4, seconds: float | None = None, label: str = "",
                    log=print) -> dict:
    """The largest impulse (N s) on the torso in ``direction`` survived at all of ``trials`` seeded
    push times, by bisection.

    A trial plays :func:`window` around a push time with the push (:func:`sim.play.play`, 0.1 s) and
    survives when no fall happens in it. The times are drawn uniformly where a whole window fits
    (in the first ``seconds`` when given) from ``default_rng(seed)``, so every mode and direction
    gets the same ones; a time whose window falls without a push as well is replaced by the next
    draw. The search doubles ``start_ns`` until a trial falls (at most ``max_ns``), then bisects
    ``steps`` times; at each level the times that fell before are tried first. Assumes that a
    robot that survives a push survives a smaller one at the same time.

    Returns ``{"impulse_ns": largest survived (0 when none was), "fell_at_ns": smallest level that
    fell (None when none did), "trials_played", "times_s", "replaced_times_s", "wall_s"}``.
    """
    from sim.play import play

    vec = np.asarray(DIRECTIONS[direction])
    end_s = motion.duration_s if seconds is None else min(seconds, motion.duration_s)
    lo_t, hi_t = before_s, end_s - after_s
    if hi_t <= lo_t:
        raise ValueError(f"{label}: {end_s:.1f} s is too short for a {before_s} + {after_s} s push window")
    rng = np.random.default_rng(seed)
    played = 0
    replaced: list[float] = []
    t_start = time.perf_counter()

    def survives(t: float, impulse_ns: float) -> bool:
        nonlocal played
        part, at = window(motion, t, before_s, after_s)
        push = None if impulse_ns == 0 else (at, impulse_ns * vec)
        played += 1
        return play(part, profile=profile, mode=mode, push=push, fidelity_every=0)["falls"] == 0

    def draw_valid() -> float:
        for _ in range(4 * trials):
            t = float(rng.uniform(lo_t, hi_t))
            if survives(t, 0.0):
                return t
            replaced.append(round(t, 3))
        raise RuntimeError(f"{label}: {4 * trials} push times in a row fall without a push")

    order = [float(t) for t in rng.uniform(lo_t, hi_t, trials)]
    checked: set[float] = set()

    def level(x: float) -> tuple[bool, list[float]]:
        new, i = [], 0
        while i < len(order):
            t = order[i]
            if survives(t, x):
                i += 1
                continue
            if t in checked or survives(t, 0.0):
                checked.add(t)
                order.insert(0, order.pop(i))       # the fragile times first at the next level
                return False, new
            replaced.append(round(order.pop(i), 3))
            t = draw_valid()
            checked.add(t)
            order.append(t)
            new.append(t)
        return True, new

    def test(x: float) -> tuple[bool, bool]:
        """Whether all times survive ``x``, and whether a replacement time falls at the old lower bound."""
        ok, new = level(x)
        log(f"{label}: {x:.3f} N s {'survived' if ok else 'fell'} ({played} trials, "
            f"{time.perf_counter() - t_start:.0f} s)")
        return ok, (not ok and lo > 0 and any(not survives(t, lo) for t in new))

    lo, hi, x = 0.0, None, start_ns
    while True:                                      # bracket: double until a trial falls
        ok, bad_lo = test(x)
        if not ok:
            lo, hi = (0.0, lo) if bad_lo else (lo, x)
            break
        lo = x
        if x >= max_ns:
            break
        x = min(2 * x, max_ns)
    for _ in range(steps if hi is not None else 0):  # bisect
        x = 0.5 * (lo + hi)
        ok, bad_lo = test(x)
        if ok:
            lo = x
        else:
            lo, hi = (0.0, lo) if bad_lo else (lo, x)
    return {"impulse_ns": round(lo, 4), "fell_at_ns": None if hi is None else round(hi, 4),
            "trials_played": played, "times_s": sorted(round(t, 3) for t in order),
            "replaced_times_s": replaced, "wall_s": round(time.perf_counter() - t_start, 1)}


def _push_task(task: tuple) -> dict:
    spec, mode, direction, kw = task
    label = f"push {spec.name} {mode} {direction}"
    r = largest_impulse(spec.load(), mode=mode, direction=direction, seed=kw.pop("seed") + _name_seed(spec.name),
                        label=label, log=lambda s: print(s, flush=True), **kw)
    return {"set": spec.set, "dance": spec.name, "mode": mode, "direction": direction, **r}


def _name_seed(name: str) -> int:
    """A stable number per dance name (Python's hash() changes between runs)."""
    return int(hashlib.sha1(name.encode()).hexdigest()[:8], 16)


def push_table(results: list[dict]) -> str:
    """Push results as a markdown table: the largest impulse survived per dance, mode and direction."""
    rows = ["| dance | mode | " + " | ".join(f"{d} (N s)" for d in DIRECTIONS)
            + " | trials played | times replaced (fall unpushed) | wall (s) |",
            "|---|---|" + "---|" * len(DIRECTIONS) + "---|---|---|"]
    keyed = defaultdict(dict)
    for r in results:
        keyed[(r["dance"], r["mode"])][r["direction"]] = r
    for (dance, mode), by_dir in keyed.items():
        cells = []
        for d in DIRECTIONS:
            r = by_dir.get(d)
            cells.append("-" if r is None else f"{r['impulse_ns']:.3f} (fell at {_num(r['fell_at_ns'], '.3f')})")
        played = sum(r["trials_played"] for r in by_dir.values())
        wall = sum(r["wall_s"] for r in by_dir.values())
        replaced = len({t for r in by_dir.values() for t in r["replaced_times_s"]})
        rows.append(f"| {dance} | {mode} | " + " | ".join(cells) + f" | {played} | {replaced} | {wall:.0f} |")
    for mode in sorted({r["mode"] for r in results}):
        cells = [_num(min((r["impulse_ns"] for r in results if r["mode"] == mode and r["direction"] == d),
                          default=None), ".3f") for d in DIRECTIONS]
        rows.append(f"| **smallest** | {mode} | " + " | ".join(cells) + " | | | |")
    return "\n".join(rows)


# -- the command -----------------------------------------------------------------------------------
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", default="/work/cache/prepared", help="prepared dances (DANCE_*.npz)")
    ap.add_argument("--sets", default=",".join(SETS), help="dataset, generated, random (comma-separated) or none")
    ap.add_argument("--modes", default="dance", help="dance, stable, upper; full only with --fixed-base")
    ap.add_argument("--seconds", type=float, default=None, help="play at most this long per dance")
    ap.add_argument("--limit", type=int, default=None, help="at most this many dances per set")
    ap.add_argument("--per-style", type=int, default=None, help="at most this many dataset dances per style")
    ap.add_argument("--only", default=None, help="comma-separated dataset dances (e.g. DANCE_W_1,DANCE_C_2)")
    ap.add_argument("--reverse", action="store_true", help="play the dances in reverse order")
    ap.add_argument("--generated", type=int, default=8, help="gtzan_dev clips to generate dances for (default 8)")
    ap.add_argument("--gen-cache", default=None, help="folder of the generated dances (default: the user cache, "
                                                      "robot_benchmark/generated)")
    ap.add_argument("--gen-seed", type=int, default=0, help="generator noise seed (default 0)")
    ap.add_argument("--beat-data", default=None, help="beat dataset folder (default ../shared/beat_dataset)")
    ap.add_argument("--random", type=int, default=20, help="random dances (default 20, seeds 0..)")
    ap.add_argument("--profile", default="op3")
    ap.add_argument("--fixed-base", action="store_true", help="bolt the torso in place")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    ap.add_argument("--out", default=None, help="write runs, summary and pushes here (JSON), after every dance")
    ap.add_argument("--push", action="store_true", help="also run the push test")
    ap.add_argument("--push-dances", default=None,
                    help="comma-separated dataset names or random:SEED (default: the first dance of two styles "
                         "and random:0)")
    ap.add_argument("--push-modes", default="dance,stable")
    ap.add_argument("--push-trials", type=int, default=10, help="push times that must all survive (default 10)")
    ap.add_argument("--push-before", type=float, default=3.0, help="seconds played before the push (default 3)")
    ap.add_argument("--push-after", type=float, default=2.0, help="seconds played after the push (default 2)")
    ap.add_argument("--push-start", type=float, default=0.8, help="first impulse tried, N s (default 0.8)")
    ap.add_argument("--push-steps", type=int, default=4, help="bisection steps (default 4)")
    ap.add_argument("--push-seed", type=int, default=0)
    args = ap.parse_args(argv)

    modes = [m for m in args.modes.split(",") if m]
    for m in modes:
        if m not in ("dance", "stable", "upper", "full"):
            ap.error(f"unknown mode {m!r} (dance, stable, upper, full)")
    if "full" in modes and not args.fixed_base:
        ap.error("full mode cannot stand free; use it with --fixed-base")
    sets = [] if args.sets == "none" else [s for s in args.sets.split(",") if s]
    for s in sets:
        if s not in SETS:
            ap.error(f"unknown set {s!r} ({', '.join(SETS)} or none)")
    _init_worker()

    specs: list[DanceSpec] = []
    for s in sets:
        if s == "dataset":
            got = dataset_dances(args.cache, per_style=args.per_style, only=args.only)
        elif s == "generated":
            got = generated_dances(args.generated, args.gen_cache, seed=args.gen_seed, limit=args.limit,
                                   beat_data=args.beat_data)
        else:
            got = random_dances(args.random)
        specs += got[: args.limit] if args.limit else got
    if args.reverse:
        specs = specs[::-1]

    out: dict = {"runs": [], "summary": {}, "push": []}

    def save() -> None:
        if args.out:
            Path(args.out).write_text(json.dumps(out, indent=1))

    tasks = [(spec, mode, args.seconds, args.profile, args.fixed_base) for mode in modes for spec in specs]
    done: dict[int, dict] = {}
    for i, r in run_tasks(_play_task, tasks, args.jobs):
        done[i] = r
        line = {k: r[k] for k in LINE_KEYS}
        if r.get("steps"):
            line["step_f"] = round(r["steps"]["f"], 3)
        print(json.dumps(line), flush=True)
        out["runs"] = [done[k] for k in sorted(done)]
        out["summary"] = summarise(out["runs"])
        save()
    if done:
        print(json.dumps(out["summary"], indent=1))
        print(markdown_table(out["summary"]))

    if args.push:
        push_specs = _push_specs(args)
        kw = {"profile": args.profile, "trials": args.push_trials, "before_s": args.push_before,
              "after_s": args.push_after, "start_ns": args.push_start, "steps": args.push_steps,
              "seconds": args.seconds, "seed": args.push_seed}
        ptasks = [(spec, mode, d, dict(kw)) for spec in push_specs for mode in args.push_modes.split(",")
                  for d in DIRECTIONS]
        pdone: dict[int, dict] = {}
        for i, r in run_tasks(_push_task, ptasks, args.jobs):
            pdone[i] = r
            print(json.dumps({k: r[k] for k in ("dance", "mode", "direction", "impulse_ns", "fell_at_ns",
                                                "trials_played", "wall_s")}), flush=True)
            out["push"] = [pdone[k] for k in sorted(pdone)]
            save()
        print(push_table(out["push"]))
    return 0


def _push_specs(args) -> list[DanceSpec]:
    if args.push_dances:
        names = args.push_dances.split(",")
    else:
        firsts: dict[str, str] = {}
        for spec in dataset_dances(args.cache):
            firsts.setdefault(spec.name.split("_")[1], spec.name)
        names = list(firsts.values())[:2] + ["random:0"]
    specs = []
    for n in names:
        if n.startswith("random:"):
            specs.append(DanceSpec("random", f"random_{int(n[7:])}", seed=int(n[7:])))
        elif n.endswith(".npz"):
            specs.append(DanceSpec("file", Path(n).stem, path=n))
        else:
            specs.append(DanceSpec("dataset", n, path=str(Path(args.cache) / f"{n}.npz")))
    return specs


if __name__ == "__main__":
    sys.exit(main())
