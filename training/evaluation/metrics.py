"""Dance evaluation metrics: the paper's (section 5) and the field's standard ones.

Every metric works on global joint positions ``(T, 24, 3)`` in metres (y up) at a known frame
rate, obtained from a :class:`~mdot_live.core.motion.Motion` by :func:`joint_positions` (forward
kinematics on the canonical skeleton, root translation included). Times are in seconds.

- Beat matching (paper 5.6): a dance beat is a local minimum of the mean joint speed; it matches a
  music beat when the two lie within +-2 frames at 25 fps (+-0.08 s); the ratio is matched dance
  beats over all dance beats. :func:`beat_matching_chance` scores the same dance beats against the
  music beats moved by a random fraction of their interval, the level a dance with no relation to
  the music gets.
- Beat Align Score (AIST++/FACT, Bailando form): ``mean_i exp(-min_j (t_i - b_j)^2 / (2 sigma^2))``
  over dance beats ``t_i`` (minima of the Gaussian-smoothed speed), sigma = 0.05 s (3 frames at
  60 fps, 1.25 frames at 25 fps).
- Frechet distance (paper eq. 11, with the squared mean term of Heusel et al.) on any features;
  kinetic (:func:`kinetic_features`) and geometric (:func:`geometric_features`) features for
  FID_k and FID_g, standardised by the reference set (:func:`standardize`).
- Diversity / multimodality: :func:`mean_pairwise_distance` of feature vectors.
- Physical plausibility: foot skating, EDGE's PFC, per-joint speed and acceleration percentiles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg
from scipy.ndimage import gaussian_filter1d, minimum_filter1d
from scipy.signal import argrelextrema

from mdot_live.core import rotations as R
from mdot_live.core.errors import DataError
from mdot_live.core.motion import Motion
from mdot_live.core.skeleton import JOINT_INDEX, forward_kinematics

__all__ = [
    "BEAT_ALIGN_SIGMA_S",
    "BEAT_TOLERANCE_S",
    "EVAL_FPS",
    "BeatMatch",
    "FootSkating",
    "beat_align_score",
    "beat_matching",
    "beat_matching_chance",
    "dance_beats",
    "foot_skating",
    "frechet_distance",
    "geometric_features",
    "joint_positions",
    "kinetic_features",
    "mean_joint_speed",
    "mean_pairwise_distance",
    "nearest_distance",
    "pfc_score",
    "resample_motion",
    "speed_accel_percentiles",
    "standardize",
]

EVAL_FPS = 25.0
"""Frame rate every metric is computed at (the dataset's rate; the paper's +-2 frames are at it)."""
BEAT_TOLERANCE_S = 2.0 / EVAL_FPS
"""Paper 5.6: a dance beat matches a music beat within +-2 frames at 25 fps = +-0.08 s."""
BEAT_ALIGN_SIGMA_S = 3.0 / 60.0
"""Beat Align Score sigma: 3 frames at AIST++'s 60 fps = 0.05 s = 1.25 frames at 25 fps."""
BEAT_ALIGN_SMOOTH_S = 5.0 / 60.0
"""Gaussian smoothing of the speed curve before the Beat Align Score's minima (5 frames at 60 fps)."""

UP = 1
FLAT = (0, 2)
LEFT_FOOT = (JOINT_INDEX["left_ankle"], JOINT_INDEX["left_foot"])
RIGHT_FOOT = (JOINT_INDEX["right_ankle"], JOINT_INDEX["right_foot"])


# --------------------------------------------------------------------------- motion helpers

def resample_motion(motion: Motion, fps: float = EVAL_FPS) -> Motion:
    """The same motion at ``fps`` (slerp for rotations, linear for translation), same duration.

    A motion already at ``fps`` is returned unchanged.
    """
    if abs(motion.fps - fps) < 1e-6:
        return motion
    t = motion.num_frames
    n_out = max(int(np.floor((t - 1) * fps / motion.fps)) + 1, 1)
    src = np.arange(n_out) * motion.fps / fps
    i0 = np.clip(np.floor(src).astype(int), 0, t - 1)
    i1 = np.clip(i0 + 1, 0, t - 1)
    w = (src - i0).astype(np.float64)
    rot = R.slerp_matrix(motion.rotations[i0].astype(np.float64), motion.rotations[i1].astype(np.float64),
                         np.broadcast_to(w[:, None], (n_out, motion.rotations.shape[1])).copy())
    trans = motion.root_translation[i0] * (1 - w[:, None]) + motion.root_translation[i1] * w[:, None]
    return Motion(rot.astype(np.float32), trans.astype(np.float32), fps, meta=dict(motion.meta))


