"""Videos of the simulated robot (``sim.video``): rendered from a trace, camera on the torso, SMPL beside."""

from __future__ import annotations

import subprocess

import imageio.v2 as imageio
import numpy as np
import pytest
import soundfile as sf

from mdot_live.cli import main
from mdot_live.core.motion import Motion
from mdot_live.commands._sinks import render_recording
from robot.profile import load_profile
from sim.play import play, synthetic_dance
from sim.trace import load_trace
from sim.video import RobotRenderer, follow_path, render_trace_video

W, H = 640, 360


def robot_mask(renderer, pos, quat, angles, target):
    """Pixels where the robot is: the frame with it, against the frame with it far out of view."""
    shown = renderer.frame(pos, quat, angles, target=target, distance_m=1.08).astype(int)
    away = renderer.frame(np.asarray(pos) + [0, 0, 50.0], quat, angles, target=target, distance_m=1.08).astype(int)
    return np.abs(shown - away).sum(axis=-1) > 30, shown


def test_the_robot_is_large_upright_and_followed():
    prof = load_profile("op3")
    with RobotRenderer(prof.urdf_path, prof.joint_names, size=(W, H)) as r:
        pos, quat, angles = np.array([0.0, 0.0, 0.36]), np.array([0, 0, 0, 1.0]), prof.rest_pose_rad()
        mask, img = robot_mask(r, pos, quat, angles, target=(0, 0, 0.245))
        assert img.shape == (H, W, 3)
        ys, xs = np.nonzero(mask)
        assert 0.04 < mask.mean() < 0.4                                  # a sensible part of the panel
        assert ys.max() - ys.min() > 0.6 * H                             # large: most of the height
        assert abs((xs.min() + xs.max()) / 2 - W / 2) < 0.1 * W          # in the middle
        head, feet = img[ys.min() + 5, xs[ys == ys.min() + 5]], img[ys.max() - 3, xs[ys == ys.max() - 3]]
        assert np.ptp(head.mean(axis=0)) < 20 and head.mean() > 120       # the grey head on top ...
        assert feet.mean() < 90                                          # ... the dark soles at the bottom
        # the camera follows: robot and target 1 m away give the same picture of the robot
        moved, _ = robot_mask(r, pos + [1.0, -0.5, 0], quat, angles, target=(1.0, -0.5, 0.245))
        assert (moved != mask).mean() < 0.002


def test_follow_path_smooths_a_jump():
    xy = np.zeros((250, 2))
    xy[125:] = [1.0, -1.0]                         # a 1 m jump at 2.5 s, 50 rows a second
    c = follow_path(xy, 50.0)                      # sigma 0.5 s
    assert np.all(np.diff(c[:, 0]) >= -1e-12) and 0.4 < c[125, 0] < 0.6
    assert 0.1 < c[100, 0] < 0.2                   # half a second before: about 16 %
    np.testing.assert_allclose(c[[0, -1]], xy[[0, -1]], atol=1e-3)


def test_sim_play_video_shows_the_robot_beside_the_dancer(tmp_path):
    video = tmp_path / "v.mp4"
    play(synthetic_dance(1.2, seed=2), mode="stable", video=video, beside=True, fidelity_every=0)
    frames = imageio.mimread(video)
    assert len(frames) == 30 and frames[0].shape == (H, W + W // 2, 3)
    f = frames[20].astype(int)
    robot, dancer = f[:, :W], f[:, W:]
    dark = robot.sum(axis=-1) < 200                                  # torso and soles; the floor is light
    ys, xs = np.nonzero(dark)
    assert dark.mean() > 0.01 and abs(xs.mean() - W / 2) < 0.15 * W and np.ptp(ys) > 0.4 * H
    coloured = (np.abs(dancer[..., 2] - dancer[..., 0]) > 80)          # the figure's blue and red bones
    assert coloured.mean() > 0.005


def test_a_performance_video_has_the_robot_the_figure_and_the_music(tmp_path):
    trace = tmp_path / "sim.npz"
    dance = synthetic_dance(1.0, seed=3)
    play(dance, mode="upper", trace=trace, fidelity_every=0)
    wav = tmp_path / "music.wav"
    sf.write(wav, 0.2 * np.sin(2 * np.pi * 440 * np.arange(24000) / 24000), 24000)
    recording = Motion(dance.rotations, dance.root_translation, dance.fps)
    out = render_recording(recording, tmp_path / "perf.mp4", audio_path=wav, title="test", robot_trace=trace)
    import imageio_ffmpeg

    info = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-i", str(out)], capture_output=True, text=True).stderr
    assert "Audio: aac" in info and "960x360" in info
    assert len(imageio.mimread(out)) == 25
    gif = render_trace_video(tmp_path / "t.gif", trace, seconds=0.4)
    assert len(imageio.mimread(gif)) == 10 and imageio.get_reader(gif).get_meta_data()["duration"] == 40  # ms


@pytest.mark.slow
def test_demo_renders_the_simulated_robot(tmp_path):
    rec = tmp_path / "demo" / "performance.npz"
    assert main(["demo", "--fast", "--duration-s", "2", "--record", str(rec), "--quiet"]) == 0
    tr = load_trace(rec.with_name("performance_sim.npz"))
    assert len(tr["time_s"]) >= 95 and tr["foot_contact"][10:].mean() > 0.9
    frames = imageio.mimread(rec.with_suffix(".mp4"))
    assert frames[0].shape == (H, W + W // 2, 3) and len(frames) == 50
