"""Dataset preparation: Tang et al. folders -> one cached ``.npz`` per sequence + ``report.json``.

For each ``DANCE_*`` folder: load and validate (:mod:`training.data.dataset`), fit SMPL rotations to
the 23 points (:mod:`training.data.ik`), compute the music features (:func:`mdot_live.audio.features.
extract_features`, causal, from the song's start) and offline beats
(:func:`mdot_live.beats.offline.offline_beats`) of the song up to the end of the danced span, and, with
``timing="retimed"`` (default), warp the motion's time so its accents land on the beats
(:mod:`training.data.retime`). Frame ``k`` of the raw motion is taken at song time
``(start_position + k) / 25`` s (contiguous from ``start_position``, docs/data.md).

Cached file ``<cache>/<name>.npz`` keys (contracts.md): ``rotations (T,24,3,3) f32``,
``root_translation (T,3) f32`` metres, ``fps``, ``style``, ``name``, ``has_audio``,
``music_features (F,dim) f32`` (F = 0 without audio), ``feature_fps``, ``beats_s`` (seconds on the
motion's own clock, frame 0 at 0 s), ``retimed``; added: ``input_hash`` (skips unchanged
sequences on a re-run), ``feature_config`` and ``report`` (JSON strings).

Beat levels: songs come first; each style's median (over its songs) of the tracked median beat
interval then serves as a reference. A song tracked at twice or half that tempo is prepared again
with its beats brought to the style's level (:func:`mdot_live.beats.level.fix_beat_level`); motion-only folders, which
get no music, take it as the tempo prior of their own beats (librosa's tracker on the inverted
mean joint speed), so they still split into comparable beat segments for the OT term.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mdot_live.beats.level import fix_beat_level
from mdot_live.core.errors import AudioError, DataError, MdotError
from mdot_live.core.jsonfile import json_safe
from mdot_live.audio.features import FeatureConfig, extract_features, load_audio
from mdot_live.beats.offline import offline_beats
from mdot_live.core.paths import cache_dir as default_cache_dir
from mdot_live.core.skeleton import CANONICAL_BONE_LENGTHS_M, forward_kinematics
from training.data import dataset, ik, retime
from training.data.dataset import DANCE_FPS, TangSequence, check_song_duration, list_sequences, load_sequence, song_duration_s
from training.evaluation.metrics import beat_matching, beat_matching_chance, dance_beats, mean_joint_speed

__all__ = ["PREP_VERSION", "TIMINGS", "PreparedSequence", "load_prepared", "prepare_dataset", "prepare_sequence"]

PREP_VERSION = "1"
"""Bump when the cached format or the method changes (the source of the modules is hashed too)."""
TIMINGS = ("retimed", "raw")
_MARGIN_S = 2.0
"""Audio decoded beyond the end of the danced span (room for the warp's shift)."""


@dataclass
class PreparedSequence:
    """One prepared sequence, as stored in ``<cache>/<name>.npz`` (see the module docstring)."""

    rotations: np.ndarray
    root_translation: np.ndarray
    fps: float
    style: str
    name: str
    has_audio: bool
    music_features: np.ndarray
    feature_fps: float
    beats_s: np.ndarray
    retimed: bool
    report: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return self.rotations.shape[0]

    @property
    def duration_s(self) -> float:
        return self.num_frames / self.fps


# ------------------------------------------------------------------------------------- hashing

def _code_fingerprint() -> str:
    h = hashlib.sha1(PREP_VERSION.encode())
    from mdot_live.audio import features
    from mdot_live.beats import level as beat_level
    from mdot_live.beats import offline
    from training.evaluation import metrics

    for mod in (dataset, ik, retime, features, offline, metrics, beat_level):  # every module whose code shapes the output
        h.update(inspect.getsource(mod).encode())
    h.update(inspect.getsource(prepare_sequence).encode())
    h.update(np.asarray(CANONICAL_BONE_LENGTHS_M, dtype=np.float64).tobytes())
    return h.hexdigest()


def input_hash(folder: Path, *, timing: str, config: FeatureConfig, beat_interval_hint_s: float | None = None) -> str:
    """Hash of a sequence folder's files, the timing, the feature config, the beat-interval prior
    (motion-only sequences) and the code version."""
    h = hashlib.sha1(_code_fingerprint().encode())
    hint = None if beat_interval_hint_s is None else round(float(beat_interval_hint_s), 4)
    h.update(json.dumps({"timing": timing, "features": config.to_dict(), "hint": hint}, sort_keys=True).encode())
    for fname in ("config.json", "skeletons.json", "audio.mp3"):
        p = folder / fname
        h.update(fname.encode())
        h.update(p.read_bytes() if p.is_file() else b"<absent>")
    return h.hexdigest()


# ------------------------------------------------------------------------------------- one sequence

def _beats_report(positions: np.ndarray, beats_s: np.ndarray) -> dict:
    db = dance_beats(positions, DANCE_FPS)
    bm = beat_matching(db, beats_s)
    ch = beat_matching_chance(db, beats_s) if len(beats_s) >= 2 else None
    return {"dance_beats": bm.total, "matched": bm.matched, "ratio": bm.ratio,
            "chance_matched": ch.matched if ch else float("nan"), "chance_ratio": ch.ratio if ch else float("nan")}


def _motion_beats(positions: np.ndarray, beat_interval_hint_s: float | None = None) -> np.ndarray:
    """Beats of a dance without music: librosa's tracker on the inverted mean joint speed.

    With ``beat_interval_hint_s`` (the style's median music beat interval) the dance's tempo is
    estimated under a prior centred there (a quarter octave wide), so it is not counted at double
    or half speed (unguided, the waltzes came out at 0.36 s against their music's 0.68 s).
    """
    import librosa

    speed = mean_joint_speed(positions, DANCE_FPS)
    env = np.maximum(0.0, np.median(speed) - speed).astype(np.float32)  # peaks at the speed minima
    bpm = None
    if beat_interval_hint_s:
        bpm = float(librosa.feature.tempo(onset_envelope=env, sr=DANCE_FPS, hop_length=1,
                                          start_bpm=60.0 / beat_interval_hint_s, std_bpm=0.25)[0])
    _, beats = librosa.beat.beat_track(onset_envelope=env, sr=DANCE_FPS, hop_length=1, units="time", bpm=bpm)
    return np.asarray(beats, dtype=np.float64)


def _is_octave_off(interval_s: float | None, median_s: float | None) -> bool:
    if not interval_s or not median_s:
        return False
    return abs(abs(np.log2(interval_s / median_s)) - 1) < 0.25


def _tracked_interval(report: dict) -> float | None:
    """A song's median beat interval as the tracker gave it (before any level fix)."""
    fix = report.get("beat_level_fix")
    return fix["from_interval_s"] if fix else report.get("median_beat_interval_s")


def _style_beat_intervals(reports) -> dict[str, float]:
    """Per style, the median over its songs of their tracked median beat interval (s, to 1 ms).

    Tracked intervals do not depend on any fix, so the result is the same on every run."""
    by_style: dict[str, list[float]] = {}
    for r in reports:
        ibi = _tracked_interval(r) if r.get("has_audio") else None
        if ibi:
            by_style.setdefault(r["style"], []).append(ibi)
    return {k: round(float(np.median(v)), 3) for k, v in by_style.items()}


def _ik_report(fit: ik.IKResult) -> dict:
    limb = {k: v for k, v in fit.bone_errors_deg.items() if k.startswith(("left_", "right_"))}
    other = {k: v for k, v in fit.bone_errors_deg.items() if k not in limb}
    return {
        "ik_bone_direction_error_deg": {"mean": float(np.mean([v.mean() for v in limb.values()])),
                                        "max": float(max(v.max() for v in limb.values())),
                                        "per_bone_mean": {k: float(v.mean()) for k, v in limb.items()}},
        "ik_composite_direction_error_deg": {k: {"mean": float(v.mean()), "max": float(v.max())} for k, v in other.items()},
        "ik_mpjpe_cm": fit.mpjpe_cm,
        "ik_scale": fit.scale,
        "sides": {"left_chain": "A (3-11, 22)" if fit.point_map.left_is_chain_a else "B (12-21)",
                  "vote": fit.point_map.vote},
    }


def prepare_sequence(seq: TangSequence, *, timing: str = "retimed", config: FeatureConfig | None = None,
                     beat_interval_hint_s: float | None = None) -> PreparedSequence:
    """Fit, (re-)time and attach music to one loaded sequence.

    ``beat_interval_hint_s`` is the style's median beat interval: a motion-only sequence's own
    beats take it as their tempo prior; a song tracked at twice or half that tempo is brought to it
    (:func:`mdot_live.beats.level.fix_beat_level`).

    Raises
    ------
    DataError, AudioError
        Naming the file when the song is shorter than the span or cannot be decoded.
    """
    if timing not in TIMINGS:
        raise ValueError(f"timing must be one of {TIMINGS}, got {timing!r}")
    config = config or FeatureConfig()
    fit = ik.fit_points(seq.points_cm, name=seq.name)
    report = {"name": seq.name, "style": seq.style, "has_audio": seq.has_audio, "raw_frames": seq.num_frames,
              "span_frames": seq.end_frame - seq.start_frame, **_ik_report(fit), "problems": []}
    report["beat_interval_hint_s"] = beat_interval_hint_s
    fps = seq.fps
    feature_fps = config.fps
    if not seq.has_audio:
        rot, trans = fit.rotations, fit.root_translation
        beats = _motion_beats(fit.positions_m, beat_interval_hint_s)
        music = np.zeros((0, config.dim), dtype=np.float32)
        report.update(timing="raw", retiming=None)
        retimed = False
    else:
        check_song_duration(seq, song_duration_s(seq.audio_path))
        start_s = seq.start_frame / fps
        raw_end_s = start_s + (seq.num_frames - 1) / fps
        y = load_audio(seq.audio_path, sr=config.sr, duration_s=raw_end_s + _MARGIN_S)
        frames, _ = extract_features(y=y, sr=config.sr, config=config)
        song_beats = offline_beats(y=y, sr=config.sr)
        if beat_interval_hint_s:
            song_beats, fix = fix_beat_level(song_beats, start_s=start_s, end_s=raw_end_s,
                                             hint_s=beat_interval_hint_s, onset=frames[:, config.onset_column],
                                             onset_fps=feature_fps)
            report["beat_level_fix"] = fix
        raw_beats = song_beats[(song_beats >= start_s) & (song_beats <= raw_end_s)] - start_s
        before = _beats_report(fit.positions_m, raw_beats)
        report["timing_evidence"] = retime.timing_evidence(
            np.round(dance_beats(fit.positions_m, fps) * fps).astype(int), mean_joint_speed(fit.positions_m, fps),
            fps=fps, n_frames=seq.num_frames, start_s=start_s, end_s=seq.end_frame / fps, song_beats_s=song_beats,
            onset=frames[:, config.onset_column], onset_fps=feature_fps)
        if timing == "raw":
            u0 = start_s
            rot, trans = fit.rotations, fit.root_translation
            report.update(timing="raw", retiming={"before": before})
            retimed = False
        else:
            accents = start_s + dance_beats(fit.positions_m, fps)
            warp = retime.fit_warp(accents, song_beats, start_s=start_s, end_s=raw_end_s, fps=fps)
            # Output frames on the song clock, starting on the feature grid (1 / feature_fps).
            # Frames the warp moves before the song's start or past its decoded end are dropped.
            u0 = max(float(np.ceil(warp(np.array(start_s)) * feature_fps - 1e-6) / feature_fps), 0.0)
            u_end = min(float(warp(np.array(raw_end_s))), len(frames) / feature_fps - 1.0 / fps)
            u = u0 + np.arange(int(np.floor((u_end - u0) * fps + 1e-6)) + 1) / fps
            rot, trans = retime.resample_motion_at(fit.rotations, fit.root_translation,
                                                   (warp.inverse(u) - start_s) * fps)
            retimed = True
            report.update(timing="retimed", retiming={"before": before, "warp": warp.rate_stats()})
        n = rot.shape[0]
        report["song_offset_s"] = u0  # song time of frame 0 (render with the music from here)
        beats = song_beats[(song_beats >= u0) & (song_beats <= u0 + (n - 1) / fps)] - u0
        k0 = int(round(u0 * feature_fps))
        n_feat = int(round(n / fps * feature_fps))
        music = frames[k0:k0 + n_feat]
        if len(music) < n_feat:
            raise AudioError(f"{seq.audio_path}: features end {n_feat - len(music)} frames before the motion")
        if retimed:
            pos, _ = forward_kinematics(rot.astype(np.float64), trans.astype(np.float64))
            report["retiming"]["after"] = _beats_report(pos, beats)
    report.update(frames=int(rot.shape[0]), seconds=float(rot.shape[0] / fps), beats=int(len(beats)),
                  median_beat_interval_s=float(np.median(np.diff(beats))) if len(beats) > 1 else None)
    return PreparedSequence(rotations=np.asarray(rot, np.float32), root_translation=np.asarray(trans, np.float32),
                            fps=fps, style=seq.style, name=seq.name, has_audio=seq.has_audio,
                            music_features=np.asarray(music, np.float32), feature_fps=float(feature_fps),
                            beats_s=np.asarray(beats, np.float64), retimed=retimed, report=report)


# ------------------------------------------------------------------------------------- cache files

def save_prepared(path: Path, seq: PreparedSequence, *, input_hash: str, config: FeatureConfig) -> None:
    """Write one prepared sequence atomically."""
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "wb") as fh:
        np.savez(fh, rotations=seq.rotations, root_translation=seq.root_translation, fps=np.float32(seq.fps),
                 style=np.str_(seq.style), name=np.str_(seq.name), has_audio=np.bool_(seq.has_audio),
                 music_features=seq.music_features, feature_fps=np.float32(seq.feature_fps),
                 beats_s=seq.beats_s, retimed=np.bool_(seq.retimed), input_hash=np.str_(input_hash),
                 feature_config=np.str_(json.dumps(config.to_dict())), report=np.str_(json.dumps(seq.report)))
    tmp.replace(path)