def joint_positions(motion: Motion, fps: float = EVAL_FPS) -> np.ndarray:
    """Global joint positions ``(T, 24, 3)`` in metres at ``fps`` (FK on the canonical skeleton)."""
    m = resample_motion(motion, fps)
    pos, _ = forward_kinematics(m.rotations.astype(np.float64), m.root_translation.astype(np.float64))
    return pos


def _check_positions(positions: np.ndarray, min_frames: int = 3) -> np.ndarray:
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 3 or positions.shape[-1] != 3:
        raise DataError(f"joint positions must have shape (T, J, 3), got {positions.shape}")
    if positions.shape[0] < min_frames:
        raise DataError(f"motion too short for this metric: {positions.shape[0]} frames, need {min_frames}")
    return positions


def _velocity(positions: np.ndarray, fps: float) -> np.ndarray:
    """Central-difference joint velocities ``(T, J, 3)`` in m/s, stamped at each frame's time."""
    return np.gradient(positions, 1.0 / fps, axis=0)


# --------------------------------------------------------------------------- beats

def mean_joint_speed(positions: np.ndarray, fps: float = EVAL_FPS) -> np.ndarray:
    """Mean over joints of the joint speed ``(T,)`` in m/s (central differences, frame times)."""
    positions = _check_positions(positions)
    return np.linalg.norm(_velocity(positions, fps), axis=-1).mean(axis=1)


def dance_beats(positions: np.ndarray, fps: float = EVAL_FPS, *, smooth_s: float = 0.0) -> np.ndarray:
    """Dance beats: times (s) of the strict local minima of the mean joint speed.

    Parameters
    ----------
    positions : array, shape (T, J, 3)
        Global joint positions in metres at ``fps``.
    fps : float
        Frame rate; frame ``t`` is at ``t / fps`` seconds.
    smooth_s : float
        Standard deviation (seconds) of a Gaussian smoothing of the speed curve before the minima
        are taken; 0 (the paper's definition, section 5.6) takes them on the raw curve.
    """
    speed = mean_joint_speed(positions, fps)
    if smooth_s > 0:
        speed = gaussian_filter1d(speed, smooth_s * fps, mode="nearest")
    frames = argrelextrema(speed, np.less)[0]
    return frames / fps


@dataclass(frozen=True)
class BeatMatch:
    """Matched dance beats over all dance beats (paper 5.6); ``ratio`` is nan with no dance beat."""

    matched: float
    total: int

    @property
    def ratio(self) -> float:
        return self.matched / self.total if self.total else float("nan")

    def __add__(self, other: "BeatMatch") -> "BeatMatch":
        return BeatMatch(self.matched + other.matched, self.total + other.total)


def nearest_distance(times_s: np.ndarray, reference_s: np.ndarray) -> np.ndarray:
    """Distance (s) from each of ``times_s`` (any shape) to the nearest of ``reference_s`` (any
    order; inf if there is none): the beat distance of :func:`beat_matching`, the Beat Align
    Score and the re-timing's accent rewards (:func:`training.data.retime.fit_warp`)."""
    times_s = np.asarray(times_s, dtype=np.float64)
    ref = np.sort(np.asarray(reference_s, dtype=np.float64))
    if ref.size == 0:
        return np.full(times_s.shape, np.inf)
    idx = np.searchsorted(ref, times_s)
    lo = ref[np.clip(idx - 1, 0, ref.size - 1)]
    hi = ref[np.clip(idx, 0, ref.size - 1)]
    return np.minimum(np.abs(times_s - lo), np.abs(times_s - hi))


def beat_matching(dance_beats_s: np.ndarray, music_beats_s: np.ndarray, *,
                  tolerance_s: float = BEAT_TOLERANCE_S) -> BeatMatch:
    """Paper 5.6: dance beats within ``tolerance_s`` of a music beat, over all dance beats.

    Parameters
    ----------
    dance_beats_s, music_beats_s : array, shape (n,), (m,)
        Beat times in seconds on the same clock.
    tolerance_s : float
        Half-width of the match window; +-2 frames at 25 fps = 0.08 s by default. A tiny slack
        (1e-9 s) keeps beats exactly 2 frames apart matched despite rounding.
    """
    d = nearest_distance(dance_beats_s, music_beats_s)
    return BeatMatch(float(np.sum(d <= tolerance_s + 1e-9)), int(d.size))


