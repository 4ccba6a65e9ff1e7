"""``mdot generate``: a dance for a song file, written as AIST++ ``.npz``, ``.bvh`` or ``.mp4``."""

from __future__ import annotations

import argparse
from pathlib import Path

FORMATS = (".npz", ".bvh", ".mp4")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "generate", help="generate a dance for a song file (npz, bvh or mp4)",
        description="Generate a dance for any song (mp3/wav/flac) with MDOT-Net: offline beats and features of "
                    "the whole song, one generator step per beat, timed by the live performance's scheduler with "
                    "its beat lock (each beat's kinematic accent on the beat) unless --no-beat-lock. Without "
                    "--checkpoint the shipped one is used.")
    p.add_argument("--audio", required=True, type=Path, help="song file")
    p.add_argument("--style", default="waltz", help="waltz, tango, cha-cha or rumba (default waltz)")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--checkpoint", type=Path, default=None, help="generator checkpoint (default: the shipped one)")
    p.add_argument("--beats", type=Path, default=None,
                   help="beat times to dance to, one per line (e.g. from `mdot beats --out`); default: librosa's "
                        "offline beats brought to the style's beat level")
    p.add_argument("--no-beat-lock", action="store_true",
                   help="plain slerp retiming (key pose 0 of each beat on the beat) instead of the live scheduler's "
                        "beat lock")
    p.add_argument("--out", required=True, type=Path, help="output file: .npz (AIST++ keys), .bvh or .mp4")
    p.set_defaults(func=run)


def run(args) -> int:
    from mdot_live.core import shutdown
    from mdot_live.core.checks import check_output, check_seed

    check_seed(args.seed)
    check_output(args.out, "--out", suffixes=FORMATS)  # before minutes of generation and rendering
    import torch

    torch.set_num_threads(1)
    from mdot_live.dance.generator import Generator
    from mdot_live.live.offline import dance_to_audio

    gen = Generator.load(args.checkpoint)
    given = None
    if args.beats is not None:
        from mdot_live.beats.level import read_beat_times

        given = read_beat_times(args.beats)
    shutdown.check()
    motion, beats = dance_to_audio(args.audio, generator=gen, style=args.style, seed=args.seed, beats_s=given,
                                  beat_lock=not args.no_beat_lock)
    for note in motion.meta.get("notes", ()):
        print(f"mdot generate: {note}")
    shutdown.check()
    write_motion(args.out, motion, audio=args.audio, offsets=gen.rest_offsets)
    fix = motion.meta.get("beat_level_fix")
    level = (f"beats {fix['action']} from a {fix['from_interval_s']:.2f} s interval" if isinstance(fix, dict)
             else fix or "beats at the style's level")
    print(f"{args.out}: {motion.num_frames} frames ({motion.duration_s:.1f} s, {len(beats)} beats, "
          f"style {args.style}, seed {args.seed}; {level}; beat lock {'off' if args.no_beat_lock else 'on'})")
    return 0


def write_motion(path: Path, motion, *, audio: Path | None = None, offsets=None) -> Path:
    """Write ``motion`` by the file's suffix: ``.npz``, ``.bvh`` (mdot_live.export.bvh), ``.mp4`` (mdot_live.export.video).

    ``audio`` is muxed into an ``.mp4``; ``offsets`` (24, 3) is the rest skeleton of a ``.bvh``
    (the generator checkpoint's; the canonical one when omitted).
    """
    from mdot_live.core.errors import ConfigError

    suffix = path.suffix.lower()
    if suffix == ".npz":
        from mdot_live.export.npz import save_npz

        return save_npz(path, motion)
    try:
        if suffix == ".bvh":
            from mdot_live.export.bvh import save_bvh

            save_bvh(path, motion, offsets=offsets)
            return path
        if suffix == ".mp4":
            from mdot_live.export.video import render_motions

            render_motions(path, [motion], [f"MDOT-Net, {motion.meta.get('style', '')}"], audio_path=audio)
            return path
    except ImportError as exc:
        raise ConfigError(f"{path}: {suffix} export is not available in this build ({exc})") from exc
    raise ConfigError(f"{path}: unknown output format {suffix!r}; use one of {', '.join(FORMATS)}")
