"""``python -m training.train`` and ``mdot train``: train MDOT-Net (paper Algorithm 3) or a baseline.

The options are defined here, once, for both (``torchrun -m training.train`` runs this module);
the work is :func:`training.trainer.train` with a :class:`training.config.TrainConfig`. This
module imports nothing heavy, so ``mdot --help`` stays fast.
"""

from __future__ import annotations

__all__ = ["add_train_arguments", "check_train_arguments", "main", "run_from_args"]


def add_train_arguments(parser) -> None:
    """The options of ``mdot train`` (shared with ``python -m training.train`` under torchrun)."""
    parser.add_argument("--config", required=True, help="training YAML, or the name of one in configs/train/: shipped (the shipped model), mdot (the paper's settings), no_gw, wgan, lstm_l2")
    parser.add_argument("--cache", help="prepared data folder (default: the user cache 'prepared')")
    parser.add_argument("--out", help="output folder for checkpoints and log.csv (default: the config's out_dir)")
    parser.add_argument("--resume", help="training checkpoint to continue from (e.g. OUT/last.pt)")
    parser.add_argument("--epochs", type=int, help="override the config's epochs")
    parser.add_argument("--max-minutes", type=float, help="stop at the first epoch end past this wall time")
    parser.add_argument("--max-cpu-minutes", type=float,
                        help="stop at the first epoch end past this much process CPU time (a budget that "
                             "does not depend on what else runs on the machine)")
    parser.add_argument("--seed", type=int, help="override the config's seed")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def check_train_arguments(args) -> None:
    """The numeric options of :func:`add_train_arguments`, before any data is loaded."""
    from mdot_live.core.checks import check_number, check_seed

    check_number(args.epochs, "--epochs", low=1, high=10**6, integer=True)
    check_number(args.max_minutes, "--max-minutes", low=0.0, low_open=True)
    check_number(args.max_cpu_minutes, "--max-cpu-minutes", low=0.0, low_open=True)
    if args.seed is not None:
        check_seed(args.seed)


def main(argv: list[str] | None = None) -> int:
    """``python -m training.train`` (also what ``torchrun`` runs); same options as ``mdot train``."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m training.train")
    add_train_arguments(parser)
    return run_from_args(parser.parse_args(argv))


def run_from_args(args) -> int:
    from training.config import load_train_config
    from training.trainer import train, _world

    check_train_arguments(args)
    cfg = load_train_config(args.config, cache=args.cache, out_dir=args.out, epochs=args.epochs,
                            max_minutes=args.max_minutes, max_cpu_minutes=args.max_cpu_minutes, seed=args.seed)
    final = train(cfg, resume=args.resume, progress=not args.no_progress)
    if _world()[0] == 0:
        print(f"final checkpoint: {final}")
    return 0


if __name__ == "__main__":
    from mdot_live.core.entry import run_tool

    raise SystemExit(run_tool(main, "python -m training.train"))
