"""Inverse kinematics: the Tang et al. 23 points -> SMPL local rotations on the canonical skeleton.

The 23 points (verified on the data, docs/data.md): two head markers 0, 1; waist 2 (about 16 cm
above the hip line); chain A = shoulder 3, elbow 4, forearm 5, wrist 6, hand 22 (4.7 cm from the
wrist, off the forearm axis), hip 7, knee 8, ankle 9, heel 10, toe 11; chain B = shoulder 12,
elbow 13, forearm 21 (12 cm below the elbow), forearm 14 (off the forearm axis), wrist 15, hip 16,
knee 17, ankle 18, heel 19, toe 20. Toe and heel are told apart by the knees, which point towards
11 and 20 (and the heel lies closer to the ankle). Which chain is the left one is decided per
sequence from the geometry (:func:`detect_sides`): with ``forward`` = heel -> toe and y up, the
body's left is ``up x forward``.

Method (all frames at once, numpy). Global orientations come from pairs of observed vectors: a
primary one that the bone matches exactly and a secondary one that fixes the twist,
``G = B(obs) B(rest)^T`` with ``B(d, s) = [d, s_perp, d x s_perp]``:

- pelvis: hip line (primary), waist point above the hip midpoint (secondary);
- spine3 (chest): shoulder line, mid-shoulder above the waist, then turned until the fit's trunk
  (hip midpoint -> shoulder midpoint) points like the observed one; spine1, spine2, spine3 share
  the pelvis -> chest rotation equally (a third of its axis-angle each); the collars take the
  smallest rotation pointing their bone at the observed shoulders;
- hips/knees: thigh/shin (primary), knee hinge axis ``thigh x shin`` (secondary);
- shoulders/elbows: upper arm/forearm, elbow hinge axis ``upper x forearm``; for both, the
  axis's sense is kept continuous in time, and where the joint is nearly straight the axis is
  interpolated (in the pelvis or chest frame) from the bent frames around it (:func:`_hinge_axes`);
- ankles: ankle -> toe (primary), foot plane normal ``(toe - ankle) x (heel - ankle)``;
- wrists: a twist about the forearm from the hand point (22, or 14 on chain B) relative to its
  sequence mean;
- neck: the smallest rotation pointing neck -> head at the head markers' midpoint;
- feet, hands, head: rest.

Root translation is the pelvis position in metres, divided by the sequence's scale (performer
size over canonical size, from bone lengths) so the canonical skeleton keeps the performer's
proportions of travel and height.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mdot_live.core import rotations as R
from mdot_live.core.errors import DataError
from mdot_live.core.skeleton import (
    JOINT_INDEX, NUM_JOINTS, PARENTS, forward_kinematics, rest_offsets, template_offsets,
)

__all__ = [
    "IKResult",
    "PointMap",
    "bone_direction_errors_deg",
    "canonical_lengths_from_measurements",
    "detect_sides",
    "fit_points",
    "measure_segments",
    "observed_joints",
    "synthesize_points",
]

J = JOINT_INDEX

# Point indices of the two chains and the midline (see the module docstring).
CHAIN_A = {"shoulder": 3, "elbow": 4, "wrist": 6, "hand": 22, "hip": 7, "knee": 8, "ankle": 9, "heel": 10, "toe": 11}
CHAIN_B = {"shoulder": 12, "elbow": 13, "wrist": 15, "hand": 14, "hip": 16, "knee": 17, "ankle": 18, "heel": 19, "toe": 20}
HEAD = (0, 1)
WAIST = 2

_STRAIGHT_SIN = np.sin(np.radians(15.0))
"""Above this bend (sin of the angle between the segments) a hinge axis is used as it is."""
_LOOSE_SIN = np.sin(np.radians(5.0))
"""Below this bend a hinge axis comes from elsewhere (the foot, other frames; blended in between)."""
WAIST_HEIGHT_M = 0.154
"""Mean distance of the waist point (2) above the hip midpoint over the dataset; in the rest pose
the waist lies this far straight above the hip midpoint (pelvis frame)."""
HEEL_REST_M = np.array([0.0, -0.07, -0.08])
"""Heel point relative to the ankle in the rest pose (ankle frame; 0.106 m, the data's mean
ankle-heel distance is 0.122 m): fixes the neutral foot roll."""
_CHEST_ITERATIONS = 3
"""Corrections of the chest orientation towards the observed trunk direction."""
HAND_REST_DISTANCE_M = 0.05
"""Distance of the hand point from the wrist in :func:`synthesize_points`."""


@dataclass(frozen=True)
class PointMap:
    """Which point index plays which part on each side, after :func:`detect_sides`."""

    left: dict
    right: dict
    left_is_chain_a: bool
    vote: float
    """Fraction of frames whose geometry agreed with the decision."""


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def detect_sides(points: np.ndarray, *, name: str = "sequence", min_vote: float = 0.8) -> PointMap:
    """Decide which chain is the body's left from the geometry, by a vote over frames.

    Facing = heel -> toe of both feet (horizontal); left = up x facing; the chain whose hip lies
    on the left side in most frames is the left chain.

    Raises
    ------
    DataError
        When fewer than ``min_vote`` of the frames agree (the layout is not the expected one).
    """
    p = np.asarray(points, dtype=np.float64)
    fwd = (p[:, CHAIN_A["toe"]] - p[:, CHAIN_A["heel"]]) + (p[:, CHAIN_B["toe"]] - p[:, CHAIN_B["heel"]])
    fwd[:, 1] = 0.0
    left = np.cross(np.array([0.0, 1.0, 0.0]), fwd)
    a_left = ((p[:, CHAIN_A["hip"]] - p[:, CHAIN_B["hip"]]) * left).sum(-1) > 0
    frac_a = float(a_left.mean())
    vote = max(frac_a, 1.0 - frac_a)
    if vote < min_vote:
        raise DataError(f"{name}: cannot tell left from right ({vote:.0%} of frames agree; "
                        f"need {min_vote:.0%}): the 23 points are not in the expected layout")
    a_is_left = frac_a >= 0.5
    return PointMap(left=CHAIN_A if a_is_left else CHAIN_B, right=CHAIN_B if a_is_left else CHAIN_A,
                    left_is_chain_a=a_is_left, vote=vote)


# ----------------------------------------------------------------------------------- lengths

def measure_segments(points: np.ndarray, pmap: PointMap) -> dict[str, np.ndarray]:
    """Per-frame lengths (input units) of the segments the canonical skeleton is sized from.

    Keys: thigh, shin, foot (ankle -> toe), upper_arm, forearm (both sides stacked), hip_width,
    shoulder_width, trunk (hip midpoint -> shoulder midpoint), head (shoulder midpoint -> head
    markers' midpoint).
    """
    p = np.asarray(points, dtype=np.float64)

    def d(a, b):
        return np.linalg.norm(p[:, a] - p[:, b], axis=-1)

    both = lambda a, b: np.concatenate([d(pmap.left[a], pmap.left[b]), d(pmap.right[a], pmap.right[b])])
    mid_hip = 0.5 * (p[:, pmap.left["hip"]] + p[:, pmap.right["hip"]])
    mid_sh = 0.5 * (p[:, pmap.left["shoulder"]] + p[:, pmap.right["shoulder"]])
    head = 0.5 * (p[:, HEAD[0]] + p[:, HEAD[1]])
    return {
        "thigh": both("hip", "knee"), "shin": both("knee", "ankle"), "foot": both("ankle", "toe"),
        "upper_arm": both("shoulder", "elbow"), "forearm": both("elbow", "wrist"),
        "hip_width": d(pmap.left["hip"], pmap.right["hip"]),
        "shoulder_width": d(pmap.left["shoulder"], pmap.right["shoulder"]),
        "trunk": np.linalg.norm(mid_sh - mid_hip, axis=-1),
        "head": np.linalg.norm(head - mid_sh, axis=-1),
    }


def _solve_scale(a: np.ndarray, b: np.ndarray, target: float) -> float:
    """Positive ``k`` with ``|k a + b| = target``."""
    qa, qb, qc = a @ a, 2 * a @ b, b @ b - target ** 2
    return float((-qb + np.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa))


def canonical_lengths_from_measurements(means_m: dict[str, float]) -> np.ndarray:
    """Bone lengths ``(24,)`` in metres whose rest skeleton has the measured segment means.

    Template directions are kept (:func:`mdot_live.core.skeleton.template_offsets`). Limb bones take the
    measured lengths; the pelvis -> hip offsets are scaled to the hip width, collars and shoulder
    offsets to the shoulder width, the three spine bones so the hip midpoint -> shoulder midpoint
    distance is the trunk length, neck and head bones so the shoulder midpoint -> head distance is
    the head length, and hands with the forearm's ratio to the template.
    """
    t = template_offsets()
    tl = np.linalg.norm(t, axis=-1)
    L = tl.copy()
    for j in (J["left_knee"], J["right_knee"]):
        L[j] = means_m["thigh"]
    for j in (J["left_ankle"], J["right_ankle"]):
        L[j] = means_m["shin"]
    for j in (J["left_foot"], J["right_foot"]):
        L[j] = means_m["foot"]
    for j in (J["left_elbow"], J["right_elbow"]):
        L[j] = means_m["upper_arm"]
    for j in (J["left_wrist"], J["right_wrist"]):
        L[j] = means_m["forearm"]
    k_hip = 0.5 * means_m["hip_width"] / abs(t[J["left_hip"], 0])
    L[J["left_hip"]] = L[J["right_hip"]] = k_hip * tl[J["left_hip"]]
    k_sh = 0.5 * means_m["shoulder_width"] / abs(t[J["left_collar"], 0] + t[J["left_shoulder"], 0])
    for j in ("left_collar", "right_collar", "left_shoulder", "right_shoulder"):
        L[J[j]] = k_sh * tl[J[j]]
    spine = t[J["spine1"]] + t[J["spine2"]] + t[J["spine3"]]
    sh_mid = 0.5 * (t[J["left_collar"]] + t[J["left_shoulder"]] + t[J["right_collar"]] + t[J["right_shoulder"]])
    hip_mid = 0.5 * (t[J["left_hip"]] + t[J["right_hip"]])
    k_sp = _solve_scale(spine, k_sh * sh_mid - k_hip * hip_mid, means_m["trunk"])
    for j in ("spine1", "spine2", "spine3"):
        L[J[j]] = k_sp * tl[J[j]]
    neck_head = t[J["neck"]] + t[J["head"]]
    k_hd = _solve_scale(neck_head, -k_sh * sh_mid, means_m["head"])
    L[J["neck"]] = k_hd * tl[J["neck"]]
    L[J["head"]] = k_hd * tl[J["head"]]
    k_hand = means_m["forearm"] / tl[J["left_wrist"]]
    L[J["left_hand"]] = L[J["right_hand"]] = k_hand * tl[J["left_hand"]]
    L[0] = 0.0
    return L


# ----------------------------------------------------------------------------------- fitting

def _basis(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray:
    """Orthonormal frames ``(..., 3, 3)`` whose columns are d, s_perp, d x s_perp."""
    d = _unit(primary)
    s = secondary - (secondary * d).sum(-1, keepdims=True) * d
    s = _unit(s)
    return np.stack([d, s, np.cross(d, s)], axis=-1)


def _two_vector(obs_p, obs_s, rest_p, rest_s) -> np.ndarray:
    """Global rotation taking rest (primary, secondary) to observed (primary exactly)."""
    b_rest = _basis(np.asarray(rest_p, float), np.asarray(rest_s, float))
    return _basis(obs_p, obs_s) @ np.swapaxes(b_rest, -1, -2)


def _fill_unreliable(axis: np.ndarray, reliable: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Unit axes where unreliable rows are interpolated in time between the nearest reliable rows
    (held beyond the first and last); ``fallback`` when no row is reliable."""
    if reliable.all():
        return _unit(axis)
    if not reliable.any():
        return fallback
    idx = np.flatnonzero(reliable)
    t = np.arange(len(axis))
    filled = np.stack([np.interp(t, idx, axis[idx, c]) for c in range(axis.shape[1])], axis=-1)
    return _unit(np.where(reliable[:, None], axis, filled))


def _hinge_axes(bend: np.ndarray, fallback: np.ndarray, *, frame: np.ndarray) -> np.ndarray:
    """Hinge axes of a knee or elbow from ``bend = unit(a) x unit(b)`` of its two segments.

    Where the joint is bent more than 15 deg the bend axis is used (its sense kept continuous over
    the frames bent more than 5 deg, :func:`_continuous_sign`); below 5 deg the axis is interpolated in time, in the body ``frame``
    ``(T, 3, 3)`` (pelvis for legs, chest for arms), from the bent frames around it; in between
    the two are blended. ``fallback`` serves a joint never bent.
    """
    mag = np.linalg.norm(bend, axis=-1)
    reliable = mag > _STRAIGHT_SIN
    b = np.einsum("tji,tj->ti", frame, _continuous_sign(bend, mag > _LOOSE_SIN))  # into the body frame
    filled = _fill_unreliable(_unit(b), reliable, np.einsum("tji,tj->ti", frame, fallback))
    w = np.clip((mag - _LOOSE_SIN) / (_STRAIGHT_SIN - _LOOSE_SIN), 0.0, 1.0)[:, None]
    return np.einsum("tij,tj->ti", frame, _unit(w * _unit(b) + (1.0 - w) * filled))


def _continuous_sign(axis: np.ndarray, reliable: np.ndarray, max_gap: int = 3) -> np.ndarray:
    """Flip hinge axes that reverse between reliable frames at most ``max_gap`` frames apart.

    An elbow axis that turns over between two nearby frames is the arm passing through straight
    into (noisy) hyperextension, not a half-turn of the upper arm; longer gaps are trusted as they
    are. Runs whose sense disagrees with most of their frames' own axes are turned back.
    """
    idx = np.flatnonzero(reliable)
    if idx.size < 2:
        return axis
    flip = np.zeros(len(axis), dtype=bool)
    run_start = 0
    out = axis.copy()
    runs = []
    for k in range(1, idx.size):
        a, b = idx[k - 1], idx[k]
        if b - a > max_gap:
            runs.append(idx[run_start:k])
            run_start = k
            continue
        flip[b] = flip[a] ^ ((axis[a] * axis[b]).sum() < 0)
    runs.append(idx[run_start:])
    for run in runs:
        if flip[run].mean() > 0.5:  # the run's first frame was the odd one out
            flip[run] = ~flip[run]
    out[flip] = -axis[flip]
    return out


def _local(glob: np.ndarray, parent_glob: np.ndarray) -> np.ndarray:
    return np.swapaxes(parent_glob, -1, -2) @ glob


def _power(rot: np.ndarray, frac: float) -> np.ndarray:
    return R.axis_angle_to_matrix(R.matrix_to_axis_angle(rot) * frac)


@dataclass
class IKResult:
    """A fit: local rotations ``(T, 24, 3, 3)``, root translation ``(T, 3)`` metres, and checks.

    ``scale`` is the performer's size over the canonical skeleton's (bone-length ratio);
    ``positions_m`` are the FK joint positions of the fit times ``scale`` (in the input's world
    frame, metres), comparable with the observed points.
    """

    rotations: np.ndarray
    root_translation: np.ndarray
    scale: float
    point_map: PointMap
    positions_m: np.ndarray
    bone_errors_deg: dict[str, np.ndarray]
    mpjpe_cm: float

    @property
    def bone_error_mean_deg(self) -> float:
        return float(np.mean([v.mean() for v in self.bone_errors_deg.values()]))

    @property
    def bone_error_max_deg(self) -> float:
        return float(max(v.max() for v in self.bone_errors_deg.values()))


def observed_joints(points_m: np.ndarray, pmap: PointMap) -> dict[int, np.ndarray]:
    """SMPL joint index -> the observed position ``(T, 3)`` standing for it (15 joints)."""
    p = points_m
    out = {}
    for side, m in (("left", pmap.left), ("right", pmap.right)):
        for part, joint in (("hip", "hip"), ("knee", "knee"), ("ankle", "ankle"), ("toe", "foot"),
                            ("shoulder", "shoulder"), ("elbow", "elbow"), ("wrist", "wrist")):
            out[J[f"{side}_{joint}"]] = p[:, m[part]]
    out[J["head"]] = 0.5 * (p[:, HEAD[0]] + p[:, HEAD[1]])
    return out


# Observed bones: (name, joint a, joint b) compared as directions a -> b.
_BONES = []
for _s in ("left", "right"):
    _BONES += [(f"{_s}_thigh", J[f"{_s}_hip"], J[f"{_s}_knee"]), (f"{_s}_shin", J[f"{_s}_knee"], J[f"{_s}_ankle"]),
               (f"{_s}_foot", J[f"{_s}_ankle"], J[f"{_s}_foot"]),
               (f"{_s}_upper_arm", J[f"{_s}_shoulder"], J[f"{_s}_elbow"]),
               (f"{_s}_forearm", J[f"{_s}_elbow"], J[f"{_s}_wrist"])]
_BONES += [("hip_line", J["right_hip"], J["left_hip"]), ("shoulder_line", J["right_shoulder"], J["left_shoulder"])]


def bone_direction_errors_deg(fk_positions: np.ndarray, observed: dict[int, np.ndarray]) -> dict[str, np.ndarray]:
    """Angle (degrees, per frame) between each observed bone and the same bone of the fit.

    The bones are the limb segments (thigh, shin, foot, upper arm, forearm, both sides), the hip
    line, the shoulder line, the trunk (hip midpoint -> shoulder midpoint) and the head (shoulder
    midpoint -> head).
    """
    out = {}

    def ang(u, v):
        c = (_unit(u) * _unit(v)).sum(-1)
        return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))

    for name, a, b in _BONES:
        out[name] = ang(fk_positions[:, b] - fk_positions[:, a], observed[b] - observed[a])
    mid = lambda src, a, b: 0.5 * (src[a] + src[b])
    fk = {j: fk_positions[:, j] for j in range(NUM_JOINTS)}
    hip_o, hip_f = mid(observed, J["left_hip"], J["right_hip"]), mid(fk, J["left_hip"], J["right_hip"])
    sh_o = mid(observed, J["left_shoulder"], J["right_shoulder"])
    sh_f = mid(fk, J["left_shoulder"], J["right_shoulder"])
    out["trunk"] = ang(sh_f - hip_f, sh_o - hip_o)
    out["head"] = ang(fk[J["head"]] - sh_f, observed[J["head"]] - sh_o)
    return out


