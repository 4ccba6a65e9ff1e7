"""The Tang et al. (2018) ballroom dataset in its published folder layout, loaded and validated.

Each performance is a folder ``DANCE_<S>_<n>`` (S = W waltz, T tango, C cha-cha, R rumba) with

- ``config.json``: ``{"start_position": s, "end_position": e}``, the danced span of the song in
  frames at 25 fps;
- ``skeletons.json``: ``{"length": N, "center": [N][3], "skeletons": [N][23][3]}``, centimetres,
  y up, skeleton points relative to ``center``;
- ``audio.mp3`` (optional: motion-only folders have none).

Every problem raises :class:`~mdot_live.core.errors.DataError` naming the file concerned.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mdot_live.core.errors import DataError

__all__ = [
    "DANCE_FPS",
    "NUM_POINTS",
    "STYLES",
    "TangSequence",
    "check_song_duration",
    "danced_span_frames",
    "danced_span_s",
    "list_sequences",
    "load_sequence",
    "song_duration_s",
    "style_of",
    "write_sequence",
]

DANCE_FPS = 25.0
"""Frame rate of the motion and of ``config.json``'s positions."""
NUM_POINTS = 23
STYLES: dict[str, str] = {"W": "waltz", "T": "tango", "C": "cha-cha", "R": "rumba"}
"""Folder letter -> style name."""

_NAME = re.compile(r"^DANCE_([A-Z])_(\d+)$")


@dataclass
class TangSequence:
    """One performance: world points ``(T, 23, 3)`` in centimetres (y up) and its song span.

    ``start_frame``/``end_frame`` are ``config.json``'s positions (25 fps frames of the song);
    ``audio_path`` is None for motion-only folders.
    """

    name: str
    style: str
    folder: Path
    points_cm: np.ndarray
    start_frame: int
    end_frame: int
    audio_path: Path | None
    fps: float = DANCE_FPS

    @property
    def num_frames(self) -> int:
        return self.points_cm.shape[0]

    @property
    def duration_s(self) -> float:
        return self.num_frames / self.fps

    @property
    def has_audio(self) -> bool:
        return self.audio_path is not None


def style_of(name: str) -> str:
    """Style of a folder name such as ``DANCE_W_1``; DataError for any other name."""
    m = _NAME.match(name)
    if m is None or m.group(1) not in STYLES:
        raise DataError(f"{name}: not a Tang et al. sequence folder name (expected DANCE_<W|T|C|R>_<n>)")
    return STYLES[m.group(1)]


def list_sequences(root: str | Path) -> list[Path]:
    """The ``DANCE_*`` folders under ``root``, sorted by style letter and number."""
    root = Path(root)
    if not root.is_dir():
        raise DataError(f"{root}: dataset folder not found")
    found = [p for p in root.iterdir() if p.is_dir() and _NAME.match(p.name)]
    if not found:
        raise DataError(f"{root}: no DANCE_<S>_<n> folders in the dataset folder")
    return sorted(found, key=lambda p: (_NAME.match(p.name).group(1), int(_NAME.match(p.name).group(2))))


def _read_json(path: Path) -> object:
    if not path.is_file():
        raise DataError(f"{path}: missing file")
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: malformed JSON ({exc})") from exc


def _as_int(value: object, what: str, path: Path) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) \
            or float(value) != int(value):
        raise DataError(f"{path}: {what} must be a whole number of frames, got {value!r}")
    return int(value)


