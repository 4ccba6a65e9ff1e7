"""The evaluation pipeline end to end on tiny synthetic dances and a fake generator."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from mdot_live.core import rotations as R
from mdot_live.core.motion import Motion
from mdot_live.core.skeleton import JOINT_INDEX, NUM_JOINTS
from training import evaluation as E
from training.evaluation import metrics as M
from training.evaluation import style_classifier as SC

FPS = 25.0
STYLE_PERIOD_S = {"waltz": 0.70, "tango": 0.55, "cha-cha": 0.48, "rumba": 0.62}
STYLE_ARM = {"waltz": (0.4, 0.0), "tango": (0.1, 1.0), "cha-cha": (1.2, 0.3), "rumba": (0.7, -0.8)}


def dance_on_beats(beats_s: np.ndarray, style: str, *, shift: float = 0.0, seed: int = 0) -> Motion:
    """A dance driven by a progress variable that pauses on every beat (+ ``shift`` of a beat):
    the mean joint speed has its minima there. Style sets the arm pattern."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(beats_s[-1] * FPS)) / FPS
    period = np.interp(t, beats_s[1:], np.diff(beats_s))
    phase = np.interp(t, beats_s, np.arange(len(beats_s))) - shift
    rate = 1.0 - np.cos(2 * np.pi * phase)
    u = np.cumsum(rate / FPS / period)
    amp, bend = STYLE_ARM[style]
    rot = np.broadcast_to(np.eye(3), (len(t), NUM_JOINTS, 3, 3)).copy()
    w = 2 * np.pi * (0.5 + 0.1 * rng.random())
    for j, sign in ((JOINT_INDEX["left_shoulder"], 1), (JOINT_INDEX["right_shoulder"], -1)):
        rot[:, j] = R.axis_angle_to_matrix(np.stack([np.zeros_like(u), sign * amp * np.sin(w * u),
                                                     0.3 * bend * np.cos(w * u)], -1))
    for j in (JOINT_INDEX["left_knee"], JOINT_INDEX["right_knee"]):
        rot[:, j] = R.axis_angle_to_matrix(np.stack([0.3 + 0.2 * np.sin(w * u), 0 * u, 0 * u], -1))
    trans = np.stack([0.4 * u, 0.9 + 0 * u, 0.1 * np.sin(0.5 * u)], -1)
    return Motion(rot, trans, FPS)


def beats_for(style: str, duration_s: float, start_s: float = 0.3) -> np.ndarray:
    return np.arange(start_s, duration_s, STYLE_PERIOD_S[style])


def make_sequences(n_per_style: int, duration_s: float, seed: int) -> list[E.EvalSequence]:
    seqs = []
    for k, style in enumerate(STYLE_PERIOD_S):
        for i in range(n_per_style):
            beats = beats_for(style, duration_s)
            motion = dance_on_beats(beats, style, seed=seed + 10 * k + i)
            music = np.zeros((len(beats) - 1, 10, 4), np.float32)
            seqs.append(E.EvalSequence(f"{style}_{seed}_{i}", style, beats, music, np.diff(beats), 0, motion))
    return seqs


def fake_generator(shift: float):
    def generate(music, durations, style, seed):
        beats = np.concatenate([[0.0], np.cumsum(durations)])
        return dance_on_beats(beats, style, shift=shift, seed=100 + seed)
    return generate


@pytest.fixture(scope="module")
def tiny_classifier():
    torch.manual_seed(0)
    seqs = make_sequences(2, 14.0, seed=1)
    data = [(M.joint_positions(s.motion), s.style) for s in seqs]
    return SC.train_style_classifier(data, steps=100, batch_size=8, seed=0,
                                     config=SC.ClassifierConfig(channels=(8, 16), strides=(2, 2)))


def test_classifier_separates_synthetic_styles_and_round_trips(tmp_path, tiny_classifier):
    seqs = make_sequences(1, 14.0, seed=7)
    data = [(M.joint_positions(s.motion), s.style) for s in seqs]
    acc = SC.clip_accuracy(tiny_classifier, data, n_clips=8)
    assert acc["all"] > 0.5  # chance is 0.25
    path = SC.save_style_classifier(tmp_path / "c.pt", tiny_classifier, {"note": "test"})
    back = SC.load_style_classifier(path)
    clips = [d[0][:120] for d in data]
    np.testing.assert_allclose(back.embed(clips), tiny_classifier.embed(clips), atol=1e-6)
    assert back.meta == {"note": "test"}