_KEYS = ("rotations", "root_translation", "fps", "style", "name", "has_audio", "music_features",
         "feature_fps", "beats_s", "retimed")


def _read_npz(path: Path) -> tuple[PreparedSequence, str]:
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as d:
            missing = [k for k in _KEYS if k not in d]
            if missing:
                raise DataError(f"{path}: missing key(s) {', '.join(missing)} (not a prepared sequence)")
            seq = PreparedSequence(
                rotations=d["rotations"].astype(np.float32), root_translation=d["root_translation"].astype(np.float32),
                fps=float(d["fps"]), style=str(d["style"]), name=str(d["name"]), has_audio=bool(d["has_audio"]),
                music_features=d["music_features"].astype(np.float32), feature_fps=float(d["feature_fps"]),
                beats_s=d["beats_s"].astype(np.float64), retimed=bool(d["retimed"]),
                report=json.loads(str(d["report"])) if "report" in d else {})
            h = str(d["input_hash"]) if "input_hash" in d else ""
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise DataError(f"{path}: not a readable prepared sequence ({exc})") from exc
    t = seq.rotations.shape[0]
    if seq.rotations.shape != (t, 24, 3, 3) or seq.root_translation.shape != (t, 3) or t == 0:
        raise DataError(f"{path}: rotations/root_translation have shapes {seq.rotations.shape}, "
                        f"{seq.root_translation.shape}; expected (T, 24, 3, 3) and (T, 3) with T > 0")
    return seq, h


