"""Train the causal beat-activation network of the online beat tracker.

Data: the beat-annotated GTZAN excerpts (``../shared/beat_dataset/gtzan_dev``, human labels), the
dance songs (``../shared/dance_dataset``, librosa's offline beats as labels) and synthesised drum
loops (:mod:`mdot_live.audio.synth`, exact labels), plus silence and noise with no beats.

Honest evaluation: the GTZAN excerpts are split into two folds (two excerpts per genre each).
``--only folds`` trains one network per fold on everything except that fold; the benchmark scores
each excerpt with the network that never saw it. The shipped default network is trained on all.

The tracker averages an ensemble of networks of two recipes that differ otherwise only in their
seed: run this once per seed and recipe (``beat_net_[TAG_]seed{S}.npz`` into ``mdot_live/assets``,
shipped; ``beat_net_[TAG_]fold{F}_seed{S}.npz`` into ``benchmarks/beat_nets``, benchmarks only).

Usage::

    python training/train_beat_net.py --seed S            # features cache + fold nets + full net
    python training/train_beat_net.py --only all --seed S # just the full-data net of seed S
    python training/train_beat_net.py --seed S --tag flux --inputs frames+d2+flux --dance-speeds --dance-weight 0.2
    python training/train_beat_net.py --only folds --seed S --augment 2 --out-dir DIR  # + augmented copies

About two minutes per network on one idle core (features are cached after the first run).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# Run as a script, this folder heads sys.path and its modules would shadow the standard library's
# (training/select.py); import them as the ``training`` package instead.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != ROOT / "training"]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from mdot_live.audio.features import FeatureConfig, extract_features, load_audio
from mdot_live.audio.synth import beat_grid, click_track, synth_music
from mdot_live.beats.activation import INPUT_RECIPES, whole_file_inputs
from mdot_live.beats.offline import offline_beats
from mdot_live.core.paths import (
    ASSET_DIR,
    cache_dir,
    shared_beat_dataset,
    shared_dance_dataset,
)
from training.augment import augment_fingerprint, augment_seed
from training.data.dataset import danced_span_s
from training.folds import GTZAN_FOLDS, check_folds, gtzan_clips

N_FOLDS = GTZAN_FOLDS


def dance_songs(root: Path) -> list[tuple[str, Path, bool]]:
    """(name, audio, held_out) of every dance song; every fourth (sorted) is kept out of training."""
    songs = sorted(root.glob("DANCE_*/audio.mp3"))
    out = [(song.parent.name, song, i % 4 == 3) for i, song in enumerate(songs)]
    check_folds([[a for _, a, held in out if not held], [a for _, a, held in out if held]])  # held out means unseen
    return out


def read_beats(path: Path) -> np.ndarray:
    """Beat times (seconds) from a ``time<TAB>beat_in_bar`` annotation file."""
    return np.loadtxt(path, ndmin=2)[:, 0].astype(np.float64)


def _cached(key: str, make) -> dict:
    f = cache_dir("beat_net") / f"{hashlib.sha1(key.encode()).hexdigest()[:16]}.npz"
    if f.is_file():
        return dict(np.load(f))
    data = make()
    np.savez(f, **data)
    return data


GTZAN_SPEEDS = (0.7, 0.8, 0.9, 1.1, 1.2, 1.3)  # speed-changed copies (tempo and pitch) for augmentation


def _speed(y: np.ndarray, speed: float, sr: int) -> np.ndarray:
    """Play ``y`` ``speed`` times faster (resampling: tempo and pitch change together)."""
    import librosa

    return librosa.resample(y, orig_sr=sr * speed, target_sr=sr).astype(np.float32)


DANCE_SPEEDS = (0.8, 0.9, 1.1, 1.2)  # speed-changed copies of the trained-on dance songs (--dance-speeds)


def prepare(config: FeatureConfig, *, n_synth: int = 60, dance_speeds: tuple[float, ...] = (),
            n_augment: int = 0, verbose: bool = True) -> list[dict]:
    """Feature frames and beat times of every training source (cached in ``cache_dir('beat_net')``).

    ``dance_speeds`` adds speed-changed copies (source "dance_aug") of the dance songs trained on,
    their level-fixed beats scaled.
    ``n_augment`` adds that many copies of every GTZAN excerpt (source "gtzan_fx", the excerpt's
    fold) and trained-on dance song (source "dance_fx", fold -1) through
    :func:`training.augment.augment` with ``AugmentConfig()``, seeded by :func:`augment_seed`;
    beats move with the tempo change (a dance song's level-fixed beats divided by its rate).
    """
    items = []
    cfg_key = json.dumps(config.to_dict(), sort_keys=True)
    aug_key = augment_fingerprint()
    beat_root = shared_beat_dataset()
    if beat_root is not None and (beat_root / "gtzan_dev").is_dir():
        for name, audio, beats_file, fold in gtzan_clips(beat_root / "gtzan_dev"):
            def make(audio=audio, beats_file=beats_file):
                y = load_audio(audio, sr=config.sr)
                frames, _ = extract_features(y=y, sr=config.sr, config=config)
                return {"frames": frames, "beats_s": read_beats(beats_file)}
            d = _cached(f"gtzan|{name}|{cfg_key}", make)
            items.append({"name": name, "source": "gtzan", "fold": fold, **d})
            for speed in GTZAN_SPEEDS:
                def make_fast(audio=audio, beats_file=beats_file, speed=speed):
                    y = _speed(load_audio(audio, sr=config.sr), speed, config.sr)
                    frames, _ = extract_features(y=y, sr=config.sr, config=config)
                    return {"frames": frames, "beats_s": read_beats(beats_file) / speed}
                d = _cached(f"gtzan|{name}|x{speed}|{cfg_key}", make_fast)
                items.append({"name": f"{name}@x{speed}", "source": "gtzan_aug", "fold": fold, **d})
            for k in range(n_augment):
                seed = augment_seed(name, k)
                def make_aug(audio=audio, beats_file=beats_file, seed=seed):
                    from training.augment import augment

                    y, beats, _ = augment(load_audio(audio, sr=config.sr), config.sr, seed=seed,
                                          beats_s=read_beats(beats_file))
                    frames, _ = extract_features(y=y, sr=config.sr, config=config)
                    return {"frames": frames, "beats_s": beats}
                d = _cached(f"gtzan|{name}|fx{seed}|{aug_key}|{cfg_key}", make_aug)
                items.append({"name": f"{name}@fx{k}", "source": "gtzan_fx", "fold": fold, **d})
    dance_root = shared_dance_dataset()
    if dance_root is not None:
        for name, song, held_out in dance_songs(dance_root):
            t0 = time.time()
            def make(song=song):
                y = load_audio(song, sr=config.sr)
                frames, _ = extract_features(y=y, sr=config.sr, config=config)
                return {"frames": frames, "beats_s": offline_beats(y=y, sr=config.sr)}
            d = _cached(f"dance|{name}|{song.stat().st_size}|{cfg_key}", make)
            if verbose and time.time() - t0 > 1:
                print(f"  {name}: {len(d['frames'])} frames ({time.time() - t0:.0f} s)", flush=True)
            # Every fourth song is kept out of all training, for an honest check on dance music.
            items.append({"name": name, "source": "dance_test" if held_out else "dance", "fold": -1,
                          "span_s": danced_span_s(song.parent), **d})
        fix_dance_beat_levels([i for i in items if i["source"] in ("dance", "dance_test")], config, verbose=verbose)
        for it in [i for i in items if i["source"] == "dance"]:
            song = dance_root / it["name"] / "audio.mp3"
            audio: list[np.ndarray] = []
            for speed in dance_speeds:
                def make_fast(song=song, speed=speed, audio=audio):
                    if not audio:
                        audio.append(load_audio(song, sr=config.sr))
                    frames, _ = extract_features(y=_speed(audio[0], speed, config.sr), sr=config.sr, config=config)
                    return {"frames": frames}
                d = _cached(f"dance|{it['name']}|x{speed}|{song.stat().st_size}|{cfg_key}", make_fast)
                items.append({"name": f"{it['name']}@x{speed}", "source": "dance_aug", "fold": -1,
                              "frames": d["frames"], "beats_s": it["beats_s"] / speed})
        for it in [i for i in items if i["source"] == "dance"]:
            song = dance_root / it["name"] / "audio.mp3"
            audio = []
            for k in range(n_augment):
                seed = augment_seed(it["name"], k)
                def make_aug(song=song, seed=seed, audio=audio):
                    from training.augment import augment

                    if not audio:
                        audio.append(load_audio(song, sr=config.sr))
                    y, _, params = augment(audio[0], config.sr, seed=seed)
                    frames, _ = extract_features(y=y, sr=config.sr, config=config)
                    rate = params["tempo"]["rate"] if "tempo" in params["applied"] else 1.0
                    return {"frames": frames, "tempo_rate": np.float64(rate)}
                d = _cached(f"dance|{it['name']}|fx{seed}|{aug_key}|{song.stat().st_size}|{cfg_key}", make_aug)
                items.append({"name": f"{it['name']}@fx{k}", "source": "dance_fx", "fold": -1,
                              "frames": d["frames"], "beats_s": it["beats_s"] / float(d["tempo_rate"])})
    rng = np.random.default_rng(1234)
    for i in range(n_synth):
        bpm = float(rng.uniform(60, 200))
        meter = int(rng.choice([3, 4]))
        def make(i=i, bpm=bpm, meter=meter):
            m = synth_music(bpm=bpm, meter=meter, duration_s=20.0, sr=config.sr, seed=100 + i,
                            start_s=float(np.random.default_rng(i).uniform(0, 1)))
            gain = 10 ** np.random.default_rng(i).uniform(-1.5, 0)
            noise = 10 ** np.random.default_rng(i + 1).uniform(-4, -1.5)
            y = gain * m.y + noise * np.random.default_rng(i + 2).standard_normal(len(m.y)).astype(np.float32)
            frames, _ = extract_features(y=y.astype(np.float32), sr=config.sr, config=config)
            return {"frames": frames, "beats_s": m.beat_times_s}
        d = _cached(f"synth2|{i}|{bpm}|{meter}|{cfg_key}", make)
        items.append({"name": f"synth{i}", "source": "synth", "fold": -1, **d})
    for i in range(n_synth // 3):
        bpm = float(rng.uniform(55, 210))
        def make(i=i, bpm=bpm):
            r = np.random.default_rng(300 + i)
            beats = beat_grid(bpm, duration_s=20.0, start_s=float(r.uniform(0, 1)))
            y = click_track(beat_times_s=beats, duration_s=20.0, sr=config.sr, downbeat_times_s=beats[:: int(r.choice([3, 4]))],
                            click_hz=float(r.uniform(400, 2000)))
            y = y * 10 ** r.uniform(-1.5, 0) + 10 ** r.uniform(-4, -2) * r.standard_normal(len(y))
            frames, _ = extract_features(y=y.astype(np.float32), sr=config.sr, config=config)
            return {"frames": frames, "beats_s": beats}
        d = _cached(f"click|{i}|{bpm}|{cfg_key}", make)
        items.append({"name": f"click{i}", "source": "synth", "fold": -1, **d})
    for i, kind in enumerate(["silence", "noise", "noise", "pink"]):
        def make(i=i, kind=kind):
            r = np.random.default_rng(500 + i)
            n = 20 * config.sr
            if kind == "silence":
                y = 1e-4 * r.standard_normal(n)
            elif kind == "noise":
                y = 10 ** r.uniform(-2, -0.5) * r.standard_normal(n)
            else:
                y = np.cumsum(r.standard_normal(n)) * 1e-3
                y -= np.convolve(y, np.ones(200) / 200, mode="same")
            frames, _ = extract_features(y=y.astype(np.float32), sr=config.sr, config=config)
            return {"frames": frames, "beats_s": np.zeros(0)}
        d = _cached(f"neg|{i}|{kind}|{cfg_key}", make)
        items.append({"name": f"{kind}{i}", "source": "negative", "fold": -1, **d})
    return items


def fix_dance_beat_levels(items: list[dict], config: FeatureConfig, *, verbose: bool = True) -> None:
    """Bring dance songs that librosa tracked at twice (or half) their style's tempo to that level.

    As data preparation does for the generator (``mdot_live.beats.level.fix_beat_level``): per style,
    the median over its songs of the median beat interval in the danced span is the reference; librosa counts several
    waltzes at eighth notes, and training on those labels taught the network eighth-note beats in
    some waltzes and quarter notes in the others. Intervals are measured in each item's danced
    span ``span_s`` (seconds), as preparation does. A song tracked at another ratio (e.g. 3:4) is
    marked ``source = "dance_off_level"`` and not trained on. Changes the items in place.
    """
    from mdot_live.beats.level import fix_beat_level
    from training.data.dataset import style_of

    span = {it["name"]: it["span_s"] for it in items}
    ibi = {}
    for it in items:
        b = it["beats_s"][(it["beats_s"] >= span[it["name"]][0]) & (it["beats_s"] <= span[it["name"]][1])]
        if len(b) > 4:
            ibi[it["name"]] = float(np.median(np.diff(b)))
    by_style: dict[str, list[float]] = {}
    for name, v in ibi.items():
        by_style.setdefault(style_of(name), []).append(v)
    hint = {k: float(np.median(v)) for k, v in by_style.items()}
    for it in items:
        if it["name"] not in ibi:
            continue
        beats, fix = fix_beat_level(it["beats_s"], start_s=span[it["name"]][0], end_s=span[it["name"]][1],
                                    hint_s=hint[style_of(it["name"])], onset=it["frames"][:, config.onset_column],
                                    onset_fps=config.fps)
        if fix is not None:
            it["beats_s"] = beats
            if verbose:
                print(f"  {it['name']}: beats {fix['action']} (median interval {fix['from_interval_s']:.3f} s, "
                      f"style {hint[style_of(it['name'])]:.3f} s)", flush=True)
        elif abs(np.log2(ibi[it["name"]] / hint[style_of(it["name"])])) > 0.25:
            it["source"] = "dance_off_level"  # neither the style's level nor twice/half: not a label
            if verbose:
                print(f"  {it['name']}: left out (median interval {ibi[it['name']]:.3f} s, "
                      f"style {hint[style_of(it['name'])]:.3f} s)", flush=True)


SOURCE_WEIGHTS = {"gtzan": 0.15, "gtzan_aug": 0.3, "dance": 0.3, "dance_aug": 0.3, "synth": 0.15, "negative": 0.1,
                  "gtzan_fx": 0.15, "dance_fx": 0.3}
# gtzan_fx / dance_fx (--augment) weigh as their originals; absent by default, so skipped.


def beat_targets(n_frames: int, beats_s: np.ndarray, fps: float) -> np.ndarray:
    """1 on the first frame stamped at or after each beat, 0.5 on the frame after, else 0."""
    y = np.zeros(n_frames, dtype=np.float32)
    k = np.ceil(np.asarray(beats_s) * fps - 1e-9).astype(int) - 1
    k = k[(k >= 0) & (k < n_frames)]
    nxt = k[k + 1 < n_frames] + 1
    y[nxt] = np.maximum(y[nxt], 0.5)
    y[k] = 1.0
    return y


def build_net(n_in: int, hidden: int):
    import torch

    class BeatNet(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.inp = torch.nn.Linear(n_in, hidden)
            self.gru = torch.nn.GRU(hidden, hidden, batch_first=True)
            self.out = torch.nn.Linear(hidden, 1)

        def forward(self, x):  # (B, T, n_in), already standardised
            h, _ = self.gru(torch.tanh(self.inp(x)))
            return self.out(h).squeeze(-1)  # logits

    return BeatNet()


def train(items: list[dict], config: FeatureConfig, *, steps: int, hidden: int, seed: int,
          inputs: str = "frames+d2", peak_lr: float = 3e-3, source_weights: dict | None = None,
          crop: int = 500, batch: int = 16, verbose: bool = True) -> dict:
    """Train on ``items``; return the weight dict that :class:`BeatActivationNet` loads.

    ``inputs`` is the input recipe (:data:`mdot_live.beats.activation.INPUT_RECIPES`), ``peak_lr`` the
    one-cycle schedule's peak learning rate, ``source_weights`` the share of each source in a
    batch (default :data:`SOURCE_WEIGHTS`; a source without items is skipped).
    """
    import torch

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    fps = config.fps
    data = []
    for it in items:
        x = whole_file_inputs(it["frames"], inputs, config)
        if len(x) < crop:
            continue
        data.append((it["source"], x, beat_targets(len(x), it["beats_s"], fps)))
    allx = np.concatenate([d[1] for d in data])
    mean = allx.mean(axis=0)
    std = allx.std(axis=0) + 1e-3
    by_source: dict[str, list[int]] = {}
    for i, d in enumerate(data):
        by_source.setdefault(d[0], []).append(i)
    source_weights = SOURCE_WEIGHTS if source_weights is None else source_weights
    sources = [s for s in source_weights if s in by_source and source_weights[s] > 0]
    w = np.array([source_weights[s] for s in sources])
    w /= w.sum()
    net = build_net(allx.shape[1], hidden)
    opt = torch.optim.AdamW(net.parameters(), lr=peak_lr, weight_decay=1e-3)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=peak_lr, total_steps=steps)
    c0_step = np.sqrt(config.n_mels)  # c0 moves by sqrt(n_mels) per dB of gain
    t0 = time.time()
    for step in range(steps):
        xb = np.empty((batch, crop, allx.shape[1]), dtype=np.float32)
        yb = np.empty((batch, crop), dtype=np.float32)
        for b in range(batch):
            src = sources[rng.choice(len(sources), p=w)]
            _, x, y = data[by_source[src][rng.integers(len(by_source[src]))]]
            s = rng.integers(0, len(x) - crop + 1)
            xb[b] = x[s : s + crop]
            yb[b] = y[s : s + crop]
            xb[b, :, 0] += rng.uniform(-12, 12) * c0_step  # loudness augmentation
        xt = torch.from_numpy((xb - mean) / std)
        logits = net(xt)
        loss = torch.nn.functional.binary_cross_entropy_with_logits(logits[:, 20:], torch.from_numpy(yb)[:, 20:])
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        sched.step()
        if verbose and (step % 200 == 0 or step == steps - 1):
            print(f"    step {step:5d}  loss {loss.item():.4f}  ({time.time() - t0:.0f} s)", flush=True)
    sd = {k: v.detach().numpy().astype(np.float32) for k, v in net.state_dict().items()}
    return {
        "mean": mean.astype(np.float32), "std": std.astype(np.float32),
        "w_in": sd["inp.weight"], "b_in": sd["inp.bias"],
        "w_ih": sd["gru.weight_ih_l0"], "b_ih": sd["gru.bias_ih_l0"],
        "w_hh": sd["gru.weight_hh_l0"], "b_hh": sd["gru.bias_hh_l0"],
        "w_out": sd["out.weight"], "b_out": sd["out.bias"],
        "feature_config": np.array(json.dumps(config.to_dict(), sort_keys=True)),
        "inputs": np.array(inputs),
        "training": np.array(json.dumps({"steps": steps, "hidden": hidden, "seed": seed, "crop": crop,
                                         "batch": batch, "peak_lr": peak_lr, "inputs": inputs,
                                         "source_weights": {s: source_weights[s] for s in sources},
                                         "items": [it["name"] for it in items]})),
    }


def net_name(seed: int, tag: str = "") -> str:
    """File name of the network of recipe ``tag`` trained on all the data with ``seed``."""
    from mdot_live.beats.activation import beat_net_file_name

    return beat_net_file_name(seed, tag)


def fold_net_name(fold: int, seed: int, tag: str = "") -> str:
    """File name of the network of recipe ``tag`` trained without GTZAN fold ``fold``, with ``seed``."""
    from mdot_live.beats.activation import beat_net_file_name

    return beat_net_file_name(seed, tag, fold)


FOLD_NET_DIR = ROOT / "benchmarks" / "beat_nets"
"""Where the fold networks (:func:`fold_net_name`) live: outside the package, as only the benchmarks
read them; the wheel ships just the all-data networks of ``mdot_live/assets``."""


def fold_net_paths(fold: int, *, tags=None, seeds=None, folder: Path | None = None) -> list[Path]:
    """The fold networks trained without GTZAN fold ``fold``: each recipe of ``tags`` (default the
    shipped ones) with each of ``seeds`` (default the shipped count), in ``folder`` (default
    :data:`FOLD_NET_DIR`); recipe by recipe, as the shipped ensemble is ordered."""
    from mdot_live.beats.activation import N_SHIPPED_NETS, SHIPPED_TAGS

    tags = SHIPPED_TAGS if tags is None else tags
    seeds = range(N_SHIPPED_NETS) if seeds is None else seeds
    folder = FOLD_NET_DIR if folder is None else Path(folder)
    return [folder / fold_net_name(fold, s, t) for t in tags for s in seeds]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--prepare-only", action="store_true")
    parser.add_argument("--only", choices=["all", "folds"], default=None)
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--hidden", type=int, default=32)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--inputs", choices=sorted(INPUT_RECIPES), default="frames+d2")
    parser.add_argument("--peak-lr", type=float, default=3e-3)
    parser.add_argument("--dance-weight", type=float, default=SOURCE_WEIGHTS["dance"],
                        help="share of the dance songs (and of their speed-changed copies) in a batch")
    parser.add_argument("--dance-speeds", action="store_true",
                        help=f"add speed-changed copies of the trained-on dance songs (x{DANCE_SPEEDS})")
    parser.add_argument("--augment", type=int, default=0, metavar="K",
                        help="add K augmented copies (training/augment.py, seeded by item and copy) of every "
                             "GTZAN excerpt and trained-on dance song; they keep their source's fold")
    parser.add_argument("--tag", default="", help="recipe name in the file names (beat_net_TAG_seedS.npz)")
    parser.add_argument("--out-dir", type=Path, default=None,
                        help="write every network here (default: the all-data nets to mdot_live/assets, "
                             "the fold nets to benchmarks/beat_nets)")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    config = FeatureConfig()
    items = prepare(config, dance_speeds=DANCE_SPEEDS if args.dance_speeds else (), n_augment=args.augment)
    weights = {**SOURCE_WEIGHTS, "dance": args.dance_weight, "dance_aug": args.dance_weight,
               "dance_fx": args.dance_weight}
    print(f"{len(items)} items, {sum(len(i['frames']) for i in items)} frames")
    if args.prepare_only:
        return 0
    items = [i for i in items if i["source"] not in ("dance_test", "dance_off_level")]
    runs = []
    if args.only in (None, "folds"):
        runs += [(args.out_dir or FOLD_NET_DIR, fold_net_name(f, args.seed, args.tag),
                  [i for i in items if i["fold"] != f]) for f in range(N_FOLDS)]
    if args.only in (None, "all"):
        runs.append((args.out_dir or ASSET_DIR, net_name(args.seed, args.tag), items))
    for out_dir in {r[0] for r in runs}:  # before training, so a bad folder fails at once
        out_dir.mkdir(parents=True, exist_ok=True)
    for out_dir, name, train_items in runs:
        print(f"training {name} on {len(train_items)} items", flush=True)
        net = train(train_items, config, steps=args.steps, hidden=args.hidden, seed=args.seed,
                    inputs=args.inputs, peak_lr=args.peak_lr, source_weights=weights)
        np.savez_compressed(out_dir / name, **net)
        print(f"  wrote {out_dir / name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
