"""Motion container and its AIST++ .npz file."""

from __future__ import annotations

import numpy as np
import pytest

from mdot_live.core import rotations as R
from mdot_live.core.errors import DataError
from mdot_live.core.motion import Motion
from mdot_live.export.npz import load_npz, save_npz


def test_npz_round_trip(tmp_path, rng):
    rot = R.axis_angle_to_matrix(rng.normal(size=(12, 24, 3)))
    m = Motion(rot, rng.normal(size=(12, 3)), 25.0)
    path = save_npz(tmp_path / "m.npz", m)
    with np.load(path) as raw:
        assert raw["smpl_poses"].shape == (12, 72) and raw["smpl_trans"].shape == (12, 3)
    back = load_npz(path)
    assert back.fps == 25.0
    assert np.allclose(back.rotations, m.rotations, atol=1e-5)
    assert np.allclose(back.root_translation, m.root_translation)


def test_bad_files_name_the_file(tmp_path):
    with pytest.raises(DataError, match="no such motion file"):
        load_npz(tmp_path / "absent.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(DataError, match="bad.npz: not an .npz file"):
        load_npz(bad)
    import zipfile

    with zipfile.ZipFile(tmp_path / "cut.npz", "w") as z:    # a zip whose member is no .npy
        z.writestr("smpl_poses.npy", b"\x93NUMPY garbage")
    with pytest.raises(DataError, match="cut.npz: not a readable .npz file"):
        load_npz(tmp_path / "cut.npz")
    np.savez(tmp_path / "k.npz", smpl_poses=np.zeros((3, 72)))
    with pytest.raises(DataError, match="smpl_trans"):
        load_npz(tmp_path / "k.npz")
    np.savez(tmp_path / "s.npz", smpl_poses=np.zeros((3, 70)), smpl_trans=np.zeros((3, 3)))
    with pytest.raises(DataError, match=r"\(T, 72\)"):
        load_npz(tmp_path / "s.npz")
