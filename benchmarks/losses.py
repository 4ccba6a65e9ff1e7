"""OT + GW objective of one training step, forward and backward, ours against POT's reference path.

One MDOT-Net step needs six dance cost matrices for the unbiased OT of eq. (8) (five with
gradients), six Sinkhorn solves, and one entropic GW (eq. 10) between the generated-generated
dance costs and the music embedding's L1 distances. Both paths below compute exactly that on the
same random inputs (m samples of ``frames`` poses of 24 joints per batch):

- **reference**: the cost matrices written the obvious vectorised way (an ``einsum`` of all pairwise
  traces, ``arccos``, square, sum; plain autograd), ``ot.sinkhorn2(..., method="sinkhorn_log")``
  for each OT term, and
  ``ot.gromov.entropic_gromov_wasserstein2`` (inner Sinkhorn capped at L iterations), all
  differentiated by autograd through POT's torch backend;
- **ours**: :mod:`training.losses` (matmul traces with a hand-written backward, one batched
  log-domain Sinkhorn for the six OT terms, GW with the envelope gradient).

Then a whole training step of the default config (generator forward and backward included) on
synthetic windows, in ms per step and beats per second.

Usage::

    python benchmarks/losses.py [--m 128] [--frames 10 20] [--repeats 3]

Runs on one torch thread; on a shared machine, run it when nothing else is busy.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import ot
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mdot_live.core import rotations as R  # noqa: E402
from training import losses as L  # noqa: E402

EPS, EPS_GW, ITERS, PROJ = 0.1, 0.5, 30, 20


def _batch(gen, m, frames, grad):
    rot = R.axis_angle_to_matrix(0.5 * torch.randn(m, frames, 24, 3, generator=gen))
    trans = torch.randn(m, frames, 3, generator=gen) * 0.2
    if grad:
        rot.requires_grad_(True)
        trans.requires_grad_(True)
    return rot, trans


def _inputs(m, frames, seed=0):
    gen = torch.Generator().manual_seed(seed)
    g, h = _batch(gen, m, frames, True), _batch(gen, m, frames, True)
    x, y = _batch(gen, m, frames, False), _batch(gen, m, frames, False)
    emb_g = torch.randn(m, 32, generator=gen, requires_grad=True)
    emb_h = torch.randn(m, 32, generator=gen, requires_grad=True)
    return g, h, x, y, emb_g, emb_h


def naive_rotation_cost(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Eq. (5) the obvious way: all pairwise traces by einsum, arccos, square, sum (autograd backward)."""
    tr = torch.einsum("itjab,ktjab->iktj", a, b)
    theta = torch.acos(((tr - 1.0) * 0.5).clamp(-1.0 + 1e-6, 1.0 - 1e-6))
    return (theta * theta).sum((-2, -1))


def objective(inputs, *, path: str):
    g, h, x, y, emb_g, emb_h = inputs

    def cost(a, b):
        if path == "reference":
            return naive_rotation_cost(a[0], b[0]) + 10.0 * L.translation_cost_matrix(a[1], b[1])
        return L.dance_cost_matrix(a[0], a[1], b[0], b[1], translation_weight=10.0, method="trace")

    c_gx, c_hx, c_gy, c_hy, c_gh = cost(g, x), cost(h, x), cost(g, y), cost(h, y), cost(g, h)
    with torch.no_grad():
        c_xy = cost(x, y)
    d = L.music_cost_matrix(emb_g, emb_h)
    if path == "ours":
        ot_value = L.unbiased_ot(c_gx, c_hx, c_gy, c_hy, c_gh, c_xy, eps=EPS, n_iter=ITERS).value
        gw = L.gw_loss(c_gh, d, eps=EPS_GW, n_outer=PROJ, n_iter=ITERS)
        return ot_value + gw
    m = c_gh.shape[0]
    u = torch.full((m,), 1.0 / m)
    scale = c_xy.mean()
    terms = [ot.sinkhorn2(u, u, c / scale, EPS, method="sinkhorn_log", numItermax=ITERS, stopThr=0.0) * scale
             for c in (c_gx, c_hx, c_gy, c_hy, c_gh, c_xy)]
    ot_value = terms[0] + terms[1] + terms[2] + terms[3] - 2 * terms[4] - 2 * terms[5]
    cn, dn = c_gh / c_gh.mean(), d / d.mean()
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gw = ot.gromov.entropic_gromov_wasserstein2(cn, dn, u, u, loss_fun="square_loss", epsilon=2 * EPS_GW,
                                                    symmetric=True, max_iter=PROJ, tol=0.0, numItermax=ITERS,
                                                    stopThr=0.0)
    return ot_value + gw


def _time(fn, repeats):
    fwd, bwd = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        value = fn()
        t1 = time.perf_counter()
        value.backward()
        t2 = time.perf_counter()
        fwd.append(t1 - t0)
        bwd.append(t2 - t1)
    return statistics.median(fwd) * 1e3, statistics.median(bwd) * 1e3


def training_step_ms(repeats: int) -> tuple[float, int]:
    """Median ms of a theta step of the default config on synthetic windows, and beats per step."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from synthetic_beats import synthetic_segments
    from training.trainer import Trainer
    from training.windows import build_window_data
    from training.config import load_train_config
    from mdot_live.core.paths import CONFIG_DIR

    cfg = load_train_config(CONFIG_DIR / "train" / "mdot.yaml")
    segs = synthetic_segments(n_sequences=8, n_beats=200, styles=("waltz", "tango", "cha-cha", "rumba"))
    data = build_window_data(segs, beats_per_sample=cfg.beats_per_sample, context_beats=cfg.context_beats)
    trainer = Trainer(cfg, data)
    times = []
    batches = trainer._batches(0)
    for i in range(repeats + 1):
        gen_b, real_b, noise = next(batches)
        trainer.step = 1  # a theta step (step % n_gen > 0)
        t0 = time.perf_counter()
        trainer._mdot_step(gen_b, real_b, noise)
        if i:
            times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3, 2 * cfg.batch_size * cfg.beats_per_sample


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--m", type=int, default=128)
    parser.add_argument("--frames", type=int, nargs="+", default=[10, 20])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, POT {ot.__version__}, 1 thread, m = {args.m}, L = {ITERS}, M = {PROJ}")
    print(f"{'poses/sample':>12} {'path':>10} {'fwd ms':>9} {'bwd ms':>9} {'total ms':>9}")
    for frames in args.frames:
        rows = {}
        for path in ("reference", "ours"):
            inputs = _inputs(args.m, frames)
            fwd, bwd = _time(lambda: objective(inputs, path=path), args.repeats)
            rows[path] = fwd + bwd
            print(f"{frames:>12} {path:>10} {fwd:9.1f} {bwd:9.1f} {fwd + bwd:9.1f}")
        print(f"{frames:>12} {'ratio':>10} {'':>9} {'':>9} {rows['reference'] / rows['ours']:8.1f}x  (reference / ours)")
    step_ms, beats = training_step_ms(args.repeats)
    print(f"training step (default config, generator included): {step_ms:.0f} ms, "
          f"{beats / (step_ms / 1e3):.0f} beats/s of training ({beats} beats per step)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