def _shift_beats(music_beats_s: np.ndarray, phase: float) -> np.ndarray:
    """Each beat moved forward by ``phase`` (0..1) of its own inter-beat interval; one beat is
    added before the first and after the last (neighbouring interval) so the shifted grid covers
    the same span."""
    b = np.sort(np.asarray(music_beats_s, dtype=np.float64))
    if b.size < 2:
        raise DataError("chance level needs at least two music beats")
    ext = np.concatenate([[2 * b[0] - b[1]], b, [2 * b[-1] - b[-2]]])
    return ext[:-1] + phase * np.diff(ext)


def beat_matching_chance(dance_beats_s: np.ndarray, music_beats_s: np.ndarray, *,
                         n_phases: int = 20, seed: int = 0,
                         tolerance_s: float = BEAT_TOLERANCE_S) -> BeatMatch:
    """Chance level of :func:`beat_matching`: the same dance beats against shifted music beats.

    The music beats are moved by a random fraction ``phi ~ U(0, 1)`` of their own inter-beat
    interval (``n_phases`` draws, stratified: ``phi_k = (k + u_k) / n_phases``), keeping tempo and
    its changes but destroying the phase; the match counts are averaged over the draws. A dance
    whose beats have no relation to the music scores this level; a beat-locked dance scores about
    ``2 * tolerance / interval`` here.

    Returns
    -------
    BeatMatch
        ``matched`` is the mean matched count over the draws (a float), ``total`` the dance beats.
    """
    rng = np.random.default_rng(seed)
    phases = (np.arange(n_phases) + rng.random(n_phases)) / n_phases
    matched = [beat_matching(dance_beats_s, _shift_beats(music_beats_s, p), tolerance_s=tolerance_s).matched
               for p in phases]
    return BeatMatch(float(np.mean(matched)), int(np.asarray(dance_beats_s).size))


def beat_align_score(dance_beats_s: np.ndarray, music_beats_s: np.ndarray, *,
                     sigma_s: float = BEAT_ALIGN_SIGMA_S) -> float:
    """Beat Align Score (AIST++/FACT, in Bailando's form averaged over dance beats).

    .. math:: BAS = \\frac{1}{|B^d|} \\sum_{t \\in B^d} \\exp\\left(-\\frac{\\min_{b \\in B^m} (t - b)^2}{2 \\sigma^2}\\right)

    with ``B^d`` the dance beats and ``B^m`` the music beats (seconds); ``sigma_s`` = 0.05 s
    (3 frames at 60 fps, 1.25 frames at 25 fps). nan when there is no dance beat. Use dance beats
    from :func:`dance_beats` with ``smooth_s=BEAT_ALIGN_SMOOTH_S`` for the standard form.
    """
    d = nearest_distance(dance_beats_s, music_beats_s)
    if d.size == 0:
        return float("nan")
    return float(np.mean(np.exp(-d ** 2 / (2 * sigma_s ** 2))))


# --------------------------------------------------------------------------- distributions

