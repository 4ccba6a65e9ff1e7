"""Song-level cross-validation folds: no song in two folds.

A *song* is the music an item is danced or annotated to. Two Tang et al. folders cut from the same
recording, or a GTZAN clip copied under a second name, are one song, so by default an item's song is
the SHA-1 of its audio file's bytes (:func:`audio_song_id`). An item is a path: a ``DANCE_<S>_<n>``
folder (its ``audio.mp3``) or an audio file (a GTZAN ``.flac``). A caller with other items, or
another notion of song, passes its own ``song_of``. An augmented copy of an item is named by
:func:`copy_item` (``<item>@fx<k>``) and is its item's song, so :func:`check_folds` refuses a split
with a copy on one side and its source on the other. :func:`gtzan_clips` lists the annotated GTZAN
excerpts, each with its beats file and its fold of the beat networks' cross-validation.

:func:`song_folds` deals whole songs into folds, deterministically for a seed, with balanced sizes and,
given ``label_of`` (a style, a genre), the same label mix in every fold. :func:`check_folds` refuses a
split in which a song (or an item) appears in two folds; every split :func:`song_folds` returns passes.
"""

from __future__ import annotations

import hashlib
import os
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np

from mdot_live.core.errors import ConfigError, DataError
from training.data.dataset import list_sequences, style_of

__all__ = [
    "GTZAN_FOLDS",
    "audio_of",
    "audio_song_id",
    "check_folds",
    "copy_item",
    "file_sha1",
    "gtzan_clips",
    "song_folds",
    "source_item",
    "style_label",
    "tang_items",
]

_HASHES: dict[str, tuple[int, int, str]] = {}
"""Resolved path -> (size, mtime_ns, sha1): a file is read again only when it changes."""


def file_sha1(path: str | os.PathLike[str]) -> str:
    """SHA-1 (hex) of a file's bytes, cached per path (and re-read when its size or mtime changes)."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError as exc:
        raise DataError(f"{p}: audio file not found ({exc.strerror})") from exc
    if not p.is_file():
        raise DataError(f"{p}: not a file")
    key = str(p.resolve())
    hit = _HASHES.get(key)
    if hit is not None and hit[:2] == (st.st_size, st.st_mtime_ns):
        return hit[2]
    with open(p, "rb") as fh:
        digest = hashlib.file_digest(fh, "sha1").hexdigest()
    _HASHES[key] = (st.st_size, st.st_mtime_ns, digest)
    return digest


def audio_of(item: str | os.PathLike[str]) -> Path:
    """The audio file of an item: a folder's ``audio.mp3``, or the item itself when it is a file."""
    p = Path(item)
    if p.is_dir():
        audio = p / "audio.mp3"
        if not audio.is_file():
            raise DataError(f"{p}: no audio.mp3, so no song to group it by (pass song_of= for motion-only items)")
        return audio
    if not p.is_file():
        raise DataError(f"{p}: item is neither a sequence folder nor an audio file")
    return p


COPY_TAG = "@fx"
"""Marks an augmented copy: ``<item>@fx<k>`` is copy ``k`` of ``<item>`` (:func:`copy_item`)."""


def copy_item(item: str | os.PathLike[str], k: int) -> str:
    """The name of augmented copy ``k`` of ``item``; its song is the item's (:func:`audio_song_id`)."""
    return f"{item}{COPY_TAG}{int(k)}"


def source_item(item: str | os.PathLike[str]) -> str:
    """The item an augmented copy was made from (:func:`copy_item`); any other item itself."""
    head, tag, k = str(item).rpartition(COPY_TAG)
    return head if tag and k.isdigit() else str(item)


def audio_song_id(item: str | os.PathLike[str]) -> str:
    """The default song of an item: the SHA-1 of its audio file's bytes (same music, same song); an
    augmented copy's is its source's (:func:`source_item`)."""
    return file_sha1(audio_of(source_item(item)))


def style_label(item: str | os.PathLike[str]) -> str:
    """The dance style of a ``DANCE_<S>_<n>`` item (a ``label_of`` for :func:`song_folds`)."""
    return style_of(Path(item).name)


def tang_items(root: str | os.PathLike[str]) -> list[str]:
    """The ``DANCE_*`` folders under ``root`` that have an ``audio.mp3``, sorted as ``list_sequences``."""
    return [str(p) for p in list_sequences(root) if (p / "audio.mp3").is_file()]


GTZAN_FOLDS = 2
"""Folds of the GTZAN excerpts in the beat networks' cross-validation (two excerpts per genre each)."""


