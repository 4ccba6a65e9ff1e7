"""The AIST++-style ``.npz`` file of a :class:`~mdot_live.core.motion.Motion` (DESIGN.md):
``smpl_poses[T,72]`` (axis-angle, radians), ``smpl_trans[T,3]`` (metres) and ``fps``, and any
extra keys the writer adds (``mdot perform``'s recording: docs/live.md)."""

from __future__ import annotations

import zipfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from mdot_live.core import rotations as R
from mdot_live.core.errors import DataError
from mdot_live.core.motion import Motion
from mdot_live.core.skeleton import NUM_JOINTS

__all__ = ["load_npz", "motion_from_aist", "read_npz", "save_npz"]


_MOTION_KEYS = ("smpl_poses", "smpl_trans", "fps")


def save_npz(path: str | Path, motion: Motion, extra: Mapping[str, object] | None = None) -> Path:
    """Write ``motion`` as an AIST++-style ``.npz`` (``smpl_poses``, ``smpl_trans``, ``fps``).

    ``extra``: more arrays to keep beside them (strings and numbers become 0-d arrays, read back
    without pickles); AIST++ readers ignore keys they do not know. A name of the motion keys is a
    ``DataError``.
    """
    path = Path(path)
    extra = dict(extra or {})
    clash = sorted(set(extra) & set(_MOTION_KEYS))
    if clash:
        raise DataError(f"{path}: extra key(s) {', '.join(clash)} would replace the motion's own")
    arrays = {k: np.asarray(v) for k, v in extra.items()}
    odd = sorted(k for k, v in arrays.items() if v.dtype.hasobject)
    if odd:
        raise DataError(f"{path}: extra key(s) {', '.join(odd)} are not plain arrays (they would need pickles)")
    path.parent.mkdir(parents=True, exist_ok=True)
    poses = R.matrix_to_axis_angle(motion.rotations.astype(np.float64)).reshape(motion.num_frames, NUM_JOINTS * 3)
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "wb") as fh:
        np.savez(fh, smpl_poses=poses.astype(np.float32), smpl_trans=motion.root_translation,
                 fps=np.float32(motion.fps), **arrays)
    tmp.replace(path)  # atomic: a crash never leaves a half-written recording under the real name
    return path


def read_npz(path: str | Path, what: str = "motion") -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` file (no pickles); ``DataError`` naming the file when it is
    missing, not a zip archive, or damaged. ``what`` names the file's role in the messages."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such {what} file")
    if not zipfile.is_zipfile(path):
        raise DataError(f"{path}: not an .npz file (not a zip archive)")
    try:
        with np.load(path) as data:
            return {k: np.asarray(data[k]) for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise DataError(f"{path}: not a readable .npz file ({exc})") from exc


def load_npz(path: str | Path) -> Motion:
    """Read an AIST++-style ``.npz``; a missing file or key or a wrong shape raises ``DataError``."""
    return motion_from_aist(read_npz(path), path)


def motion_from_aist(data: dict[str, np.ndarray], path: str | Path) -> Motion:
    """The :class:`Motion` of the arrays of an AIST++-style ``.npz`` read from ``path`` (named in
    errors): a missing key, a wrong shape or a NaN raises ``DataError``."""
    path = Path(path)
    missing = [k for k in ("smpl_poses", "smpl_trans") if k not in data]
    if missing:
        raise DataError(f"{path}: missing key(s) {', '.join(missing)} (expected AIST++ keys)")
    poses = data["smpl_poses"].astype(np.float64)
    trans = data["smpl_trans"].astype(np.float64)
    fps = float(data["fps"]) if "fps" in data else 60.0  # AIST++ motions are 60 fps
    if poses.ndim != 2 or poses.shape[1] != NUM_JOINTS * 3:
        raise DataError(f"{path}: smpl_poses must have shape (T, 72), got {poses.shape}")
    if not (np.isfinite(poses).all() and np.isfinite(trans).all()):
        raise DataError(f"{path}: contains NaN or infinite values")
    rot = R.axis_angle_to_matrix(poses.reshape(-1, NUM_JOINTS, 3))
    try:
        return Motion(rot, trans, fps, meta={"source": str(path)})
    except DataError as exc:
        raise DataError(f"{path}: {exc}") from exc