def frechet_distance(features_a: np.ndarray, features_b: np.ndarray) -> float:
    """Frechet distance between Gaussians fitted to two feature sets (paper eq. 11).

    .. math:: FID = \\|\\mu_a - \\mu_b\\|^2 + \\mathrm{Tr}\\left[\\Sigma_a + \\Sigma_b - 2(\\Sigma_a \\Sigma_b)^{1/2}\\right]

    Eq. 11 as printed omits the square on the mean term; the squared form is Heusel et al.'s
    definition, which the paper cites [13] and every FID implementation uses.
    ``Tr (Sigma_a Sigma_b)^{1/2}`` is computed as the sum of the square roots of the eigenvalues
    of the symmetric ``Sigma_a^{1/2} Sigma_b Sigma_a^{1/2}``, which is exact and stable for
    singular covariances.

    Parameters
    ----------
    features_a, features_b : array, shape (n_a, d), (n_b, d)
        Feature vectors, one row per sample (n >= 2).
    """
    a = np.asarray(features_a, dtype=np.float64)
    b = np.asarray(features_b, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise ValueError(f"feature sets must be (n, d) with the same d, got {a.shape} and {b.shape}")
    if a.shape[0] < 2 or b.shape[0] < 2:
        raise ValueError("each feature set needs at least two samples")
    mu_a, mu_b = a.mean(0), b.mean(0)
    cov_a = np.atleast_2d(np.cov(a, rowvar=False))
    cov_b = np.atleast_2d(np.cov(b, rowvar=False))
    w, v = linalg.eigh(cov_a)
    sqrt_a = (v * np.sqrt(np.clip(w, 0, None))) @ v.T
    m = sqrt_a @ cov_b @ sqrt_a
    tr_sqrt = np.sqrt(np.clip(linalg.eigvalsh((m + m.T) / 2), 0, None)).sum()
    value = float(np.sum((mu_a - mu_b) ** 2) + np.trace(cov_a) + np.trace(cov_b) - 2 * tr_sqrt)
    return max(value, 0.0)


def standardize(reference: np.ndarray, *others: np.ndarray) -> list[np.ndarray]:
    """Standardise every set by the reference set's per-dimension mean and standard deviation.

    Dimensions constant in the reference are only centred. Returns ``[reference, *others]``
    transformed (FID_k / FID_g normalisation: z-scores relative to the real data).
    """
    ref = np.asarray(reference, dtype=np.float64)
    mu = ref.mean(0)
    sd = ref.std(0)
    sd = np.where(sd > 1e-12, sd, 1.0)
    return [(np.asarray(x, dtype=np.float64) - mu) / sd for x in (ref, *others)]


def mean_pairwise_distance(features: np.ndarray) -> float:
    """Mean Euclidean distance over all pairs of rows of ``features`` ``(n, d)`` (n >= 2)."""
    f = np.asarray(features, dtype=np.float64)
    if f.ndim != 2 or f.shape[0] < 2:
        raise ValueError(f"need at least two feature vectors (n, d), got {f.shape}")
    diff = f[:, None, :] - f[None, :, :]
    d = np.sqrt((diff ** 2).sum(-1))
    iu = np.triu_indices(f.shape[0], 1)
    return float(d[iu].mean())


# --------------------------------------------------------------------------- features

def kinetic_features(positions: np.ndarray, fps: float = EVAL_FPS) -> np.ndarray:
    """AIST++-style kinetic features ``(3 * J,)`` of one clip of global joint positions.

    Per joint, in this order: mean horizontal kinetic energy ``mean(0.5 (v_x^2 + v_z^2))``, mean
    vertical kinetic energy ``mean(0.5 v_y^2)`` (unit mass, m^2/s^2), and mean energy expenditure
    proxy ``mean |a|`` (m/s^2), with central-difference velocity and acceleration.
    """
    positions = _check_positions(positions)
    v = _velocity(positions, fps)
    a = np.gradient(v, 1.0 / fps, axis=0)
    ke_h = 0.5 * (v[..., 0] ** 2 + v[..., 2] ** 2).mean(0)
    ke_v = 0.5 * (v[..., 1] ** 2).mean(0)
    ee = np.linalg.norm(a, axis=-1).mean(0)
    return np.stack([ke_h, ke_v, ee], axis=1).reshape(-1)


_J = JOINT_INDEX


def _angle_deg(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Angle at ``b`` between ``a - b`` and ``c - b`` in degrees, per frame."""
    u, w = a - b, c - b
    cos = (u * w).sum(-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(w, axis=-1) + 1e-9)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def _yaw(direction: np.ndarray) -> np.ndarray:
    return np.arctan2(direction[..., 0], direction[..., 2])


GEOMETRIC_FEATURE_NAMES: tuple[str, ...] = (
    "l_hand_front", "r_hand_front", "l_hand_above_shoulder", "r_hand_above_shoulder",
    "l_hand_above_head", "r_hand_above_head", "l_hand_wide", "r_hand_wide",
    "l_elbow_bent", "r_elbow_bent", "l_knee_bent", "r_knee_bent",
    "l_foot_front", "r_foot_front", "l_foot_raised", "r_foot_raised", "feet_apart", "hands_apart",
    "l_hand_crossed", "r_hand_crossed", "lean_forward", "lean_back", "lean_side", "pelvis_low",
    "l_hand_fast", "r_hand_fast", "l_foot_fast", "r_foot_fast", "turning", "head_turned",
    "l_foot_behind", "r_foot_behind",
)


def geometric_features(positions: np.ndarray, fps: float = EVAL_FPS) -> np.ndarray:
    """Geometric features ``(32,)``: the fraction of frames in which each of 32 boolean relations
    holds (in the spirit of Mueller et al. 2005, as AIST++'s FID_g; our own set, named in
    :data:`GEOMETRIC_FEATURE_NAMES`).

    Relations use the body frame of each frame: up = +y, forward = horizontal normal of the hip
    line (left hip minus right hip, crossed with up), and thresholds relative to the canonical
    skeleton (metres, degrees, m/s, deg/s).
    """
    p = _check_positions(positions)
    up = np.array([0.0, 1.0, 0.0])
    hip_line = p[:, _J["left_hip"]] - p[:, _J["right_hip"]]
    hip_line[:, UP] = 0
    left = hip_line / (np.linalg.norm(hip_line, axis=-1, keepdims=True) + 1e-9)
    fwd = np.cross(left, up)  # left (+x) cross up (+y) = +z at rest: the facing direction
    pelvis = p[:, _J["pelvis"]]
    rel = p - pelvis[:, None]
    f = (rel * fwd[:, None]).sum(-1)          # forward coordinate of each joint (m)
    s = (rel * left[:, None]).sum(-1)         # leftward coordinate (m)
    y = p[..., UP]
    v = np.linalg.norm(_velocity(p - pelvis[:, None], fps), axis=-1)  # speed relative to the pelvis
    vg = np.linalg.norm(_velocity(p, fps), axis=-1)
    lh, rh = _J["left_hand"], _J["right_hand"]
    lf, rf = _J["left_foot"], _J["right_foot"]
    la, ra = _J["left_ankle"], _J["right_ankle"]
    spine = p[:, _J["neck"]] - pelvis
    spine = spine / (np.linalg.norm(spine, axis=-1, keepdims=True) + 1e-9)
    lean_f = (spine * fwd).sum(-1)
    lean_s = (spine * left).sum(-1)
    yaw = np.unwrap(_yaw(fwd))
    yaw_rate = np.degrees(np.abs(np.gradient(yaw, 1.0 / fps)))
    shoulder_line = p[:, _J["left_shoulder"]] - p[:, _J["right_shoulder"]]
    shoulder_line[:, UP] = 0
    chest_fwd = np.cross(shoulder_line / (np.linalg.norm(shoulder_line, axis=-1, keepdims=True) + 1e-9), up)
    chest_twist = np.degrees(np.abs(np.angle(np.exp(1j * (_yaw(chest_fwd) - _yaw(fwd))))))
    foot_low = np.minimum(y[:, lf], y[:, rf])
    leg_len = 0.85
    rels = [
        f[:, lh] > 0.25, f[:, rh] > 0.25,
        y[:, lh] > y[:, _J["left_shoulder"]], y[:, rh] > y[:, _J["right_shoulder"]],
        y[:, lh] > y[:, _J["head"]], y[:, rh] > y[:, _J["head"]],
        s[:, lh] > 0.45, -s[:, rh] > 0.45,
        _angle_deg(p[:, _J["left_shoulder"]], p[:, _J["left_elbow"]], p[:, _J["left_wrist"]]) < 110,
        _angle_deg(p[:, _J["right_shoulder"]], p[:, _J["right_elbow"]], p[:, _J["right_wrist"]]) < 110,
        _angle_deg(p[:, _J["left_hip"]], p[:, _J["left_knee"]], p[:, la]) < 155,
        _angle_deg(p[:, _J["right_hip"]], p[:, _J["right_knee"]], p[:, ra]) < 155,
        f[:, la] - f[:, ra] > 0.15, f[:, ra] - f[:, la] > 0.15,
        y[:, lf] - y[:, rf] > 0.05, y[:, rf] - y[:, lf] > 0.05,
        np.linalg.norm(p[:, la] - p[:, ra], axis=-1) > 0.45,
        np.linalg.norm(p[:, lh] - p[:, rh], axis=-1) > 1.0,
        s[:, lh] < -0.05, s[:, rh] > 0.05,
        lean_f > np.sin(np.radians(15)), lean_f < -np.sin(np.radians(10)), np.abs(lean_s) > np.sin(np.radians(10)),
        y[:, _J["pelvis"]] - foot_low < leg_len * 0.9,
        v[:, lh] > 1.5, v[:, rh] > 1.5, vg[:, lf] > 1.5, vg[:, rf] > 1.5,
        yaw_rate > 90.0,
        chest_twist > 25.0,
        f[:, la] < -0.25, f[:, ra] < -0.25,
    ]
    return np.array([np.mean(r) for r in rels], dtype=np.float64)


# --------------------------------------------------------------------------- physical plausibility

@dataclass(frozen=True)
class FootSkating:
    """Foot skating over a motion: mean horizontal speed of a foot in contact (m/s), the fraction
    of contact frames sliding faster than the threshold, and the fraction of frames in contact."""

    contact_speed_mps: float
    skating_ratio: float
    contact_ratio: float


def _foot_heights(p: np.ndarray, fps: float, floor_window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Height above the local floor of each foot's lowest joint ``(T, 2)`` and the index of that
    joint. The floor is the running minimum of both feet over ``floor_window_s`` (the data's
    heights drift, so no global floor)."""
    feet = np.array([LEFT_FOOT, RIGHT_FOOT])  # (2, 2)
    h = p[:, feet, UP]                        # (T, 2 feet, 2 joints)
    low = h.argmin(-1)
    h_low = h.min(-1)
    size = max(int(round(floor_window_s * fps)) | 1, 1)
    floor = minimum_filter1d(h_low.min(-1), size=size, mode="nearest")
    return h_low - floor[:, None], feet[np.arange(2)[None, :], low]


def foot_skating(positions: np.ndarray, fps: float = EVAL_FPS, *, contact_height_m: float = 0.05,
                 skate_speed_mps: float = 0.3, floor_window_s: float = 2.0) -> FootSkating:
    """Horizontal speed of feet while in contact with the (local) floor.

    A foot is in contact when its lowest joint (ankle or foot) is within ``contact_height_m`` of
    the local floor (running minimum over ``floor_window_s``); its horizontal speed is that joint's.
    """
    p = _check_positions(positions)
    height, joint = _foot_heights(p, fps, floor_window_s)
    v = _velocity(p, fps)
    vh = np.linalg.norm(v[..., list(FLAT)], axis=-1)  # (T, J)
    speed = np.take_along_axis(vh, joint, axis=1)     # (T, 2)
    contact = height < contact_height_m
    if not contact.any():
        return FootSkating(float("nan"), float("nan"), 0.0)
    cs = speed[contact]
    return FootSkating(float(cs.mean()), float(np.mean(cs > skate_speed_mps)), float(contact.mean()))


def pfc_score(positions: np.ndarray, fps: float = EVAL_FPS) -> float:
    """Physical Foot Contact score of EDGE (Tseng et al. 2023); lower is more plausible.

    Per frame: the horizontal speed of the slower of each foot's two joints (ankle, foot), left
    times right, times the root's acceleration magnitude (upward part clamped at 0) scaled by its
    maximum over the motion; averaged over frames, times 1e4. Foot speeds are expressed per 1/30 s
    (EDGE's frame) so the numbers compare with EDGE's tables whatever ``fps`` is; the root
    acceleration is in m/s^2 before scaling. Central differences throughout.
    """
    p = _check_positions(positions)
    dt = 1.0 / fps
    root_a = np.gradient(np.gradient(p[:, 0], dt, axis=0), dt, axis=0)
    root_a[:, UP] = np.maximum(root_a[:, UP], 0.0)
    root_a = np.linalg.norm(root_a, axis=-1)
    peak = root_a.max()
    if peak > 0:
        root_a = root_a / peak
    v = _velocity(p, fps)
    vh = np.linalg.norm(v[..., list(FLAT)], axis=-1) / 30.0  # metres per 1/30 s
    left = np.minimum(vh[:, LEFT_FOOT[0]], vh[:, LEFT_FOOT[1]])
    right = np.minimum(vh[:, RIGHT_FOOT[0]], vh[:, RIGHT_FOOT[1]])
    return float(np.mean(left * right * root_a) * 1e4)


def speed_accel_percentiles(positions: np.ndarray | list[np.ndarray], fps: float = EVAL_FPS,
                            q: tuple[float, ...] = (50.0, 95.0, 99.0)) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint percentiles of speed (m/s) and acceleration magnitude (m/s^2).

    Parameters
    ----------
    positions : array (T, J, 3) or list of such arrays
        Global joint positions; the frames of all motions in a list are pooled.

    Returns
    -------
    speed, accel : array, shape (len(q), J)
    """
    items = [positions] if isinstance(positions, np.ndarray) else list(positions)
    speeds, accels = [], []
    for p in items:
        p = _check_positions(p)
        v = _velocity(p, fps)
        speeds.append(np.linalg.norm(v, axis=-1))
        accels.append(np.linalg.norm(np.gradient(v, 1.0 / fps, axis=0), axis=-1))
    return (np.percentile(np.concatenate(speeds), q, axis=0),
            np.percentile(np.concatenate(accels), q, axis=0))
