"""``mdot data download|prepare|show``: the Tang et al. dataset, fetched, prepared and looked at."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("data", help="dataset: download, prepare (IK, re-timing, features), show a fit")
    sub = p.add_subparsers(dest="data_command", metavar="ACTION")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    d = sub.add_parser("download", help="fetch the public dataset repository (resumable)")
    d.add_argument("--dest", required=True, type=Path, help="folder to unpack into")
    d.add_argument("--url", default=None, help="archive URL (default: the GitHub repository's zip)")
    d.set_defaults(func=_download)

    q = sub.add_parser("prepare", help="fit SMPL rotations, re-time, extract music features; write a cache")
    q.add_argument("--data", type=Path, default=None, help="dataset folder (default: the shared copy)")
    q.add_argument("--cache", type=Path, default=None, help="output folder (default: the user cache 'prepared')")
    q.add_argument("--timing", choices=("retimed", "raw"), default="retimed",
                   help="warp each dance onto its music's beats (default) or keep the files' timing")
    q.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    q.set_defaults(func=_prepare)

    s = sub.add_parser("show", help="render the fitted skeleton beside the raw points, with the music")
    s.add_argument("sequence", help="sequence folder name, e.g. DANCE_W_1")
    s.add_argument("--out", required=True, type=Path, help="output .mp4 or .gif")
    s.add_argument("--data", type=Path, default=None, help="dataset folder (default: the shared copy)")
    s.add_argument("--seconds", type=float, default=None, help="render only the first SECONDS")
    s.add_argument("--fps", type=float, default=25.0, help="video frame rate (default 25)")
    s.set_defaults(func=_show)


def _data_dir(path: Path | None) -> Path:
    from mdot_live.core.errors import DataError
    from mdot_live.core.paths import shared_dance_dataset

    if path is not None:
        return path
    found = shared_dance_dataset()
    if found is None:
        raise DataError("no dataset folder given and no shared copy found: pass --data DIR "
                        "(or fetch it with `mdot data download --dest DIR`)")
    return found


def _download(args: argparse.Namespace) -> int:
    from training.data.download import DEFAULT_URL, download_dataset

    root = download_dataset(args.dest, url=args.url or DEFAULT_URL)
    print(f"dataset unpacked in {root}")
    return 0


def _prepare(args: argparse.Namespace) -> int:
    import torch

    from mdot_live.core.checks import check_number
    from training.data.prepare import prepare_dataset

    check_number(args.jobs, "--jobs", low=1, high=1024, integer=True)
    torch.set_num_threads(1)
    report = prepare_dataset(_data_dir(args.data), args.cache, timing=args.timing, jobs=args.jobs)
    t = report["total"]
    print(f"prepared {t['sequences']} sequences ({t['frames']} frames, {t['seconds']:.0f} s) in "
          f"{t['elapsed_s']:.1f} s ({t['skipped_unchanged']} unchanged, skipped)")
    print(f"IK: bone direction error mean {t['ik_bone_direction_error_deg']['mean']:.2g} deg "
          f"(max {t['ik_bone_direction_error_deg']['max']:.2g}), MPJPE {t['ik_mpjpe_cm']:.2f} cm")
    for style, s in t["styles"].items():
        if "beat_matching_before" in s:
            after = (f", after {s['beat_matching_after']:.3f} (chance {s['chance_after']:.3f})"
                     if "beat_matching_after" in s else "")
            print(f"  {style}: beat matching before {s['beat_matching_before']:.3f} "
                  f"(chance {s['chance_before']:.3f}){after}")
    for prob in t["problems"]:
        print(f"  skipped {prob['sequence']}: {prob['error']}")
    return 0 if not t["problems"] else 1


def _show(args: argparse.Namespace) -> int:
    from mdot_live.core.checks import check_number, check_output
    from training.data.show import show_sequence

    check_number(args.seconds, "--seconds", low=0.0, low_open=True)
    check_number(args.fps, "--fps", low=0.0, high=240.0, low_open=True)
    check_output(args.out, "--out", suffixes=(".mp4", ".gif"))
    out = show_sequence(_data_dir(args.data) / args.sequence, args.out, seconds=args.seconds, fps=args.fps)
    print(f"wrote {out}")
    return 0
