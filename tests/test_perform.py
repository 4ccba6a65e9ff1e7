"""The ``mdot demo`` and ``mdot perform`` commands, run end to end on short inputs."""

from __future__ import annotations

import numpy as np

from mdot_live.cli import main
from mdot_live.motion import load_npz


def test_demo_writes_music_and_a_readable_motion(tmp_path):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--duration-s", "4"]) == 0
    assert (out / "demo_music.wav").is_file()
    motion = load_npz(out / "demo_motion.npz")
    assert motion.num_frames == 100 and motion.fps == 25
    assert np.isfinite(motion.rotations).all()
    # the sway must actually move
    assert np.ptp(motion.root_translation[:, 0]) > 0.05