def _array(value: object, what: str, shape: tuple, path: Path) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{path}: {what} is not a numeric array ({exc})") from exc
    if arr.ndim != len(shape) or any(s is not None and a != s for a, s in zip(arr.shape, shape)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise DataError(f"{path}: {what} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise DataError(f"{path}: {what} holds NaN or infinite values (first at index {tuple(int(i) for i in bad)})")
    return arr


def danced_span_frames(folder: str | Path) -> tuple[int, int]:
    """The danced span ``(start_position, end_position)`` of a ``DANCE_*`` folder's song, read
    from its ``config.json`` (25 fps frames of the song).

    Raises
    ------
    DataError
        Naming ``config.json``: missing, malformed JSON, not an object with both keys, a position
        that is not a whole number, or a span that is empty or negative.
    """
    cfg_path = Path(folder) / "config.json"
    cfg = _read_json(cfg_path)
    if not isinstance(cfg, dict) or not {"start_position", "end_position"} <= set(cfg):
        raise DataError(f"{cfg_path}: must be an object with start_position and end_position")
    start = _as_int(cfg["start_position"], "start_position", cfg_path)
    end = _as_int(cfg["end_position"], "end_position", cfg_path)
    if start < 0 or end <= start:
        raise DataError(f"{cfg_path}: span [{start}, {end}] is empty or negative")
    return start, end


def danced_span_s(folder: str | Path) -> tuple[float, float]:
    """:func:`danced_span_frames` in seconds of the song (``/ DANCE_FPS``); the same DataErrors."""
    start, end = danced_span_frames(folder)
    return start / DANCE_FPS, end / DANCE_FPS


def load_sequence(folder: str | Path) -> TangSequence:
    """Load and validate one ``DANCE_*`` folder.

    Raises
    ------
    DataError
        Naming the file: missing ``config.json``/``skeletons.json``, malformed JSON, missing keys,
        wrong array shapes, NaN or infinite values, zero-length motion, a span that is empty or
        negative, or a ``length`` that disagrees with the arrays.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder}: sequence folder not found")
    style = style_of(folder.name)
    start, end = danced_span_frames(folder)

    sk_path = folder / "skeletons.json"
    sk = _read_json(sk_path)
    if not isinstance(sk, dict) or not {"length", "center", "skeletons"} <= set(sk):
        raise DataError(f"{sk_path}: must be an object with length, center and skeletons")
    length = _as_int(sk["length"], "length", sk_path)
    if length == 0 or (isinstance(sk["skeletons"], list) and len(sk["skeletons"]) == 0):
        raise DataError(f"{sk_path}: zero-length motion")
    skel = _array(sk["skeletons"], "skeletons", (None, NUM_POINTS, 3), sk_path)
    center = _array(sk["center"], "center", (None, 3), sk_path)
    if not (len(skel) == len(center) == length):
        raise DataError(f"{sk_path}: length {length} disagrees with skeletons ({len(skel)}) "
                        f"and center ({len(center)})")
    audio = folder / "audio.mp3"
    return TangSequence(
        name=folder.name, style=style, folder=folder, points_cm=skel + center[:, None, :],
        start_frame=start, end_frame=end, audio_path=audio if audio.is_file() else None,
    )


def song_duration_s(path: str | Path) -> float:
    """Duration of an audio file in seconds from its header (DataError naming it if unreadable)."""
    import soundfile as sf

    try:
        info = sf.info(str(path))
    except Exception as exc:  # libsndfile raises its own error types
        raise DataError(f"{path}: cannot read audio ({type(exc).__name__}: {exc})") from exc
    if not info.frames or not info.samplerate:
        raise DataError(f"{path}: audio holds no samples")
    return info.frames / info.samplerate


def check_song_duration(seq: TangSequence, duration_s: float) -> None:
    """DataError naming the audio file when the song ends before ``config.json``'s span does."""
    end_s = seq.end_frame / seq.fps
    if duration_s + 0.5 / seq.fps < end_s:
        raise DataError(f"{seq.audio_path}: song is {duration_s:.2f} s long, shorter than the span "
                        f"end_position={seq.end_frame} ({end_s:.2f} s) in {seq.folder / 'config.json'}")


def write_sequence(folder: str | Path, points_cm: np.ndarray, *, start_frame: int = 0,
                   end_frame: int | None = None, audio: np.ndarray | None = None, audio_sr: int = 22050) -> Path:
    """Write a sequence in the Tang et al. layout (for tests, exports and hand-made data).

    ``points_cm`` ``(T, 23, 3)`` are world positions; ``center`` is written as their mean over
    points per frame and ``skeletons`` relative to it. ``audio`` (mono, ``audio_sr`` Hz) becomes
    ``audio.mp3`` (MPEG layer III via libsndfile); without it the folder is motion-only.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    pts = np.asarray(points_cm, dtype=np.float64)
    end_frame = start_frame + len(pts) if end_frame is None else end_frame
    center = pts.mean(axis=1)
    with open(folder / "config.json", "w", encoding="utf-8") as fh:
        json.dump({"start_position": int(start_frame), "end_position": int(end_frame)}, fh)
    with open(folder / "skeletons.json", "w", encoding="utf-8") as fh:
        json.dump({"length": len(pts), "center": np.round(center, 3).tolist(),
                   "skeletons": np.round(pts - center[:, None], 3).tolist()}, fh)
    if audio is not None:
        import soundfile as sf

        sf.write(str(folder / "audio.mp3"), np.asarray(audio, dtype=np.float32), audio_sr, format="MP3")
    return folder
