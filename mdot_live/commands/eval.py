"""``mdot eval``: the paper's tables (and the field's standard metrics) for the test split.

Evaluates the test split's ground truth (re-timed, and with the raw timing unless --no-raw), the
shipped checkpoint and every ``--checkpoint``; writes ``results.md``, ``results.json``, bar charts
and a pose strip under ``--out``. ``--music DIR`` adds songs that have no dance (music-only metrics).
"""

from __future__ import annotations

import argparse
from pathlib import Path

AUDIO_SUFFIXES = (".mp3", ".wav", ".flac", ".ogg", ".m4a")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("eval", help="evaluate generators on the test split (paper Tables 2-4 and more)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", type=Path, required=True,
                   help="the Tang et al. dataset folder (its prepared cache is used; see --cache)")
    p.add_argument("--out", type=Path, required=True, help="report folder, e.g. reports/NAME")
    p.add_argument("--checkpoint", action="append", default=[], metavar="CK[=LABEL]",
                   help="a generator checkpoint to evaluate (repeatable); LABEL names its row")
    p.add_argument("--music", type=Path, default=None, help="a folder of songs with no dance (new music)")
    p.add_argument("--music-max", type=int, default=None, metavar="N",
                   help="use at most N songs of --music, evenly spaced in name order")
    p.add_argument("--cache", type=Path, default=None,
                   help="prepared (re-timed) cache of --data (default: the cache `mdot data prepare` uses)")
    p.add_argument("--raw-cache", type=Path, default=None,
                   help="where the test sequences prepared with the raw timing are kept (default: CACHE-raw)")
    p.add_argument("--no-raw", action="store_true", help="skip the raw-timing ground-truth row")
    p.add_argument("--split", type=Path, default=None, help="train/test split (default configs/split.yaml)")
    p.add_argument("--classifier", type=Path, default=None,
                   help="style classifier for FID features (default: the shipped one)")
    p.add_argument("--no-shipped", action="store_true", help="skip the shipped checkpoint")
    p.add_argument("--controls", action="store_true",
                   help="add two control rows for the first generator: the same weights dancing to another "
                        "song's music features (same beats), and the same network untrained (random weights)")
    p.add_argument("--calibration", action="store_true",
                   help="add rows of the ground truth changed in known ways (played at half speed; limb motion "
                        "halved) to show what each metric sees")
    p.add_argument("--seeds", type=int, default=5, help="dances per test song and generator (default 5)")
    p.add_argument("--trials", type=int, default=20, help="diversity / multimodality trials (default 20)")
    p.add_argument("--fid-trials", type=int, default=10, help="FID clip draws (default 10)")
    p.add_argument("--fid-clips", type=int, default=60, help="clips per style in each FID draw (default 60)")
    p.set_defaults(func=run)


def _label_and_path(spec: str) -> tuple[str | None, Path]:
    if "=" in spec:
        path, label = spec.split("=", 1)
        return label, Path(path)
    return None, Path(spec)


def _generator_label(gen, path: Path | None) -> str:
    """A row name from the checkpoint's training metadata: its method (``no_gw`` for MDOT-Net
    trained without the GW term), and the file's stem."""
    meta = getattr(gen, "metadata", {}) or {}
    cfg = meta.get("config") if isinstance(meta.get("config"), dict) else {}
    kind = str(meta.get("method") or cfg.get("method") or "")
    if kind == "mdot" and float(cfg.get("gw_weight", 1.0)) == 0.0:
        kind = "no_gw"
    stem = path.stem if path is not None else "shipped"
    return f"{kind} ({stem})" if kind else stem


def _untrained(gen):
    """The same generator with freshly initialised weights (seed 0): a control for beat metrics."""
    import torch

    from mdot_live.dance.model import MDOTGenerator

    torch.manual_seed(0)
    fresh = MDOTGenerator(gen.config)
    fresh.music_mean.copy_(gen.model.music_mean)
    fresh.music_std.copy_(gen.model.music_std)
    fresh.eval()
    gen.model = fresh
    return gen