def fit_points(points: np.ndarray, *, units_per_m: float = 100.0, name: str = "sequence",
               pmap: PointMap | None = None, offsets: np.ndarray | None = None) -> IKResult:
    """Fit SMPL local rotations on the canonical skeleton to a sequence of 23-point frames.

    Parameters
    ----------
    points : array, shape (T, 23, 3)
        World positions (skeleton + center), y up, in units with ``units_per_m`` per metre
        (centimetres for the Tang et al. files).
    name : str
        Named in errors.
    pmap : PointMap, optional
        Side assignment; decided by :func:`detect_sides` when omitted.
    offsets : array, shape (24, 3), optional
        Rest skeleton; the canonical one when omitted.

    Returns
    -------
    IKResult
    """
    p = np.asarray(points, dtype=np.float64) / units_per_m
    if p.ndim != 3 or p.shape[1:] != (23, 3) or len(p) == 0:
        raise DataError(f"{name}: points must have shape (T, 23, 3) with T > 0, got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise DataError(f"{name}: points hold NaN or infinite values")
    pmap = pmap or detect_sides(p, name=name)
    off = rest_offsets() if offsets is None else np.asarray(offsets, dtype=np.float64)
    rest_pos, _ = forward_kinematics(np.broadcast_to(np.eye(3), (NUM_JOINTS, 3, 3)).copy(), offsets=off)
    T = len(p)
    L, Rt = pmap.left, pmap.right
    P = lambda i: p[:, i]
    G = np.zeros((T, NUM_JOINTS, 3, 3))
    G[:] = np.eye(3)
    ex, ey = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])

    # Pelvis: hip line exact, waist above the hip midpoint.
    hip_l, hip_r = P(L["hip"]), P(Rt["hip"])
    sh_l, sh_r = P(L["shoulder"]), P(Rt["shoulder"])
    mid_hip, mid_sh = 0.5 * (hip_l + hip_r), 0.5 * (sh_l + sh_r)
    waist = P(WAIST)
    head_obs = 0.5 * (P(HEAD[0]) + P(HEAD[1]))
    rest_mid_hip = 0.5 * (rest_pos[J["left_hip"]] + rest_pos[J["right_hip"]])
    rest_mid_sh = 0.5 * (rest_pos[J["left_shoulder"]] + rest_pos[J["right_shoulder"]])
    rest_waist = rest_mid_hip + WAIST_HEIGHT_M * ey
    G[:, 0] = _two_vector(hip_l - hip_r, waist - mid_hip, rest_pos[J["left_hip"]] - rest_pos[J["right_hip"]], ey)

    # Scale (performer / canonical) from the limb bones; root from the hip midpoint.
    obs = observed_joints(p, pmap)
    num = den = 0.0
    for _, a, b in _BONES[:-2]:
        num += np.linalg.norm(obs[b] - obs[a], axis=-1).sum()
        den += len(p) * np.linalg.norm(rest_pos[b] - rest_pos[a])
    scale = num / den
    root = mid_hip / scale - np.einsum("tij,j->ti", G[:, 0], rest_mid_hip)

    # Chest: shoulder line and mid-shoulder above the waist, then turned until the fit's trunk
    # (hip midpoint -> shoulder midpoint) points where the observed one does. The three spine
    # joints share the pelvis -> chest rotation equally. Collars aim their bone at the observed
    # shoulders, the neck at the head markers' midpoint (smallest rotation from the rest bone).
    rot = lambda j, v: np.einsum("tij,tj->ti", G[:, j], np.broadcast_to(v, root.shape))
    g_chest = _two_vector(sh_l - sh_r, mid_sh - waist,
                          rest_pos[J["left_shoulder"]] - rest_pos[J["right_shoulder"]], rest_mid_sh - rest_waist)
    trunk_obs = (mid_sh - mid_hip) / scale
    for it in range(_CHEST_ITERATIONS + 1):
        third = _power(_local(g_chest, G[:, 0]), 1.0 / 3.0)
        G[:, J["spine1"]] = G[:, 0] @ third
        G[:, J["spine2"]] = G[:, J["spine1"]] @ third
        G[:, J["spine3"]] = G[:, J["spine2"]] @ third
        chest_pos = root + rot(0, off[J["spine1"]]) + rot(J["spine1"], off[J["spine2"]]) + rot(J["spine2"], off[J["spine3"]])
        g9 = G[:, J["spine3"]]
        fk_sh = []
        for joint, child, target in (("left_collar", "left_shoulder", sh_l), ("right_collar", "right_shoulder", sh_r),
                                     ("neck", "head", head_obs)):
            base = chest_pos + rot(J["spine3"], off[J[joint]])
            want = np.einsum("tji,tj->ti", g9, target / scale - base)
            G[:, J[joint]] = g9 @ R.rotation_between(np.broadcast_to(_unit(off[J[child]]), want.shape), want)
            fk_sh.append(base + rot(J[joint], off[J[child]]))
        if it == _CHEST_ITERATIONS:
            break
        trunk_fk = 0.5 * (fk_sh[0] + fk_sh[1]) - mid_hip / scale
        g_chest = R.rotation_between(trunk_fk, trunk_obs) @ g_chest
    G[:, J["head"]] = G[:, J["neck"]]

    pelvis_fwd = G[:, 0, :, 2]
    chest_fwd = G[:, J["spine3"], :, 2]
    for side, m in (("left", L), ("right", Rt)):
        # Legs.
        hip, knee, ankle, toe, heel = P(m["hip"]), P(m["knee"]), P(m["ankle"]), P(m["toe"]), P(m["heel"])
        thigh, shin, foot = knee - hip, ankle - knee, toe - ankle
        bend = np.cross(_unit(thigh), _unit(shin))
        along = np.cross(_unit(foot), _unit(thigh))
        along = np.where((np.linalg.norm(along, axis=-1) > 0.2)[:, None], along, np.cross(pelvis_fwd, _unit(thigh)))
        hinge = _hinge_axes(bend, _unit(along), frame=G[:, 0])
        jh, jk, ja, jf = J[f"{side}_hip"], J[f"{side}_knee"], J[f"{side}_ankle"], J[f"{side}_foot"]
        G[:, jh] = _two_vector(thigh, hinge, off[jk], ex)
        G[:, jk] = _two_vector(shin, hinge, off[ja], ex)
        foot_normal = np.cross(foot, heel - ankle)
        G[:, ja] = _two_vector(foot, foot_normal, off[jf], np.cross(off[jf], HEEL_REST_M))
        G[:, jf] = G[:, ja]
        # Arms.
        sh, el, wr, hand = P(m["shoulder"]), P(m["elbow"]), P(m["wrist"]), P(m["hand"])
        upper, fore = el - sh, wr - el
        rest_hinge = -ey if side == "left" else ey
        bend = _hinge_axes(np.cross(_unit(upper), _unit(fore)), _unit(np.cross(_unit(upper), chest_fwd)),
                           frame=G[:, J["spine3"]])
        js, je, jw, jhd = J[f"{side}_shoulder"], J[f"{side}_elbow"], J[f"{side}_wrist"], J[f"{side}_hand"]
        G[:, js] = _two_vector(upper, bend, off[je], rest_hinge)
        G[:, je] = _two_vector(fore, bend, off[jw], rest_hinge)
        # Wrist twist about the forearm from the hand point, relative to its sequence mean.
        axis_rest = _unit(off[jw])
        v = np.einsum("tji,tj->ti", G[:, je], hand - wr)  # in the elbow frame
        ref = _unit(rest_hinge - (rest_hinge @ axis_rest) * axis_rest)
        ref2 = np.cross(axis_rest, ref)
        phi = np.arctan2(v @ ref2, v @ ref)
        phi0 = np.arctan2(np.sin(phi).mean(), np.cos(phi).mean())
        twist = np.angle(np.exp(1j * (phi - phi0)))
        G[:, jw] = G[:, je] @ R.axis_angle_to_matrix(axis_rest[None] * twist[:, None])
        G[:, jhd] = G[:, jw]

    local = np.empty_like(G)
    local[:, 0] = G[:, 0]
    for j in range(1, NUM_JOINTS):
        local[:, j] = _local(G[:, j], G[:, PARENTS[j]])
    pos, _ = forward_kinematics(local, root, offsets=off)
    pos_m = pos * scale
    errs = bone_direction_errors_deg(pos_m, obs)
    mpjpe = float(np.mean([np.linalg.norm(pos_m[:, j] - o, axis=-1).mean() for j, o in obs.items()]) * 100.0)
    return IKResult(rotations=local.astype(np.float32), root_translation=root.astype(np.float32), scale=float(scale),
                    point_map=pmap, positions_m=pos_m, bone_errors_deg=errs, mpjpe_cm=mpjpe)


