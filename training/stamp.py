"""Add the training-data facts newer code reads to a checkpoint written before they were stored.

Checkpoints from before ``metadata["style_stats"]`` existed (beat-level hint, floor height and
posture limit per style, :func:`training.windows.style_stats`) get it computed from the same training
split of the prepared cache, exactly as training now stores it. Weights are untouched.

``python -m training.stamp CKPT [CKPT ...] --config shipped --cache DIR``
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mdot_live.dance.checkpoint import load_checkpoint, save_checkpoint

__all__ = ["stamp_checkpoint"]


def stamp_checkpoint(path: str | Path, stats: dict[str, dict[str, float]]) -> bool:
    """Write ``stats`` into the checkpoint's metadata unless it has them; True when it changed."""
    ckpt = load_checkpoint(path)
    if "style_stats" in ckpt.metadata:
        return False
    ckpt.metadata["style_stats"] = {k: dict(v) for k, v in stats.items()}
    save_checkpoint(path, ckpt)
    return True


def main(argv: list[str] | None = None) -> int:
    from mdot_live.core.errors import CheckpointError
    from training.windows import build_window_data, load_segments, style_stats
    from training.config import load_train_config

    parser = argparse.ArgumentParser(prog="python -m training.stamp", description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoints", nargs="+", type=Path)
    parser.add_argument("--config", required=True, help="the training config (its split and window sizes)")
    parser.add_argument("--cache", required=True, help="the prepared cache the checkpoints were trained on")
    args = parser.parse_args(argv)
    missing = [str(p) for p in args.checkpoints if not p.is_file()]
    if missing:  # named before the data is read
        raise CheckpointError(f"checkpoint not found: {', '.join(missing)}")
    cfg = load_train_config(args.config, cache=args.cache)
    data = build_window_data(load_segments(cfg), beats_per_sample=cfg.beats_per_sample,
                             context_beats=cfg.context_beats)
    stats = style_stats(data)
    for style, v in stats.items():
        print(f"{style}: " + ", ".join(f"{k} {x:.3f}" for k, x in v.items()))
    for path in args.checkpoints:
        print(f"{path}: {'stamped' if stamp_checkpoint(path, stats) else 'already has them'}")
    return 0


if __name__ == "__main__":
    from mdot_live.core.entry import run_tool

    raise SystemExit(run_tool(main, "python -m training.stamp"))
