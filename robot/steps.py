"""Stance and swing phases of each foot, read from the dance itself.

A foot is in *swing* when it is off the floor: its height above the lower foot passes
``lift_height_m``, or it is a little off the floor (``move_height_m``) while moving faster than
``lift_speed_m_s`` horizontally. It is back in *stance* once it is below ``land_height_m`` and
slower than ``land_speed_m_s``. Between the two thresholds the phase is kept (hysteresis), and
a phase shorter than ``min_phase_s`` is not started (a swing must last that long to count as a
step; a touchdown that short is a skim). A foot's height is the lower of its ankle and its toe
(SMPL joints 7/8 and 10/11) above their rest-pose height, so a heel raise with the toes down is
still stance. The floor is the lower foot, so no floor level is needed and a jump (both feet
up) reads as the lower foot in stance.

:class:`StepDetector` runs frame by frame (streaming, as poses arrive); :func:`foot_contacts`
runs it over a whole motion; :func:`lift_offs` lists each foot's lift-off times.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mdot_live.core.skeleton import JOINT_INDEX, forward_kinematics

J = JOINT_INDEX
FEET = (("left_ankle", "left_foot"), ("right_ankle", "right_foot"))


@dataclass(frozen=True)
class StepThresholds:
    """Hysteresis thresholds of :class:`StepDetector` (metres, metres per second, seconds)."""

    lift_height_m: float = 0.045
    move_height_m: float = 0.02
    lift_speed_m_s: float = 0.6
    land_height_m: float = 0.025
    land_speed_m_s: float = 0.35
    min_phase_s: float = 0.1


def _rest_heights() -> np.ndarray:
    """Height ``(2, 2)`` of (ankle, toe) of each foot above the lowest point, rest pose."""
    pos, _ = forward_kinematics(np.tile(np.eye(3), (24, 1, 1)))
    low = min(pos[J[n], 1] for pair in FEET for n in pair)
    return np.array([[pos[J[a], 1] - low, pos[J[t], 1] - low] for a, t in FEET])


class StepDetector:
    """Streaming stance/swing detection for both feet (see the module docstring).

    Parameters
    ----------
    rate_hz : float
        Rate of the frames given to :meth:`update`.
    thresholds : StepThresholds, optional
    """

    def __init__(self, rate_hz: float, thresholds: StepThresholds | None = None):
        self.rate_hz = float(rate_hz)
        self.th = thresholds or StepThresholds()
        self._rest = _rest_heights()
        self.reset()
        self.changes: list[tuple[int, int]] = []

    def reset(self) -> None:
        self.contact = np.array([True, True])
        self._pending = np.zeros(2, int)         # frames the other phase's condition has held
        self._prev_xz: np.ndarray | None = None
        self._speed = np.zeros(2)

    @property
    def speed(self) -> np.ndarray:
        """Smoothed horizontal speed of each foot ``(2,)``, m/s."""
        return self._speed

    def foot_state(self, joints_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-foot height above the lower foot (m) and horizontal foot point ``(2, 2)``."""
        h = np.array([min(joints_world[J[a], 1] - self._rest[i, 0], joints_world[J[t], 1] - self._rest[i, 1])
                      for i, (a, t) in enumerate(FEET)])
        xz = np.array([0.5 * (joints_world[J[a], [0, 2]] + joints_world[J[t], [0, 2]]) for a, t in FEET])
        return h - h.min(), xz

    def update(self, joints_world: np.ndarray) -> np.ndarray:
        """Feed one frame of world joint positions ``(24, 3)`` (SMPL, y up, root translation
        included); returns the contact flags ``[left, right]`` for that frame.

        A phase change is confirmed ``min_phase_s`` after its condition began; ``changes`` lists
        this frame's confirmations as ``(foot, frames_ago)``, ``frames_ago`` counting back to
        where the new phase began."""
        th = self.th
        self.changes = []
        height, xz = self.foot_state(np.asarray(joints_world, float))
        if self._prev_xz is not None:
            v = np.linalg.norm(xz - self._prev_xz, axis=1) * self.rate_hz
            self._speed = 0.5 * self._speed + 0.5 * v          # one-pole smoothing of the finite difference
        self._prev_xz = xz
        need = max(1, int(round(th.min_phase_s * self.rate_hz)))
        for i in range(2):
            if self.contact[i]:
                other = (height[i] > th.lift_height_m
                         or (height[i] > th.move_height_m and self._speed[i] > th.lift_speed_m_s))
            else:
                other = height[i] < th.land_height_m and self._speed[i] < th.land_speed_m_s
            self._pending[i] = self._pending[i] + 1 if other else 0
            if self._pending[i] >= need:
                self.contact[i] = not self.contact[i]
                self._pending[i] = 0
                self.changes.append((i, need - 1))
        if not self.contact.any():                             # a jump: the lower foot stands
            i = int(np.argmin(height))
            self.contact[i] = True
            self.changes.append((i, 0))
        return self.contact.copy()


