"""Turns one generated beat at a time into a continuous pose stream on the music's clock.

Each beat the generator delivers 10 key poses for the coming inter-beat interval. The scheduler
keeps them on a *content phase* axis ``phi`` measured in beats (key pose ``k`` of segment ``j``
sits at ``phi = j + k / 10``), so the content is one continuous curve however the beats are
timed. Playback is a monotonic, smooth map from stream time to phase:

- every control tick the phase advances at a rate steered towards the next beat goal
  ``phi(b) = a`` (``a = j`` for segment ``j``; with beat lock, the phase of the segment's
  kinematic accent nearest ``j``), with a first-order smoothing of the rate, so an early or late
  beat re-times the motion without a jump;
- the phase never runs past the last key pose that exists: as the content runs out the rate
  decays towards zero (the dancer slows down rather than jumps when a beat is late);
- poses between adjacent key poses are spherical interpolations of the joint rotations
  (:func:`mdot_live.core.rotations.slerp`) and linear interpolations of the root translation, as in
  offline generation (:func:`mdot_live.dance.generator.retime_beats`), so live and offline dances have
  the same shape between key poses;
- when beats stop (none for ``idle_after_beats`` predicted intervals) the dance is blended into
  an idle stance over ``fade_out_s``; when a beat arrives again the dance fades back in over
  ``fade_in_s`` (at most one beat), restarting the phase on the new beat if fully idle.

Beat lock (on by default): for each coming beat (centre phase ``c``) the scheduler looks for a
kinematic accent: the key interval with the lowest mean joint speed (forward kinematics of the key
poses) that is a strict local minimum among its neighbours, within ``lock_window_beats`` of ``c``
among the key poses that exist (all of the window's key poses have arrived), and in and around it
the phase where the interpolated motion is slowest as the evaluation measures speed (central
differences over +-``accent_span_s``, sampled every 0.01 beat). (The interval's midpoint refined by
a parabola through the neighbouring intervals' speeds put the evaluation's minima 20 to 46 ms
late, ``benchmarks/accent_timing.py``: the speed within a slerped key interval is not constant,
and a slow stretch often ends in a sudden acceleration.) The phase goal for that beat becomes the
accent's phase, so the slowest instant of the motion (a dance beat in the paper's sense, section
5.6) lands on the music beat. When no reachable accent is known the previous beat's offset is
kept (dancers accent consistently). Causality limits it: an accent later than the beat can only be
aimed at when the tracker announces the beat early enough for the poses to exist beforehand.

Look-ahead: :class:`Forecast` (and :meth:`Scheduler.peek`) plays a copy of the playback state
forward, so the control loop can tell a sink what playback will produce at coming ticks if no new
beat arrives, without changing what :meth:`Scheduler.pose_at` returns. A pose is ``known`` while
the dance is on and its content reaches past it: beyond the last key pose (the generator's next
beat not announced yet) or after the beats stopped, what playback will do depends on what comes.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from mdot_live.core import rotations as R
from mdot_live.core.errors import ConfigError, DataError
from mdot_live.core.skeleton import JOINT_INDEX, NUM_JOINTS, forward_kinematics

__all__ = ["Forecast", "POSES_PER_BEAT", "Scheduler", "ScheduledPose", "idle_pose", "schedule_offline"]

POSES_PER_BEAT = 10


@dataclass
class ScheduledPose:
    """One pose on the stream clock.

    Attributes
    ----------
    time_s : float
        Stream time of the pose, seconds.
    rotations : np.ndarray, shape (24, 3, 3)
    root_translation : np.ndarray, shape (3,), metres
    phase : float
        Content phase in beats (``floor(phase)`` is the segment being danced).
    dance_weight : float
        1 dancing, 0 idle, in between while fading.
    known : bool
        Playback plays this pose whatever beat is announced next, up to re-timing: the dance is on
        (not idle, not fading for want of beats) and not held back by the end of the key poses.
    """

    time_s: float
    rotations: np.ndarray
    root_translation: np.ndarray
    phase: float
    dance_weight: float
    known: bool = True


def _stance_axis_angle() -> np.ndarray:
    aa = np.zeros((NUM_JOINTS, 3))
    aa[JOINT_INDEX["left_shoulder"], 2] = -1.15  # arms down from the T-pose (left arm is +x)
    aa[JOINT_INDEX["right_shoulder"], 2] = 1.15
    aa[JOINT_INDEX["left_elbow"], 1] = 0.25
    aa[JOINT_INDEX["right_elbow"], 1] = -0.25
    return aa


_STANCE = R.axis_angle_to_matrix(_stance_axis_angle())


def idle_pose(time_s: float, root_translation: np.ndarray,
              base_rotations: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The idle stance with a slow breathing sway at ``time_s``.

    Parameters
    ----------
    time_s : float
        Stream time, seconds (the sway is a function of it, so idle motion is deterministic).
    root_translation : np.ndarray, shape (3,)
        Where the pelvis stands, metres.
    base_rotations : np.ndarray, shape (24, 3, 3), optional
        The stance the sway is added to (local rotations); arms down from the rest pose if omitted.

    Returns
    -------
    rotations : np.ndarray, shape (24, 3, 3) float32
    root_translation : np.ndarray, shape (3,) float32
    """
    breath = np.sin(2.0 * np.pi * 0.25 * time_s)
    sway = np.zeros((NUM_JOINTS, 3))
    sway[JOINT_INDEX["spine3"], 0] = 0.03 * breath
    sway[JOINT_INDEX["pelvis"], 1] = 0.04 * np.sin(2.0 * np.pi * 0.125 * time_s)
    sway[JOINT_INDEX["left_shoulder"], 2] = 0.04 * breath
    sway[JOINT_INDEX["right_shoulder"], 2] = -0.04 * breath
    base = _STANCE if base_rotations is None else np.asarray(base_rotations, dtype=np.float64)
    rot = base @ R.axis_angle_to_matrix(sway)
    return rot.astype(np.float32), np.asarray(root_translation, dtype=np.float32)