def synthesize_points(rotations: np.ndarray, root_translation: np.ndarray, *, offsets: np.ndarray | None = None,
                      left_is_chain_a: bool = False, units_per_m: float = 100.0) -> np.ndarray:
    """The 23-point layout of a pose sequence on the skeleton (the forward model of the IK).

    Joints give the hips, knees, ankles, toes (foot joints), shoulders, elbows, wrists and the head
    (midpoint of markers 0 and 1, 5 cm either side); the heel is :data:`HEEL_REST_M` in the ankle
    frame, the waist :data:`WAIST_HEIGHT_M` above the hip midpoint in the pelvis frame, the hand
    point 5 cm from the wrist across the forearm, the forearm points halfway down the forearm.

    Returns
    -------
    points : array, shape (T, 23, 3), in units with ``units_per_m`` per metre
    """
    off = rest_offsets() if offsets is None else np.asarray(offsets, dtype=np.float64)
    pos, glob = forward_kinematics(np.asarray(rotations, np.float64), np.asarray(root_translation, np.float64),
                                   offsets=off)
    T = len(pos)
    p = np.zeros((T, 23, 3))
    rot = lambda j, v: np.einsum("tij,j->ti", glob[:, j], np.asarray(v, float))
    left, right = (CHAIN_A, CHAIN_B) if left_is_chain_a else (CHAIN_B, CHAIN_A)
    for side, m in (("left", left), ("right", right)):
        for part, joint in (("hip", "hip"), ("knee", "knee"), ("ankle", "ankle"), ("toe", "foot"),
                            ("shoulder", "shoulder"), ("elbow", "elbow"), ("wrist", "wrist")):
            p[:, m[part]] = pos[:, J[f"{side}_{joint}"]]
        p[:, m["heel"]] = pos[:, J[f"{side}_ankle"]] + rot(J[f"{side}_ankle"], HEEL_REST_M)
        axis = _unit(off[J[f"{side}_wrist"]])
        hinge = np.array([0.0, -1.0, 0.0]) if side == "left" else np.array([0.0, 1.0, 0.0])
        ref = _unit(hinge - (hinge @ axis) * axis)
        p[:, m["hand"]] = pos[:, J[f"{side}_wrist"]] + rot(J[f"{side}_wrist"], HAND_REST_DISTANCE_M * ref)
        forearm = 5 if m is CHAIN_A else 21
        p[:, forearm] = 0.5 * (pos[:, J[f"{side}_elbow"]] + pos[:, J[f"{side}_wrist"]])
    mid_hip = 0.5 * (pos[:, J["left_hip"]] + pos[:, J["right_hip"]])
    p[:, WAIST] = mid_hip + rot(0, [0.0, WAIST_HEIGHT_M, 0.0])
    p[:, HEAD[0]] = pos[:, J["head"]] + rot(J["head"], [0.05, 0.0, 0.0])
    p[:, HEAD[1]] = pos[:, J["head"]] - rot(J["head"], [0.05, 0.0, 0.0])
    return p * units_per_m


