"""Training MDOT-Net (paper Algorithm 3) and its baselines: the :class:`Trainer` and :func:`train`.

One step of Algorithm 3 draws two independent mini-batches of music-dance windows and noise,
generates both, and either descends :math:`\\overline{OT}_\\epsilon + GW_\\varepsilon` with the
generator (``step % n_gen > 0``) or ascends :math:`GW_\\varepsilon` with the music embedding ``f``
(the critic of the music-dance correspondence). ``method: lstm_l2`` and ``method: wgan`` train the
baselines of :mod:`training.baselines` on the same windows.

A training sample is a *window* of ``beats_per_sample`` consecutive beats of one sequence:
the generator gets, for each beat, the music of the interval that just ended and the duration of
the coming one (causal, as live), after a warm-up of up to ``context_beats`` earlier beats, and
continues from the real pose before the window (with ``seed_replay``, a share of the windows
continues from the last pose of a window generated in an earlier step instead). Generated and real windows are compared in the
heading frame of that start pose. The data side of OT draws real windows of the same styles (from
every training sequence, motion-only ones included).

Reproducible: the window order, the data draws and the noise of epoch ``e`` are functions of
``(seed, e)`` only, so ``--resume`` from an epoch checkpoint continues exactly as an uninterrupted
run, and a ``torchrun`` run over W processes (each generating ``m / W`` of every batch, gathered
before OT and GW) follows the same trajectory as one process.
"""

from __future__ import annotations

import csv
import math
import os
import subprocess
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch import nn

from mdot_live.core.errors import CheckpointError, ConfigError
from mdot_live.core.paths import REPO_ROOT
from mdot_live.dance.checkpoint import checkpoint_from_model, load_checkpoint, save_checkpoint
from mdot_live.dance.model import MDOTGenerator, ModelConfig
from training import losses as L
from training.config import TrainConfig
from training.music_embedding import MusicEmbedding
from training.windows import (WindowData, build_window_data, canonicalize, load_segments, music_stats,
                              seed_pose_bank, style_stats, window_batch)

__all__ = ["StepLosses", "Trainer", "train"]

REPLAY_PER_STYLE = 512
"""Generated end poses kept per style for ``seed_replay`` (a few steps' worth at m = 128)."""


def _world() -> tuple[int, int]:
    import torch.distributed as dist

    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def _gather(t: torch.Tensor) -> torch.Tensor:
    """Concatenate ``t`` over ranks (rank order); only the local part carries gradients."""
    import torch.distributed as dist

    rank, world = _world()
    if world == 1:
        return t
    parts = [torch.empty_like(t) for _ in range(world)]
    dist.all_gather(parts, t.detach().contiguous())
    parts[rank] = t
    return torch.cat(parts)


def _unwrap(m: nn.Module) -> nn.Module:
    return m.module if hasattr(m, "module") else m


# ============================================================================ the trainer

@dataclass
class StepLosses:
    ot: float = float("nan")
    gw: float = float("nan")
    loss: float = float("nan")
    phase: str = "theta"