def gtzan_clips(root: str | os.PathLike[str], n_folds: int = GTZAN_FOLDS) -> list[tuple[str, Path, Path, int]]:
    """``(name, audio, beats file, fold)`` of every GTZAN excerpt under ``root``, sorted by name.

    The layout of ``../shared/beat_dataset/gtzan_dev``: ``<genre>.<nnnnn>.flac`` beside its beat
    annotation ``<genre>.<nnnnn>.beats`` (``time_s<TAB>beat_in_bar`` a line); ``name`` is the stem.
    The folds alternate within a genre in that order (the beat networks' folds: the benchmarks score
    each excerpt with the networks of the fold that never saw it); :func:`check_folds` refuses them
    when the same audio sits in two folds under two names. ``DataError`` when the folder is missing,
    holds no ``.flac``, or an excerpt has no ``.beats``.
    """
    root = Path(root)
    if not root.is_dir():
        raise DataError(f"{root}: clip folder not found")
    files = sorted(root.glob("*.flac"))
    if not files:
        raise DataError(f"{root}: no .flac clips in the folder")
    out, per_genre = [], Counter()
    for f in files:
        beats = f.with_suffix(".beats")
        if not beats.is_file():
            raise DataError(f"{f}: no beat annotation beside it ({beats.name})")
        genre = f.name.split(".")[0]
        out.append((f.stem, f, beats, per_genre[genre] % n_folds))
        per_genre[genre] += 1
    check_folds([[a for _, a, _, k in out if k == fold] for fold in range(n_folds)])  # a clip in two folds: refused
    return out


def _majority(labels: list[str]) -> str:
    counts = Counter(labels)
    best = max(counts.values())
    return min(lab for lab, c in counts.items() if c == best)


def song_folds(
    items: Iterable[str | os.PathLike[str]],
    *,
    n_folds: int,
    seed: int,
    song_of: Callable[[str], str] = audio_song_id,
    label_of: Callable[[str], str] | None = None,
) -> list[list[str]]:
    """Deal the items' songs into ``n_folds`` folds; every item of a song lands in the same fold.

    Parameters
    ----------
    items : iterable of str or path
        The items (returned as ``str``); each once.
    n_folds : int
        Number of folds, at least 2 and at most the number of distinct songs.
    seed : int
        The same items and seed give the same folds, whatever the items' order.
    song_of : callable
        Item -> song id; by default the SHA-1 of the item's audio (:func:`audio_song_id`).
    label_of : callable, optional
        Item -> label to stratify by (e.g. :func:`style_label`). A song whose items disagree takes
        its most common label (ties: the first in sorted order).

    Returns
    -------
    folds : list of list of str
        ``n_folds`` non-empty folds, items sorted within each. With a label, each fold's count of
        each label is within one song of every other fold's; sizes are balanced the same way.

    Raises
    ------
    ConfigError
        ``n_folds`` is not a whole number of at least 2.
    DataError
        An item is given twice, there are fewer songs than folds, or an item has no audio.
    """
    if isinstance(n_folds, bool) or not isinstance(n_folds, (int, np.integer)) or n_folds < 2:
        raise ConfigError(f"n_folds must be a whole number of at least 2, got {n_folds!r}")
    names = [str(it) for it in items]
    dup = [n for n, c in Counter(names).items() if c > 1]
    if dup:
        raise DataError(f"{dup[0]}: item given {names.count(dup[0])} times; each item may appear once")
    names.sort()

    songs: dict[str, list[str]] = {}
    for n in names:
        songs.setdefault(str(song_of(n)), []).append(n)
    if len(songs) < n_folds:
        raise DataError(
            f"{len(songs)} distinct song(s) in {len(names)} item(s) cannot fill {n_folds} folds; "
            f"use at most {len(songs)} folds or more songs")

    label = {s: (_majority([str(label_of(n)) for n in its]) if label_of is not None else "")
             for s, its in songs.items()}
    rng = np.random.default_rng(seed)
    total = np.zeros(n_folds, dtype=np.int64)
    folds: list[list[str]] = [[] for _ in range(n_folds)]
    for lab in sorted(set(label.values())):
        stratum = sorted(s for s in songs if label[s] == lab)
        order = [stratum[i] for i in rng.permutation(len(stratum))]
        order.sort(key=lambda s: -len(songs[s]))            # stable: largest songs first, random among equals
        in_label = np.zeros(n_folds, dtype=np.int64)
        for s in order:
            tie = rng.permutation(n_folds)
            f = min(range(n_folds), key=lambda k: (in_label[k], total[k], tie[k]))
            folds[f].extend(songs[s])
            in_label[f] += len(songs[s])
            total[f] += len(songs[s])
    out = [sorted(f) for f in folds]
    check_folds(out, song_of)
    return out


def check_folds(folds: Sequence[Sequence[str | os.PathLike[str]]],
                song_of: Callable[[str], str] = audio_song_id) -> None:
    """Refuse a split in which a song, or an item, appears in two folds (``DataError`` naming both folds).

    Items are compared as ``str``; ``song_of`` maps an item to its song as in :func:`song_folds`.
    """
    item_fold: dict[str, int] = {}
    song_fold: dict[str, tuple[int, str]] = {}
    for k, fold in enumerate(folds):
        for it in fold:
            name = str(it)
            if name in item_fold:
                where = f"twice in fold {k}" if item_fold[name] == k else f"in folds {item_fold[name]} and {k}"
                raise DataError(f"{name}: item appears {where}; each item belongs to one fold")
            item_fold[name] = k
            song = str(song_of(name))
            if song in song_fold and song_fold[song][0] != k:
                j, first = song_fold[song]
                raise DataError(
                    f"song {song} appears in folds {j} and {k} (as {first} in fold {j} and {name} in fold {k}); "
                    f"a song's items must share one fold")
            song_fold.setdefault(song, (k, name))