def _smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


class Scheduler:
    """Beat-by-beat key poses in, a pose at any (increasing) stream time out. Thread-safe.

    Parameters
    ----------
    beat_lock : bool
        Steer each beat's kinematic accent onto the beat (otherwise key pose 0 lands on it).
    idle_after_beats : float
        Predicted intervals without a new beat after which the dance fades to idle.
    fade_out_s, fade_in_s : float
        Blend durations into and out of the idle stance (fade in is capped at one beat).
    lock_window_beats : float
        How far (in beats) from a beat the beat lock looks for its accent.
    accent_span_s : float
        Half-span of the central differences the accent's speed is measured with, seconds (0.04:
        one frame at the paper's 25 fps evaluation rate).
    lock_memory_beats : int
        The accent offset aimed at is the median over this many recent beats (robust to a beat
        whose slowest instant is an outlier).
    rate_smoothing_s : float
        Time constant of the phase-rate smoothing (larger: softer re-timing).
    content_margin_s : float
        Time constant of the slow-down as the phase approaches the last key pose.
    idle_root_translation : array, shape (3,)
        Where the idle stance stands before the first beat, metres.
    idle_rotations : array, shape (24, 3, 3), optional
        The idle stance (e.g. the generator's start pose); arms down from the rest pose if omitted.
    """

    GOAL_HORIZON_BEATS = 0.5  # goals are at least half a beat ahead: corrections spread over it

    def __init__(self, *, beat_lock: bool = True, idle_after_beats: float = 1.25, fade_out_s: float = 0.6,
                 fade_in_s: float = 0.5, lock_window_beats: float = 0.25, accent_span_s: float = 0.04,
                 lock_memory_beats: int = 8, rate_smoothing_s: float = 0.08, content_margin_s: float = 0.03,
                 idle_root_translation=(0.0, 0.0, 0.0), idle_rotations: np.ndarray | None = None) -> None:
        self.beat_lock = beat_lock
        self.idle_after_beats = idle_after_beats
        self.fade_out_s = fade_out_s
        self.fade_in_s = fade_in_s
        self.lock_window_beats = lock_window_beats
        self.accent_span_s = accent_span_s
        self.rate_smoothing_s = rate_smoothing_s
        self.content_margin_s = content_margin_s
        self._lock = threading.Lock()
        # Key poses on the phase axis, with the mean joint speed at each (inf where unknown).
        self._kf_phase = np.zeros(0)
        self._kf_quat = np.zeros((0, NUM_JOINTS, 4))
        self._kf_trans = np.zeros((0, 3))
        self._kf_pos = np.zeros((0, NUM_JOINTS, 3))
        self._kf_speed = np.zeros(0)
        self.n_segments = 0
        # Beat grid from the latest beat: segment `_grid_segment` starts at `_grid_time_s`.
        self._grid_time_s: float | None = None
        self._grid_segment = 0
        self.interval_s = 0.5
        self._offset = 0.0
        self._recent_offsets: deque = deque(maxlen=lock_memory_beats)
        # Current goal: phase `goal_phase` at stream time `goal_time_s` (grid beat `_goal_n`).
        self.goal_time_s: float | None = None
        self.goal_phase = 0.0
        self._planned_rate = 0.0
        self._replan = False
        self.goals: list[tuple[float, float]] = []  # every goal set: (time_s, phase)
        # Playback state.
        self.phase = 0.0
        self.rate = 0.0
        self.weight = 0.0
        self._t_prev: float | None = None
        self._needs_anchor = True
        self._known = False
        self._idle_trans = np.asarray(idle_root_translation, dtype=np.float64)
        self._idle_rot = None if idle_rotations is None else np.asarray(idle_rotations, dtype=np.float64)

    # ------------------------------------------------------------------ input (worker thread)

    def push(self, *, beat_time_s: float, interval_s: float, rotations: np.ndarray,
             root_translation: np.ndarray, now_s: float | None = None, positions: np.ndarray | None = None) -> int:
        """Queue the key poses of the interval starting at the beat ``beat_time_s``.

        Parameters
        ----------
        beat_time_s : float
            Stream time of the beat the poses start on (the tracker's prediction), seconds.
        interval_s : float
            Predicted duration of the interval, seconds (> 0).
        rotations : np.ndarray, shape (10, 24, 3, 3)
        root_translation : np.ndarray, shape (10, 3), metres
        now_s : float, optional
            Current stream time (default: the last control tick); beat lock only aims at accents
            that playback can still reach in time.
        positions : np.ndarray, shape (10, 24, 3), optional
            The poses' joint positions (metres) where the generator computed them already
            (:class:`mdot_live.dance.generator.GeneratedBeat`); forward kinematics here otherwise.

        Returns
        -------
        int
            The segment's index (its start phase).
        """
        rotations = np.asarray(rotations, dtype=np.float64)
        root_translation = np.asarray(root_translation, dtype=np.float64)
        n = POSES_PER_BEAT
        if rotations.shape != (n, NUM_JOINTS, 3, 3) or root_translation.shape != (n, 3):
            raise DataError(f"a beat needs rotations (10, 24, 3, 3) and root_translation (10, 3), got "
                             f"{rotations.shape} and {root_translation.shape}")
        if not (interval_s > 0 and np.isfinite(beat_time_s)):
            raise DataError(f"bad beat: time {beat_time_s} s, interval {interval_s} s")
        if not (np.isfinite(rotations).all() and np.isfinite(root_translation).all()):
            raise DataError("a beat's poses contain NaN or infinite values")
        if positions is None:
            pos, _ = forward_kinematics(rotations, root_translation)
        else:
            pos = np.asarray(positions, dtype=np.float64)
            if pos.shape != (n, NUM_JOINTS, 3):
                raise DataError(f"a beat's joint positions must have shape (10, 24, 3), got {pos.shape}")
        quat = R.matrix_to_quaternion(rotations)
        with self._lock:
            j = self.n_segments
            prev = self._kf_quat[-1] if len(self._kf_quat) else None
            for k in range(n):  # each joint's quaternions on one hemisphere: short slerps
                ref = quat[k - 1] if k else prev
                if ref is not None:
                    quat[k] *= np.where(np.sum(quat[k] * ref, axis=-1, keepdims=True) < 0, -1.0, 1.0)
            keep = self._kf_phase >= self.phase - 2.0  # drop content played long ago
            self._kf_phase = np.concatenate([self._kf_phase[keep], j + np.arange(n) / n])
            self._kf_quat = np.concatenate([self._kf_quat[keep], quat])
            self._kf_trans = np.concatenate([self._kf_trans[keep], root_translation])
            self._kf_pos = np.concatenate([self._kf_pos[keep], pos])
            self._kf_speed = self._speeds()
            self.n_segments += 1
            if self.weight <= 0.0:
                self._needs_anchor = True
            self._grid_time_s = float(beat_time_s)
            self._grid_segment = j
            self.interval_s = float(interval_s)
            now = self._t_prev if now_s is None else float(now_s)
            if now is None:
                now = float(beat_time_s) - interval_s
            if self.beat_lock:
                accent = self._find_accent(j, lead_beats=(beat_time_s - now) / interval_s)
                if accent is not None:  # the dancer's habit: the median of the recent beats
                    self._recent_offsets.append(accent - j)
                    self._offset = float(np.median(self._recent_offsets))
            self._set_goal(now)
            self._replan = True
            return j

    def beat_phase(self, segment: int) -> float:
        """Content phase whose pose belongs on the beat segment ``segment`` starts on."""
        with self._lock:
            return float(segment + (self._offset if self.beat_lock else 0.0))

    def _speeds(self) -> np.ndarray:
        """Mean joint speed (metres per beat of phase) over each key interval ``[m, m + 1]``; inf
        where the two key poses are not adjacent."""
        ph = self._kf_phase
        if len(ph) < 2:
            return np.zeros(0)
        d_phase = 1.0 / POSES_PER_BEAT
        sp = np.linalg.norm(self._kf_pos[1:] - self._kf_pos[:-1], axis=-1).mean(axis=-1) / d_phase
        return np.where(np.isclose(np.diff(ph), d_phase), sp, np.inf)

    def _set_goal(self, now_s: float) -> None:
        """Aim at the first grid beat at least GOAL_HORIZON_BEATS ahead of ``now_s`` (lock held)."""
        d = self.interval_s
        n = max(0, int(np.ceil((now_s + self.GOAL_HORIZON_BEATS * d - self._grid_time_s) / d)))
        centre = self._grid_segment + n
        self.goal_time_s = self._grid_time_s + n * d
        self.goal_phase = centre + (self._offset if self.beat_lock else 0.0)
        self.goals.append((self.goal_time_s, self.goal_phase))

    def _find_accent(self, centre: int, *, lead_beats: float) -> float | None:
        """Phase of the slowest key interval (a strict local minimum of the speed) within
        ``lock_window_beats`` of ``centre``; None when there is none, when it is too late to be
        sustained at the announcement lead ``lead_beats``, or when the window's poses have not
        all arrived (lock held)."""
        speed = self._kf_speed
        w = self.lock_window_beats
        if len(speed) < 3 or self._kf_phase[-1] < centre + w + 1.0 / POSES_PER_BEAT:
            return None
        mid = 0.5 * (self._kf_phase[1:] + self._kf_phase[:-1])
        # With the poses of each beat arriving `lead_beats` before it, an accent later than
        # c + lead_beats - 0.15 would leave playback waiting for poses every beat.
        hi = centre + max(lead_beats, 0.0) - 1.5 / POSES_PER_BEAT
        inner = np.zeros(len(speed), dtype=bool)
        # A minimum may be shared by two equal intervals (symmetric motion): ties on the right.
        inner[1:-1] = ((speed[1:-1] < speed[:-2]) & (speed[1:-1] <= speed[2:])
                       & np.isfinite(speed[:-2]) & np.isfinite(speed[2:]))
        cand = np.flatnonzero(inner & (mid >= centre - w) & (mid <= centre + w))
        if cand.size == 0:
            return None
        m = cand[np.argmin(speed[cand])]
        if mid[m] > hi:
            return None  # the accent is too late to aim at; a lesser one elsewhere would be worse
        # Inside and around the slowest key interval the played speed is not constant (slerp of
        # the joint rotations, then FK): take the minimum of the speed the evaluation measures,
        # central differences over +-accent_span_s of the interpolated motion, sampled densely.
        h = self.accent_span_s / self.interval_s
        grid = mid[m] + np.arange(-1.0, 1.0 + 1e-9, 0.1) / POSES_PER_BEAT
        grid = grid[(grid - h >= self._kf_phase[0]) & (grid + h <= self._kf_phase[-1]) & (grid <= hi)]
        if grid.size == 0:
            return float(mid[m])
        pos = self._positions_at(np.concatenate([grid - h, grid + h]))
        d = np.linalg.norm(pos[grid.size:] - pos[:grid.size], axis=-1).mean(axis=-1)
        return float(grid[np.argmin(d)])

    def _interpolate(self, phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Quaternions ``(n, 24, 4)`` and root translations ``(n, 3)`` of the content at phases
        ``(n,)`` (slerp and linear interpolation between the key poses around each; lock held)."""
        ph = self._kf_phase
        m = np.clip(np.searchsorted(ph, phase, side="right") - 1, 0, len(ph) - 2)
        u = np.clip((phase - ph[m]) / (ph[m + 1] - ph[m]), 0.0, 1.0)
        q = R.slerp(self._kf_quat[m], self._kf_quat[m + 1], np.repeat(u[:, None], NUM_JOINTS, axis=1))
        return q, self._kf_trans[m] + (self._kf_trans[m + 1] - self._kf_trans[m]) * u[:, None]

    def _positions_at(self, phase: np.ndarray) -> np.ndarray:
        """Joint positions ``(n, 24, 3)`` of the content at phases ``(n,)`` (lock held)."""
        q, trans = self._interpolate(phase)
        pos, _ = forward_kinematics(R.quaternion_to_matrix(q), trans)
        return pos

    # ------------------------------------------------------------------ output (control thread)

    def pose_at(self, time_s: float) -> ScheduledPose:
        """Advance playback to ``time_s`` (stream seconds, non-decreasing) and return the pose there."""
        with self._lock:
            return self._step(time_s)

    def peek(self, times_s: Iterable[float]) -> list[ScheduledPose]:
        """The poses playback would return at ``times_s`` (increasing, not before the last tick),
        stepped at exactly those times, if no new beat arrived; changes nothing here."""
        forecast = Forecast(self)
        return [forecast.pose_at(t) for t in times_s]

    def _fork(self) -> Scheduler:
        """A copy of this scheduler's playback (lock held), to be stepped on its own.

        Playback state (``phase``, ``rate``, ``weight``, ``_t_prev``, ``_needs_anchor``,
        ``_planned_rate``, ``_replan``, ``goal_time_s``, ``goal_phase``, ``_known``) is numbers,
        copied; ``_idle_trans`` is copied, ``goals`` starts empty (a forecast's goals are not this
        scheduler's). The key poses and the beat grid are shared: only :meth:`push` changes them,
        and it replaces the arrays rather than writing into them.
        """
        fork = object.__new__(Scheduler)
        fork.__dict__.update(self.__dict__)
        fork._lock = threading.Lock()
        fork.goals = []
        fork._recent_offsets = deque(self._recent_offsets, maxlen=self._recent_offsets.maxlen)
        fork._idle_trans = self._idle_trans.copy()
        return fork

    def _step(self, time_s: float) -> ScheduledPose:
        """:meth:`pose_at`'s work (lock held). The time is taken as a Python float, so that the
        arithmetic (numpy's promotion of a float32 array by a float64 scalar) does not depend on
        the caller's type."""
        time_s = float(time_s)
        dt = 0.0 if self._t_prev is None else max(time_s - self._t_prev, 0.0)
        self._t_prev = time_s
        self._advance(time_s, dt)
        return self._pose(time_s)

    def _advance(self, t: float, dt: float) -> None:
        has_content = len(self._kf_phase) > 0
        d = self.interval_s
        dancing = has_content and self._grid_time_s is not None and (
            t < self._grid_time_s + d * self.idle_after_beats)
        if dancing and self._needs_anchor:
            # Start, or restart after idle (invisible: the dance weight is 0): the phase goes where
            # the current goal puts it at tempo, within the content.
            self._needs_anchor = False
            self._set_goal(t)
            self.phase = max(self._kf_phase[0], min(self.goal_phase - (self.goal_time_s - t) / d,
                                                    self._kf_phase[-1]))
            self.rate = self._planned_rate = 1.0 / d
            self._replan = True
        if has_content and not self._needs_anchor:
            # The rate chosen at the previous tick covers the time since; then choose the next one.
            self.phase = min(self.phase + self.rate * dt, self._kf_phase[-1])
            if t >= self.goal_time_s:
                self._set_goal(t)  # this beat is reached: aim at the next one
                self._replan = True
            if self._replan:
                # Plan once per beat or announcement, not per tick: a constant rate in between
                # keeps the speed curve free of wobbles that would read as extra dance beats.
                plan = (self.goal_phase - self.phase) / max(self.goal_time_s - t, 1e-3)
                self._planned_rate = min(max(plan, 0.25 / d), 3.0 / d)
                self._replan = False
            alpha = 1.0 - np.exp(-dt / self.rate_smoothing_s) if dt > 0 else 0.0
            self.rate += (self._planned_rate - self.rate) * alpha
            room = self._kf_phase[-1] - self.phase
            held = room / self.content_margin_s < self.rate  # slowed by the end of the content
            self.rate = max(0.0, min(self.rate, room / self.content_margin_s))
        else:
            held = True
        if dancing:
            fade_in = min(self.fade_in_s, d)
            self.weight = min(1.0, self.weight + dt / fade_in) if fade_in > 0 else 1.0
        else:
            self.weight = max(0.0, self.weight - dt / self.fade_out_s) if self.fade_out_s > 0 else 0.0
            if self.weight <= 0.0:
                self._needs_anchor = True
        self._known = bool(dancing and not held)

    def _dance_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Slerp (rotations) and linear interpolation (translation) between the key poses around
        the current phase."""
        if len(self._kf_phase) == 1:
            return self._kf_quat[0], self._kf_trans[0]
        q, trans = self._interpolate(np.array([self.phase]))
        return q[0], trans[0]

    def _pose(self, t: float) -> ScheduledPose:
        w = _smoothstep(self.weight)
        if len(self._kf_phase) and w > 0.0:
            q_dance, trans_dance = self._dance_pose()
            if w >= 1.0:
                self._idle_trans = np.asarray(trans_dance, dtype=np.float64).copy()
                rot, trans = R.quaternion_to_matrix(q_dance), trans_dance
            else:
                rot_idle, trans_idle = idle_pose(t, self._idle_trans, self._idle_rot)
                q_idle = R.matrix_to_quaternion(rot_idle.astype(np.float64))
                rot = R.quaternion_to_matrix(R.slerp(q_idle, q_dance, np.full(NUM_JOINTS, w)))
                trans = (1.0 - w) * trans_idle + w * trans_dance
        else:
            rot, trans = idle_pose(t, self._idle_trans, self._idle_rot)
        return ScheduledPose(time_s=float(t), rotations=np.asarray(rot, dtype=np.float32),
                             root_translation=np.asarray(trans, dtype=np.float32), phase=float(self.phase),
                             dance_weight=float(w), known=self._known)


class Forecast:
    """What playback would do from the scheduler's present on if no new beat arrived.

    A copy of the playback state taken under the scheduler's lock (:meth:`Scheduler._fork`),
    stepped by the same code as :meth:`Scheduler.pose_at`, so with no push in between its poses
    are bit-identical to the ones playback will return at the same tick times. It never touches
    the scheduler again (no lock needed to step it). ``segments``: the scheduler's segment count
    when it was taken (a push since makes it stale).
    """

    def __init__(self, scheduler: Scheduler) -> None:
        with scheduler._lock:
            self._s = scheduler._fork()
        self.segments = self._s.n_segments

    def copy(self) -> Forecast:
        """An independent copy (to try a step and keep it only if its pose is known)."""
        other = object.__new__(Forecast)
        other._s, other.segments = self._s._fork(), self.segments
        return other

    @property
    def time_s(self) -> float | None:
        """Stream time of the last pose stepped to (the scheduler's last tick when just taken)."""
        return self._s._t_prev

    def pose_at(self, time_s: float) -> ScheduledPose:
        """Step the copy to ``time_s`` (non-decreasing) and return the pose there."""
        return self._s._step(time_s)


def schedule_offline(rotations: np.ndarray, root_translation: np.ndarray, beat_times_s: np.ndarray, *,
                     fps: float, n_frames: int, announce_lead_s: float, control_rate_hz: float = 50.0,
                     beat_lock: bool = True, idle_rotations: np.ndarray | None = None,
                     idle_root_translation=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Play known beats' key poses through a :class:`Scheduler` as the live path does, at ``fps``.

    The scheduler is stepped at a multiple of ``fps`` of at least ``control_rate_hz`` (the live
    control rate: 50 Hz gives 2 steps per 25 fps frame) and every beat's key poses are pushed when
    playback is ``announce_lead_s`` before the beat (live: the tracker's announcement lead less the
    control loop's queue lead), so the offline dance is warped (and, with ``beat_lock``, locked) as
    a live performance fed the same beats is.

    Parameters
    ----------
    rotations : np.ndarray, shape (N, 10, 24, 3, 3)
    root_translation : np.ndarray, shape (N, 10, 3), metres
    beat_times_s : np.ndarray, shape (N + 1,)
        Segment ``i`` spans ``[beat_times_s[i], beat_times_s[i + 1])``.
    fps : float
        Output frame rate; frame ``f`` is the pose at ``f / fps`` s.
    n_frames : int
    announce_lead_s : float
        How long before its beat each segment reaches the scheduler, seconds.
    control_rate_hz : float
    beat_lock : bool
    idle_rotations, idle_root_translation
        The stance before the first beat (the generator's start pose).

    Returns
    -------
    rotations (n_frames, 24, 3, 3), root_translation (n_frames, 3), float32
    """
    rotations = np.asarray(rotations)
    beats = np.asarray(beat_times_s, dtype=np.float64).reshape(-1)
    n = rotations.shape[0]
    if beats.shape != (n + 1,) or root_translation.shape[:1] != (n,):
        raise DataError(f"{n} segments need {n + 1} beat times and {n} root translation rows, got "
                         f"{beats.shape} and {root_translation.shape}")
    if not (fps > 0 and control_rate_hz > 0 and n_frames >= 0):
        raise ConfigError(f"bad frame rate {fps}, control rate {control_rate_hz} or frame count {n_frames}")
    sched = Scheduler(beat_lock=beat_lock, idle_rotations=idle_rotations,
                      idle_root_translation=idle_root_translation)
    sub = max(1, int(np.ceil(control_rate_hz / fps - 1e-9)))
    out_r = np.zeros((n_frames, NUM_JOINTS, 3, 3), np.float32)
    out_t = np.zeros((n_frames, 3), np.float32)
    j = 0
    for k in range((n_frames - 1) * sub + 1 if n_frames else 0):
        t = k / (fps * sub)
        while j < n and beats[j] - announce_lead_s <= t + 1e-9:
            sched.push(beat_time_s=float(beats[j]), interval_s=float(beats[j + 1] - beats[j]),
                       rotations=rotations[j], root_translation=root_translation[j], now_s=t)
            j += 1
        pose = sched.pose_at(t)
        if k % sub == 0:
            out_r[k // sub], out_t[k // sub] = pose.rotations, pose.root_translation
    return out_r, out_t
