"""Bad input to every ``mdot`` command and ``python -m`` tool: one clear line, a non-zero exit, nothing left.

Each case runs the command in this process (``mdot_live.cli.main``, or ``run_tool`` for the tools)
on small generated files and checks that it

- exits non-zero,
- prints exactly one error line ``PROG: error: ...`` naming the bad thing, and no traceback,
- leaves nothing half-written in its output folder (no file at all: every case fails before
  writing its output).

The kinds of input (docs/bad_input.md): missing, empty, truncated, mislabelled and corrupt files of
each kind a command reads; numbers out of range (negative, zero, huge, NaN); unwritable and odd
output paths; silence, noise and too-short audio.
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from mdot_live.cli import main
from mdot_live.core.entry import run_tool
from mdot_live.core.paths import ASSET_DIR

SR = 24000


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> SimpleNamespace:
    """One folder of bad (and a few good) files of every kind the commands read."""
    import soundfile as sf

    from mdot_live.export.npz import save_npz
    from mdot_live.audio.synth import synth_music
    from sim.play import synthetic_dance

    d = tmp_path_factory.mktemp("inputs")
    rng = np.random.default_rng(0)
    music = synth_music(duration_s=6.0, sr=SR, bpm=120.0, meter=4)
    sf.write(d / "song.wav", music.y, SR)
    sf.write(d / "noise.wav", rng.normal(0.0, 0.3, 12 * SR).astype(np.float32), SR)
    sf.write(d / "silence.wav", np.zeros(4 * SR, np.float32), SR)
    sf.write(d / "short.wav", music.y[: SR // 20], SR)  # 50 ms
    (d / "empty.mp3").write_bytes(b"")
    (d / "text.mp3").write_text("this is not music\n")
    (d / "truncated.wav").write_bytes((d / "song.wav").read_bytes()[:30])  # a header cut short
    save_npz(d / "dance.npz", synthetic_dance(2.0))
    (d / "dance_as.wav").write_bytes((d / "dance.npz").read_bytes())  # mislabelled: a dance named .wav
    (d / "song_as.npz").write_bytes((d / "song.wav").read_bytes())  # mislabelled: a song named .npz
    (d / "dance_truncated.npz").write_bytes((d / "dance.npz").read_bytes()[:200])
    np.savez(d / "dance_zero.npz", smpl_poses=np.zeros((0, 72)), smpl_trans=np.zeros((0, 3)), fps=25.0)
    np.savez(d / "dance_nan.npz", smpl_poses=np.full((10, 72), np.nan), smpl_trans=np.zeros((10, 3)), fps=25.0)
    np.savez(d / "dance_keys.npz", poses=np.zeros((10, 72)))
    np.savez(d / "dance_fps0.npz", smpl_poses=np.zeros((10, 72)), smpl_trans=np.zeros((10, 3)), fps=0.0)
    (d / "beats_empty.txt").write_text("")
    (d / "beats_text.txt").write_text("one two\nthree\n")
    (d / "beats_backwards.txt").write_text("2.0\n1.0\n0.5\n")
    (d / "beats_nan.txt").write_text("0.5\nnan\n1.5\n")
    (d / "beats_long.txt").write_text("".join(f"{0.5 * k:.2f}\n" for k in range(1, 900)))  # 450 s
    (d / "beats_one.txt").write_text("1.0\n")
    ck = (ASSET_DIR / "mdot_default.pt").read_bytes()
    (d / "ck_truncated.pt").write_bytes(ck[:4096])
    (d / "ck_text.pt").write_text("not a checkpoint\n")
    (d / "ck_empty.pt").write_bytes(b"")
    (d / "profile_empty.yaml").write_text("")
    (d / "profile_bad.yaml").write_text("servos: [\n")
    (d / "profile_list.yaml").write_text("- 1\n- 2\n")
    (d / "config_empty.yaml").write_text("")
    (d / "config_bad.yaml").write_text("epochs: [\n")
    (d / "config_list.yaml").write_text("- epochs\n")
    (d / "config_unknown.yaml").write_text("no_such_option: 3\n")
    (d / "afile").write_text("a file where a folder should be\n")
    (d / "empty_dir").mkdir()
    (d / "folder.npz").mkdir()
    _empty_training_split(d)
    return SimpleNamespace(dir=d, **{p.stem.replace("-", "_"): p for p in d.iterdir()})


def _empty_training_split(d: Path) -> None:
    """A prepared cache of one test sequence and a split that leaves no training sequence."""
    from test_evaluate import make_sequences, write_prepared_cache

    seqs = make_sequences(1, 6.0, seed=3)[:1]
    seqs[0].name = "DANCE_W_1"
    write_prepared_cache(d / "cache_test_only", seqs, retimed=True)
    (d / "split_test_only.yaml").write_text("test: [DANCE_W_1]\n")


def _tools():
    from training.evaluation import drift, selection, style_classifier
    from training.data import ik
    from training import loss_balance, stamp, train

    return {"training.evaluation.selection": selection.main, "training.evaluation.drift": drift.main, "training.stamp": stamp.main,
            "training.data.ik": ik.main, "training.loss_balance": loss_balance.main,
            "training.evaluation.style_classifier": style_classifier.main, "training.train": train.main}


# (case id, argv with {name} placeholders for inputs / {out} for the case's output folder, expected text)
CASES = [
    # mdot generate: audio, beats, checkpoint, numbers, outputs; silence, noise, too short
    ("generate-audio-missing", "generate --audio {dir}/none.mp3 --out {out}/d.npz", "audio file not found"),
    ("generate-audio-empty", "generate --audio {empty} --out {out}/d.npz", "empty.mp3 is empty"),
    ("generate-audio-text", "generate --audio {text} --out {out}/d.npz", "text.mp3"),
    ("generate-audio-truncated", "generate --audio {truncated} --out {out}/d.npz", "truncated.wav"),
    ("generate-audio-mislabelled", "generate --audio {dance_as} --out {out}/d.npz", "dance_as.wav"),
    ("generate-silence", "generate --audio {silence} --out {out}/d.npz", "no beat heard"),
    ("generate-noise", "generate --audio {noise} --out {out}/d.npz", "no beat heard"),
    ("generate-too-short", "generate --audio {short} --out {out}/d.npz", "short.wav"),
    ("generate-seed-negative", "generate --audio {song} --out {out}/d.npz --seed -1", "--seed"),
    ("generate-seed-huge", "generate --audio {song} --out {out}/d.npz --seed 99999999999", "--seed"),
    ("generate-style-unknown", "generate --audio {song} --out {out}/d.npz --style polka", "polka"),
    ("generate-out-format", "generate --audio {song} --out {out}/d.wav", "unknown output format"),
    ("generate-out-unwritable-mp4", "generate --audio {song} --out /proc/mdot/d.mp4", "/proc/mdot/d.mp4"),
    ("generate-out-under-a-file", "generate --audio {song} --out {afile}/d.npz", "afile/d.npz"),
    ("generate-out-a-folder", "generate --audio {song} --out {folder}", "is a folder"),
    ("generate-checkpoint-missing", "generate --audio {song} --out {out}/d.npz --checkpoint {dir}/no.pt", "no.pt"),
    ("generate-checkpoint-truncated", "generate --audio {song} --out {out}/d.npz --checkpoint {ck_truncated}",
     "ck_truncated.pt"),
    ("generate-checkpoint-text", "generate --audio {song} --out {out}/d.npz --checkpoint {ck_text}", "ck_text.pt"),
    ("generate-checkpoint-empty", "generate --audio {song} --out {out}/d.npz --checkpoint {ck_empty}", "ck_empty.pt"),
    ("generate-beats-missing", "generate --audio {song} --out {out}/d.npz --beats {dir}/no.txt", "no.txt"),
    ("generate-beats-empty", "generate --audio {song} --out {out}/d.npz --beats {beats_empty}", "beat"),
    ("generate-beats-text", "generate --audio {song} --out {out}/d.npz --beats {beats_text}", "beats_text.txt, line 1"),
    ("generate-beats-backwards", "generate --audio {song} --out {out}/d.npz --beats {beats_backwards}", "increasing"),
    ("generate-beats-nan", "generate --audio {song} --out {out}/d.npz --beats {beats_nan}", "finite"),
    ("generate-beats-past-the-end", "generate --audio {song} --out {out}/d.npz --beats {beats_long}", "past its end"),
    ("generate-beats-one", "generate --audio {song} --out {out}/d.npz --beats {beats_one}", "at least two"),
    # mdot beats
    ("beats-missing", "beats {dir}/none.wav", "audio file not found"),
    ("beats-empty", "beats {empty}", "is empty"),
    ("beats-text", "beats {text}", "text.mp3"),
    ("beats-silence", "beats {silence} --out {out}/b.txt", "no beat heard"),
    ("beats-noise", "beats {noise} --out {out}/b.txt", "no beat heard"),
    ("beats-block-zero", "beats {song} --block 0", "--block"),
    ("beats-block-negative", "beats {song} --block -5", "--block"),
    ("beats-interval-nan", "beats {song} --beat-interval-s nan", "--beat-interval-s"),
    ("beats-interval-negative", "beats {song} --beat-interval-s -1", "--beat-interval-s"),
    ("beats-out-unwritable", "beats {song} --out /proc/mdot/b.txt", "/proc/mdot/b.txt"),
    ("beats-out-under-a-file", "beats {song} --out {afile}/b.txt", "afile/b.txt"),
    # mdot perform / demo: numbers, inputs, outputs (all refused before the show starts)
    ("perform-seed-negative", "perform --seed -1 --fast --record {out}/p.npz", "--seed"),
    ("perform-rate-zero", "perform --rate 0 --fast --record {out}/p.npz", "--rate"),
    ("perform-rate-nan", "perform --rate nan --fast --record {out}/p.npz", "--rate"),
    ("perform-rate-huge", "perform --rate 1e9 --fast --record {out}/p.npz", "--rate"),
    ("perform-duration-negative", "perform --duration-s -3 --fast --record {out}/p.npz", "--duration-s"),
    ("perform-duration-nan", "perform --duration-s nan --fast --record {out}/p.npz", "--duration-s"),
    ("perform-duration-huge", "perform --duration-s 1e12 --fast --record {out}/p.npz", "--duration-s"),
    ("perform-tempo-zero", "perform --tempo-bpm 0 --fast --record {out}/p.npz", "--tempo-bpm"),
    ("perform-tempo-huge", "perform --tempo-bpm 1e6 --fast --record {out}/p.npz", "--tempo-bpm"),
    ("perform-beat-grid-negative", "perform --beat-grid -2 --fast --record {out}/p.npz", "beat_grid -2"),
    ("perform-preview-negative", "perform --robot-mode dance --preview-s -1 --fast --record {out}/p.npz",
     "--preview-s"),
    ("perform-priority", "perform --realtime-priority 500 --record {out}/p.npz", "--realtime-priority"),
    ("perform-input-missing", "perform --input {dir}/none.wav --fast --record {out}/p.npz", "none.wav"),
    ("perform-input-empty", "perform --input {empty} --fast --record {out}/p.npz", "is empty"),
    ("perform-input-text", "perform --input {text} --fast --record {out}/p.npz", "text.mp3"),
    ("perform-record-format", "perform --fast --record {out}/p.mp4", "--record"),
    ("perform-record-unwritable", "perform --fast --record /proc/mdot/p.npz", "/proc/mdot/p.npz"),
    ("perform-record-under-a-file", "perform --fast --record {afile}/p.npz", "afile/p.npz"),
    ("perform-report-format", "perform --fast --record {out}/p.npz --report {out}/r.txt", "--report"),
    ("perform-report-unwritable", "perform --fast --record {out}/p.npz --report /proc/mdot/r.json", "/proc/mdot/r.json"),
    ("perform-checkpoint-truncated", "perform --fast --checkpoint {ck_truncated} --record {out}/p.npz",
     "ck_truncated.pt"),
    ("perform-profile-missing", "perform --fast --profile {dir}/none.yaml --record {out}/p.npz", "none.yaml"),
    ("perform-profile-empty", "perform --fast --profile {profile_empty} --record {out}/p.npz", "profile_empty.yaml"),
    ("perform-profile-corrupt", "perform --fast --profile {profile_bad} --record {out}/p.npz", "profile_bad.yaml"),
    ("perform-profile-list", "perform --fast --profile {profile_list} --record {out}/p.npz", "profile_list.yaml"),
    ("perform-fast-mic", "perform --input mic --fast --record {out}/p.npz", "--fast"),
    ("perform-record-conflict", "perform --output record --no-record --fast", "--no-record"),
    ("demo-seed-negative", "demo --seed -1 --fast --record {out}/p.npz", "--seed"),
    # mdot sim play / sim-bus
    ("sim-play-missing", "sim play {dir}/none.npz", "none.npz"),
    ("sim-play-zero-frames", "sim play {dance_zero}", "no frames"),
    ("sim-play-truncated", "sim play {dance_truncated}", "dance_truncated.npz"),
    ("sim-play-mislabelled", "sim play {song_as}", "song_as.npz"),
    ("sim-play-nan", "sim play {dance_nan}", "NaN"),
    ("sim-play-keys", "sim play {dance_keys}", "missing key"),
    ("sim-play-fps-zero", "sim play {dance_fps0}", "dance_fps0.npz"),
    ("sim-play-video-unwritable", "sim play {dance} --video /proc/x.mp4", "/proc/x.mp4"),
    ("sim-play-video-format", "sim play {dance} --video {out}/v.avi", "--video"),
    ("sim-play-report-unwritable", "sim play {dance} --report {afile}/r.json", "afile/r.json"),
    ("sim-play-seconds-negative", "sim play {dance} --seconds -1", "--seconds"),
    ("sim-play-seconds-nan", "sim play {dance} --seconds nan", "--seconds"),
    ("sim-play-profile-corrupt", "sim play {dance} --profile {profile_bad}", "profile_bad.yaml"),
    ("sim-play-full-free-standing", "sim play {dance} --mode full", "--fixed-base"),
    ("sim-play-preview-negative", "sim play {dance} --mode dance --preview-s -1", "--preview-s"),
    ("sim-bus-profile-missing", "sim-bus --profile {dir}/none.yaml --seconds 0.1", "none.yaml"),
    ("sim-bus-seconds-zero", "sim-bus --seconds 0", "--seconds"),
    # mdot robot (no robot here: a bad port, profile or number is what is named)
    ("robot-ping-port-missing", "robot ping --port {dir}/ttyNONE", "ttyNONE"),
    ("robot-scan-ids", "robot scan --ids 9-x --port {dir}/ttyNONE", "--ids"),
    ("robot-scan-ids-range", "robot scan --ids 5-999 --port {dir}/ttyNONE", "--ids"),
    ("robot-pose-speed-zero", "robot pose REST --speed 0 --port {dir}/ttyNONE", "--speed"),
    ("robot-pose-speed-nan", "robot pose REST --speed nan --port {dir}/ttyNONE", "--speed"),
    ("robot-pose-baud-negative", "robot pose REST --baud -9600 --port {dir}/ttyNONE", "--baud"),
    ("robot-torque-profile-corrupt", "robot torque off --profile {profile_bad} --port {dir}/ttyNONE",
     "profile_bad.yaml"),
    ("robot-calibrate-profile-list", "robot calibrate --yes --profile {profile_list} --port {dir}/ttyNONE",
     "profile_list.yaml"),
    # mdot data
    ("data-prepare-missing", "data prepare --data {dir}/none --cache {out}/cache", "none"),
    ("data-prepare-empty", "data prepare --data {empty_dir} --cache {out}/cache", "empty_dir"),
    ("data-prepare-a-file", "data prepare --data {afile} --cache {out}/cache", "afile"),
    ("data-prepare-jobs-zero", "data prepare --data {empty_dir} --cache {out}/cache --jobs 0", "--jobs"),
    ("data-show-missing", "data show DANCE_W_1 --data {dir}/none --out {out}/s.mp4", "none"),
    ("data-show-fps-zero", "data show DANCE_W_1 --data {empty_dir} --out {out}/s.mp4 --fps 0", "--fps"),
    ("data-show-seconds-nan", "data show DANCE_W_1 --data {empty_dir} --out {out}/s.mp4 --seconds nan", "--seconds"),
    ("data-show-out-format", "data show DANCE_W_1 --data {empty_dir} --out {out}/s.txt", "--out"),
    ("data-download-dest-a-file", "data download --dest {afile}/x --url file:///nonexistent.zip", "afile"),
    # mdot eval
    ("eval-empty-training-split", "eval --data {dir}/none --cache {cache_test_only} --split {split_test_only} "
     "--no-shipped --no-raw --out {out}/r", "no training sequence"),
    ("eval-cache-empty", "eval --data {dir}/none --cache {empty_dir} --no-shipped --no-raw --out {out}/r",
     "no prepared sequences"),
    ("eval-seeds-zero", "eval --data {dir}/none --out {out}/r --seeds 0", "--seeds"),
    ("eval-trials-negative", "eval --data {dir}/none --out {out}/r --trials -1", "--trials"),
    ("eval-checkpoint-text", "eval --data {dir}/none --out {out}/r --no-shipped --checkpoint {ck_text}", "ck_text.pt"),
    ("eval-out-under-a-file", "eval --data {dir}/none --out {afile}/r", "afile/r"),
    ("eval-music-missing", "eval --data {dir}/none --out {out}/r --music {dir}/no_songs", "no_songs"),
    # mdot train (no training runs: each config or number is refused first)
    ("train-config-missing", "train --config {dir}/none.yaml", "none.yaml"),
    ("train-config-unknown-name", "train --config no_such_config", "no_such_config"),
    ("train-config-corrupt", "train --config {config_bad}", "config_bad.yaml"),
    ("train-config-list", "train --config {config_list}", "config_list.yaml"),
    ("train-config-unknown-key", "train --config {config_unknown}", "no_such_option"),
    ("train-epochs-zero", "train --config shipped --epochs 0", "--epochs"),
    ("train-minutes-nan", "train --config shipped --max-minutes nan", "--max-minutes"),
    ("train-cpu-minutes-negative", "train --config shipped --max-cpu-minutes -1", "--max-cpu-minutes"),
    ("train-seed-negative", "train --config shipped --seed -1", "--seed"),
]

TOOL_CASES = [
    ("training.train", "--config {dir}/none.yaml", "none.yaml"),
    ("training.train", "--config {config_list}", "config_list.yaml"),
    ("training.evaluation.selection", "{dir}/no_run", "no_run"),
    ("training.evaluation.selection", "{empty_dir}", "empty_dir"),
    ("training.evaluation.drift", "{ck_truncated} --cache {empty_dir}", "ck_truncated.pt"),
    ("training.evaluation.drift", "{ck_text} --cache {empty_dir}", "ck_text.pt"),
    ("training.evaluation.drift", "shipped --seeds 0", "--seeds"),
    ("training.evaluation.selection", "{empty_dir} --min-diversity 1.5", "--min-diversity"),
    ("training.stamp", "{ck_truncated} --config {config_bad} --cache {empty_dir}", "config_bad.yaml"),
    ("training.stamp", "{dir}/no.pt --config shipped --cache {cache_test_only}", "no.pt"),
    ("training.data.ik", "{dir}/none", "none"),
    ("training.data.ik", "{empty_dir}", "empty_dir"),
    ("training.loss_balance", "{ck_text} --config {config_list}", "config_list.yaml"),
    ("training.loss_balance", "{dir}/no.pt --config shipped --cache {empty_dir}", "no.pt"),
    ("training.evaluation.style_classifier", "--cache {empty_dir} --out {out}/c.pt", "empty_dir"),
    ("training.evaluation.style_classifier", "--cache {cache_test_only} --split {split_test_only} --out {out}/c.pt --steps 0",
     "--steps"),
]


def _argv(template: str, inputs, out: Path) -> list[str]:
    names = {k: str(v) for k, v in vars(inputs).items()}
    return template.format(out=out, **names).split()


def _files_in(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()) if folder.exists() else []


def _assert_one_clean_error(err: str, prog: str, expected: str) -> None:
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith(f"{prog}: error: ")]
    assert len(errors) == 1, f"expected one '{prog}: error:' line, got:\n{err}"
    assert expected in errors[0], f"{expected!r} not named in: {errors[0]}"
    assert "()" not in errors[0].split("error:", 1)[1][-3:], errors[0]  # never an empty reason


@pytest.mark.parametrize("template, expected", [pytest.param(t, e, id=i) for i, t, e in CASES])
def test_each_command_refuses_bad_input_in_one_line(template, expected, inputs, tmp_path, capsys):
    out = tmp_path / "out"
    before = sorted(p.name for p in inputs.dir.iterdir())
    argv = _argv(template, inputs, out)
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc not in (0, 130), err
    prog = f"mdot {' '.join(argv[:2]) if argv[0] in ('sim', 'robot', 'data') else argv[0]}"
    _assert_one_clean_error(err, prog, expected)
    assert _files_in(out) == [], f"left behind: {_files_in(out)}"
    assert sorted(p.name for p in inputs.dir.iterdir()) == before  # nothing written beside the inputs


@pytest.mark.parametrize("tool, template, expected",
                         [pytest.param(t, a, e, id=f"{t}-{k}") for k, (t, a, e) in enumerate(TOOL_CASES)])
def test_each_python_m_tool_refuses_bad_input_in_one_line(tool, template, expected, inputs, tmp_path, capsys):
    out = tmp_path / "out"
    rc = run_tool(_tools()[tool], f"python -m {tool}", _argv(template, inputs, out))
    err = capsys.readouterr().err
    assert rc not in (0, 130), err
    _assert_one_clean_error(err, f"python -m {tool}", expected)
    assert _files_in(out) == [], f"left behind: {_files_in(out)}"


def test_every_command_and_tool_has_a_bad_input_case():
    """The suite grows with the CLI: each (sub)command and each ``python -m`` tool has a case."""
    from mdot_live.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    commands = set()
    for name, p in sub.choices.items():
        nested = [a for a in p._actions if a.dest.endswith("_command")]
        commands |= {f"{name}-{c}" for c in nested[0].choices} if nested else {name}
    covered = {case_id for case_id, _, _ in CASES}
    missing = [c for c in commands if not any(i.startswith(c + "-") for i in covered)]
    assert not missing or missing == ["devices"], missing  # `mdot devices` reads no input
    assert {t for t, _, _ in TOOL_CASES} == set(_tools())


def test_a_beat_file_that_ends_early_is_danced_to_its_last_beat_and_said_so(inputs, tmp_path, capsys):
    beats = tmp_path / "early.txt"
    beats.write_text("".join(f"{0.5 * k:.2f}\n" for k in range(1, 7)))  # 0.5 .. 3.0 s of a 6 s song
    out = tmp_path / "d.npz"
    assert main(["generate", "--audio", str(inputs.song), "--out", str(out), "--beats", str(beats)]) == 0
    text = capsys.readouterr().out
    assert "the beats end at 3.0 s, the song at 6.0 s: dancing to the last beat" in text
    from mdot_live.export.npz import load_npz

    assert load_npz(out).duration_s < 3.2


def test_beats_a_little_past_the_end_are_a_trackers_prediction_and_dropped(inputs, tmp_path, capsys):
    beats = tmp_path / "overhang.txt"
    beats.write_text("".join(f"{0.5 * k:.2f}\n" for k in range(1, 13)) + "6.2\n")  # 6.2 s of a 6.0 s song
    out = tmp_path / "d.npz"
    assert main(["generate", "--audio", str(inputs.song), "--out", str(out), "--beats", str(beats)]) == 0
    assert "12 beats" in capsys.readouterr().out


def test_generate_beats_and_perform_agree_that_noise_is_not_music(inputs, tmp_path, capsys):
    """One rule (the online tracker announces at least two beats): generate and beats refuse white
    noise, perform dances idle through it and says no beat was heard; the song passes all three."""
    from mdot_live.audio.features import FeatureConfig, extract_features, load_audio
    from mdot_live.beats.tracker import MIN_MUSIC_BEATS, heard_beats

    cfg = FeatureConfig()
    for name, music in (("noise", False), ("silence", False), ("song", True)):
        frames, _ = extract_features(y=load_audio(getattr(inputs, name), sr=cfg.sr), sr=cfg.sr, config=cfg)
        assert (heard_beats(frames, config=cfg) >= MIN_MUSIC_BEATS) is music, name
    assert main(["beats", str(inputs.song)]) == 0
    capsys.readouterr()
    rc = main(["perform", "--input", str(inputs.noise), "--fast", "--output", "record", "--no-video", "--quiet",
               "--record", str(tmp_path / "p.npz")])
    out = capsys.readouterr().out
    assert rc == 0 and "0 beats danced" in out and "no beat heard" in out


def test_prepare_report_is_standard_json_without_nan():
    from training.data.prepare import json_safe

    report = {"a": float("nan"), "b": [1.0, np.float32(np.inf), {"c": np.float64(2.5)}], "d": np.int64(3)}
    text = json.dumps(json_safe(report), allow_nan=False)
    assert json.loads(text) == {"a": None, "b": [1.0, None, {"c": 2.5}], "d": 3}


def test_an_unwritable_output_is_named_by_its_own_name_not_its_part_file(tmp_path, capsys):
    """A write that fails on the hidden ``.part`` file is reported under the name the user gave."""
    from mdot_live.core.entry import exit_code as _exit_code

    target = tmp_path / "out.npz"

    def fails():
        raise PermissionError(13, "Permission denied", str(target) + ".part")

    assert _exit_code(fails, "mdot x") == 1
    assert capsys.readouterr().err.strip() == f"mdot x: error: {target}: Permission denied"


def test_an_error_without_a_message_says_what_it_is(capsys):
    from mdot_live.core.entry import exit_code as _exit_code
    from mdot_live.core.errors import AudioError

    def fails():
        raise AudioError("")

    assert _exit_code(fails, "mdot x") == 1
    assert capsys.readouterr().err.strip() == "mdot x: error: AudioError (no details)"