def load_prepared(cache_dir: str | Path | None = None) -> list[PreparedSequence]:
    """All prepared sequences in ``cache_dir`` (default ``cache_dir("prepared")``), sorted by name.

    Raises
    ------
    DataError
        When the folder holds no prepared sequence, or a file is unreadable (naming it).
    """
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir("prepared")
    files = sorted(folder.glob("DANCE_*.npz"))
    if not files:
        raise DataError(f"{folder}: no prepared sequences (run `mdot data prepare --cache {folder}`)")
    return [_read_npz(p)[0] for p in files]


# ------------------------------------------------------------------------------------- whole dataset

def _summarise(entries: list[dict], problems: list[dict], elapsed_s: float, timing: str) -> dict:
    ok = [e for e in entries if "frames" in e]
    frames = sum(e["frames"] for e in ok)

    def wmean(key, sub):
        return float(sum(e[key][sub] * e["raw_frames"] for e in ok) / max(sum(e["raw_frames"] for e in ok), 1))

    styles = {}
    for style in sorted({e["style"] for e in ok}):
        es = [e for e in ok if e["style"] == style]
        s = {"sequences": len(es), "with_audio": sum(e["has_audio"] for e in es),
             "frames": sum(e["frames"] for e in es), "seconds": sum(e["seconds"] for e in es)}
        for when in ("before", "after"):
            rs = [e["retiming"][when] for e in es if e.get("retiming") and when in e["retiming"]]
            if rs:
                tot = sum(r["dance_beats"] for r in rs)
                s[f"beat_matching_{when}"] = sum(r["matched"] for r in rs) / tot if tot else float("nan")
                s[f"chance_{when}"] = sum(r["chance_matched"] for r in rs) / tot if tot else float("nan")
        ibi = {e["name"]: e["median_beat_interval_s"] for e in es if e.get("median_beat_interval_s")}
        music_ibi = [ibi[e["name"]] for e in es if e["has_audio"] and e["name"] in ibi]
        if music_ibi:
            med = float(np.median(music_ibi))
            s["median_beat_interval_s"] = med
            # Beat tracks still at another metrical level than the style's other songs, and the
            # songs whose level was fixed (octave errors of the tracker).
            s["beat_interval_outliers"] = {n: v for n, v in ibi.items() if abs(np.log(v / med)) > np.log(1.25)}
            for e in es:
                if e["name"] in s["beat_interval_outliers"]:
                    e["problems"] = [p for p in e["problems"] if not p.startswith("beat interval")] + [
                        f"beat interval {ibi[e['name']]:.3f} s is off the {style} median {med:.3f} s "
                        "(not an octave, left as tracked)"]
            s["beat_level_fixes"] = {e["name"]: e["beat_level_fix"] for e in es if e.get("beat_level_fix")}
        ev = [e["timing_evidence"] for e in es if e.get("timing_evidence")]
        if ev:
            s["timing_evidence"] = {}
            for reading in ev[0]:
                tot = sum(x[reading]["dance_beats"] for x in ev)
                s["timing_evidence"][reading] = {
                    "beat_matching": sum(x[reading]["matched"] for x in ev) / tot if tot else float("nan"),
                    "chance": sum(x[reading]["chance_matched"] for x in ev) / tot if tot else float("nan"),
                    "xcorr_lag0_mean": float(np.mean([x[reading]["xcorr_lag0"] for x in ev])),
                    "xcorr_best_mean": float(np.mean([x[reading]["xcorr_best"] for x in ev])),
                    "xcorr_best_lag_s": [x[reading]["xcorr_best_lag_s"] for x in ev]}
        warps = [e["retiming"]["warp"] for e in es if e.get("retiming") and "warp" in e["retiming"]]
        if warps:
            s["warp_rate_min"] = min(w["rate_min"] for w in warps)
            s["warp_rate_max"] = max(w["rate_max"] for w in warps)
            s["warp_rate_std_mean"] = float(np.mean([w["rate_std"] for w in warps]))
            s["warp_shift_mean_abs_s"] = float(np.mean([w["shift_mean_abs_s"] for w in warps]))
        styles[style] = s
    total = {
        "sequences": len(ok), "frames": frames, "seconds": frames / DANCE_FPS, "timing": timing,
        "ik_bone_direction_error_deg": {"mean": wmean("ik_bone_direction_error_deg", "mean"),
                                        "max": max((e["ik_bone_direction_error_deg"]["max"] for e in ok), default=float("nan"))},
        "ik_mpjpe_cm": float(sum(e["ik_mpjpe_cm"] * e["raw_frames"] for e in ok) / max(sum(e["raw_frames"] for e in ok), 1)),
        "ik_composite_direction_error_deg": {
            k: float(sum(e["ik_composite_direction_error_deg"][k]["mean"] * e["raw_frames"] for e in ok)
                     / max(sum(e["raw_frames"] for e in ok), 1))
            for k in (ok[0]["ik_composite_direction_error_deg"] if ok else {})},
        "styles": styles, "problems": problems,
        "elapsed_s": elapsed_s,  # wall time of the run that wrote this report (skips included)
        "prepare_s_sum": float(sum(e.get("prepare_s", 0.0) for e in ok)),  # when each was prepared
    }
    return {"total": total, "sequences": {e["name"]: e for e in entries}}


