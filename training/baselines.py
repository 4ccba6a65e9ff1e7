"""Baselines and ablations of paper section 5.3, on the same generator, data and split.

- ``lstm_l2``: Tang et al. (2018)-style regression: the generator with an LSTM context and no
  noise, trained with an L2 loss against the paired ground truth (:func:`l2_loss`).
- ``wgan``: OT and GW replaced by WGAN critics with a gradient penalty (Gulrajani et al. 2017):
  :class:`DanceCritic`, a skeleton-graph convolutional critic of dances (the paper adapts AGCN,
  Shi et al. 2019: graph convolutions over the SMPL tree with a learned adjacency offset, then
  temporal convolutions), and :class:`PairCritic`, a critic of music-dance pairs in place of GW.
- ``no_gw``: MDOT-Net with the GW weight set to 0 (a config of the main trainer).
"""

from __future__ import annotations

import torch
from torch import nn

from mdot_live.core import rotations as R
from mdot_live.core.skeleton import NUM_JOINTS
from training.evaluation.style_classifier import skeleton_adjacency

__all__ = ["dance_features", "l2_loss", "DanceCritic", "PairCritic", "gradient_penalty"]

NODE_CHANNELS = 9  # 6D rotation of the joint + root translation (on the root node only)


def dance_features(rotations: torch.Tensor, root_translation: torch.Tensor) -> torch.Tensor:
    """Per-frame, per-joint critic input ``(B, T, 24, 9)`` from ``(B, T, 24, 3, 3)`` and ``(B, T, 3)``."""
    six = R.matrix_to_6d(rotations)
    trans = torch.zeros(*six.shape[:-1], 3, dtype=six.dtype, device=six.device)
    trans[:, :, 0] = root_translation
    return torch.cat([six, trans], -1)


def l2_loss(rotations: torch.Tensor, root_translation: torch.Tensor, target_rotations: torch.Tensor,
            target_translation: torch.Tensor) -> torch.Tensor:
    """Mean squared error of the 6D rotations and root translations against the paired ground truth."""
    return (((R.matrix_to_6d(rotations) - R.matrix_to_6d(target_rotations)) ** 2).mean()
            + ((root_translation - target_translation) ** 2).mean())


class _GraphTemporalBlock(nn.Module):
    """Graph convolution ``(A + B) X W`` (B learned, AGCN's adaptive graph), then a temporal conv."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1) -> None:
        super().__init__()
        self.register_buffer("adjacency", skeleton_adjacency())
        self.offset = nn.Parameter(torch.zeros(NUM_JOINTS, NUM_JOINTS))
        self.spatial = nn.Linear(c_in, c_out)
        self.temporal = nn.Conv2d(c_out, c_out, kernel_size=(3, 1), stride=(stride, 1), padding=(1, 0))
        self.act = nn.LeakyReLU(0.2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # x: (B, T, J, C)
        x = torch.einsum("jk,btkc->btjc", self.adjacency + self.offset, x)
        x = self.act(self.spatial(x))
        x = self.temporal(x.permute(0, 3, 1, 2)).permute(0, 2, 3, 1)
        return self.act(x)


class DanceCritic(nn.Module):
    """WGAN critic of dance windows ``(B, T, 24, 9)`` -> scores ``(B,)``."""

    def __init__(self, channels: int = 32) -> None:
        super().__init__()
        self.blocks = nn.Sequential(
            _GraphTemporalBlock(NODE_CHANNELS, channels),
            _GraphTemporalBlock(channels, 2 * channels, stride=2),
            _GraphTemporalBlock(2 * channels, 2 * channels, stride=2),
        )
        self.head = nn.Linear(2 * channels, 1)

    def embed(self, x: torch.Tensor) -> torch.Tensor:
        return self.blocks(x).mean((1, 2))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.embed(x)).squeeze(-1)


class PairCritic(nn.Module):
    """WGAN critic of (music, dance) pairs: music ``(B, K, 10, dim)``, dance ``(B, T, 24, 9)`` -> ``(B,)``."""

    def __init__(self, music_numel: int, dance_numel: int, hidden: int = 128) -> None:
        super().__init__()
        self.music = nn.Sequential(nn.Linear(music_numel, hidden), nn.LeakyReLU(0.2))
        self.dance = nn.Sequential(nn.Linear(dance_numel, hidden), nn.LeakyReLU(0.2))
        self.head = nn.Sequential(nn.Linear(2 * hidden, hidden), nn.LeakyReLU(0.2), nn.Linear(hidden, 1))

    def forward(self, music: torch.Tensor, dance: torch.Tensor) -> torch.Tensor:
        m = self.music(music.flatten(1))
        d = self.dance(dance.flatten(1))
        return self.head(torch.cat([m, d], -1)).squeeze(-1)


def gradient_penalty(critic, real: torch.Tensor, fake: torch.Tensor, *, condition: torch.Tensor | None = None,
                     generator: torch.Generator | None = None) -> torch.Tensor:
    """WGAN-GP penalty ``E[(||grad_x critic(x_hat)|| - 1)^2]`` on random interpolates of real and fake."""
    alpha = torch.rand(real.shape[0], *([1] * (real.ndim - 1)), generator=generator, dtype=real.dtype)
    x_hat = (alpha * real.detach() + (1 - alpha) * fake.detach()).requires_grad_(True)
    score = critic(condition, x_hat) if condition is not None else critic(x_hat)
    (grad,) = torch.autograd.grad(score.sum(), x_hat, create_graph=True)
    return ((grad.flatten(1).norm(dim=1) - 1.0) ** 2).mean()
