"""Renderer and exports: videos (gif, mp4 with music), strips, BVH round trip, `mdot data show`."""

from __future__ import annotations

import re

import numpy as np
import pytest

from mdot_live.core import rotations as R
from mdot_live.export.bvh import save_bvh
from mdot_live.core.errors import MdotError
from mdot_live.core.motion import Motion
from mdot_live.export.video import project, render_motions, render_strip
from mdot_live.core.skeleton import JOINT_NAMES, NUM_JOINTS, PARENTS


def _motion(rng, n=12, fps=25.0):
    rot = R.axis_angle_to_matrix(0.3 * rng.normal(size=(n, 24, 3)))
    trans = np.cumsum(0.01 * rng.normal(size=(n, 3)), axis=0) + [0, 0.95, 0]
    return Motion(rot, trans, fps)


def test_project_is_orthographic_three_quarter_view():
    p = project(np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), azimuth_deg=0.0, elevation_deg=0.0)
    assert np.allclose(p, [[0, 1], [1, 0], [0, 0]])


def test_gif_has_one_frame_per_video_frame(rng, tmp_path):
    import imageio.v3 as iio

    out = render_motions(tmp_path / "a.gif", [_motion(rng), _motion(rng)], ["one", "two"], fps=10.0)
    frames = iio.imread(out, index=None)
    assert frames.shape[0] == 4  # 12 frames at 25 fps = 0.48 s -> 4 frames at 10 fps
    assert frames.shape[2] > frames.shape[1]  # two panels side by side
    assert frames.std() > 1  # something is drawn


def test_mp4_muxes_the_music(rng, tmp_path):
    import subprocess

    import imageio_ffmpeg
    import soundfile as sf

    sr = 22050
    sf.write(tmp_path / "song.wav", (0.2 * np.sin(np.arange(sr * 3) * 0.05)).astype(np.float32), sr)
    pts = rng.normal(size=(12, 23, 3)) * 0.3 + [0, 1, 0]
    out = render_motions(tmp_path / "a.mp4", [_motion(rng)], ["m"], audio_path=tmp_path / "song.wav",
                         audio_offset_s=1.0, points=pts)
    info = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-i", str(out)], capture_output=True, text=True).stderr
    assert "Video: h264" in info and "Audio: aac" in info
    dur = re.search(r"Duration: (\d+):(\d+):([\d.]+)", info)
    assert float(dur.group(3)) == pytest.approx(0.48, abs=0.1)


def test_bad_output_and_empty_input(rng, tmp_path):
    with pytest.raises(MdotError, match=r"\.mp4 or \.gif"):
        render_motions(tmp_path / "a.avi", [_motion(rng)])
    with pytest.raises(MdotError, match="no motions"):
        render_motions(tmp_path / "a.gif", [])


def test_strip_png(rng, tmp_path):
    import imageio.v3 as iio

    out = render_strip(tmp_path / "s.png", [_motion(rng, n=80), _motion(rng, n=60)], ["a", "b"], interval_s=1.0)
    img = iio.imread(out)
    assert img.shape[0] > 100 and img.shape[1] > img.shape[0]


def _parse_bvh(text: str):
    names = re.findall(r"(?:ROOT|JOINT) (\w+)", text)
    offsets = [list(map(float, m.split())) for m in re.findall(r"OFFSET ([-\d. ]+)", text)]
    motion = text.split("MOTION")[1].strip().splitlines()
    n = int(motion[0].split(":")[1])
    dt = float(motion[1].split(":")[1])
    data = np.array([list(map(float, line.split())) for line in motion[2:]])
    return names, offsets, n, dt, data


def test_bvh_round_trip(rng, tmp_path):
    from scipy.spatial.transform import Rotation

    m = _motion(rng, n=7, fps=30.0)
    names, offsets, n, dt, data = _parse_bvh(save_bvh(tmp_path / "a.bvh", m).read_text())
    assert sorted(names) == sorted(JOINT_NAMES) and n == 7 and dt == pytest.approx(1 / 30)
    assert data.shape == (7, 3 + 3 * NUM_JOINTS)
    assert np.allclose(data[:, :3], m.root_translation * 100, atol=1e-3)
    eul = data[:, 3:].reshape(7, NUM_JOINTS, 3)
    for k, name in enumerate(names):
        j = JOINT_NAMES.index(name)
        rot = Rotation.from_euler("ZXY", eul[:, k], degrees=True).as_matrix()
        assert np.allclose(rot, m.rotations[:, j], atol=1e-4), name
        if k:
            assert PARENTS[j] >= 0
    with pytest.raises(MdotError, match=r"\.mp4 or \.gif"):
        render_motions(tmp_path / "x.png", [m])


def test_data_show_command(dance_dataset, tmp_path):
    import imageio.v3 as iio

    from mdot_live.cli import main

    out = tmp_path / "w22.gif"
    assert main(["data", "show", "DANCE_W_22", "--out", str(out), "--data", str(dance_dataset),
                 "--seconds", "0.4", "--fps", "10"]) == 0
    frames = iio.imread(out, index=None)
    assert frames.shape[0] == 4 and frames.shape[2] > frames.shape[1]  # fit beside the points