def test_classifier_load_errors_name_the_file(tmp_path):
    from mdot_live.core.errors import CheckpointError

    with pytest.raises(CheckpointError, match="nothere.pt"):
        SC.load_style_classifier(tmp_path / "nothere.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="bad.pt"):
        SC.load_style_classifier(bad)


def test_pipeline_end_to_end(tmp_path, tiny_classifier):
    train = make_sequences(2, 14.0, seed=1)
    test = make_sequences(1, 14.0, seed=5)
    test = [s for s in test if s.style != "tango"]  # a style with no test music is danced cross-style
    reference = E.ground_truth_dances(train, "train")
    gt = {"Ground truth": E.ground_truth_dances(test, "Ground truth")}
    styles = list(STYLE_PERIOD_S)
    gens = {"on beat": (fake_generator(0.0), styles), "off beat": (fake_generator(0.5), styles)}
    new_beats = beats_for("waltz", 12.0)
    new = [E.EvalSequence("song", None, new_beats, np.zeros((len(new_beats) - 1, 10, 4)), np.diff(new_beats))]
    cfg = E.EvalConfig(n_seeds=3, n_fid_clips=6, n_fid_trials=3, n_diversity=4, n_multimodality=3, n_trials=3,
                       chance_phases=8)
    ev = E.evaluate(reference=reference, ground_truth=gt, generators=gens, test_sequences=test,
                    classifier=tiny_classifier, new_music=new, cfg=cfg, log=lambda s: None)
    res = ev.results
    assert set(res) == {"Ground truth (train split)", "Ground truth", "on beat", "off beat"}
    on, off = res["on beat"], res["off beat"]
    assert on["beat_matching"]["all"] > 0.8
    assert on["beat_matching_minus_chance"]["all"] > 0.4
    assert off["beat_matching"]["all"] < off["beat_matching_chance"]["all"]
    assert res["Ground truth"]["beat_matching"]["all"] > 0.8
    assert "tango" in on["beat_matching"] and "tango" not in res["Ground truth"]["beat_matching"]
    for name in ("fid", "fid_k", "fid_g"):
        assert on[name]["all"] >= 0 and np.isfinite(on[name]["all"])
    # style-wise FID: each style with test music once (tango is danced cross-style: not counted)
    assert on["fid_style_mean"]["all"] == pytest.approx(np.mean([on["fid"][s] for s in ("waltz", "cha-cha", "rumba")]))
    assert "multimodality" in on and "multimodality" not in res["Ground truth"]
    assert on["diversity"]["all"] > 0
    assert ev.new_music["on beat"]["beat_matching_minus_chance"]["all"] > 0.4
    assert ev.new_music["off beat"]["beat_matching_minus_chance"]["all"] < 0.0

    # a row's figures do not depend on the other rows: "off beat" alone scores as it did beside "on beat"
    alone = E.evaluate(reference=reference, ground_truth={}, generators={"off beat": gens["off beat"]},
                       test_sequences=test, classifier=tiny_classifier, new_music=new, cfg=cfg, log=lambda s: None)
    for metric in ("fid", "diversity", "multimodality"):
        assert alone.results["off beat"][metric] == off[metric]
    assert alone.new_music["off beat"]["diversity"] == ev.new_music["off beat"]["diversity"]
    assert off["fid"]["all"] != on["fid"]["all"]

    paths = E.write_report(ev, tmp_path / "report", sequences=test,
                           paper_rows={"on beat": "MDOT-Net (Ours)", "Ground truth": "Ground Truth"})
    blob = json.loads(paths["json"].read_text())
    assert blob["results"]["on beat"]["beat_matching"]["all"] == pytest.approx(on["beat_matching"]["all"], abs=1e-6)
    md = paths["md"].read_text()
    assert "| Method | FID | style-wise |" in md
    for heading in ("Table 2", "Table 3", "Table 4", "standard metrics", "New music"):
        assert heading in md
    assert "25.6 ± 3.3" in md and "[63.2]" in md
    assert paths["strip"].stat().st_size > 1000
    assert (tmp_path / "report" / "bar_beat_matching.png").is_file()


def write_prepared_cache(folder, seqs, *, retimed: bool):
    from mdot_live.audio.features import FeatureConfig
    from training.data.prepare import PreparedSequence, save_prepared

    config = FeatureConfig()
    rng = np.random.default_rng(3)
    folder.mkdir(parents=True, exist_ok=True)
    for s in seqs:
        n_feat = int(round(s.motion.num_frames / FPS * config.fps))
        prep = PreparedSequence(rotations=s.motion.rotations, root_translation=s.motion.root_translation, fps=FPS,
                                style=s.style, name=s.name, has_audio=True,
                                music_features=rng.normal(size=(n_feat, config.dim)).astype(np.float32),
                                feature_fps=float(config.fps), beats_s=s.beats_s, retimed=retimed)
        save_prepared(folder / f"{s.name}.npz", prep, input_hash="synthetic", config=config)


def dataset_named_cache(folder) -> list[E.EvalSequence]:
    """Two synthetic dances per style named like the dataset's (DANCE_W_1 ...), written as a prepared cache."""
    seqs = make_sequences(2, 12.0, seed=11)
    for s, n in zip(seqs, [f"DANCE_{c}_{i}" for c in "WTCR" for i in (1, 2)]):
        s.name = n
    write_prepared_cache(folder, seqs, retimed=True)
    return seqs


def tiny_checkpoint(path):
    from mdot_live.dance.checkpoint import checkpoint_from_model, save_checkpoint
    from mdot_live.audio.features import FeatureConfig
    from mdot_live.dance.model import MDOTGenerator, ModelConfig

    torch.manual_seed(0)
    fc = FeatureConfig()
    model = MDOTGenerator(ModelConfig(music_dim=fc.dim, noise_dim=4, local_dim=8, context_dim=8, latent_dim=8,
                                      decoder_dim=16))
    seed = (torch.eye(3).expand(2, 24, 3, 3).clone(), torch.tensor([[0.0, 0.9, 0.0]] * 2))
    ckpt = checkpoint_from_model(model, feature_config=fc.to_dict(), styles=list(STYLE_PERIOD_S),
                                 seed_poses={s: seed for s in STYLE_PERIOD_S}, metadata={"method": "mdot", "config": {"gw_weight": 0.0}})
    return save_checkpoint(path, ckpt)


def test_mdot_eval_command_end_to_end(tmp_path, tiny_classifier):
    from mdot_live.cli import main

    seqs = dataset_named_cache(tmp_path / "cache")
    write_prepared_cache(tmp_path / "raw", [s for s in seqs if s.name.endswith("_2")], retimed=False)
    split = tmp_path / "split.yaml"
    split.write_text("test: [DANCE_W_2, DANCE_C_2, DANCE_R_2]\n")
    clf = SC.save_style_classifier(tmp_path / "clf.pt", tiny_classifier)
    ck = tiny_checkpoint(tmp_path / "tiny.pt")
    import librosa
    import soundfile as sf

    songs = tmp_path / "songs"
    songs.mkdir()
    sr = 22050
    for k, bpm in enumerate((100, 126)):
        clicks = librosa.clicks(times=np.arange(0.5, 12.0, 60 / bpm), sr=sr, length=12 * sr)
        sf.write(songs / f"song{k}.wav", clicks.astype(np.float32), sr)
    (songs / "notes.txt").write_text("not audio")
    (songs / "song0.beats").write_text("".join(f"{t:.3f}\t1\n" for t in np.arange(0.5, 12.0, 0.6)))
    out = tmp_path / "reports" / "tiny"
    rc = main(["eval", "--data", str(tmp_path / "no_dataset_here"), "--out", str(out), "--cache", str(tmp_path / "cache"),
               "--raw-cache", str(tmp_path / "raw"), "--split", str(split), "--classifier", str(clf),
               "--checkpoint", str(ck), "--no-shipped", "--controls", "--calibration", "--seeds", "2", "--trials", "4", "--fid-trials", "3", "--fid-clips", "8",
               "--music", str(songs)])
    assert rc == 0
    blob = json.loads((out / "results.json").read_text())
    res = blob["results"]
    calibration = [name for name, _, _ in E.CALIBRATIONS]
    assert set(res) == {"Ground truth (train split)", "Ground truth (raw)", "Ground truth (re-timed)", "no_gw (tiny)",
                        "control: no_gw (tiny), other song's music", "control: no_gw (tiny), untrained", *calibration}
    for name in calibration:
        assert blob["paper_rows"][name] == "" and "fid" in res[name] and "fid_k" in res[name]
    assert blob["paper_rows"]["no_gw (tiny)"] == "Ablation: Remove GW"
    gen = res["no_gw (tiny)"]
    for metric in ("beat_matching", "beat_matching_chance", "fid", "fid_k", "fid_g", "diversity", "multimodality", "pfc"):
        assert metric in gen, metric
    assert "tango" in gen["beat_matching"]  # no tango test song: danced on the others' music
    md = (out / "results.md").read_text()
    assert "DANCE_W_2" in md and "Ablation: Remove GW" in md
    assert (out / "strip.png").is_file()
    new = blob["new_music"]["no_gw (tiny)"]
    assert new["beat_matching"]["all"] >= 0 and "multimodality" in new
    assert "beat_matching_annotated" in new and "beat_matching_annotated_chance" in new
    assert "control: no_gw (tiny), other song's music" not in blob["new_music"]
    assert blob["info"]["new_music"] == ["song0", "song1"]
    assert "New music" in md


def test_calibration_dances_slow_down_and_stiffen_the_ground_truth():
    gt = E.ground_truth_dances(make_sequences(1, 14.0, seed=3)[:2], "gt")
    slow = E.calibration_dances(gt, "speed", 0.5, "slow")
    stiff = E.calibration_dances(gt, "amplitude", 0.5, "stiff")
    for d, s, t in zip(gt, slow, stiff):
        assert s.method == "slow" and s.style == d.style and s.num_frames == 2 * (d.num_frames - 1)
        speed = lambda p: np.linalg.norm(np.diff(p, axis=0), axis=-1).mean()  # noqa: E731
        assert speed(s.positions) / speed(d.positions) == pytest.approx(0.5, rel=0.02)
        np.testing.assert_allclose(s.beats_s, 2 * d.beats_s)
        dev = lambda p: (p - p[:, :1]) - (p - p[:, :1]).mean(0)  # noqa: E731
        np.testing.assert_allclose(dev(t.positions), 0.5 * dev(d.positions), atol=1e-9)
        np.testing.assert_allclose(t.positions[:, 0], d.positions[:, 0])  # the root's path is kept
        np.testing.assert_array_equal(t.beats_s, d.beats_s)
    with pytest.raises(ValueError, match="unknown calibration"):
        E.calibration_dances(gt, "colour", 0.5, "x")
    with pytest.raises(ValueError, match="out of range"):
        E.calibration_dances(gt, "speed", 0.0, "x")


def test_beat_annotation_reader(tmp_path):
    from mdot_live.core.errors import DataError

    song = tmp_path / "a.flac"
    assert E.read_beat_annotation(song) is None
    (tmp_path / "a.beats").write_text("0.50\t1\n1.00\t2\n\n1.50\t3\n")
    np.testing.assert_allclose(E.read_beat_annotation(song), [0.5, 1.0, 1.5])
    (tmp_path / "a.beats").write_text("half past one\n")
    with pytest.raises(DataError, match="a.beats"):
        E.read_beat_annotation(song)


def test_paper_rows_and_swapped_music():
    assert E.paper_row_for("lstm_l2 (last)") == "Tang et al. (2018) [27]"
    assert E.paper_row_for("no_gw (last)") == "Ablation: Remove GW"
    assert E.paper_row_for("wgan (epoch_0010)") == "Ablation: WGAN"
    assert E.paper_row_for("mdot (last)") == "MDOT-Net (Ours)"
    assert E.paper_row_for("Ground truth (raw)") == "Ground Truth"
    assert E.paper_row_for("something else") == ""
    seqs = make_sequences(1, 8.0, seed=2)[:2]
    seqs[0].music = np.ones_like(seqs[0].music)
    swapped = E.swapped_music(seqs)
    assert swapped[1].music.shape == seqs[1].music.shape and np.all(swapped[1].music == 1)
    np.testing.assert_array_equal(swapped[0].beats_s, seqs[0].beats_s)


def test_raw_ground_truth_is_prepared_once_then_read_from_its_cache(tmp_path):
    import librosa

    from training.data.dataset import write_sequence
    from training.data.ik import synthesize_points

    beats = beats_for("rumba", 9.0)
    motion = dance_on_beats(beats, "rumba")
    sr = 22050
    audio = librosa.clicks(times=np.arange(0.2, 10.0, 0.5), sr=sr, length=10 * sr)
    write_sequence(tmp_path / "data" / "DANCE_R_1", synthesize_points(motion.rotations, motion.root_translation),
                   start_frame=5, audio=audio, audio_sr=sr)
    logs: list[str] = []
    first = E.raw_test_sequences(tmp_path / "data", ["DANCE_R_1"], tmp_path / "raw", log=logs.append)
    assert len(logs) == 1 and "DANCE_R_1" in logs[0]
    assert [s.name for s in first] == ["DANCE_R_1"] and not first[0].retimed
    assert first[0].num_frames == motion.num_frames
    again = E.raw_test_sequences(tmp_path / "data", ["DANCE_R_1"], tmp_path / "raw", log=logs.append)
    assert len(logs) == 1  # current: not prepared again
    np.testing.assert_array_equal(again[0].rotations, first[0].rotations)
    # the re-timed row's beat-level hint makes a different input: prepared again, with the hint
    hinted = E.raw_test_sequences(tmp_path / "data", ["DANCE_R_1"], tmp_path / "raw", log=logs.append,
                                  beat_interval_hints_s={"DANCE_R_1": 0.5})
    assert len(logs) == 2 and hinted[0].report["beat_interval_hint_s"] == 0.5
    from mdot_live.core.errors import DataError

    with pytest.raises(DataError, match="DANCE_W_9"):
        E.raw_test_sequences(tmp_path / "data", ["DANCE_W_9"], tmp_path / "raw")


def test_select_picks_the_lowest_validation_fid_and_exports_it(tmp_path, tiny_classifier):
    from mdot_live.dance.checkpoint import load_checkpoint
    from mdot_live.core.errors import CheckpointError
    from training.evaluation import selection as S

    seqs = dataset_named_cache(tmp_path / "cache")
    split = tmp_path / "split.yaml"
    split.write_text("test: [DANCE_W_2]\n")
    clf = SC.save_style_classifier(tmp_path / "clf.pt", tiny_classifier)
    run = tmp_path / "run"
    run.mkdir()
    with pytest.raises(CheckpointError, match="no epoch_NNNN.pt"):
        S.select_run(run, cache=tmp_path / "cache", split=split, classifier=clf)
    for epoch in (5, 10):
        tiny_checkpoint(run / f"epoch_{epoch:04d}.pt")
        torch.manual_seed(epoch)  # a different network per epoch
        ck = load_checkpoint(run / f"epoch_{epoch:04d}.pt")
        ck.weights = {k: v + 0.5 * torch.randn_like(v) if v.is_floating_point() else v for k, v in ck.weights.items()}
        from mdot_live.dance.checkpoint import save_checkpoint

        save_checkpoint(run / f"epoch_{epoch:04d}.pt", ck)
    from mdot_live.core.errors import ConfigError

    with pytest.raises(ConfigError, match="DANCE_W_2 are in the test split"):
        S.select_run(run, cache=tmp_path / "cache", split=split, classifier=clf, validation=["DANCE_W_1", "DANCE_W_2"])
    out = S.select_run(run, cache=tmp_path / "cache", split=split, classifier=clf,
                       validation=["DANCE_W_1", "DANCE_C_1", "DANCE_R_1"])
    sel = load_checkpoint(out).metadata["selection"]
    table = sel["table"]
    assert set(table) == {"ground truth", "epoch_0005.pt", "epoch_0010.pt"}
    assert sel["validation_sequences"] == ["DANCE_W_1", "DANCE_C_1", "DANCE_R_1"]
    assert sel["chosen"] == min(["epoch_0005.pt", "epoch_0010.pt"], key=lambda k: table[k]["fid_style_mean"])
    assert table["epoch_0005.pt"]["fid_style_mean"] != table["epoch_0010.pt"]["fid_style_mean"]
    for row in table.values():  # the style-wise FID is the mean of the validation songs' styles' FIDs
        assert row["fid_style_mean"] == pytest.approx(np.mean([row[f"fid_{s}"] for s in ("waltz", "cha-cha", "rumba")]))
    assert sel["criterion"] == "fid_style_mean" and sel["rule"] == S.RULE
    assert "diversity" in table["ground truth"] and json.loads((run / "selection.json").read_text())["chosen"] == sel["chosen"]
    assert load_checkpoint(out).training_state is None
    # the same scores again, without scoring: with a floor nobody meets, the note says so and the pick stays
    again = S.select_run(run, cache=None, split=split, validation=["DANCE_W_1", "DANCE_C_1", "DANCE_R_1"],
                         min_diversity=1e6, reuse_scores=True)
    resel = load_checkpoint(again).metadata["selection"]
    assert resel["table"] == table and resel["chosen"] == sel["chosen"] and resel["rule"].endswith("so among all")
    floor = min(table["epoch_0005.pt"]["diversity"], table["epoch_0010.pt"]["diversity"]) / table["ground truth"]["diversity"]
    more_diverse = max(["epoch_0005.pt", "epoch_0010.pt"], key=lambda k: table[k]["diversity"])
    resel = load_checkpoint(S.select_run(run, cache=None, split=split, validation=["DANCE_W_1", "DANCE_C_1", "DANCE_R_1"],
                                         min_diversity=floor + 1e-9, reuse_scores=True)).metadata["selection"]
    assert resel["chosen"] == more_diverse and ">=" in resel["rule"]
    with pytest.raises(CheckpointError, match="selection.json: scored on"):
        S.select_run(run, cache=None, split=split, validation=["DANCE_W_1"], reuse_scores=True)
    tiny_checkpoint(run / "epoch_0015.pt")  # the run went on: its stored scores no longer cover it
    with pytest.raises(CheckpointError, match="score the run again"):
        S.select_run(run, cache=None, split=split, validation=["DANCE_W_1", "DANCE_C_1", "DANCE_R_1"], reuse_scores=True)
    (run / "epoch_0015.pt").unlink()
    # a scored run folder stands for its candidates: the lowest FID, and the lowest FID with the floor
    lowest = min(["epoch_0005.pt", "epoch_0010.pt"], key=lambda k: table[k]["fid_style_mean"])
    assert [p.name for p in S.run_candidates(run, validation=["DANCE_W_1", "DANCE_C_1", "DANCE_R_1"], floor=0.0)] == [lowest]
    assert [p.name for p in S.run_candidates(run, validation=["DANCE_W_1", "DANCE_C_1", "DANCE_R_1"], floor=1e6)] == [lowest]
    # the final round among near-tied runs: the named files, the larger round, the lowest FID
    val = ["DANCE_W_1", "DANCE_C_1", "DANCE_R_1"]
    import shutil

    files = [tmp_path / "pick_a.pt", run / "epoch_0010.pt"]  # any names, e.g. runs' selected.pt
    shutil.copy(run / "epoch_0005.pt", files[0])
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        S.final_round(files + [run / "none.pt"], cache=tmp_path / "cache", split=split, classifier=clf,
                      validation=val, out=tmp_path / "final.json")
    chosen = S.final_round(files, cache=tmp_path / "cache", split=split, classifier=clf, validation=val,
                           out=tmp_path / "final.json", ship=tmp_path / "assets" / "shipped.pt")
    final = json.loads((tmp_path / "final.json").read_text())
    assert final["round"] == S.FINAL_ROUND and final["chosen"] == str(chosen)
    shipped = load_checkpoint(tmp_path / "assets" / "shipped.pt")  # the winner's export, saying why it won
    assert shipped.training_state is None and shipped.metadata["selection"] == final
    assert all(torch.equal(shipped.weights[k], v) for k, v in load_checkpoint(chosen).weights.items())
    assert str(chosen) == min(map(str, files), key=lambda k: final["table"][k]["fid_style_mean"])
    pooled = S.final_round(files, cache=tmp_path / "cache", split=split, classifier=clf, validation=val,
                           out=tmp_path / "final_pooled.json", criterion="fid")  # the rule of rounds 1-8
    by_pooled = json.loads((tmp_path / "final_pooled.json").read_text())
    assert by_pooled["criterion"] == "fid" and by_pooled["table"] == final["table"]
    assert str(pooled) == min(map(str, files), key=lambda k: final["table"][k]["fid"])
    S.final_round([files[0], run], cache=tmp_path / "cache", split=split, classifier=clf, validation=val,
                  out=tmp_path / "final2.json")
    final2 = json.loads((tmp_path / "final2.json").read_text())
    assert set(final2["table"]) == {"ground truth", str(files[0])} | {str(p) for p in S.run_candidates(run, validation=val)}


def test_final_round_rule_with_a_diversity_floor():
    from mdot_live.core.errors import CheckpointError
    from training.evaluation.selection import RULE, RULES, _lowest_fid

    table = {"ground truth": {"fid_style_mean": 0.3, "fid": 0.2, "diversity": 10.0},
             "a.pt": {"fid_style_mean": 20.0, "fid": 30.0, "diversity": 7.0},  # lowest style-wise FID, not diverse enough
             "b.pt": {"fid_style_mean": 30.0, "fid": 10.0, "diversity": 9.5},  # lowest pooled FID
             "c.pt": {"fid_style_mean": 25.0, "fid": 12.0, "diversity": 9.0}}  # exactly at the floor: competes
    assert _lowest_fid(table) == ("a.pt", RULE)
    assert _lowest_fid(table, criterion="fid") == ("b.pt", RULES["fid"])
    del table["b.pt"]["fid_style_mean"]  # scored before the column existed: an error, not a silent infinity
    with pytest.raises(CheckpointError, match="no fid_style_mean score for b.pt"):
        _lowest_fid(table)
    with pytest.raises(CheckpointError, match="unknown selection criterion"):
        _lowest_fid(table, criterion="speed")
    table["b.pt"]["fid_style_mean"] = 30.0
    best, rule = _lowest_fid(table, min_diversity=0.9)
    assert best == "c.pt" and "90%" in rule and "9.00" in rule
    best, rule = _lowest_fid(table, min_diversity=0.99)  # nobody qualifies: all compete, and the rule says so
    assert best == "a.pt" and rule.endswith("none is, so among all")


def test_run_candidates_are_the_lowest_fid_and_the_lowest_fid_above_the_floor(tmp_path):
    from training.evaluation import selection as S

    table = {"ground truth": {"fid_style_mean": 0.3, "diversity": 10.0},
             "epoch_0005.pt": {"fid_style_mean": 40.0, "diversity": 9.0},   # diverse enough, worst FID
             "epoch_0010.pt": {"fid_style_mean": 30.0, "diversity": 8.6},   # diverse enough (85 % is 8.5)
             "epoch_0015.pt": {"fid_style_mean": 20.0, "diversity": 7.0}}   # lowest FID, not diverse
    for name in table:
        if name != "ground truth":
            (tmp_path / name).write_bytes(b"")
    (tmp_path / "selection.json").write_text(json.dumps({"validation_sequences": ["DANCE_W_3"], "table": table}))
    names = lambda **kw: [p.name for p in S.run_candidates(tmp_path, validation=["DANCE_W_3"], **kw)]
    assert names() == ["epoch_0015.pt", "epoch_0010.pt"]
    assert names(floor=0.88) == ["epoch_0015.pt", "epoch_0005.pt"]
    assert names(floor=0.5) == ["epoch_0015.pt"]   # the same checkpoint once
    assert names(floor=0.95) == ["epoch_0015.pt"]  # nobody that diverse: the lowest FID alone


def test_pelvis_height_is_measured_from_the_lowest_joint():
    from training.evaluation.drift import pelvis_height_m

    pos = np.zeros((2, NUM_JOINTS, 3))
    pos[:, :, 1] = 0.5
    pos[:, 0, 1] = [1.0, 0.8]
    pos[0, 10, 1], pos[1, 11, 1] = 0.05, 0.10  # the lowest joint changes from frame to frame
    np.testing.assert_allclose(pelvis_height_m(pos), [0.95, 0.70])


def test_drift_table_sees_a_crouch_and_scores_whole_dances_as_eval_does(tiny_classifier):
    import dataclasses

    from training.evaluation.drift import drift_table

    reference = E.ground_truth_dances(make_sequences(2, 14.0, seed=1), "train")
    gt = E.ground_truth_dances([s for s in make_sequences(1, 50.0, seed=5) if s.style != "tango"], "gt")
    crouched = []
    for d in gt:  # squash every pose towards its lowest joint, from 1.0 at the start to 0.6 at the end
        p = d.positions.copy()
        low = p[:, :, 1].min(1, keepdims=True)
        p[:, :, 1] = low + (p[:, :, 1] - low) * np.linspace(1.0, 0.6, len(p))[:, None]
        crouched.append(dataclasses.replace(d, method="crouched", positions=p))
    cfg = E.EvalConfig(n_seeds=1, n_fid_clips=6, n_fid_trials=3, n_diversity=2, n_multimodality=2, n_trials=2,
                       chance_phases=4)
    table = drift_table({"gt": gt, "crouched": crouched}, reference, tiny_classifier, cfg)
    for style, pts in table["gt"]["pelvis_height_m"].items():
        assert set(pts) == {0, 4, 8, 16, 32, 48}  # 64 s is past the 50-s dances: left out
        assert max(pts.values()) - min(pts.values()) < 0.05
        sunk = table["crouched"]["pelvis_height_m"][style]
        assert sunk[48] / pts[48] == pytest.approx(0.6, abs=0.02) and sunk[0] / pts[0] == pytest.approx(1.0, abs=0.01)
    fid = table["crouched"]["fid"]
    assert fid["last third"]["all"] > fid["first third"]["all"]
    ev = E.evaluate(reference=reference, ground_truth={"gt": gt}, generators={}, test_sequences=[],
                    classifier=tiny_classifier, cfg=cfg, log=lambda s: None)
    assert table["gt"]["fid"]["whole"] == ev.results["gt"]["fid"]  # the same draws as mdot eval's row


def test_drift_table_diversity_grows_when_each_song_sinks_to_its_own_depth(tiny_classifier):
    """Dancers crouched to different depths in different songs look "diverse": the late parts show it."""
    import dataclasses

    from training.evaluation.drift import drift_table

    reference = E.ground_truth_dances(make_sequences(2, 14.0, seed=1), "train")
    gt = E.ground_truth_dances(make_sequences(2, 50.0, seed=5), "gt")
    spread = []
    for k, d in enumerate(gt):  # song k keeps its first third and sinks to 1 - 0.12 k by its end
        p = d.positions.copy()
        low = p[:, :, 1].min(1, keepdims=True)
        t = np.linspace(0.0, 1.0, len(p))
        depth = 1.0 - 0.12 * k * np.clip((t - 1 / 3) * 1.5, 0.0, 1.0)
        p[:, :, 1] = low + (p[:, :, 1] - low) * depth[:, None]
        spread.append(dataclasses.replace(d, method="spread", positions=p))
    cfg = E.EvalConfig(n_seeds=1, n_fid_clips=6, n_fid_trials=2, n_diversity=6, n_multimodality=2, n_trials=4,
                       chance_phases=4)
    table = drift_table({"gt": gt, "spread": spread}, reference, tiny_classifier, cfg)
    div, base = table["spread"]["diversity"], table["gt"]["diversity"]
    assert set(div) == {"whole", "first third", "middle third", "last third"}
    assert div["last third"] > 1.5 * base["last third"], (div, base)
    assert div["first third"] == pytest.approx(base["first third"])  # the same poses, the same draws
