"""The style recogniser's training data: dance songs, their feature frames and training windows,
augmented copies, and GTZAN's meter versions (``training/train_style.py`` fits the model on them).

A song's training windows are 8 s long and start every :data:`WINDOW_STEP_S` into its danced span
(:data:`N_WINDOWS` of them by default); a fresh tracker runs over each and the recogniser's features
are read at :data:`SNAPSHOTS_S`. Frames are cached under ``cache_dir('style')``, never beside the data.
An augmented copy of a song (:func:`copy_frames`) is filed under its song and named by
:func:`training.folds.copy_item`, so :func:`check_split` refuses any split that trains on a copy of a
scored song.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mdot_live.audio.features import FeatureConfig, extract_features, load_audio
from mdot_live.beats.style import style_guess
from mdot_live.beats.style_recogniser import STYLE_DECIDE_BY_S, WINDOW_S, style_features
from mdot_live.beats.tracker import OnlineBeatTracker
from mdot_live.core.paths import cache_dir, shared_beat_dataset, shared_dance_dataset
from training.augment import AugmentConfig, augment, augment_fingerprint, augment_seed
from training.folds import check_folds, copy_item, gtzan_clips

STYLES = ("waltz", "tango", "cha-cha", "rumba")
METER = {"waltz": 3, "tango": 4, "cha-cha": 4, "rumba": 4}
WINDOW_STEP_S = 10.0  # training windows start 0, 10, 20, ... s into the danced span
N_WINDOWS = 5  # of them per song by default (0-40 s)
#: the copies' effects (--augment): AugmentConfig's defaults without the tempo change. A stretch moves
#: the tempo feature, which alone separates the 4/4 styles and carries their WDSF priors: cha-cha
#: (124 BPM) and tango (128) are 3 % apart, so even a 3 % stretch would make a cha-cha a tango's tempo.
STYLE_AUGMENT = AugmentConfig(p_tempo=0.0)
SNAPSHOTS_S = (4.0, 6.0, 8.0)
LISTEN_S = 60.0  # of each song's danced span run through the live recogniser when scoring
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


def cached_frames(audio: Path, start_s: float, duration_s: float | None, config: FeatureConfig, *,
                  seed: int | None = None, augment_config: AugmentConfig = STYLE_AUGMENT) -> np.ndarray:
    """Feature frames of ``audio`` from ``start_s`` (cached under ``cache_dir('style')``, never beside the data);
    with ``seed``, of the excerpt's :func:`~training.augment.augment` copy of that seed and ``augment_config``."""
    st = audio.stat()
    parts = [str(audio.resolve()), st.st_size, int(st.st_mtime), start_s, duration_s, config.to_dict()]
    if seed is not None:
        parts += ["augment", int(seed), augment_fingerprint(augment_config)]
    key = json.dumps(parts, sort_keys=True)
    f = cache_dir("style") / f"{hashlib.sha1(key.encode()).hexdigest()[:16]}.npy"
    if f.is_file():
        return np.load(f)
    y = load_audio(audio, sr=config.sr, offset_s=start_s, duration_s=duration_s)
    if seed is not None:
        y = augment(y, config.sr, seed=seed, config=augment_config)[0]
    frames, _ = extract_features(y=y, sr=config.sr, config=config)
    np.save(f, frames)
    return frames


def loaded_s(song: Song) -> float:
    """Seconds of a song's danced span whose frames are loaded (and augmented)."""
    return min(song.end_s - song.start_s, LISTEN_S + 40.0)


