"""The learned music embedding f of the GW term (paper eq. 9), trained as the critic of the music-dance correspondence."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from training import losses as L

__all__ = ["MusicEmbedding"]


class MusicEmbedding(nn.Module):
    """The learned music embedding f of eq. (9): a window's music ``(B, K, 10, dim)`` -> the unit sphere.

    f ascends GW, so it must be constrained (as a WGAN critic is): unconstrained, it inflated GW by
    sending a few windows far away while collapsing the rest (a heavy-tailed distance matrix the
    generator cannot mirror; seen in the first run). On the unit sphere of ``R^d`` the L1
    distances lie in ``[0, 2 sqrt(d)]``; :meth:`distances` divides them by ``2 sqrt(d / pi)``, the
    mean L1 distance of random unit vectors, so they are O(1) and bounded by ``sqrt(pi)``.
    """

    def __init__(self, numel: int, embed_dim: int) -> None:
        super().__init__()
        self.embed_dim = embed_dim
        self.net = nn.Sequential(nn.Linear(numel, 128), nn.ReLU(), nn.Linear(128, embed_dim))

    def forward(self, music: torch.Tensor) -> torch.Tensor:
        return nn.functional.normalize(self.net(music.flatten(1)), dim=-1)

    def distances(self, emb_a: torch.Tensor, emb_b: torch.Tensor) -> torch.Tensor:
        """Eq. (9) on the sphere, scaled to O(1): ``||f(y) - f(y')||_1 / (2 sqrt(d / pi))``."""
        return L.music_cost_matrix(emb_a, emb_b) / (2.0 * (self.embed_dim / np.pi) ** 0.5)
