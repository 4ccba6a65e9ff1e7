"""Keep a generated dance upright and on its floor, one beat at a time.

The generator integrates residual updates of the root's rotation and height, and it was trained on
2-beat windows that start from real poses, so over a whole song both drift: the pelvis height
random-walks (the figure floated 0.8 m above the floor in a 30 s demo) and about 3 % of the
frames of an earlier model leaned more than 72 degrees from upright, some upside down, where the
data never leans more than 69 (docs/experiments.md). After each
generated beat,
:func:`stabilise_beat`

1. turns each pose that leans further than its style's tilt range (the 99th percentile of the
   training poses' pelvis tilt) back onto that limit, about the level axis it leans over (a
   continuous map: poses inside the range are untouched, so nothing jumps), and
2. moves the beat's mean lowest-foot height a fraction ``grounding`` of the way to the style's
   median (the data's floor is not at y = 0), ramped over the beat's poses;

the generator then goes on from the corrected pose. Rises, falls and leans within the data's range
are left alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mdot_live.core import rotations as R
from mdot_live.core.skeleton import JOINT_INDEX, forward_kinematics

__all__ = ["DEFAULT_GROUNDING", "StylePosture", "foot_height_m", "root_tilt_deg", "stabilise_beat"]

DEFAULT_GROUNDING = 0.25
"""Share of a beat's floor offset corrected per beat (0: off); how it was chosen: docs/experiments.md."""

_FEET = [JOINT_INDEX[n] for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")]
_UP = np.array([0.0, 1.0, 0.0])


@dataclass(frozen=True)
class StylePosture:
    """A style's posture facts from its training poses (checkpoint ``metadata["style_stats"]``)."""

    foot_height_m: float
    root_tilt_max_deg: float


def foot_height_m(rotations: np.ndarray, root_translation: np.ndarray, offsets: np.ndarray | None = None) -> np.ndarray:
    """Height of the lowest ankle or toe joint of poses ``(..., 24, 3, 3)``, ``(..., 3)`` -> ``(...)``."""
    positions, _ = forward_kinematics(rotations, root_translation, offsets)
    return positions[..., _FEET, 1].min(-1)


def root_tilt_deg(root_rotations: np.ndarray) -> np.ndarray:
    """Angle between the pelvis's up axis and the world's up, degrees: ``(..., 3, 3)`` -> ``(...)``."""
    return np.degrees(np.arccos(np.clip(root_rotations[..., 1, 1], -1.0, 1.0)))


def stabilise_beat(rotations: np.ndarray, root_translation: np.ndarray, posture: StylePosture, *,
                   grounding: float = DEFAULT_GROUNDING,
                   offsets: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One beat's poses ``(K, 24, 3, 3)``, ``(K, 3)`` kept upright and near the floor (module docstring).

    Returns new arrays ``(rotations, root_translation)`` (float32) and the joint positions
    ``(K, 24, 3)`` of the returned poses (metres, float64: the beat's one forward kinematics, which
    the scheduler's beat lock reads too); the inputs are not changed.
    """
    rot = np.array(rotations, dtype=np.float64)
    trans = np.array(root_translation, dtype=np.float64)
    k = len(rot)
    ramp = np.arange(1, k + 1, dtype=np.float64) / k
    excess = np.radians(root_tilt_deg(rot[:, 0]) - posture.root_tilt_max_deg)  # (K,)
    over = excess > 0
    if over.any():
        axis = np.cross(rot[over, 0, :, 1], _UP)  # level axes the pelvis's up axis leans over
        norm = np.linalg.norm(axis, axis=-1, keepdims=True)
        axis = np.where(norm > 1e-9, axis / np.maximum(norm, 1e-12), [1.0, 0.0, 0.0])  # upside down: any
        rot[over, 0] = R.axis_angle_to_matrix(axis * excess[over, None]) @ rot[over, 0]
    positions, _ = forward_kinematics(rot, trans, offsets)
    if grounding > 0:
        lowest = positions[..., _FEET, 1].min(-1)
        lift = grounding * (posture.foot_height_m - float(lowest.mean())) * ramp
        trans[:, 1] += lift
        positions[..., 1] += lift[:, None]  # the root moves every joint alike
    return rot.astype(np.float32), trans.astype(np.float32), positions
