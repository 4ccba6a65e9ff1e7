"""The beat scheduler: continuity under re-timing, idle and resume, beat lock."""

from __future__ import annotations

import numpy as np
import pytest

from mdot_live.core import rotations as R
from mdot_live.core.errors import DataError
from mdot_live.core.motion import Motion
from mdot_live.live.scheduler import POSES_PER_BEAT, Scheduler, idle_pose
from mdot_live.core.skeleton import JOINT_INDEX
from training.evaluation.metrics import beat_matching, beat_matching_chance, dance_beats, joint_positions

RATE_HZ = 50.0


def sway_beat(j: int, accent: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Key poses of beat ``j`` of a sway whose slowest instant is at phase ``j + accent``.

    A second harmonic makes the motion asymmetric, as real dancing is (an exactly symmetric
    speed curve has two equal frames at a minimum, which is no strict minimum).
    """
    u = j + np.arange(POSES_PER_BEAT) / POSES_PER_BEAT - accent
    swing = np.cos(np.pi * u) + 0.1 * np.cos(2 * np.pi * u)
    aa = np.zeros((POSES_PER_BEAT, 24, 3))
    aa[:, JOINT_INDEX["left_shoulder"], 2] = -0.2 + swing
    aa[:, JOINT_INDEX["right_shoulder"], 2] = 0.2 + swing
    aa[:, JOINT_INDEX["pelvis"], 2] = 0.2 * swing
    trans = np.zeros((POSES_PER_BEAT, 3))
    trans[:, 1] = 0.9
    trans[:, 0] = 0.1 * swing
    return R.axis_angle_to_matrix(aa).astype(np.float32), trans.astype(np.float32)


def play(beats_s, intervals_s, *, duration_s: float, lead_s: float = 0.2, accent: float = 0.0,
         beat_lock: bool = True, **kw) -> tuple[Scheduler, list]:
    """Announce each beat ``lead_s`` before it and collect the poses at 50 Hz."""
    s = Scheduler(beat_lock=beat_lock, **kw)
    poses, ev = [], 0
    for t in np.arange(int(duration_s * RATE_HZ)) / RATE_HZ:
        while ev < len(beats_s) and beats_s[ev] - lead_s <= t:
            rot, trans = sway_beat(ev, accent)
            s.push(beat_time_s=beats_s[ev], interval_s=intervals_s[ev], rotations=rot, root_translation=trans,
                   now_s=t)
            ev += 1
        poses.append(s.pose_at(t))
    return s, poses


def as_motion(poses) -> Motion:
    return Motion(np.stack([p.rotations for p in poses]), np.stack([p.root_translation for p in poses]), RATE_HZ)


def max_step_rad(poses) -> float:
    """Largest change of any joint's rotation between consecutive ticks, radians."""
    rot = np.stack([p.rotations for p in poses]).astype(np.float64)
    return float(R.geodesic(rot[1:], rot[:-1]).max())


def test_steady_beats_play_key_pose_zero_on_each_beat_without_lock():
    period = 0.5
    beats = 1.0 + period * np.arange(20)
    s, poses = play(beats, np.full(20, period), duration_s=10.0, beat_lock=False)
    t = np.array([p.time_s for p in poses])
    phase = np.array([p.phase for p in poses])
    assert np.all(np.diff(phase) >= 0)
    for j in range(3, 18):  # once locked in, phase j is reached within one tick of beat j
        assert np.interp(beats[j], t, phase) == pytest.approx(j, abs=0.03)


def test_early_and_late_beats_retime_without_a_jump(rng):
    period = 0.5
    regular = 1.0 + period * np.arange(30)
    jittered = regular + rng.uniform(-0.06, 0.06, size=30)
    _, steady = play(regular, np.full(30, period), duration_s=14.0)
    _, shaken = play(jittered, np.full(30, period), duration_s=14.0)
    steady_step = max_step_rad(steady[100:])
    assert max_step_rad(shaken[100:]) < 1.6 * steady_step
    phase = np.array([p.phase for p in shaken])
    assert np.all(np.diff(phase) >= 0)


def test_tempo_jump_is_followed():
    beats = 1.0 + (60 / 90) * np.arange(10)
    beats = np.concatenate([beats, beats[-1] + (60 / 130) * np.arange(1, 16)])
    intervals = np.diff(np.append(beats, beats[-1] + 60 / 130))
    s, poses = play(beats, intervals, duration_s=float(beats[-1]), beat_lock=False)
    t = np.array([p.time_s for p in poses])
    phase = np.array([p.phase for p in poses])
    for j in range(14, len(beats) - 1):  # within 4 beats of the jump the phase is on the beat
        assert np.interp(beats[j], t, phase) == pytest.approx(j, abs=0.05)


def test_beats_stopping_settle_to_idle_and_resume_within_two_beats():
    period = 0.5
    first = 1.0 + period * np.arange(8)  # beats until 4.5 s
    second = 9.0 + period * np.arange(8)  # and again from 9 s
    beats = np.concatenate([first, second])
    s, poses = play(beats, np.full(len(beats), period), duration_s=13.0)
    t = np.array([p.time_s for p in poses])
    w = np.array([p.dance_weight for p in poses])
    assert w[np.searchsorted(t, 4.0)] == 1.0
    k_idle = np.searchsorted(t, 4.5 + 1.25 * period + 0.6 + 0.05)
    assert w[k_idle] == 0.0  # faded out 1.25 beats after the last beat, then the fade
    rot, _ = idle_pose(t[k_idle], poses[k_idle].root_translation)
    np.testing.assert_allclose(poses[k_idle].rotations, rot, atol=1e-5)
    assert w[np.searchsorted(t, 9.0 + 2 * period)] == 1.0  # dancing again within two beats
    assert max_step_rad(poses[60:]) < 0.5


def test_beat_lock_moves_the_accent_onto_the_beat():
    period = 0.5
    beats = 1.0 + period * np.arange(30)
    scores = {}
    for lock in (False, True):
        _, poses = play(beats, np.full(30, period), duration_s=15.0, accent=-0.2, beat_lock=lock)
        db = dance_beats(joint_positions(as_motion(poses)))
        db = db[(db > 3.0) & (db < 14.0)]
        scores[lock] = beat_matching(db, beats).ratio - beat_matching_chance(db, beats).ratio
    assert scores[True] > 0.5
    assert scores[True] > scores[False] + 0.4


def test_accents_later_than_the_announcement_allows_are_not_chased():
    period = 0.5
    beats = 1.0 + period * np.arange(20)
    # announced 0.05 s (0.1 beat) early: an accent 0.3 beat after the beat cannot be reached
    s, poses = play(beats, np.full(20, period), duration_s=10.0, accent=0.3, lead_s=0.05)
    assert all(abs(p - round(p)) < 1e-9 for _, p in s.goals)
    assert np.all(np.diff([p.phase for p in poses]) >= 0)


def test_bad_beats_are_rejected():
    s = Scheduler()
    rot, trans = sway_beat(0)
    with pytest.raises(DataError, match="10, 24, 3, 3"):
        s.push(beat_time_s=1.0, interval_s=0.5, rotations=rot[:9], root_translation=trans[:9])
    with pytest.raises(DataError, match="interval"):
        s.push(beat_time_s=1.0, interval_s=0.0, rotations=rot, root_translation=trans)
    bad = rot.copy()
    bad[0, 0, 0, 0] = np.nan
    with pytest.raises(DataError, match="NaN"):
        s.push(beat_time_s=1.0, interval_s=0.5, rotations=bad, root_translation=trans)


def test_before_any_beat_the_idle_stance_is_emitted():
    s = Scheduler(idle_root_translation=(0.0, 0.9, 0.0))
    p = s.pose_at(0.3)
    rot, trans = idle_pose(0.3, np.array([0.0, 0.9, 0.0]))
    np.testing.assert_allclose(p.rotations, rot, atol=1e-6)
    np.testing.assert_allclose(p.root_translation, trans)
    assert p.dance_weight == 0.0


def test_beat_lock_lands_the_played_motions_speed_minimum_on_the_beat():
    """A dancer who decelerates slowly into the accent and then accelerates at once (the shipped
    model's habit): the slowest instant of the played motion, as the evaluation measures it, lands
    on the beat (the slowest key interval's midpoint refined by a parabola missed it by 40 ms)."""
    period = 0.6
    beats = 1.0 + period * np.arange(24)

    def sawtooth_beat(j, accent=0.0):
        u = (np.arange(POSES_PER_BEAT) / POSES_PER_BEAT - accent) % 1.0
        # angular speed falls from 3 to 0.6 rad per beat over 0.7 beat, then jumps to 3 again
        speed = np.where(u < 0.7, 3.0 - 2.4 * u / 0.7, 3.0)
        angle = np.cumsum(np.r_[0.0, speed[:-1]]) / POSES_PER_BEAT + 1.9 * j
        aa = np.zeros((POSES_PER_BEAT, 24, 3))
        aa[:, JOINT_INDEX["left_shoulder"], 2] = np.sin(angle)
        aa[:, JOINT_INDEX["right_elbow"], 1] = 0.5 * np.cos(angle)
        trans = np.tile([0.0, 0.9, 0.0], (POSES_PER_BEAT, 1))
        return R.axis_angle_to_matrix(aa).astype(np.float32), trans.astype(np.float32)

    s, poses, ev = Scheduler(beat_lock=True), [], 0
    for t in np.arange(int(15.0 * RATE_HZ)) / RATE_HZ:
        while ev < len(beats) and beats[ev] - 0.2 <= t:
            rot, trans = sawtooth_beat(ev, accent=-0.3)  # the slowest instant 0.4 beat after key pose 0
            s.push(beat_time_s=beats[ev], interval_s=period, rotations=rot, root_translation=trans, now_s=t)
            ev += 1
        poses.append(s.pose_at(t))
    db = dance_beats(joint_positions(as_motion(poses)))
    ref = beats[(beats > 4.0) & (beats < 13.0)]
    d = db[None, :] - ref[:, None]
    offsets = d[np.arange(len(ref)), np.abs(d).argmin(axis=1)]
    assert abs(np.median(offsets)) <= 0.02, np.median(offsets)


# --------------------------------------------------------------------------- look-ahead (peek)


def _poses_equal(a, b) -> bool:
    return (a.time_s == b.time_s and a.phase == b.phase and a.dance_weight == b.dance_weight
            and np.array_equal(a.rotations, b.rotations) and np.array_equal(a.root_translation, b.root_translation))


def _stream(peek_every: int | None, *, horizon_ticks: int = 25, duration_s: float = 8.0):
    """Announce beats 0.2 s ahead (an early and a late one, a tempo change, then silence) and step
    at 50 Hz; with ``peek_every``, peek ``horizon_ticks`` ticks ahead every that many ticks."""
    beats = np.r_[1.0 + 0.5 * np.arange(6), 4.07, 4.5, 4.93, 5.33, 5.73]
    s, out, peeks, ev = Scheduler(), [], [], 0
    for k in range(int(duration_s * RATE_HZ)):
        t = k / RATE_HZ
        while ev < len(beats) and beats[ev] - 0.2 <= t:
            rot, trans = sway_beat(ev)
            interval = beats[ev + 1] - beats[ev] if ev + 1 < len(beats) else 0.4
            s.push(beat_time_s=beats[ev], interval_s=interval, rotations=rot, root_translation=trans, now_s=t)
            ev += 1
        out.append(s.pose_at(t))
        if peek_every and k % peek_every == 0:
            peeks.append((k, s.peek((k + np.arange(1, horizon_ticks + 1)) / RATE_HZ)))
    return out, peeks


def test_peeking_never_changes_what_playback_returns():
    plain, _ = _stream(None)
    peeked, _ = _stream(1)
    assert len(plain) == len(peeked) and all(_poses_equal(a, b) for a, b in zip(plain, peeked))


def test_without_a_new_beat_the_peeked_pose_is_the_one_played_at_that_tick():
    played, peeks = _stream(1)
    by_tick = dict(enumerate(played))
    beats = np.r_[1.0 + 0.5 * np.arange(6), 4.07, 4.5, 4.93, 5.33, 5.73]
    pushes = np.ceil((beats - 0.2) * RATE_HZ - 1e-9).astype(int)  # the tick at which each beat is pushed
    checked = 0
    for k, future in peeks:
        for h, pose in enumerate(future, start=1):
            if k + h in by_tick and not np.any((pushes > k) & (pushes <= k + h)):  # no push in between
                assert _poses_equal(pose, by_tick[k + h])
                checked += 1
    assert checked > 2000


def test_a_peeked_pose_is_known_only_where_the_content_reaches():
    s = Scheduler()
    assert not any(p.known for p in s.peek(np.arange(1, 10) / RATE_HZ))  # idle: nothing announced
    rot, trans = sway_beat(0)
    s.push(beat_time_s=0.2, interval_s=0.5, rotations=rot, root_translation=trans, now_s=0.0)
    s.pose_at(0.0)
    future = s.peek(np.arange(1, 50) / RATE_HZ)
    known = [p.known for p in future]
    assert known[0] and not known[-1]  # the one beat's content runs out, then the dance fades
    first_unknown = known.index(False)
    assert not any(known[first_unknown:])  # once held back, it stays so without a new beat
    assert future[first_unknown].phase > 0.8  # held back near the last key pose (phase 0.9)
    assert s.pose_at(1 / RATE_HZ).known
