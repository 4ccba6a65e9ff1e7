"""The Generator API (contracts.md) and ``mdot generate``: streaming == offline, errors, file outputs."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from mdot_live.cli import main as cli_main
from mdot_live.core.errors import CheckpointError, ConfigError, DataError
from mdot_live.dance.generator import Generator, retime_beats
from mdot_live.live.offline import dance_to_audio
from mdot_live.export.npz import load_npz

from test_checkpoint import visible_checkpoint


@pytest.fixture
def gen_path(tmp_path):
    return visible_checkpoint(tmp_path / "g.pt")


def _music(n=6, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 10, 53)).astype(np.float32), 0.4 + 0.2 * rng.random(n)


def test_streaming_equals_generate(gen_path):
    gen = Generator.load(gen_path)
    music, dur = _music()
    rot, trans = gen.generate_beats(music, dur, "tango", seed=5)
    state = gen.init("tango", seed=5)
    first = gen.model.music_mean.numpy()[None].repeat(10, 0)
    for i in range(len(dur)):
        beat, state = gen.step(state, music[i - 1] if i else first, float(dur[i]))
        assert beat.rotations.dtype == np.float32 and beat.rotations.shape == (10, 24, 3, 3)
        np.testing.assert_allclose(beat.rotations, rot[i], atol=1e-5)
        np.testing.assert_allclose(beat.root_translation, trans[i], atol=1e-5)
    assert state.beats == len(dur)


def test_seed_changes_the_dance_and_repeats_exactly(gen_path):
    gen = Generator.load(gen_path)
    music, dur = _music()
    a, _ = gen.generate_beats(music, dur, "waltz", seed=1)
    b, _ = gen.generate_beats(music, dur, "waltz", seed=1)
    c, _ = gen.generate_beats(music, dur, "waltz", seed=2)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3


def test_state_can_be_stepped_again(gen_path):
    gen = Generator.load(gen_path)
    music, dur = _music()
    s0 = gen.init("rumba", seed=0)
    b1, _ = gen.step(s0, music[0], 0.5)
    b2, _ = gen.step(s0, music[0], 0.5)
    np.testing.assert_array_equal(b1.rotations, b2.rotations)


def test_generate_motion_timeline(gen_path):
    gen = Generator.load(gen_path)
    music, dur = _music()
    motion = gen.generate(music, dur, "waltz", seed=0, start_s=1.0)
    assert motion.fps == 25.0
    assert motion.duration_s == pytest.approx(1.0 + dur.sum(), abs=0.05)
    rot = motion.rotations
    np.testing.assert_allclose(np.swapaxes(rot, -1, -2) @ rot, np.broadcast_to(np.eye(3), rot.shape), atol=1e-4)
    # the start pose is held before the first beat
    np.testing.assert_allclose(rot[0], rot[10], atol=1e-6)


def test_retime_beats_hits_key_poses_at_their_times():
    rng = np.random.default_rng(0)
    from mdot_live.core import rotations as R

    keys = R.axis_angle_to_matrix(0.3 * rng.normal(size=(2, 10, 24, 3)))
    trans = rng.normal(size=(2, 10, 3))
    beats = np.array([0.4, 0.8, 1.2])  # key pose k of beat i at 0.4 + 0.4 i + 0.04 k
    r, t = retime_beats(keys, trans, beats, fps=25.0, first_rotations=keys[0, 0], first_translation=trans[0, 0])
    # frame 10 is t = 0.4 s = key pose 0 of beat 0; frame 21 is t = 0.84 s = key pose 1 of beat 1
    np.testing.assert_allclose(r[10], keys[0, 0], atol=1e-5)
    np.testing.assert_allclose(t[21], trans[1, 1], atol=1e-6)


def test_errors(gen_path, tmp_path):
    gen = Generator.load(gen_path)
    with pytest.raises(ConfigError, match="unknown style 'salsa'"):
        gen.init("salsa")
    state = gen.init("waltz")
    with pytest.raises(DataError, match="shape"):
        gen.step(state, np.zeros((10, 12)), 0.5)
    with pytest.raises(DataError, match="interval_s"):
        gen.step(state, np.zeros((10, 53)), 0.0)
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        Generator.load(tmp_path / "missing.pt")


def test_shipped_checkpoint_loads():
    from mdot_live.dance.generator import DEFAULT_CHECKPOINT

    if not DEFAULT_CHECKPOINT.is_file():
        pytest.skip("no shipped checkpoint in this checkout")
    gen = Generator.load()
    assert set(gen.styles) == {"waltz", "tango", "cha-cha", "rumba"}
    assert DEFAULT_CHECKPOINT.stat().st_size < 20 * 2**20
    assert set(gen.posture) == set(gen.styles) and gen.beat_interval_hint_s("waltz") > 0.5  # style_stats shipped
    beat, _ = gen.step(gen.init("waltz", 0), np.zeros((10, gen.feature_config.dim), np.float32), 0.5)
    assert np.isfinite(beat.rotations).all()


def _click_song(path, tempo_bpm=120.0, duration_s=6.0, sr=22050):
    import librosa

    beats = np.arange(0.5, duration_s, 60.0 / tempo_bpm)
    y = librosa.clicks(times=beats, sr=sr, length=int(duration_s * sr))
    sf.write(path, y.astype(np.float32), sr)
    return beats


def test_dance_to_audio_and_cli(gen_path, tmp_path):
    song = tmp_path / "song.wav"
    _click_song(song)
    gen = Generator.load(gen_path)
    motion, beats = dance_to_audio(song, generator=gen, style="cha-cha", seed=0)
    assert len(beats) >= 8
    assert motion.duration_s == pytest.approx(beats[-1], abs=0.05)
    out = tmp_path / "dance.npz"
    assert cli_main(["generate", "--audio", str(song), "--style", "cha-cha", "--checkpoint", str(gen_path),
                     "--out", str(out)]) == 0
    back = load_npz(out)
    assert back.num_frames == motion.num_frames
    np.testing.assert_allclose(back.root_translation, motion.root_translation, atol=1e-5)
    bvh = tmp_path / "dance.bvh"
    assert cli_main(["generate", "--audio", str(song), "--style", "cha-cha", "--checkpoint", str(gen_path),
                     "--out", str(bvh)]) == 0
    text = bvh.read_text()
    assert text.startswith("HIERARCHY") and f"Frames: {motion.num_frames}" in text
    assert cli_main(["generate", "--audio", str(song), "--checkpoint", str(gen_path), "--out",
                     str(tmp_path / "x.gif")]) == 1  # unknown format: a clear error, exit code 1
    assert cli_main(["generate", "--audio", str(tmp_path / "none.wav"), "--checkpoint", str(gen_path), "--out",
                     str(out)]) == 1


def test_dance_to_audio_brings_eighth_note_beats_to_the_style_level(gen_path, tmp_path):
    """A song tracked at twice the style's tempo dances at the style's tempo (as in training)."""
    from mdot_live.dance.checkpoint import load_checkpoint

    song = tmp_path / "eighths.wav"
    clicks = _click_song(song, tempo_bpm=120.0, duration_s=10.0)
    ckpt = load_checkpoint(gen_path)
    ckpt.metadata["style_stats"] = {s: {"beat_interval_s": 1.0, "foot_height_m": 0.0, "root_tilt_p99_deg": 40.0}
                                    for s in ckpt.styles}
    gen = Generator(ckpt)
    plain_beats = dance_to_audio(song, generator=Generator.load(gen_path), style="waltz")[1]
    motion, beats = dance_to_audio(song, generator=gen, style="waltz")
    assert np.median(np.diff(plain_beats)) == pytest.approx(0.5, abs=0.02)  # librosa counts every click
    assert np.median(np.diff(beats)) == pytest.approx(1.0, abs=0.04)
    assert motion.meta["beat_level_fix"]["action"] == "halved"
    given = clicks[::3]
    motion, beats = dance_to_audio(song, generator=gen, style="waltz", beats_s=given)
    np.testing.assert_array_equal(beats, given)
    assert motion.duration_s == pytest.approx(given[-1] - 1.5 / 10, abs=0.05)  # up to the last key pose
    beat_file = tmp_path / "beats.txt"
    beat_file.write_text("# time_s\n" + "".join(f"{t:.3f}\n" for t in given))
    out = tmp_path / "given.npz"
    assert cli_main(["generate", "--audio", str(song), "--style", "waltz", "--checkpoint", str(gen_path),
                     "--beats", str(beat_file), "--out", str(out)]) == 0
    assert load_npz(out).num_frames == motion.num_frames
