"""A motion on the canonical SMPL skeleton (DESIGN.md): ``(root_translation[T,3] m,
rotations[T,24,3,3], fps)``. Its file format is :mod:`mdot_live.export.npz`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mdot_live.core.errors import DataError
from mdot_live.core.skeleton import NUM_JOINTS

__all__ = ["Motion", "POSE_ROW"]

POSE_ROW = NUM_JOINTS * 9 + 3
"""float32 values per pose row (a recorder's spill file, process sinks' shared memory): the 24
local rotation matrices, then the root translation."""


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
