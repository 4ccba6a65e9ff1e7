"""How strongly each loss term pulls on the generator: gradient norms of OT and GW at a checkpoint.

A weight in the training config is only meaningful against the other terms' gradients, not their
values: GW works on mean-normalised costs (values near 1) while OT is in cost units (hundreds), and
RMSprop normalises the summed gradient, so a term whose gradient is a tiny fraction of the other's
has no say in the update. Run::

    python -m training.loss_balance --config shipped --cache DIR CHECKPOINT

It prints, for a few training batches of the checkpoint's run, |grad OT|, |grad GW| (weight 1) and
their ratio and cosine, i.e. the GW weight that would give the two equal pull.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import numpy as np
import torch


def gradient_balance(trainer, *, batches: int = 3, epoch: int = 0) -> list[dict[str, float]]:
    """Per batch: OT and GW values and the norms of their generator gradients (GW at weight 1).

    ``trainer`` is a :class:`training.trainer.Trainer` of an MDOT-Net run (with GW). Nothing is
    updated: the optimiser step is skipped, and the config's ``gw_weight`` is restored afterwards.
    """
    if not trainer.cfg.uses_gw:
        raise ValueError(f"method {trainer.cfg.method!r} has no GW term")
    weight, step = trainer.cfg.gw_weight, trainer.step
    own_step = trainer.gen_opt.__dict__.get("step")  # an instance attribute, if torch set one
    trainer.gen_opt.step = lambda *a, **k: None

    def flat_grad() -> torch.Tensor:
        return torch.cat([(p.grad if p.grad is not None else torch.zeros_like(p)).flatten()
                          for p in trainer.model.parameters()])

    rows = []
    try:
        for i, (gen_b, real_b, noise) in enumerate(trainer._batches(epoch)):
            if i >= batches:
                break
            trainer.step = 1  # a generator (theta) step, not the embedding's ascent
            trainer.cfg.gw_weight = 0.0
            ot_only = trainer._mdot_step(gen_b, real_b, noise)
            g_ot = flat_grad().clone()
            trainer.cfg.gw_weight = 1.0
            both = trainer._mdot_step(gen_b, real_b, noise)
            g_gw = flat_grad() - g_ot  # the loss is linear in the weight
            rows.append({"ot": ot_only.ot, "gw": both.gw, "grad_ot": float(g_ot.norm()),
                         "grad_gw": float(g_gw.norm()), "ratio": float(g_gw.norm() / g_ot.norm()),
                         "cosine": float(torch.nn.functional.cosine_similarity(g_ot, g_gw, dim=0))})
    finally:
        trainer.cfg.gw_weight, trainer.step = weight, step
        if own_step is None:
            del trainer.gen_opt.step  # back to the class's method
        else:
            trainer.gen_opt.step = own_step
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("checkpoint", help="a training checkpoint (epoch_NNNN.pt or last.pt) of a run with GW")
    p.add_argument("--config", required=True, help="the run's training YAML")
    p.add_argument("--cache", help="prepared-data cache (default: the config's)")
    p.add_argument("--batches", type=int, default=3)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    from mdot_live.core.checks import check_number
    from mdot_live.core.errors import CheckpointError
    from training.trainer import Trainer
    from training.windows import build_window_data, load_segments
    from training.config import load_train_config

    check_number(args.batches, "--batches", low=1, high=10**6, integer=True)
    if not Path(args.checkpoint).is_file():  # named before the data is read
        raise CheckpointError(f"checkpoint not found: {args.checkpoint}")
    cfg = load_train_config(args.config, cache=args.cache)
    data = build_window_data(load_segments(cfg), beats_per_sample=cfg.beats_per_sample,
                             context_beats=cfg.context_beats)
    trainer = Trainer(cfg, data)
    trainer.restore(args.checkpoint)
    rows = gradient_balance(trainer, batches=args.batches)
    print("batch | OT | GW | |grad OT| | |grad GW| (weight 1) | ratio | cosine")
    for i, r in enumerate(rows):
        print(f"{i} | {r['ot']:.1f} | {r['gw']:.3f} | {r['grad_ot']:.4g} | {r['grad_gw']:.4g} | {r['ratio']:.3g} | "
              f"{r['cosine']:+.3f}")
    ratio = float(np.median([r["ratio"] for r in rows]))
    print(f"median ratio {ratio:.3g}: a GW weight of {1 / ratio:.0f} would give GW the pull of OT")
    return 0


if __name__ == "__main__":
    from mdot_live.core.entry import run_tool

    raise SystemExit(run_tool(main, "python -m training.loss_balance"))