def load_songs(config: FeatureConfig, verbose: bool = True) -> list[Song]:
    songs = dance_songs()
    for s in songs:
        s.frames = cached_frames(s.audio, s.start_s, loaded_s(s), config)
    if verbose:
        counts = {st: sum(s.style == st for s in songs) for st in STYLES}
        print(f"{len(songs)} dance songs with audio: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    return songs


def splice(y: np.ndarray, sr: int, keep: list[tuple[float, float]], fade_s: float = 0.01) -> np.ndarray:
    """The spans ``keep`` (s) of ``y`` joined end to end, with a ``fade_s`` cross-fade at each join."""
    parts = [y[int(a * sr):int(b * sr)] for a, b in keep if b > a]
    out, n = parts[0].copy(), int(fade_s * sr)
    ramp = np.linspace(0.0, 1.0, n, dtype=np.float32)
    for p in parts[1:]:
        if len(p) > n and len(out) > n:
            out[-n:] = out[-n:] * (1 - ramp) + p[:n] * ramp
            p = p[n:]
        out = np.concatenate([out, p])
    return out


def meter_versions(y: np.ndarray, sr: int, beats: np.ndarray, cut_beat: int, pre_s: float = 0.02) -> dict:
    """A 4/4 excerpt's 3/4 version (beat ``cut_beat`` of every bar cut out) and a spliced 4/4 control
    (every third bar cut out); ``beats``: rows (time s, beat in bar). Cuts fall ``pre_s`` before beats."""
    t, pos = beats[:, 0], beats[:, 1].astype(int)
    end = len(y) / sr
    keep, start = [], 0.0
    for k in np.flatnonzero(pos == cut_beat):
        keep.append((start, t[k] - pre_s))
        start = t[k + 1] - pre_s if k + 1 < len(t) else end
    cut3 = splice(y, sr, keep + [(start, end)])
    down = np.flatnonzero(pos == 1)
    keep, start = [], 0.0
    for j in range(2, len(down) - 1, 3):
        keep.append((start, t[down[j]] - pre_s))
        start = t[down[j + 1]] - pre_s
    return {"cut3": cut3, "ctrl4": splice(y, sr, keep + [(start, end)])}


def gtzan_meter_set(config: FeatureConfig) -> list[tuple[str, str, bool, np.ndarray]]:
    """(excerpt, version, is 3/4, frames): each GTZAN excerpt, and of each 4/4 one its :func:`meter_versions`
    (the beat cut out: 2, 3, 4 in turn). Frames cached under ``cache_dir('style')``."""
    root = shared_beat_dataset()
    if root is None or not (root / "gtzan_dev").is_dir():
        return []
    out = []
    for i, (_, audio, beats_file, _) in enumerate(gtzan_clips(root / "gtzan_dev")):
        beats = np.loadtxt(beats_file, ndmin=2)
        meter = int(beats[:, 1].max())
        out.append((audio.stem, "orig", meter == 3, cached_frames(audio, 0.0, None, config)))
        if meter != 4:
            continue
        st = audio.stat()
        key = json.dumps([str(audio.resolve()), st.st_size, int(st.st_mtime), "meter_versions", 2 + i % 3,
                          config.to_dict()], sort_keys=True)
        f = cache_dir("style") / f"{hashlib.sha1(key.encode()).hexdigest()[:16]}.npz"
        if not f.is_file():
            y = load_audio(audio, sr=config.sr)
            versions = {k: extract_features(y=v, sr=config.sr, config=config)[0]
                        for k, v in meter_versions(y, config.sr, beats, 2 + i % 3).items()}
            np.savez(f, **versions)
        with np.load(f) as z:
            out += [(audio.stem, "cut3", True, z["cut3"]), (audio.stem, "ctrl4", False, z["ctrl4"])]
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
    window = round(WINDOW_S * fps)
    xs, rule, events, meter8 = [], None, 0, None
    want = [round(t * fps) for t in snapshots_s]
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


def song_examples(song: Song, config: FeatureConfig, *, n_windows: int = N_WINDOWS,
                  frames: np.ndarray | None = None, item: str | None = None) -> list[dict]:
    """The training windows of one song (never split across folds), each with its ``item``: of the song's
    frames and audio by default, or of a copy's ``frames`` named ``item``."""
    frames = song.frames if frames is None else frames
    item = str(song.audio) if item is None else item
    out = []
    span = song.end_s - song.start_s
    fps = config.fps
    for w in (WINDOW_STEP_S * i for i in range(n_windows)):
        if w + 8.0 > span or int((w + 8.0) * fps) > len(frames):
            break
        out.append({**window_trace(frames[int(w * fps):int((w + 8.0) * fps) + 50], config), "item": item})
    return out


def copy_frames(song: Song, config: FeatureConfig, k: int) -> np.ndarray:
    """Feature frames of augmented copy ``k`` of a song's loaded span (:data:`STYLE_AUGMENT`, cached)."""
    return cached_frames(song.audio, song.start_s, loaded_s(song), config, seed=augment_seed(song.name, k))


def build_examples(songs: list[Song], config: FeatureConfig, *, n_augment: int = 0,
                   n_windows: int = N_WINDOWS) -> dict[str, list[dict]]:
    """Song name -> its training windows: the original's first (window 0 is the one inner CV scores), then
    those of its ``n_augment`` copies (:func:`copy_frames`, items :func:`training.folds.copy_item`)."""
    out = {}
    for s in songs:
        ex = song_examples(s, config, n_windows=n_windows)
        for k in range(n_augment):
            ex += song_examples(s, config, n_windows=n_windows, frames=copy_frames(s, config, k),
                                item=copy_item(s.audio, k))
        out[s.name] = ex
    return out


def check_split(examples: dict[str, list[dict]], scored: list[str], train: list[str]) -> None:
    """Refuse (``DataError``) a split whose training windows hold one of a scored song, or of a copy of it,
    under whatever song they are filed (:func:`training.folds.check_folds` on the windows' items)."""
    def items(names):
        return sorted({ex["item"] for n in names for ex in examples[n]})
    check_folds([items(scored), items(train)])


def check_loso(examples: dict[str, list[dict]], names: list[str]) -> None:
    """:func:`check_split` for every leave-one-song-out split of ``names`` (an inner CV's)."""
    for held in names:
        check_split(examples, [held], [n for n in names if n != held])
