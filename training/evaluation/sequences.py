"""What the evaluation is run on: the split, its sequences from the prepared cache (or prepared
with the raw timing), new music, and the swapped-music control."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from mdot_live.core.errors import DataError
from mdot_live.core.motion import Motion
from training.evaluation import metrics as M

__all__ = ["EvalSequence", "default_cache", "eval_sequence", "load_split", "load_split_sequences", "music_sequence",
           "raw_test_sequences", "read_beat_annotation", "sequence_motion", "sequence_positions", "swapped_music"]


@dataclass
class EvalSequence:
    """One piece of music to evaluate on, with its ground-truth dance when it has one.

    ``beats_s`` and the ground truth share one clock (ground truth frame 0 at 0 s). The generator
    gets ``music`` ``(N, 10, dim)`` and ``durations_s`` ``(N,)`` of the intervals starting at
    ``beats_s[first_beat]``; its frame 0 sits there.
    """

    name: str
    style: str | None
    beats_s: np.ndarray
    music: np.ndarray
    durations_s: np.ndarray
    first_beat: int = 0
    motion: Motion | None = None
    annotated_beats_s: np.ndarray | None = None  # human beat annotation, when the song has one

    @property
    def start_s(self) -> float:
        return float(self.beats_s[self.first_beat])


def load_split(split_path: str | Path | None = None) -> dict[str, set[str]]:
    """``{"train": names, "test": names}`` from the split YAML (default ``configs/split.yaml``).

    Accepted layouts: ``train:``/``test:`` each a list of sequence names or a mapping style -> list;
    or a mapping style -> {train: [...], test: [...]}.
    """
    import yaml

    from mdot_live.core.paths import CONFIG_DIR

    path = Path(split_path) if split_path is not None else CONFIG_DIR / "split.yaml"
    if not path.is_file():
        raise DataError(f"{path}: no train/test split file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise DataError(f"{path}: not valid YAML ({exc})") from exc
    out: dict[str, set[str]] = {"train": set(), "test": set()}

    def names(v) -> set[str]:
        if isinstance(v, dict):
            return {str(x) for vv in v.values() for x in (vv or [])}
        return {str(x) for x in (v or [])}

    if isinstance(data, dict) and "test" in data:
        out["test"] = names(data["test"])
        out["train"] = names(data.get("train"))
    elif isinstance(data, dict):
        for v in data.values():
            if isinstance(v, dict):
                out["test"] |= names(v.get("test"))
                out["train"] |= names(v.get("train"))
    if not out["test"]:
        raise DataError(f"{path}: no test sequences found (expected a 'test:' list)")
    return out


def load_split_sequences(cache: str | Path, split_path: str | Path | None = None) -> tuple[list, list]:
    """The prepared sequences of the cache, as (train, test) by the split (train = the rest if
    the split names no train list)."""
    from training.data.prepare import load_prepared

    seqs = load_prepared(cache)
    if not seqs:
        raise DataError(f"{cache}: no prepared sequences (run: mdot data prepare --data DIR --cache {cache})")
    split = load_split(split_path)
    test = [s for s in seqs if s.name in split["test"]]
    train = [s for s in seqs if s.name not in split["test"] and (not split["train"] or s.name in split["train"])]
    missing = split["test"] - {s.name for s in seqs}
    if missing:
        print(f"warning: test sequences not in {cache}: {', '.join(sorted(missing))}")
    return train, test


def sequence_motion(seq) -> Motion:
    """The ground-truth Motion of a prepared sequence."""
    return Motion(seq.rotations, seq.root_translation, float(seq.fps), meta={"name": seq.name})


def sequence_positions(seq) -> np.ndarray:
    """Global joint positions ``(T, 24, 3)`` at 25 fps of a prepared sequence."""
    return M.joint_positions(sequence_motion(seq))


def _first_beat(beats_s: np.ndarray, durations_s: np.ndarray) -> int:
    """Index of the beat the first segment starts on (segments are consecutive inter-beat intervals)."""
    gaps = np.diff(np.asarray(beats_s, float))
    n = len(durations_s)
    best, err = 0, np.inf
    for k in range(0, len(gaps) - n + 1):
        e = float(np.max(np.abs(gaps[k:k + n] - durations_s))) if n else 0.0
        if e < err:
            best, err = k, e
    if n and err > 0.02:
        raise DataError(f"segments do not match the sequence's beats (max gap error {err:.3f} s)")
    return best


def eval_sequence(seq) -> EvalSequence:
    """A prepared sequence as an :class:`EvalSequence` (music segments from ``beat_segments``)."""
    from training.data.segments import beat_segments

    segs = beat_segments(seq)
    beats = np.asarray(seq.beats_s, float)
    durations = np.asarray(segs.duration_s, float)
    return EvalSequence(seq.name, seq.style, beats, np.asarray(segs.music, np.float32), durations,
                        _first_beat(beats, durations), sequence_motion(seq))


def music_sequence(path: str | Path, feature_config) -> EvalSequence:
    """A song with no dance: features, offline beats and per-beat segments, as for training."""
    from mdot_live.audio.features import beat_features, extract_features, load_audio
    from mdot_live.beats.offline import offline_beats

    y = load_audio(path, sr=feature_config.sr)
    frames, _ = extract_features(y=y, sr=feature_config.sr, config=feature_config)
    beats = np.asarray(offline_beats(y=y, sr=feature_config.sr), float)
    if len(beats) < 3:
        raise DataError(f"{path}: fewer than three beats found; cannot evaluate on it")
    music = beat_features(frames, feature_fps=feature_config.sr / feature_config.hop_length, beat_times_s=beats)
    return EvalSequence(Path(path).stem, None, beats, music, np.diff(beats), 0, None, read_beat_annotation(path))


def read_beat_annotation(audio_path: str | Path) -> np.ndarray | None:
    """Beat times (s) from ``<song>.beats`` beside the audio (first column per line), if present."""
    from mdot_live.beats.level import read_beat_times

    path = Path(audio_path).with_suffix(".beats")
    return read_beat_times(path) if path.is_file() else None


def swapped_music(sequences: Sequence[EvalSequence]) -> list[EvalSequence]:
    """Control inputs: each song keeps its beats and durations but gets the per-beat music features
    of the next song (cyclically; tiled or cut to its number of beats). A generator whose beat
    matching does not drop here puts its accents on the beat from the beat timing alone."""
    out = []
    for i, seq in enumerate(sequences):
        other = sequences[(i + 1) % len(sequences)].music
        reps = int(np.ceil(len(seq.music) / max(len(other), 1)))
        music = np.concatenate([other] * reps)[: len(seq.music)]
        out.append(EvalSequence(seq.name, seq.style, seq.beats_s, music, seq.durations_s, seq.first_beat, seq.motion))
    return out


def default_cache(data_dir: str | Path) -> Path:
    """The prepared cache ``mdot data prepare`` writes for ``data_dir`` by default."""
    from mdot_live.core.paths import cache_dir

    return cache_dir("prepared")


def raw_test_sequences(data_dir: str | Path, names: Iterable[str], raw_cache: str | Path,
                       log: Callable[[str], None] = print, *,
                       beat_interval_hints_s: dict[str, float | None] | None = None) -> list:
    """The test sequences prepared with the raw timing (frames contiguous from ``start_position``).

    Each is read from ``raw_cache`` when its file there is current (same inputs, timing and code as
    ``training.data.prepare`` hashes them), else prepared now (IK and features, no re-timing) and stored.
    ``beat_interval_hints_s`` maps a name to the beat-level hint its re-timed version was prepared
    with (``report["beat_interval_hint_s"]``), so both rows score against the same music beats:
    without it a song the tracker follows at eighth notes keeps them in the raw row.
    """
    hints = dict(beat_interval_hints_s or {})
    from mdot_live.audio.features import FeatureConfig
    from training.data import prepare as P
    from training.data.dataset import load_sequence

    raw_cache = Path(raw_cache)
    raw_cache.mkdir(parents=True, exist_ok=True)
    config = FeatureConfig()
    out = []
    for name in sorted(names):
        folder = Path(data_dir) / name
        path = raw_cache / f"{name}.npz"
        hint = hints.get(name)
        want = (P.input_hash(folder, timing="raw", config=config, beat_interval_hint_s=hint)
                if folder.is_dir() else None)
        current = False
        if path.is_file():
            with np.load(path) as d:
                current = want is None or ("input_hash" in d and str(d["input_hash"]) == want)
        if not current:
            if want is None:
                raise DataError(f"{folder}: test sequence missing from the dataset and from {raw_cache}")
            t = time.time()
            seq = P.prepare_sequence(load_sequence(folder), timing="raw", config=config, beat_interval_hint_s=hint)
            P.save_prepared(path, seq, input_hash=want, config=config)
            log(f"  prepared {name} with raw timing in {time.time() - t:.1f} s")
    files = {p.stem for p in raw_cache.glob("DANCE_*.npz")}
    for seq in P.load_prepared(raw_cache):
        if seq.name in set(names) and seq.name in files:
            out.append(seq)
    return out