def _work(args: tuple) -> tuple[str, dict | None, dict | None]:
    folder, out_path, timing, config_dict, h, hint = args
    config = FeatureConfig.from_dict(config_dict)
    t0 = time.perf_counter()
    try:
        seq = load_sequence(folder)
        prepared = prepare_sequence(seq, timing=timing, config=config, beat_interval_hint_s=hint)
    except MdotError as exc:
        return Path(folder).name, None, {"sequence": Path(folder).name, "error": str(exc)}
    prepared.report["input_hash"] = h
    prepared.report["prepare_s"] = time.perf_counter() - t0
    save_prepared(Path(out_path), prepared, input_hash=h, config=config)
    return prepared.name, prepared.report, None


def prepare_dataset(data_dir: str | Path, cache_dir: str | Path | None = None, *, timing: str = "retimed",
                    config: FeatureConfig | None = None, jobs: int = 1, progress: bool = True) -> dict:
    """Prepare every sequence of ``data_dir`` into ``cache_dir``; returns the report (also written).

    A sequence whose inputs, timing, feature config and code are unchanged since its cached file
    was written is skipped (its stored report is reused). A bad sequence is reported under
    ``problems`` and skipped; the others are still prepared. Cached files of sequences that fail
    now are removed, so the cache never holds a stale fit.
    """
    if timing not in TIMINGS:
        raise ValueError(f"timing must be one of {TIMINGS}, got {timing!r}")
    from tqdm import tqdm

    t0 = time.perf_counter()
    config = config or FeatureConfig()
    out = Path(cache_dir) if cache_dir is not None else default_cache_dir("prepared")
    out.mkdir(parents=True, exist_ok=True)
    folders = list_sequences(data_dir)
    entries: dict[str, dict] = {}
    problems: list[dict] = []
    skipped = prepared_now = 0
    bar = tqdm(total=len(folders), desc="prepare", unit="seq", disable=not progress)
    def run(items: list[tuple]) -> None:
        nonlocal prepared_now
        if jobs > 1 and len(items) > 1:
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(max_workers=jobs, initializer=_init_worker) as pool:
                results = []
                for r in pool.map(_work, items):
                    results.append(r)
                    bar.update(1)
        else:
            results = []
            for item in items:
                results.append(_work(item))
                bar.update(1)
        for (name, rep, prob), item in zip(results, items):
            if prob is not None:
                problems.append(prob)
                entries.pop(name, None)
                Path(item[1]).unlink(missing_ok=True)
            else:
                entries[name] = rep
                prepared_now += 1

    def pending(folder: Path, hint: float | None, *, count: bool = True) -> tuple | None:
        """The work item for ``folder``, or None when its cached file is up to date."""
        nonlocal skipped
        path = out / f"{folder.name}.npz"
        h = input_hash(folder, timing=timing, config=config, beat_interval_hint_s=hint)
        if path.is_file():
            try:
                cached, old = _read_npz(path)
                if old == h:
                    entries[folder.name] = cached.report
                    if count:
                        skipped += 1
                        bar.update(1)
                    return None
            except DataError:
                pass  # unreadable cache entry: prepared again
        return (str(folder), str(path), timing, config.to_dict(), h, hint)

    # 1. Songs, as tracked (or with the level fix a cached file was made with).
    with_audio = [f for f in folders if (f / "audio.mp3").is_file()]
    first = []
    for folder in with_audio:
        old_hint = None
        cached_path = out / f"{folder.name}.npz"
        if cached_path.is_file():
            try:
                old_hint = _read_npz(cached_path)[0].report.get("beat_interval_hint_s")
            except DataError:
                old_hint = None
        item = pending(folder, old_hint)
        if item is not None:
            first.append(item)
    run(first)
    # 2. Songs tracked at twice or half their style's tempo: again, brought to the style's level.
    hints = _style_beat_intervals(entries.values())
    again = []
    for folder in with_audio:
        rep = entries.get(folder.name)
        if rep is None:
            continue
        hint = hints.get(rep["style"])
        want = hint if _is_octave_off(_tracked_interval(rep), hint) else None
        if (rep.get("beat_interval_hint_s") or None) != want:
            item = pending(folder, want, count=False)
            if item is not None:
                again.append(item)
                bar.total += 1
    run(again)
    # 3. Motion-only sequences, with their style's beat interval as tempo prior.
    hints = _style_beat_intervals(entries.values())
    run([item for item in (pending(f, hints.get(dataset.style_of(f.name))) for f in folders if f not in with_audio)
         if item is not None])
    bar.close()
    order = [f.name for f in folders if f.name in entries]
    report = _summarise([entries[n] for n in order], problems, time.perf_counter() - t0, timing)
    report["total"]["skipped_unchanged"] = skipped
    report["total"]["prepared_now"] = prepared_now
    tmp = out / "report.json.part"
    tmp.write_text(json.dumps(json_safe(report), indent=1, allow_nan=False))  # NaN is not JSON: null
    tmp.replace(out / "report.json")
    return report


def _init_worker() -> None:
    import torch

    torch.set_num_threads(1)