def run(args: argparse.Namespace) -> int:
    import time

    import torch
    from threadpoolctl import threadpool_limits

    from mdot_live.core.errors import DataError
    from mdot_live.dance.generator import Generator
    from training import evaluation as E
    from training.evaluation.style_classifier import load_style_classifier

    from mdot_live.core.checks import check_number, check_output

    for option in ("seeds", "trials", "fid_trials", "fid_clips", "music_max"):
        check_number(getattr(args, option), "--" + option.replace("_", "-"), low=1, high=10**6, integer=True)
    check_output(args.out / "results.json", "--out")  # the report folder, writable, before minutes of work
    torch.set_num_threads(1)
    t0 = time.time()
    cache = Path(args.cache) if args.cache is not None else E.default_cache(args.data)
    print(f"mdot eval: data {args.data}, prepared cache {cache}")
    if args.music is not None and not args.music.is_dir():
        raise DataError(f"{args.music}: --music folder not found")
    # checkpoints and the classifier first: a bad file is named before minutes of data loading
    classifier = load_style_classifier(args.classifier)
    generators, paper_rows, feature_configs = {}, {}, {}
    specs: list[tuple[str | None, Path | None]] = [] if args.no_shipped else [("MDOT-Net (shipped)", None)]
    specs += [_label_and_path(s) for s in args.checkpoint]
    for label, path in specs:
        gen = Generator.load(path)
        name = label or _generator_label(gen, path)
        if name in generators:
            name = f"{name} ({path})"
        generators[name] = (gen.generate, list(gen.styles))
        feature_configs[name] = gen.feature_config
        paper_rows[name] = E.paper_row_for(name if label != "MDOT-Net (shipped)" else "mdot")
    train, test = E.load_split_sequences(cache, args.split)
    if not train:
        raise DataError(f"{args.split or 'configs/split.yaml'}: no training sequence of the split is in {cache} "
                        "(FID and the motion statistics are measured against the training data)")
    test_music = [s for s in test if s.has_audio]
    if not test_music:
        raise DataError(f"{args.split or 'configs/split.yaml'}: no test sequence has music")
    sequences = [E.eval_sequence(s) for s in test_music]
    reference = [E.Dance("train", s.name, s.style, 0, E.sequence_positions(s), None) for s in train]
    gt_retimed = E.ground_truth_dances(sequences, "Ground truth (re-timed)")
    ground_truth = {"Ground truth (re-timed)": gt_retimed}
    if not args.no_raw:
        raw_cache = args.raw_cache if args.raw_cache is not None else cache.parent / f"{cache.name}-raw"
        hints = {s.name: s.report.get("beat_interval_hint_s") for s in test_music}
        raw = [E.eval_sequence(s) for s in E.raw_test_sequences(args.data, [s.name for s in test_music], raw_cache,
                                                                 beat_interval_hints_s=hints)]
        ground_truth = {"Ground truth (raw)": E.ground_truth_dances(raw, "Ground truth (raw)"), **ground_truth}
    if args.calibration:
        for name, kind, factor in E.CALIBRATIONS:
            ground_truth[name] = E.calibration_dances(gt_retimed, kind, factor, name)
    if args.controls and specs:
        first_name, (first_path) = next(iter(generators)), specs[0][1]
        g = Generator.load(first_path)
        generators[f"control: {first_name}, other song's music"] = (g.generate, list(g.styles),
                                                                    E.swapped_music(sequences))
        u = _untrained(Generator.load(first_path))
        generators[f"control: {first_name}, untrained"] = (u.generate, list(u.styles))
    for name in ground_truth:
        paper_rows[name] = "" if name.startswith("calibration") else "Ground Truth"
    new_music = []
    if args.music is not None:
        songs = sorted(p for p in Path(args.music).iterdir() if p.suffix.lower() in AUDIO_SUFFIXES)
        if not songs:
            raise DataError(f"{args.music}: no audio files ({', '.join(AUDIO_SUFFIXES)})")
        if args.music_max is not None and len(songs) > args.music_max:
            songs = [songs[int(i * len(songs) / args.music_max)] for i in range(args.music_max)]
        configs = {repr(c) for c in feature_configs.values()}
        if len(configs) > 1:
            raise DataError("the checkpoints use different feature configs; evaluate new music one at a time")
        fc = next(iter(feature_configs.values()))
        new_music = [E.music_sequence(p, fc) for p in songs]
    print(f"  {len(train)} training and {len(sequences)} test sequences with music; "
          f"methods: {', '.join([*ground_truth, *generators])}")
    cfg = E.EvalConfig(n_seeds=args.seeds, n_trials=args.trials, n_fid_trials=args.fid_trials,
                       n_fid_clips=args.fid_clips)
    with threadpool_limits(1):  # one BLAS thread too: small eigendecompositions, shared cores
        ev = E.evaluate(reference=reference, ground_truth=ground_truth, generators=generators,
                        test_sequences=sequences, classifier=classifier, new_music=new_music, cfg=cfg)
    ev.info.update({"data": str(args.data), "cache": str(cache), "raw_timing": not args.no_raw,
                    "test_sequences": [s.name for s in sequences], "train_sequences": [s.name for s in train],
                    "checkpoints": {n: str(p or "shipped") for n, (_, p) in zip(generators, specs)},
                    "classifier": getattr(classifier, "meta", {}), "seeds": args.seeds,
                    "new_music": [s.name for s in new_music]})
    header = (f"# Evaluation results\n\nTest sequences: {', '.join(s.name for s in sequences)}; "
              f"{len(train)} training sequences form the data distribution for FID. "
              f"{args.seeds} dances per song and generator. Wall time {time.time() - t0:.0f} s on one thread.")
    paths = E.write_report(ev, args.out, sequences=sequences, paper_rows=paper_rows, header=header,
                           notes=E.PROTOCOL_NOTES)
    print(f"  wrote {paths['md']} and {paths['json']} in {time.time() - t0:.0f} s")
    return 0