def main(argv: list[str] | None = None) -> int:
    """``python -m training.data.ik DATA_DIR``: print the dataset's mean segment lengths and the bone
    lengths they give (the provenance of :data:`mdot_live.core.skeleton.CANONICAL_BONE_LENGTHS_M`)."""
    import argparse
    from pathlib import Path

    from training.data.dataset import list_sequences, load_sequence

    parser = argparse.ArgumentParser(
        prog="python -m training.data.ik",
        description="Mean segment lengths of the Tang et al. dataset and the canonical bone lengths they give.")
    parser.add_argument("data", type=Path, help="dataset folder holding the DANCE_<S>_<n> folders")
    args = parser.parse_args(argv)
    sums: dict[str, float] = {}
    counts: dict[str, int] = {}
    for folder in list_sequences(args.data):
        seq = load_sequence(folder)
        seg = measure_segments(seq.points_cm / 100.0, detect_sides(seq.points_cm, name=seq.name))
        for k, v in seg.items():
            sums[k] = sums.get(k, 0.0) + float(v.sum())
            counts[k] = counts.get(k, 0) + v.size
    means = {k: sums[k] / counts[k] for k in sums}
    print("segment means (m):", {k: round(v, 4) for k, v in means.items()})
    lengths = canonical_lengths_from_measurements(means)
    print("CANONICAL_BONE_LENGTHS_M = np.array([" + ", ".join(f"{x:.4f}" for x in lengths) + "])")
    return 0


if __name__ == "__main__":
    from mdot_live.core.entry import run_tool

    raise SystemExit(run_tool(main, "python -m training.data.ik"))
