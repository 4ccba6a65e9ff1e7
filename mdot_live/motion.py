"""A motion on the canonical SMPL skeleton, and its AIST++-style ``.npz`` file.

DESIGN.md: ``(root_translation[T,3] m, rotations[T,24,3,3], fps)``; the file holds
``smpl_poses[T,72]`` (axis-angle, radians), ``smpl_trans[T,3]`` (metres) and ``fps``.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mdot_live import rotations as R
from mdot_live.errors import DataError
from mdot_live.skeleton import NUM_JOINTS


@dataclass
class Motion:
    """Local joint rotations ``(T, 24, 3, 3)``, root translation ``(T, 3)`` in metres, frame rate."""

    rotations: np.ndarray
    root_translation: np.ndarray
    fps: float
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.rotations = np.asarray(self.rotations, dtype=np.float32)
        self.root_translation = np.asarray(self.root_translation, dtype=np.float32)
        t = self.rotations.shape[0]
        if self.rotations.shape != (t, NUM_JOINTS, 3, 3):
            raise DataError(f"motion rotations must have shape (T, 24, 3, 3), got {self.rotations.shape}")
        if self.root_translation.shape != (t, 3):
            raise DataError(f"motion root translation must have shape ({t}, 3), got {self.root_translation.shape}")
        if not self.fps > 0:
            raise DataError(f"motion fps must be positive, got {self.fps}")

    @property
    def num_frames(self) -> int:
        return self.rotations.shape[0]

    @property
    def duration_s(self) -> float:
        return self.num_frames / self.fps


def save_npz(path: str | Path, motion: Motion) -> Path:
    """Write ``motion`` as an AIST++-style ``.npz`` (``smpl_poses``, ``smpl_trans``, ``fps``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    poses = R.matrix_to_axis_angle(motion.rotations.astype(np.float64)).reshape(motion.num_frames, NUM_JOINTS * 3)
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "wb") as fh:
        np.savez(fh, smpl_poses=poses.astype(np.float32), smpl_trans=motion.root_translation,
                 fps=np.float32(motion.fps))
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
