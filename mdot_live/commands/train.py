"""``mdot train``: train MDOT-Net or a baseline (paper Algorithm 3) on the prepared dataset."""

from __future__ import annotations


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "train", help="train MDOT-Net or a baseline on the prepared data",
        description="Train with a config of configs/train/ (shipped, mdot, no_gw, lstm_l2, wgan); checkpoints and "
                    "log.csv go to the config's out_dir (or --out). For several processes run "
                    "`torchrun --nproc_per_node N -m training.train --config ...`.")
    from training.train import add_train_arguments

    add_train_arguments(p)
    p.set_defaults(func=_run)


def _run(args) -> int:
    from training.train import run_from_args

    return run_from_args(args)
