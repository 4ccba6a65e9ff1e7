"""Song-level folds (training/folds.py) on small folders and clips the tests write."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from mdot_live.core.errors import ConfigError, DataError
from training.folds import (
    audio_song_id,
    check_folds,
    file_sha1,
    gtzan_clips,
    song_folds,
    style_label,
    tang_items,
)


def _clip(folder: Path, name: str, music: bytes) -> Path:
    """A GTZAN excerpt as gtzan_dev lays it out: ``name.flac`` (``music`` for the audio) beside ``name.beats``."""
    (folder / f"{name}.beats").write_text("0.5\t1\n1.0\t2\n")
    (folder / f"{name}.flac").write_bytes(music)
    return folder / f"{name}.flac"


def _song(folder: Path, music: bytes) -> str:
    """A DANCE_* folder whose audio.mp3 holds ``music`` (the bytes stand for the recording)."""
    folder.mkdir(parents=True)
    (folder / "audio.mp3").write_bytes(music)
    return str(folder)


def _dataset(root: Path, per_style: int = 6) -> list[str]:
    items = []
    for letter in "WTCR":
        for n in range(1, per_style + 1):
            items.append(_song(root / f"DANCE_{letter}_{n}", f"music {letter}{n}".encode()))
    return items


def test_duplicate_song_under_two_names_lands_in_one_fold(tmp_path):
    items = _dataset(tmp_path, per_style=3)
    copy = _song(tmp_path / "DANCE_W_9", b"music W1")          # the same recording as DANCE_W_1
    items.append(copy)
    assert audio_song_id(copy) == audio_song_id(tmp_path / "DANCE_W_1")
    for seed in range(10):
        folds = song_folds(items, n_folds=3, seed=seed)
        home = [k for k, f in enumerate(folds) if str(tmp_path / "DANCE_W_1") in f]
        assert len(home) == 1 and copy in folds[home[0]]
        assert sorted(i for f in folds for i in f) == sorted(items)


def test_gtzan_clips_and_own_song_of(tmp_path):
    clips = tmp_path / "gtzan"
    clips.mkdir()
    for i in range(6):
        _clip(clips, f"blues.{i:05d}", f"clip {i}".encode())
    _clip(clips, "blues.00099", b"clip 0")                   # a copy of clip 0 under another name
    items = [str(audio) for _, audio, _, _ in gtzan_clips(clips)]
    assert len(items) == 7
    folds = song_folds(items, n_folds=3, seed=0)
    zero = next(f for f in folds if str(clips / "blues.00000.flac") in f)
    assert str(clips / "blues.00099.flac") in zero
    # a caller's own song id: by genre here, so one genre is one song and 2 folds need 2 genres
    by_name = song_folds(["rock.1", "rock.2", "jazz.1"], n_folds=2, seed=0, song_of=lambda s: s.split(".")[0])
    assert sorted(map(sorted, by_name)) == [["jazz.1"], ["rock.1", "rock.2"]]


def test_bad_split_is_refused_naming_song_and_folds(tmp_path):
    a = _song(tmp_path / "DANCE_W_1", b"one song")
    b = _song(tmp_path / "DANCE_T_4", b"one song")
    c = _song(tmp_path / "DANCE_C_2", b"another")
    song = file_sha1(Path(a) / "audio.mp3")
    with pytest.raises(DataError) as err:
        check_folds([[a, c], [b]])
    msg = str(err.value)
    assert song in msg and "folds 0 and 1" in msg and a in msg and b in msg
    check_folds([[a, b], [c]])                                  # same song in one fold: fine
    with pytest.raises(DataError, match="folds 0 and 2"):
        check_folds([[c], [a, b], [c]])
    with pytest.raises(DataError, match="twice in fold 0"):
        check_folds([[c, c]])
    with pytest.raises(DataError, match="given 2 times"):
        song_folds([a, c, c], n_folds=2, seed=0)


def test_deterministic_for_a_seed_whatever_the_order(tmp_path):
    items = _dataset(tmp_path)
    first = song_folds(items, n_folds=4, seed=7)
    assert song_folds(list(reversed(items)), n_folds=4, seed=7) == first
    assert song_folds([Path(i) for i in items], n_folds=4, seed=7) == first
    others = {str(song_folds(items, n_folds=4, seed=s)) for s in range(8)}
    assert len(others) > 1                                      # the seed matters


def test_stratification_keeps_each_folds_label_mix(tmp_path):
    items = _dataset(tmp_path, per_style=7)                   # 7 songs per style, 28 in all
    for seed in range(5):
        folds = song_folds(items, n_folds=4, seed=seed, label_of=style_label)
        assert sorted(len(f) for f in folds) == [7, 7, 7, 7]
        mixes = [Counter(style_label(i) for i in f) for f in folds]
        for style in ("waltz", "tango", "cha-cha", "rumba"):
            counts = [m[style] for m in mixes]
            assert max(counts) - min(counts) <= 1, (style, counts)
    unstratified = song_folds(items, n_folds=5, seed=0)
    sizes = [len(f) for f in unstratified]
    assert max(sizes) - min(sizes) <= 1 and sum(sizes) == 28


def test_too_many_folds_and_bad_inputs_are_clear_errors(tmp_path):
    items = [_song(tmp_path / "DANCE_R_1", b"x"), _song(tmp_path / "DANCE_R_2", b"x"),
             _song(tmp_path / "DANCE_R_3", b"y")]
    with pytest.raises(DataError, match=r"2 distinct song\(s\) in 3 item\(s\) cannot fill 3 folds"):
        song_folds(items, n_folds=3, seed=0)
    assert len(song_folds(items, n_folds=2, seed=0)) == 2
    for bad in (1, 0, 2.5, True):
        with pytest.raises(ConfigError, match="n_folds"):
            song_folds(items, n_folds=bad, seed=0)
    (tmp_path / "DANCE_W_1").mkdir()                           # motion-only: no song to group by
    with pytest.raises(DataError, match="no audio.mp3"):
        song_folds(items + [str(tmp_path / "DANCE_W_1")], n_folds=2, seed=0)
    assert tang_items(tmp_path) == items                       # the motion-only folder is left out


def test_hash_cache_notices_a_changed_file(tmp_path):
    f = tmp_path / "a.flac"
    f.write_bytes(b"first")
    h1 = file_sha1(f)
    f.write_bytes(b"second, longer")
    assert file_sha1(f) != h1
    with pytest.raises(DataError, match="not found"):
        file_sha1(tmp_path / "missing.flac")


def test_the_beat_networks_folds_refuse_a_clip_in_two_folds(tmp_path):
    """The beat networks' GTZAN folds (gtzan_clips, which train_beat_net and the benchmarks use) go
    through check_folds: the same excerpt under two names in two folds stops the training before it
    starts."""
    clips = tmp_path / "gtzan"
    clips.mkdir()
    for i in range(4):
        _clip(clips, f"blues.{i:05d}", f"clip {i}".encode())
    _clip(clips, "rock.00007", b"a rock clip")
    got = gtzan_clips(clips)
    assert [(name, fold) for name, *_, fold in got] == [("blues.00000", 0), ("blues.00001", 1), ("blues.00002", 0),
                                                        ("blues.00003", 1), ("rock.00007", 0)]  # per genre, sorted
    assert all(audio.suffix == ".flac" and beats == audio.with_suffix(".beats") for _, audio, beats, _ in got)
    _clip(clips, "blues.00004", b"clip 1")                   # clip 1 again, dealt to fold 0
    with pytest.raises(DataError, match="folds 0 and 1|folds 1 and 0"):
        gtzan_clips(clips)


def test_gtzan_clips_refuse_a_missing_folder_no_clips_and_a_clip_without_beats(tmp_path):
    with pytest.raises(DataError, match="clip folder not found"):
        gtzan_clips(tmp_path / "missing")
    with pytest.raises(DataError, match="no .flac clips"):
        gtzan_clips(tmp_path)
    (tmp_path / "jazz.00001.flac").write_bytes(b"music")
    with pytest.raises(DataError, match=r"jazz\.00001\.flac: no beat annotation beside it \(jazz\.00001\.beats\)"):
        gtzan_clips(tmp_path)


def test_an_augmented_copy_is_its_sources_song(tmp_path):
    from training.folds import copy_item, source_item

    a = _song(tmp_path / "DANCE_W_1", b"music a")
    b = _song(tmp_path / "DANCE_W_2", b"music b")
    a0, a1 = copy_item(a, 0), copy_item(a, 1)
    assert source_item(a1) == a and source_item(a) == a and source_item("x@fxy") == "x@fxy"
    assert audio_song_id(a0) == audio_song_id(a)
    check_folds([[a, a0, a1], [b, copy_item(b, 0)]])
    with pytest.raises(DataError, match="folds 0 and 1"):
        check_folds([[a], [b, a1]])