class Trainer:
    """Holds the networks, optimisers and data of one run; :meth:`run_epoch` does one epoch."""

    def __init__(self, cfg: TrainConfig, data: WindowData) -> None:
        self.cfg, self.data = cfg, data
        self.rank, self.world = _world()
        if cfg.batch_size % self.world:
            raise ConfigError(f"batch_size {cfg.batch_size} is not divisible by the {self.world} processes")
        torch.manual_seed(cfg.seed)
        model_kw = dict(cfg.model)
        if cfg.method == "lstm_l2":
            model_kw.setdefault("context_cell", "lstm")
            model_kw.setdefault("noise_dim", 0)
        self.model_config = ModelConfig(music_dim=data.music_dim, num_styles=len(data.styles), **model_kw)
        self.model = MDOTGenerator(self.model_config)
        mean, std = music_stats(data)
        self.model.music_mean.copy_(mean)
        self.model.music_std.copy_(std)
        k = data.beats_per_sample
        music_numel = k * self.model_config.frames_per_beat * data.music_dim
        self.critics: dict[str, nn.Module] = {}
        if cfg.uses_gw:
            self.critics["f"] = MusicEmbedding(music_numel, cfg.embed_dim)
        if cfg.method == "wgan":
            from training.baselines import NODE_CHANNELS, DanceCritic, PairCritic

            frames = k * self.model_config.frames_per_beat
            self.critics["dance"] = DanceCritic()
            self.critics["pair"] = PairCritic(music_numel, frames * 24 * NODE_CHANNELS)
        self.gen_opt = self._optimizer(self.model.parameters())
        self.critic_opt = (self._optimizer([p for c in self.critics.values() for p in c.parameters()])
                           if self.critics else None)
        self.ddp_model, self.ddp_critics = self.model, dict(self.critics)
        if self.world > 1:
            from torch.nn.parallel import DistributedDataParallel as DDP

            self.ddp_model = DDP(self.model)
            self.ddp_critics = {n: DDP(c) for n, c in self.critics.items()}
        self.ema = None
        if cfg.ema_decay is not None:
            if not 0.0 < cfg.ema_decay < 1.0:
                raise ConfigError(f"ema_decay must lie in (0, 1), got {cfg.ema_decay}")
            self.ema = MDOTGenerator(self.model_config)
            self.ema.load_state_dict(self.model.state_dict())
            self.ema.requires_grad_(False)
        self.replay: dict[int, tuple[torch.Tensor, torch.Tensor]] = {}  # style id -> canonical end poses
        self.epoch = 0
        self.step = 0
        self.cpu_s = 0.0  # process CPU seconds of this run so far (the budget of --max-cpu-minutes)

    def _optimizer(self, params):
        if self.cfg.optimizer == "rmsprop":
            return torch.optim.RMSprop(params, lr=self.cfg.lr)
        return torch.optim.Adam(params, lr=self.cfg.lr, betas=(0.5, 0.9))

    @property
    def steps_per_epoch(self) -> int:
        return max(1, len(self.data.gen_starts) // (2 * self.cfg.batch_size))

    # ------------------------------------------------------------------ batches
    def _epoch_plan(self, epoch: int):
        """Window order, data draws and noise of an epoch: functions of (seed, epoch) only."""
        rng = np.random.default_rng([self.cfg.seed, epoch])
        order = rng.permutation(self.data.gen_starts)
        noise_gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
        return rng, order, noise_gen

    def _batches(self, epoch: int):
        m, k = self.cfg.batch_size, self.data.beats_per_sample
        rng, order, noise_gen = self._epoch_plan(epoch)
        for i in range(self.steps_per_epoch):
            starts = order[i * 2 * m:(i + 1) * 2 * m]
            styles = self.data.style_id[torch.as_tensor(starts)].numpy()
            real = np.array([rng.choice(self.data.data_starts[int(s)]) for s in styles])
            noise = torch.randn(2 * m, k, self.model_config.noise_dim, generator=noise_gen)
            per = m // self.world
            local = np.arange(self.rank * per, (self.rank + 1) * per)
            local = np.concatenate([local, local + m])  # this rank's part of both mini-batches
            gen_b = window_batch(self.data, starts[local])
            if self.cfg.seed_replay > 0:  # drawn now, after the previous step has filled the buffer
                self._replay_seeds(gen_b, styles, local)
            yield gen_b, window_batch(self.data, real[local]), noise[local]

    # ------------------------------------------------------------------ seed replay
    def _replay_seeds(self, gen_b: dict, styles: np.ndarray, local: np.ndarray) -> None:
        """Start a share ``seed_replay`` of the windows from generated end poses of their style.

        Live, the decoder goes on from its own poses for a whole song, while a window otherwise
        always starts from a real pose; over a song the model's small biases then add up
        (checkpoints trained without seed replay crouched ever deeper; docs/experiments.md). A
        replayed start is the last pose of a window generated in an earlier step (a replayed
        window's end goes back in, so chains of windows form across steps), and OT then scores what
        the generator does from its own states. Draws are functions of ``(seed, step)`` and of the
        buffer, which every process fills from the gathered batch: resume and ``torchrun`` stay exact.
        """
        rng = np.random.default_rng([self.cfg.seed, self.step, 1])
        use = rng.random(len(styles)) < self.cfg.seed_replay
        where = rng.random(len(styles))
        for j_local, j in enumerate(local):
            buf = self.replay.get(int(styles[j]))
            if use[j] and buf is not None:
                i = int(where[j] * len(buf[0]))
                gen_b["seed_rotations"][j_local] = buf[0][i]
                gen_b["seed_translation"][j_local] = buf[1][i]

    @torch.no_grad()
    def _remember(self, rot: torch.Tensor, trans: torch.Tensor, gen_b: dict) -> None:
        """With ``seed_replay``, keep the last poses of this step's generated windows ``(B, T, ...)``,
        canonical, by style, gathered in the global batch order (every process keeps the same buffer)."""
        if self.cfg.seed_replay <= 0:
            return
        order = lambda t: torch.cat(self._halves(_gather(t.detach())))  # noqa: E731
        rot, trans, style = order(rot[:, -1]), order(trans[:, -1]), order(gen_b["style"])
        rot, trans, _, _ = canonicalize(rot, trans, rot[:, None], trans[:, None])
        for s in torch.unique(style).tolist():
            sel = style == s
            old_r, old_t = self.replay.get(s, (rot[:0], trans[:0]))
            self.replay[s] = (torch.cat([old_r, rot[sel]])[-REPLAY_PER_STYLE:],
                              torch.cat([old_t, trans[sel]])[-REPLAY_PER_STYLE:])

    # ------------------------------------------------------------------ pieces
    def _generate(self, b: dict, noise: torch.Tensor):
        rot, trans = self.ddp_model(b["music"], b["duration_s"], noise, b["style"], b["seed_rotations"],
                                    b["seed_translation"], context_music=b["context_music"],
                                    context_duration_s=b["context_duration_s"], context_lengths=b["context_lengths"])
        return rot.flatten(1, 2), trans.flatten(1, 2)

    def _normalised_music(self, b: dict) -> torch.Tensor:
        return (b["music"] - self.model.music_mean) / self.model.music_std

    def _halves(self, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Split a gathered (2m, ...) tensor, laid out as [rank0: A, B | rank1: A, B | ...], into A and B."""
        per = t.shape[0] // self.world // 2
        parts = t.reshape(self.world, 2, per, *t.shape[1:])
        return parts[:, 0].flatten(0, 1), parts[:, 1].flatten(0, 1)

    # ------------------------------------------------------------------ one step per method
    def _mdot_step(self, gen_b: dict, real_b: dict, noise: torch.Tensor) -> StepLosses:
        cfg = self.cfg
        update_f = cfg.uses_gw and self.step % cfg.n_gen == 0
        with torch.set_grad_enabled(not update_f):
            rot, trans = self._generate(gen_b, noise)
        self._remember(rot, trans, gen_b)
        g_rot, h_rot = self._halves(_gather(rot))
        g_tr, h_tr = self._halves(_gather(trans))

        def cost(ra, ta, rb, tb):
            return L.dance_cost_matrix(ra, ta, rb, tb, translation_weight=cfg.translation_weight,
                                       method=cfg.cost_method, velocity_weight=cfg.velocity_weight)

        c_gh = cost(g_rot, g_tr, h_rot, h_tr)
        out = StepLosses(phase="f" if update_f else "theta")
        total = torch.zeros(())
        if not update_f:
            x_rot, y_rot = self._halves(_gather(real_b["rotations"]))
            x_tr, y_tr = self._halves(_gather(real_b["root_translation"]))
            s_g, s_h = self._halves(_gather(gen_b["style"]))
            s_x, s_y = self._halves(_gather(real_b["style"]))
            with torch.no_grad():
                c_xy = cost(x_rot, x_tr, y_rot, y_tr)
            pen = cfg.style_cost * c_xy.mean()

            def styled(c, sa, sb):
                return c + pen * (sa[:, None] != sb[None, :]).to(c.dtype)

            ot_terms = L.unbiased_ot(styled(cost(g_rot, g_tr, x_rot, x_tr), s_g, s_x),
                                     styled(cost(h_rot, h_tr, x_rot, x_tr), s_h, s_x),
                                     styled(cost(g_rot, g_tr, y_rot, y_tr), s_g, s_y),
                                     styled(cost(h_rot, h_tr, y_rot, y_tr), s_h, s_y),
                                     styled(c_gh, s_g, s_h), styled(c_xy, s_x, s_y),
                                     eps=cfg.eps, n_iter=cfg.sinkhorn_iters)
            total = total + ot_terms.value
            out.ot = float(ot_terms.value.detach())
        if cfg.uses_gw:
            f = self.ddp_critics["f"]
            with torch.set_grad_enabled(update_f):
                emb = f(self._normalised_music(gen_b))
            e_g, e_h = self._halves(_gather(emb))
            d = self.critics["f"].distances(e_g, e_h)
            # C / mean(C) (scale-free in the dances) against the bounded music distances
            gw = L.gw_loss(c_gh / c_gh.mean().clamp_min(1e-12), d, eps=cfg.eps_gw, n_outer=cfg.gw_projections,
                           n_iter=cfg.sinkhorn_iters, normalize=False)
            out.gw = float(gw.detach())
            total = total + cfg.gw_weight * gw if not update_f else -gw
        out.loss = float(total.detach())
        opt = self.critic_opt if update_f else self.gen_opt
        opt.zero_grad(set_to_none=True)
        (total * self.world).backward()  # each rank holds the global loss; DDP averages the parts
        opt.step()
        return out

    def _l2_step(self, gen_b: dict, real_b: dict, noise: torch.Tensor) -> StepLosses:
        from training.baselines import l2_loss

        rot, trans = self._generate(gen_b, noise)
        loss = l2_loss(rot, trans, gen_b["rotations"], gen_b["root_translation"])
        self.gen_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.gen_opt.step()
        return StepLosses(loss=float(loss.detach()), phase="theta")

    def _wgan_step(self, gen_b: dict, real_b: dict, noise: torch.Tensor) -> StepLosses:
        from training.baselines import dance_features, gradient_penalty

        cfg = self.cfg
        dance, pair = self.ddp_critics["dance"], self.ddp_critics["pair"]
        music = self._normalised_music(gen_b)
        real = dance_features(gen_b["rotations"], gen_b["root_translation"])
        update_g = self.step % cfg.n_critic == cfg.n_critic - 1
        with torch.set_grad_enabled(update_g):
            rot, trans = self._generate(gen_b, noise)
            fake = dance_features(rot, trans)
        self._remember(rot, trans, gen_b)
        if update_g:
            loss = -(dance(fake).mean() + pair(music, fake).mean())
            self.gen_opt.zero_grad(set_to_none=True)
            loss.backward()
            self.gen_opt.step()
            return StepLosses(loss=float(loss.detach()), phase="theta")
        gp_gen = torch.Generator().manual_seed(self.cfg.seed * 7919 + self.step)
        w_dance = dance(fake).mean() - dance(real).mean()
        w_pair = pair(music, fake).mean() - pair(music, real).mean()
        loss = (w_dance + w_pair + cfg.gp_weight * (gradient_penalty(dance, real, fake, generator=gp_gen)
                                                    + gradient_penalty(pair, real, fake, condition=music,
                                                                       generator=gp_gen)))
        self.critic_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_opt.step()
        return StepLosses(ot=-float(w_dance.detach()), gw=-float(w_pair.detach()), loss=float(loss.detach()),
                          phase="critic")

    def learning_rate(self, step: int) -> float:
        """The learning rate of ``step``: linear warm-up, then constant or a cosine decay to ``lr_final``."""
        cfg = self.cfg
        lr = cfg.lr
        if cfg.lr_final is not None:
            progress = min(1.0, step / max(1, cfg.epochs * self.steps_per_epoch))
            lr = cfg.lr_final + 0.5 * (cfg.lr - cfg.lr_final) * (1.0 + math.cos(math.pi * progress))
        if cfg.warmup_steps:
            lr *= min(1.0, (step + 1) / cfg.warmup_steps)
        return lr

    def train_step(self, gen_b: dict, real_b: dict, noise: torch.Tensor) -> StepLosses:
        lr = self.learning_rate(self.step)
        for opt in (self.gen_opt, self.critic_opt):
            for group in (opt.param_groups if opt is not None else []):
                group["lr"] = lr
        fn = {"mdot": self._mdot_step, "lstm_l2": self._l2_step, "wgan": self._wgan_step}[self.cfg.method]
        out = fn(gen_b, real_b, noise)
        if self.ema is not None and out.phase == "theta":
            self._update_ema()
        self.step += 1
        return out

    @torch.no_grad()
    def _update_ema(self) -> None:
        """``ema = decay * ema + (1 - decay) * weights`` after each generator step (buffers copied)."""
        for e, p in zip(self.ema.parameters(), self.model.parameters()):
            e.lerp_(p, 1.0 - self.cfg.ema_decay)
        for e, b in zip(self.ema.buffers(), self.model.buffers()):
            e.copy_(b)

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self, *, wall_s: float, losses: dict, with_state: bool = True):
        cfg = self.cfg
        meta = {
            "method": cfg.method, "config_name": cfg.name, "config": asdict(cfg), "epochs": self.epoch, "steps": self.step,
            "wall_s": round(wall_s, 1), "cpu_s": round(self.cpu_s, 1), "losses": losses,
            "train_sequences": self.data.names,
            "train_beats": int(self.data.rotations.shape[0]), "windows": int(len(self.data.gen_starts)),
            "processes": self.world, "commit": _git_commit(), "torch": str(torch.__version__),
            "style_stats": style_stats(self.data),
        }
        state = None
        if with_state:
            state = {"generator_optimizer": self.gen_opt.state_dict(), "epoch": self.epoch, "step": self.step,
                     "wall_s": wall_s, "cpu_s": self.cpu_s,
                     "critics": {n: c.state_dict() for n, c in self.critics.items()},
                     "critic_optimizer": self.critic_opt.state_dict() if self.critic_opt else None,
                     # with an EMA the checkpoint's weights are the average; the trained ones resume from here
                     "weights": self.model.state_dict() if self.ema is not None else None,
                     "replay": {str(s): [r, t] for s, (r, t) in self.replay.items()}}
        from mdot_live.audio.features import FeatureConfig

        exported = self.ema if self.ema is not None else self.model
        return checkpoint_from_model(exported, feature_config=FeatureConfig().to_dict(), styles=self.data.styles,
                                     seed_poses=seed_pose_bank(self.data, seed=cfg.seed), metadata=meta,
                                     training_state=state)

    def restore(self, path: str | Path) -> float:
        """Load weights and optimiser states from a training checkpoint; returns its wall time."""
        ckpt = load_checkpoint(path)
        state = ckpt.training_state
        if state is None:
            raise CheckpointError(f"{path}: holds no training state (an export, not a training checkpoint)")
        if ckpt.model_config != self.model_config.to_dict():
            raise CheckpointError(f"{path}: its model config differs from this run's")
        if ckpt.metadata.get("method") != self.cfg.method:
            raise CheckpointError(f"{path}: trained with method {ckpt.metadata.get('method')!r}, not {self.cfg.method!r}")
        if self.ema is not None:
            if state.get("weights") is None:
                raise CheckpointError(f"{path}: trained without an EMA; cannot resume it with ema_decay set")
            self.ema.load_state_dict(ckpt.weights)
            self.model.load_state_dict(state["weights"])
        else:  # a run trained with an EMA continues from its trained weights, not the average
            self.model.load_state_dict(state["weights"] if state.get("weights") is not None else ckpt.weights)
        self.gen_opt.load_state_dict(state["generator_optimizer"])
        for name, c in self.critics.items():
            c.load_state_dict(state["critics"][name])
        if self.critic_opt is not None:
            self.critic_opt.load_state_dict(state["critic_optimizer"])
        self.epoch, self.step = int(state["epoch"]), int(state["step"])
        self.cpu_s = float(state.get("cpu_s", 0.0))
        self.replay = {int(s): (r, t) for s, (r, t) in (state.get("replay") or {}).items()}
        return float(state.get("wall_s", 0.0))


def _git_commit() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO_ROOT, capture_output=True, text=True,
                              timeout=5).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def train(cfg: TrainConfig, *, segments: Sequence | None = None, resume: str | Path | None = None,
          progress: bool = True) -> Path:
    """Run (or resume) a training; returns the path of the final checkpoint ``<out_dir>/final.pt``."""
    torch.set_num_threads(cfg.threads)
    _maybe_init_distributed()
    rank, world = _world()
    if segments is None:
        segments = load_segments(cfg)
    data = build_window_data(segments, beats_per_sample=cfg.beats_per_sample, context_beats=cfg.context_beats)
    trainer = Trainer(cfg, data)
    out_dir = Path(cfg.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    wall_before = trainer.restore(resume) if resume else 0.0
    log_path = out_dir / "log.csv"
    if rank == 0 and (not resume or not log_path.exists()):
        with open(log_path, "w", newline="") as fh:
            csv.writer(fh).writerow(["step", "epoch", "phase", "ot", "gw", "loss", "wall_s"])
    total_steps = cfg.epochs * trainer.steps_per_epoch
    if cfg.max_steps is not None:
        total_steps = min(total_steps, cfg.max_steps)
    bar = None
    if progress and rank == 0:
        from tqdm import tqdm

        bar = tqdm(total=total_steps, initial=min(trainer.step, total_steps), desc=f"mdot train ({cfg.method})",
                   mininterval=5.0, dynamic_ncols=True)
    t0 = time.perf_counter() - wall_before
    cpu0, cpu_before = time.process_time(), trainer.cpu_s
    epoch_losses: dict = {}
    stop = False
    while trainer.epoch < cfg.epochs and not stop:
        sums = {"ot": [], "gw": [], "loss": []}
        rows = []
        for gen_b, real_b, noise in trainer._batches(trainer.epoch):
            if cfg.max_steps is not None and trainer.step >= cfg.max_steps:
                stop = True
                break
            out = trainer.train_step(gen_b, real_b, noise)
            for key in sums:
                v = getattr(out, key)
                if out.phase == "theta" and np.isfinite(v):
                    sums[key].append(v)
            rows.append([trainer.step, trainer.epoch, out.phase, out.ot, out.gw, out.loss,
                         round(time.perf_counter() - t0, 2)])
            if bar is not None:
                bar.update(1)
                if sums["loss"]:  # the epoch's first step may be an f-step: keep the last postfix
                    bar.set_postfix(epoch=trainer.epoch, ot=_mean(sums["ot"]), gw=_mean(sums["gw"]),
                                    loss=_mean(sums["loss"]), refresh=False)
        if rank == 0 and rows:
            with open(log_path, "a", newline="") as fh:
                csv.writer(fh).writerows(rows)
        if stop and not rows:
            break
        trainer.epoch += 1
        epoch_losses = {k: _mean(v) for k, v in sums.items()}
        wall = time.perf_counter() - t0
        trainer.cpu_s = cpu_before + time.process_time() - cpu0
        over_budget = ((cfg.max_minutes is not None and wall > 60.0 * cfg.max_minutes)
                       or (cfg.max_cpu_minutes is not None and trainer.cpu_s > 60.0 * cfg.max_cpu_minutes))
        stop = stop or over_budget
        if rank == 0 and (trainer.epoch % cfg.checkpoint_every == 0 or trainer.epoch >= cfg.epochs or stop):
            ckpt = trainer.checkpoint(wall_s=wall, losses=epoch_losses)
            save_checkpoint(out_dir / f"epoch_{trainer.epoch:04d}.pt", ckpt)
            save_checkpoint(out_dir / "last.pt", ckpt)
    wall = time.perf_counter() - t0
    trainer.cpu_s = cpu_before + time.process_time() - cpu0
    final = out_dir / "final.pt"
    if rank == 0:
        ckpt = trainer.checkpoint(wall_s=wall, losses=epoch_losses)
        save_checkpoint(out_dir / "last.pt", ckpt)
        ckpt.training_state = None  # the export: weights and everything needed to run, no optimiser
        save_checkpoint(final, ckpt)
    if bar is not None:
        bar.close()
    return final


def _mean(v: list) -> float:
    return round(float(np.mean(v)), 4) if v else float("nan")


def _maybe_init_distributed() -> None:
    import torch.distributed as dist

    if int(os.environ.get("WORLD_SIZE", "1")) > 1 and not dist.is_initialized():
        dist.init_process_group(backend="nccl" if torch.cuda.is_available() else "gloo")