def world_joints(rotations: np.ndarray, root_translation: np.ndarray | None) -> np.ndarray:
    """SMPL joint positions ``(..., 24, 3)`` in the world (y up), root translation added."""
    pos, _ = forward_kinematics(np.asarray(rotations, np.float64))
    if root_translation is not None:
        pos = pos + np.asarray(root_translation, float)[..., None, :]
    return pos


def foot_contacts(rotations: np.ndarray, root_translation: np.ndarray | None, rate_hz: float,
                  thresholds: StepThresholds | None = None) -> np.ndarray:
    """Contact flags ``(T, 2)`` ``[left, right]`` of a whole motion (rotations ``(T, 24, 3, 3)``).

    Each phase starts where its condition began (the detector's confirmation delay is undone).
    """
    det = StepDetector(rate_hz, thresholds)
    pos = world_joints(rotations, root_translation)
    out = np.ones((len(pos), 2), bool)
    for k, p in enumerate(pos):
        out[k] = det.update(p)
        for i, ago in det.changes:
            out[max(0, k - ago):k + 1, i] = det.contact[i]
    return out


def lift_offs(contact: np.ndarray, rate_hz: float, *, min_off_s: float = 0.1) -> list[np.ndarray]:
    """Lift-off times (s) of each foot ``[left, right]``: where its contact flag ``(T, 2)`` goes
    off and stays off for at least ``min_off_s``."""
    contact = np.asarray(contact, bool)
    need = int(round(min_off_s * rate_hz))
    out = []
    for i in range(contact.shape[1]):
        c = contact[:, i]
        times = []
        k = 1
        while k < len(c):
            if c[k - 1] and not c[k]:
                end = k
                while end < len(c) and not c[end]:
                    end += 1
                if end - k >= need:
                    times.append(k / rate_hz)
                k = end
            k += 1
        out.append(np.array(times))
    return out


def step_f_measure(reference: list[np.ndarray], estimate: list[np.ndarray], tolerance_s: float = 0.12) -> dict:
    """F-measure of lift-offs per foot, pooled: each reference lift-off matches at most one
    estimated lift-off of the same foot within ``tolerance_s`` (greedy by time)."""
    hits = n_ref = n_est = 0
    for ref, est in zip(reference, estimate):
        used = np.zeros(len(est), bool)
        for t in ref:
            d = np.abs(est - t)
            d[used] = np.inf
            if len(d) and d.min() <= tolerance_s:
                used[int(np.argmin(d))] = True
                hits += 1
        n_ref += len(ref)
        n_est += len(est)
    p = hits / n_est if n_est else 0.0
    r = hits / n_ref if n_ref else 0.0
    return {"f": 2 * p * r / (p + r) if p + r else 0.0, "precision": p, "recall": r,
            "reference": n_ref, "estimate": n_est, "ratio": n_est / n_ref if n_ref else float("nan")}
