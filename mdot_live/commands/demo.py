"""``mdot demo``: what ``make demo`` runs.

INTERIM (until the shipped generator checkpoint lands): the music is the built-in demo music
(:func:`mdot_live.synth.synth_music`), its beats are found by the offline tracker
(:func:`mdot_live.features.offline_beats`), and the dance is a simple procedural sway (not
MDOT-Net) whose slow points fall on those beats. It writes the music (``.wav``) and the motion (AIST++ ``.npz``)
and says so; it will become ``mdot perform`` on its defaults.
"""

from __future__ import annotations

import argparse
from pathlib import Path

DANCE_FPS = 25.0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("demo", help="run the main job on built-in defaults (what `make demo` runs)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder (default: out/demo)")
    p.add_argument("--duration-s", type=float, default=12.0, help="length of the demo music in seconds")
    p.add_argument("--tempo-bpm", type=float, default=120.0, help="tempo of the demo music")
    p.set_defaults(func=run)


def sway_motion(beat_times_s, duration_s: float, fps: float = DANCE_FPS):
    """A procedural side-to-side sway whose turning points (zero speed) fall on ``beat_times_s``.

    Between beats ``b_i`` and ``b_{i+1}`` the pelvis roll follows ``A cos(pi (i + u))`` with
    ``u`` the fraction of the interval elapsed, so the mean joint speed is zero on each beat.
    """
    import numpy as np

    from mdot_live import rotations as R
    from mdot_live.motion import Motion
    from mdot_live.skeleton import JOINT_INDEX, NUM_JOINTS

    beats = np.asarray(beat_times_s, dtype=np.float64)
    t = np.arange(int(round(duration_s * fps))) / fps
    phase = np.interp(t, beats, np.arange(len(beats)), left=0.0, right=len(beats) - 1.0)
    swing = np.cos(np.pi * phase)                      # +1 / -1 on alternate beats
    bounce = 0.5 * (1.0 + np.cos(2.0 * np.pi * phase))  # knees straight on the beat
    aa = np.zeros((len(t), NUM_JOINTS, 3))
    aa[:, JOINT_INDEX["pelvis"], 2] = 0.12 * swing
    aa[:, JOINT_INDEX["spine2"], 2] = -0.15 * swing
    for side, sign in (("left", 1.0), ("right", -1.0)):
        aa[:, JOINT_INDEX[f"{side}_hip"], 0] = -0.25 * (1.0 - bounce)
        aa[:, JOINT_INDEX[f"{side}_knee"], 0] = 0.5 * (1.0 - bounce)
        aa[:, JOINT_INDEX[f"{side}_shoulder"], 2] = sign * (-1.1 + 0.3 * swing)
        aa[:, JOINT_INDEX[f"{side}_elbow"], 1] = sign * 0.6 * (1.0 - bounce)
    trans = np.zeros((len(t), 3))
    trans[:, 0] = 0.05 * swing
    trans[:, 1] = 0.95 - 0.05 * (1.0 - bounce)
    return Motion(R.axis_angle_to_matrix(aa), trans, fps, meta={"kind": "procedural sway (interim demo)"})


def run(args: argparse.Namespace) -> int:
    import numpy as np
    import soundfile as sf

    from mdot_live.features import FeatureConfig, offline_beats
    from mdot_live.motion import save_npz
    from mdot_live.synth import synth_music

    sr = FeatureConfig().sr
    print("mdot demo (INTERIM): demo music, offline beats, procedural sway - not MDOT-Net yet")
    y = synth_music(bpm=args.tempo_bpm, meter=4, duration_s=args.duration_s, sr=sr, start_s=0.5).y
    beat_times_s = offline_beats(y=y, sr=sr)
    tempo_bpm = 60.0 / float(np.median(np.diff(beat_times_s))) if len(beat_times_s) > 1 else float("nan")
    print(f"  music: {args.duration_s:.1f} s demo music at {args.tempo_bpm:.1f} BPM; "
          f"tracker found {len(beat_times_s)} beats, {tempo_bpm:.1f} BPM")
    motion = sway_motion(beat_times_s, args.duration_s)
    args.out.mkdir(parents=True, exist_ok=True)
    sf.write(args.out / "demo_music.wav", y, sr)
    npz = save_npz(args.out / "demo_motion.npz", motion)
    print(f"  wrote {args.out / 'demo_music.wav'} and {npz} ({motion.num_frames} frames at {motion.fps:g} fps)")
    return 0
