"""Preparation: cached files in the agreed format, a report, bad sequences skipped, re-runs skipped."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mdot_live.core import rotations as R
from mdot_live.audio.features import FeatureConfig, beat_features
from mdot_live.core.skeleton import JOINT_INDEX as J
from training.data import ik
from training.data.dataset import write_sequence
from training.data.prepare import load_prepared, prepare_dataset
from training.data.segments import beat_segments

FPS = 25.0


def smooth_dance(n_frames: int, *, period_s: float = 0.6, phase_s: float = 0.0) -> np.ndarray:
    """23 points (cm) of a dancer bobbing on a beat of ``period_s``: knees and elbows flex, the body turns."""
    t = np.arange(n_frames) / FPS + phase_s
    w = 2 * np.pi / period_s
    rot = np.broadcast_to(np.eye(3), (n_frames, 24, 3, 3)).copy()
    rot[:, 0] = R.axis_angle_to_matrix(np.stack([0 * t, 0.3 * t, 0 * t], -1))
    for side, s in (("left", 1.0), ("right", -1.0)):
        rot[:, J[f"{side}_hip"]] = R.axis_angle_to_matrix(np.stack([-0.3 - 0.25 * np.sin(w * t), 0 * t, 0 * t], -1))
        rot[:, J[f"{side}_knee"]] = R.axis_angle_to_matrix(np.stack([0.6 + 0.4 * np.sin(w * t), 0 * t, 0 * t], -1))
        rot[:, J[f"{side}_shoulder"]] = R.axis_angle_to_matrix(np.stack([0 * t, 0 * t, -s * (1.0 + 0.3 * np.sin(w * t))], -1))
        rot[:, J[f"{side}_elbow"]] = R.axis_angle_to_matrix(np.stack([0 * t, -s * (1.0 + 0.4 * np.cos(w * t)), 0 * t], -1))
    trans = np.stack([0.3 * np.sin(0.2 * t), 0.9 + 0.03 * np.sin(w * t), 0.4 * t], -1)
    return ik.synthesize_points(rot, trans)


def clicks(seconds: float, period_s: float, sr: int = 22050) -> np.ndarray:
    t = np.arange(int(seconds * sr)) / sr
    env = np.exp(-np.mod(t, period_s) * 40.0)
    return (0.6 * env * np.sin(2 * np.pi * 1000 * t)).astype(np.float32)


@pytest.fixture
def small_dataset(tmp_path):
    root = tmp_path / "data"
    write_sequence(root / "DANCE_W_1", smooth_dance(200), start_frame=25, end_frame=228, audio=clicks(11.0, 0.6))
    write_sequence(root / "DANCE_C_9", smooth_dance(150, period_s=0.5))  # motion only
    write_sequence(root / "DANCE_W_2", smooth_dance(120, period_s=0.6))  # motion only, a style with music
    write_sequence(root / "DANCE_R_2", smooth_dance(100), start_frame=50, end_frame=150, audio=clicks(3.0, 0.6))
    return root


def test_prepare_writes_the_agreed_format_and_reports(small_dataset, tmp_path):
    cache = tmp_path / "cache"
    report = prepare_dataset(small_dataset, cache, progress=False)
    total = report["total"]
    # The song of DANCE_R_2 ends at 3 s, its span at 150 / 25 = 6 s: reported and skipped, not fatal.
    assert [p["sequence"] for p in total["problems"]] == ["DANCE_R_2"]
    assert "DANCE_R_2/audio.mp3" in total["problems"][0]["error"] and "shorter than the span" in total["problems"][0]["error"]
    assert sorted(p.name for p in cache.glob("*.npz")) == ["DANCE_C_9.npz", "DANCE_W_1.npz", "DANCE_W_2.npz"]
    assert json.loads((cache / "report.json").read_text())["total"]["sequences"] == 3

    dim = FeatureConfig().dim
    with np.load(cache / "DANCE_W_1.npz") as d:
        assert d["rotations"].shape[1:] == (24, 3, 3) and d["rotations"].dtype == np.float32
        assert d["root_translation"].dtype == np.float32 and float(d["fps"]) == 25.0
        assert str(d["style"]) == "waltz" and str(d["name"]) == "DANCE_W_1"
        assert bool(d["has_audio"]) and bool(d["retimed"])
        t = d["rotations"].shape[0]
        assert d["music_features"].shape == (round(t / 25 * 50), dim) and float(d["feature_fps"]) == 50.0
        beats = d["beats_s"]
        assert np.all(np.diff(beats) > 0) and beats[0] >= 0 and beats[-1] <= (t - 1) / 25
        assert np.median(np.diff(beats)) == pytest.approx(0.6, abs=0.03)  # the click track's beat

    seq = report["sequences"]["DANCE_W_1"]
    assert abs(seq["song_offset_s"] - 1.0) <= 0.8  # start_position 25 = 1 s, moved by the warp
    assert seq["ik_bone_direction_error_deg"]["mean"] < 1e-3 and seq["ik_mpjpe_cm"] < 0.5
    for when in ("before", "after"):
        r = seq["retiming"][when]
        assert 0 <= r["ratio"] <= 1 and 0 <= r["chance_ratio"] <= 1 and r["dance_beats"] > 5
    assert 0.9 - 1e-9 <= seq["retiming"]["warp"]["rate_min"] <= seq["retiming"]["warp"]["rate_max"] <= 1.1 + 1e-9
    style = total["styles"]["waltz"]
    assert {"beat_matching_before", "beat_matching_after", "chance_before", "chance_after", "warp_rate_min"} <= set(style)
    assert set(seq["timing_evidence"]) == {"contiguous", "spread", "to_end"}
    c9 = report["sequences"]["DANCE_C_9"]
    assert not c9["has_audio"] and c9["retiming"] is None and c9["frames"] == 150
    assert c9["beat_interval_hint_s"] is None  # no cha-cha with music to take a tempo prior from
    w2 = report["sequences"]["DANCE_W_2"]
    assert w2["beat_interval_hint_s"] == pytest.approx(seq["median_beat_interval_s"], abs=1e-3)
    assert w2["median_beat_interval_s"] == pytest.approx(0.6, abs=0.05)
    assert total["styles"]["waltz"]["beat_interval_outliers"] == {}


def test_rerun_skips_unchanged_and_redoes_changed(small_dataset, tmp_path):
    cache = tmp_path / "cache"
    prepare_dataset(small_dataset, cache, progress=False)
    before = {p.name: p.stat().st_mtime_ns for p in cache.glob("*.npz")}
    again = prepare_dataset(small_dataset, cache, progress=False)
    assert again["total"]["skipped_unchanged"] == 3 and again["total"]["prepared_now"] == 0
    assert {p.name: p.stat().st_mtime_ns for p in cache.glob("*.npz")} == before
    assert again["sequences"]["DANCE_W_1"]["ik_mpjpe_cm"] > 0  # the stored report is reused
    cfg = small_dataset / "DANCE_C_9" / "config.json"
    cfg.write_text(json.dumps({"start_position": 0, "end_position": 160}))
    third = prepare_dataset(small_dataset, cache, progress=False)
    assert third["total"]["skipped_unchanged"] == 2 and third["total"]["prepared_now"] == 1
    raw = prepare_dataset(small_dataset, cache, timing="raw", progress=False)  # timing is an input too
    assert raw["total"]["skipped_unchanged"] == 0


def test_raw_timing_keeps_the_files_frames(small_dataset, tmp_path):
    report = prepare_dataset(small_dataset, tmp_path / "raw", timing="raw", progress=False, jobs=2)
    assert report["total"]["prepared_now"] == 3 and len(report["total"]["problems"]) == 1  # worker processes
    seqs = {s.name: s for s in load_prepared(tmp_path / "raw")}
    w1 = seqs["DANCE_W_1"]
    assert not w1.retimed and w1.num_frames == 200
    assert w1.report["timing"] == "raw" and "after" not in w1.report["retiming"]


def test_load_prepared_and_beat_segments(small_dataset, tmp_path):
    prepare_dataset(small_dataset, tmp_path / "c", progress=False)
    seqs = {s.name: s for s in load_prepared(tmp_path / "c")}
    w1 = seqs["DANCE_W_1"]
    seg = beat_segments(w1)
    n = len(w1.beats_s) - 1
    assert seg.rotations.shape == (n, 10, 24, 3, 3) and seg.root_translation.shape == (n, 10, 3)
    assert seg.music.shape == (n, 10, FeatureConfig().dim) and seg.has_music and seg.style == "waltz"
    assert np.allclose(seg.duration_s, np.diff(w1.beats_s))
    assert np.allclose(seg.music, beat_features(w1.music_features, feature_fps=50.0, beat_times_s=w1.beats_s))
    # Pose 0 of each segment is the motion at its beat (slerp between the neighbouring frames).
    f = w1.beats_s[1] * 25.0
    i = int(np.floor(f))
    ref = R.slerp_matrix(w1.rotations[i].astype(float), w1.rotations[i + 1].astype(float), f - i)
    assert np.allclose(seg.rotations[1, 0], ref, atol=1e-5)
    c9 = beat_segments(seqs["DANCE_C_9"])
    assert not c9.has_music and len(c9) > 3 and np.all(c9.music == 0)
    assert np.median(c9.duration_s) == pytest.approx(0.5, rel=0.15)  # the dance's own beat


def test_load_prepared_errors(tmp_path):
    from mdot_live.core.errors import DataError

    with pytest.raises(DataError, match="no prepared sequences"):
        load_prepared(tmp_path)
    (tmp_path / "DANCE_W_1.npz").write_bytes(b"garbage")
    with pytest.raises(DataError, match="DANCE_W_1.npz"):
        load_prepared(tmp_path)


def test_prepare_one_shared_sequence(dance_dataset, tmp_path):
    root = tmp_path / "one"
    root.mkdir()
    (root / "DANCE_W_22").symlink_to(dance_dataset / "DANCE_W_22")
    report = prepare_dataset(root, tmp_path / "c", progress=False)
    seq = report["sequences"]["DANCE_W_22"]
    assert seq["ik_bone_direction_error_deg"]["mean"] < 1.0 and seq["ik_mpjpe_cm"] < 4.0
    assert seq["retiming"]["after"]["ratio"] > seq["retiming"]["after"]["chance_ratio"]
