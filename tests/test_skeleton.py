"""The SMPL tree and forward kinematics."""

from __future__ import annotations

import numpy as np
import torch

from mdot_live.core import rotations as R
from mdot_live.core import skeleton as S


def test_tree_is_smpl():
    assert len(S.JOINT_NAMES) == len(S.PARENTS) == 24
    assert all(p < j for j, p in enumerate(S.PARENTS) if j)
    assert S.JOINT_NAMES[S.MIRROR[S.JOINT_INDEX["left_wrist"]]] == "right_wrist"
    assert S.MIRROR[S.JOINT_INDEX["spine2"]] == S.JOINT_INDEX["spine2"]


def test_rest_skeleton_faces_plus_z_left_is_plus_x():
    pos, _ = S.forward_kinematics(np.broadcast_to(np.eye(3), (24, 3, 3)).copy())
    assert pos[S.JOINT_INDEX["left_hip"], 0] > 0 > pos[S.JOINT_INDEX["right_hip"], 0]
    assert pos[S.JOINT_INDEX["head"], 1] > pos[0, 1] > pos[S.JOINT_INDEX["left_ankle"], 1]
    assert pos[S.JOINT_INDEX["left_foot"], 2] > pos[S.JOINT_INDEX["left_ankle"], 2]  # toes forward


def test_fk_preserves_bone_lengths_and_matches_torch(rng):
    rot = R.axis_angle_to_matrix(rng.normal(size=(5, 24, 3)))
    trans = rng.normal(size=(5, 3))
    pos, glob = S.forward_kinematics(rot, trans)
    lengths = np.linalg.norm(pos[:, 1:] - pos[:, list(S.PARENTS[1:])], axis=-1)
    assert np.allclose(lengths, S.CANONICAL_BONE_LENGTHS_M[1:], atol=1e-12)
    assert np.allclose(pos[:, 0], trans)
    pos_t, glob_t = S.forward_kinematics(torch.tensor(rot), torch.tensor(trans))
    assert np.allclose(pos_t.numpy(), pos) and np.allclose(glob_t.numpy(), glob)


def test_fk_root_rotation_turns_whole_body():
    yaw = R.axis_angle_to_matrix(np.array([0.0, np.pi, 0.0]))
    rot = np.broadcast_to(np.eye(3), (24, 3, 3)).copy()
    rot[0] = yaw
    pos, _ = S.forward_kinematics(rot)
    rest, _ = S.forward_kinematics(np.broadcast_to(np.eye(3), (24, 3, 3)).copy())
    assert np.allclose(pos, (yaw @ rest[..., None])[..., 0])
