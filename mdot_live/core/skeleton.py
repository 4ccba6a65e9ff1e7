"""The SMPL 24-joint tree, the canonical rest skeleton, and batched forward kinematics.

Frame (DESIGN.md): right-handed, y up, metres; the rest pose faces +z and its left is +x.
A motion is ``(root_translation[T,3], rotations[T,24,3,3], fps)`` with local rotations
relative to the parent; joint 0's rotation is the global orientation.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

__all__ = ["CANONICAL_BONE_LENGTHS_M", "JOINT_INDEX", "JOINT_NAMES", "MIRROR", "NUM_JOINTS", "PARENTS", "forward_kinematics", "offsets_from_lengths", "rest_offsets", "template_offsets"]

JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
    "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hand", "right_hand",
)
PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21,
)
NUM_JOINTS = 24
JOINT_INDEX = {name: i for i, name in enumerate(JOINT_NAMES)}

# Left <-> right joint pairs (for mirroring and symmetry checks).
MIRROR: tuple[int, ...] = tuple(
    JOINT_INDEX[n.replace("left_", "@").replace("right_", "left_").replace("@", "right_")]
    for n in JOINT_NAMES
)

# Rest-pose joint positions of the SMPL neutral template (metres, T-pose), used only for the
# bone *directions* of the canonical skeleton; lengths come from CANONICAL_BONE_LENGTHS_M.
_SMPL_TEMPLATE_JOINTS = np.array([
    [0.000, 0.000, 0.000], [0.070, -0.090, -0.005], [-0.070, -0.090, -0.005],
    [0.000, 0.115, -0.025], [0.105, -0.470, 0.000], [-0.105, -0.470, 0.000],
    [0.000, 0.250, -0.005], [0.090, -0.870, -0.045], [-0.090, -0.870, -0.045],
    [0.000, 0.305, 0.005], [0.120, -0.930, 0.075], [-0.120, -0.930, 0.075],
    [0.000, 0.515, -0.035], [0.080, 0.425, -0.020], [-0.080, 0.425, -0.020],
    [0.000, 0.600, 0.015], [0.175, 0.455, -0.040], [-0.175, 0.455, -0.040],
    [0.435, 0.445, -0.070], [-0.435, 0.445, -0.070], [0.690, 0.450, -0.070],
    [-0.690, 0.450, -0.070], [0.775, 0.440, -0.080], [-0.775, 0.440, -0.080],
])


def template_offsets() -> np.ndarray:
    """Offsets ``(24, 3)`` of each joint from its parent in the SMPL template (joint 0: zero)."""
    off = np.zeros((NUM_JOINTS, 3))
    for j in range(1, NUM_JOINTS):
        off[j] = _SMPL_TEMPLATE_JOINTS[j] - _SMPL_TEMPLATE_JOINTS[PARENTS[j]]
    return off


def offsets_from_lengths(bone_lengths_m: np.ndarray) -> np.ndarray:
    """Rest offsets ``(24, 3)``: template directions scaled to ``bone_lengths_m`` ``(24,)``."""
    off = template_offsets()
    norms = np.linalg.norm(off, axis=-1, keepdims=True)
    norms[0] = 1.0
    return off / norms * np.asarray(bone_lengths_m, dtype=np.float64)[:, None]


# Canonical bone lengths (metres, from parent to joint; joint 0 unused): the Tang et al. dataset's
# mean segment lengths over all frames of all 44 sequences of ../shared/dance_dataset (thigh 0.480,
# shin 0.332, ankle->toe 0.174, upper arm 0.295, forearm 0.245, hip width 0.212, shoulder width
# 0.286, hip midpoint->shoulder midpoint 0.452, shoulder midpoint->head markers 0.177), turned into
# bone lengths on the template's directions by training.data.ik.canonical_lengths_from_measurements.
# Recompute with: python -m training.data.ik ../shared/dance_dataset
CANONICAL_BONE_LENGTHS_M: np.ndarray = np.array([
    0.0000, 0.1728, 0.1728, 0.0744, 0.4799, 0.4799, 0.0863, 0.3321, 0.3321, 0.0353, 0.1735, 0.1735,
    0.2124, 0.1195, 0.1195, 0.0980, 0.0829, 0.0829, 0.2952, 0.2952, 0.2453, 0.2453, 0.0829, 0.0829,
])


_REST_OFFSETS = offsets_from_lengths(CANONICAL_BONE_LENGTHS_M)
_REST_OFFSETS.flags.writeable = False


def rest_offsets() -> np.ndarray:
    """The canonical rest skeleton used everywhere (IK, FK, metrics, retargeting): ``(24, 3)``
    (computed once; a fresh copy each call)."""
    return _REST_OFFSETS.copy()


def forward_kinematics(rotations: Any, root_translation: Any | None = None,
                       offsets: Any | None = None) -> tuple[Any, Any]:
    """Global joint positions and orientations from local rotations.

    Parameters
    ----------
    rotations : array or tensor, shape (..., 24, 3, 3)
        Local joint rotations (joint 0: global orientation).
    root_translation : array or tensor, shape (..., 3), optional
        Pelvis position in metres (zero when omitted).
    offsets : array or tensor, shape (24, 3), optional
        Rest offsets from each parent; the canonical skeleton when omitted.

    Returns
    -------
    positions : shape (..., 24, 3), metres
    global_rotations : shape (..., 24, 3, 3)
    """
    is_t = isinstance(rotations, torch.Tensor)
    if offsets is None:
        offsets = rest_offsets()
    if is_t:
        offsets = torch.as_tensor(offsets, dtype=rotations.dtype, device=rotations.device)
    else:
        offsets = np.asarray(offsets, dtype=rotations.dtype)
    glob = [rotations[..., 0, :, :]]
    pos = [rotations[..., 0, :, 0] * 0.0 if root_translation is None else root_translation]
    for j in range(1, NUM_JOINTS):
        p = PARENTS[j]
        glob.append(glob[p] @ rotations[..., j, :, :])
        pos.append(pos[p] + (glob[p] @ offsets[j][:, None])[..., 0])
    stack = torch.stack if is_t else np.stack
    return stack(pos, -2), stack(glob, -3)
