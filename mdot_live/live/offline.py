"""Offline dancing: a whole song's dance, timed as a live performance would time it.

The generated key poses are played through the live path's scheduler and beat lock
(:func:`mdot_live.live.scheduler.schedule_offline`), so ``mdot generate`` and ``mdot perform``
warp a dance alike. That is why this module sits in ``live`` and not in ``dance``.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from mdot_live.beats.level import fit_beats_to_song
from mdot_live.beats.tracker import MIN_MUSIC_BEATS, heard_beats
from mdot_live.core.errors import DataError
from mdot_live.core.motion import Motion
from mdot_live.dance.generator import Generator

__all__ = ["dance_to_audio", "dance_to_beats"]

log = logging.getLogger(__name__)


def dance_to_beats(frames: np.ndarray, beats_s: np.ndarray, *, generator: Generator, style: str, seed: int = 0,
                   fps: float = 25.0, beat_lock: bool = True) -> Motion:
    """A dance over known beats from a whole song's feature frames, timed as live or retimed plainly.

    With ``beat_lock`` (``mdot generate``'s default) the key poses of :meth:`Generator.generate_beats`
    are played through the live path's :class:`~mdot_live.live.scheduler.Scheduler` and its beat lock
    (:func:`mdot_live.live.scheduler.schedule_offline`: each beat reaching it as early as a live
    performance's tracker announcement does), so offline and live dances are warped alike;
    without, :meth:`Generator.generate`'s slerp retiming (key pose 0 of each beat on the beat).

    Parameters
    ----------
    frames : np.ndarray, shape (T, dim)
        :func:`mdot_live.audio.features.extract_features` of the song.
    beats_s : np.ndarray, shape (n,)
        Increasing beat times, seconds (at least two).
    generator, style, seed, fps, beat_lock

    Returns
    -------
    Motion
        From time 0 to the last key pose, at ``fps``; ``meta["beat_lock"]`` says which timing.
    """
    from mdot_live.audio.features import beat_features
    from mdot_live.live.scheduler import schedule_offline
    from mdot_live.live.performance import PerformanceConfig

    beats = np.asarray(beats_s, dtype=np.float64).reshape(-1)
    cfg = generator.feature_config
    segments = beat_features(frames, feature_fps=cfg.fps, beat_times_s=beats, frames_per_beat=generator.frames_per_beat)
    durations = np.diff(beats)
    if not beat_lock:
        motion = generator.generate(segments, durations, style, seed, start_s=float(beats[0]), fps=fps)
    else:
        rot, trans = generator.generate_beats(segments, durations, style, seed)
        start_rot, start_trans = generator.start_pose(style, seed)
        last_key_s = beats[-2] + durations[-1] * (generator.frames_per_beat - 1) / generator.frames_per_beat
        live = PerformanceConfig()
        out_r, out_t = schedule_offline(
            rot, trans, beats, fps=fps, n_frames=int(np.floor(last_key_s * fps)) + 1,
            announce_lead_s=live.lead_s - live.queue_lead_s, control_rate_hz=live.control_rate_hz,
            idle_rotations=start_rot.numpy(), idle_root_translation=start_trans.numpy())
        motion = Motion(out_r, out_t, fps, meta={"style": style, "seed": int(seed), "checkpoint": generator.source})
    motion.meta["beat_lock"] = bool(beat_lock)
    return motion


def dance_to_audio(audio_path: str | Path, *, generator: Generator, style: str, seed: int = 0,
                   fps: float = 25.0, beats_s: np.ndarray | None = None,
                   beat_lock: bool = True) -> tuple[Motion, np.ndarray]:
    """Generate a dance for a song file (mp3, wav, flac, ...) offline.

    The features are :func:`mdot_live.audio.features.extract_features` of the whole song and, unless
    ``beats_s`` is given, the beats librosa's offline tracker (:func:`mdot_live.beats.offline.offline_beats`)
    brought to the style's beat level (:func:`mdot_live.beats.level.fix_beat_level`), as in training;
    ``motion.meta["beat_level_fix"]`` says what that did. The dance is timed by
    :func:`dance_to_beats`: with ``beat_lock`` as a live performance is (the live scheduler and its
    beat lock), without by plain slerp retiming.

    Returns
    -------
    motion : Motion
        From the song's start to its last beat, at ``fps``.
    beat_times_s : np.ndarray, shape (n_beats,)

    Raises
    ------
    AudioError
        When the file is missing or cannot be decoded.
    DataError
        When the song has fewer than two beats.
    """
    from mdot_live.beats.level import fix_beat_level
    from mdot_live.audio.features import extract_features, load_audio
    from mdot_live.beats.offline import offline_beats

    cfg = generator.feature_config
    y = load_audio(audio_path, sr=cfg.sr)
    frames, _ = extract_features(y=y, sr=cfg.sr, config=cfg)
    fix: dict | str | None = "beats given"
    notes: list[str] = []
    song_s = len(y) / cfg.sr
    if beats_s is not None:
        beats, notes = fit_beats_to_song(beats_s, song_s=song_s, what=str(audio_path))
    else:
        if heard_beats(frames, config=cfg) < MIN_MUSIC_BEATS:
            raise DataError(f"{audio_path}: no beat heard ({song_s:.1f} s of silence, noise or speech?); the online "
                            "beat tracker `mdot beats` and `mdot perform` use announces none, so there is nothing "
                            "to dance to (pass --beats FILE to dance to beats of your own)")
        beats = offline_beats(path=audio_path)
        hint = generator.beat_interval_hint_s(style)
        if hint is None:
            fix = "not checked: the checkpoint stores no style beat intervals"
            log.warning("%s has no per-style beat intervals; the beat level of %s is not checked (a waltz "
                        "tracked at eighth notes will dance at double tempo)", generator.source, audio_path)
        else:
            beats, fix = fix_beat_level(beats, start_s=0.0, end_s=len(y) / cfg.sr, hint_s=hint,
                                        onset=frames[:, cfg.onset_column], onset_fps=cfg.fps)
    if len(beats) < 2:
        raise DataError(f"{audio_path}: found {len(beats)} beat(s); a dance needs at least two")
    motion = dance_to_beats(frames, beats, generator=generator, style=style, seed=seed, fps=fps, beat_lock=beat_lock)
    motion.meta["audio"] = str(audio_path)
    motion.meta["beat_level_fix"] = fix
    motion.meta["notes"] = notes
    return motion, beats
