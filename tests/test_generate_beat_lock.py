"""``mdot generate`` timed as live: the live scheduler's beat lock by default, plain retiming without."""

from __future__ import annotations

import numpy as np
import pytest

from mdot_live.cli import main as cli_main
from mdot_live.audio.features import beat_features
from mdot_live.dance.generator import Generator
from mdot_live.live.offline import dance_to_beats
from mdot_live.export.npz import load_npz

from test_checkpoint import visible_checkpoint
from test_generate import _click_song


@pytest.fixture(scope="module")
def gen_path(tmp_path_factory):
    return visible_checkpoint(tmp_path_factory.mktemp("ckpt") / "g.pt")


@pytest.fixture(scope="module")
def gen(gen_path):
    return Generator.load(gen_path)


@pytest.fixture(scope="module")
def song():
    rng = np.random.default_rng(0)
    beats = 0.5 + np.cumsum(0.55 + 0.1 * rng.random(24))
    frames = rng.normal(size=(int(beats[-1] * 50) + 10, 53)).astype(np.float32)
    return frames, beats


def _minimum_offsets_ms(motion, beats):
    """|nearest speed minimum (the evaluation's dance beats) - beat| per inner beat, ms."""
    from training.evaluation.metrics import dance_beats, joint_positions

    db = dance_beats(joint_positions(motion))
    d = db[None, :] - beats[1:-1, None]
    return np.abs(d[np.arange(len(beats) - 2), np.abs(d).argmin(axis=1)]) * 1e3


def test_without_lock_is_generate_exactly(gen, song):
    frames, beats = song
    motion = dance_to_beats(frames, beats, generator=gen, style="waltz", seed=4, beat_lock=False)
    seg = beat_features(frames, feature_fps=gen.feature_config.fps, beat_times_s=beats)
    plain = gen.generate(seg, np.diff(beats), "waltz", 4, start_s=float(beats[0]), fps=25.0)
    np.testing.assert_array_equal(motion.rotations, plain.rotations)
    np.testing.assert_array_equal(motion.root_translation, plain.root_translation)
    assert motion.meta["beat_lock"] is False


def test_lock_puts_the_speed_minima_on_the_beats(gen, song):
    frames, beats = song
    locked = dance_to_beats(frames, beats, generator=gen, style="waltz", seed=4)
    plain = dance_to_beats(frames, beats, generator=gen, style="waltz", seed=4, beat_lock=False)
    assert locked.meta["beat_lock"] is True and locked.num_frames == plain.num_frames
    rot = locked.rotations
    np.testing.assert_allclose(np.swapaxes(rot, -1, -2) @ rot, np.broadcast_to(np.eye(3), rot.shape), atol=1e-4)
    near_locked = np.median(_minimum_offsets_ms(locked, beats))
    near_plain = np.median(_minimum_offsets_ms(plain, beats))
    assert near_locked < 35.0 and near_locked < 0.6 * near_plain, (near_locked, near_plain)


def test_lock_is_deterministic_and_seeded(gen, song):
    frames, beats = song
    a = dance_to_beats(frames, beats, generator=gen, style="tango", seed=1)
    b = dance_to_beats(frames, beats, generator=gen, style="tango", seed=1)
    c = dance_to_beats(frames, beats, generator=gen, style="tango", seed=2)
    np.testing.assert_array_equal(a.rotations, b.rotations)
    assert np.abs(a.rotations - c.rotations).max() > 1e-3


def test_cli_beat_lock_default_and_off(gen_path, tmp_path):
    path = gen_path
    audio = tmp_path / "song.wav"
    _click_song(audio)
    outs = {}
    for flag in ([], ["--no-beat-lock"]):
        out = tmp_path / f"d{len(flag)}.npz"
        assert cli_main(["generate", "--audio", str(audio), "--style", "cha-cha", "--checkpoint", str(path),
                         "--out", str(out), *flag]) == 0
        outs[len(flag)] = load_npz(out)
    assert outs[0].num_frames == outs[1].num_frames
    assert np.abs(outs[0].root_translation - outs[1].root_translation).max() > 1e-4
