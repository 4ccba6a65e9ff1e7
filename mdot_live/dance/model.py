r"""The MDOT-Net generator: a causal music encoder and a GRU pose decoder, one inter-beat interval at a time.

Paper section 3.4, Fig. 2/3: an encoder maps per-beat musical features and a noise vector to
latents :math:`h_1 \dots h_N`, each combining a global musical context with local beat-level
features; a GRU decoder turns each :math:`h_i` into the 10 poses of that inter-beat interval.

Here, per beat ``i``:

- local features ``e_i = MLP(music of the interval that just ended, log duration of the coming one)``;
- global context ``g_i = RNN(e_1 .. e_i)``: a GRU (or LSTM for the Tang et al. baseline) over the
  beats so far, so it is causal and streams (DESIGN.md: at beat i the model has heard the music only
  up to beat i);
- latent ``h_i = tanh(W [e_i, g_i, z_i, s])`` with noise ``z_i ~ N(0, I)`` and a style embedding ``s``;
- decoder: a GRU cell started from ``h_i`` and its own state at the end of the previous beat, fed
  the previous frame, emits 10 residual updates of the 6D joint rotations and the root translation
  (at most ``max_translation_step_m`` per pose, a soft tanh bound), continuing from the previous
  beat's last pose.

Each beat is generated in the *heading frame* of the previous beat's last pose (yaw and horizontal
position removed, height kept), and mapped back, so a dance that travels or turns looks the same
to the network. The same code runs over a batch of beat windows (:meth:`MDOTGenerator.forward`,
training) and one beat at a time (:meth:`MDOTGenerator.init_state` / :meth:`MDOTGenerator.step`,
live); a test checks that the two agree.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import torch
import torch.nn.functional as F
from torch import nn

from mdot_live.core import rotations as R
from mdot_live.core.errors import ConfigError
from mdot_live.core.skeleton import NUM_JOINTS

__all__ = ["ModelConfig", "ModelState", "MDOTGenerator", "heading_frame", "yaw_matrix", "POSE_DIM"]

POSE_DIM = NUM_JOINTS * 6 + 3
"""Per-frame decoder vector: 6D rotations of the 24 joints, then the root translation (metres)."""

_EPS = R._EPS  # the norm's guard in mdot_live.core.rotations.sixd_to_matrix


@dataclass(frozen=True)
class ModelConfig:
    """Sizes of the generator; stored in every checkpoint."""

    music_dim: int
    num_styles: int = 4
    frames_per_beat: int = 10
    noise_dim: int = 16
    style_dim: int = 8
    local_dim: int = 128
    context_dim: int = 128
    latent_dim: int = 128
    decoder_dim: int = 256
    context_cell: str = "gru"
    max_translation_step_m: float = 0.1

    def __post_init__(self) -> None:
        if self.context_cell not in ("gru", "lstm"):
            raise ConfigError(f"context_cell must be 'gru' or 'lstm', got {self.context_cell!r}")
        if self.music_dim <= 0 or self.frames_per_beat <= 0 or self.num_styles <= 0:
            raise ConfigError(f"invalid model sizes (music_dim, frames_per_beat and num_styles must be positive): "
                              f"music_dim={self.music_dim}, frames_per_beat={self.frames_per_beat}, "
                              f"num_styles={self.num_styles}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "ModelConfig":
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ConfigError(f"unknown model config key(s): {', '.join(sorted(unknown))}")
        return cls(**data)


@dataclass
class ModelState:
    """Streaming state after some beats (batch-first tensors).

    ``context``: the global RNN's hidden state (a tuple for the LSTM); ``decoder``: the decoder's
    hidden state ``(B, decoder_dim)``; ``rotations (B, 24, 3, 3)`` and ``root_translation (B, 3)``:
    the last pose emitted (world frame); ``beats``: beats emitted so far.
    """

    context: torch.Tensor | tuple[torch.Tensor, torch.Tensor]
    decoder: torch.Tensor
    rotations: torch.Tensor
    root_translation: torch.Tensor
    beats: int = 0


def heading_frame(root_rotation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """cos and sin of the heading (yaw about +y) of root orientations ``(..., 3, 3)``.

    The heading is the direction of the body's forward axis (+z in the rest pose) projected on the
    floor: ``R_y(yaw) e_z`` points the same way. Returns ``(cos, sin)``, each ``(...)``.
    """
    fx, fz = root_rotation[..., 0, 2], root_rotation[..., 2, 2]
    norm = torch.sqrt(fx * fx + fz * fz + 1e-8)
    return fz / norm, fx / norm


def _orthonormal_6d(cols: torch.Tensor) -> torch.Tensor:
    """Gram-Schmidt of 6D rotations given as two 3-vectors ``(..., 2, 3)``: the columns
    :func:`mdot_live.core.rotations.sixd_to_matrix` puts first in its matrix (the norms' guard is a
    floor of 1e-8 here, a 1e-16 added to the square there: the same for any usable rotation)."""
    a1, a2 = cols[..., 0, :], cols[..., 1, :]
    b1 = F.normalize(a1, dim=-1, eps=_EPS)
    b2 = F.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1, eps=_EPS)
    return torch.stack([b1, b2], -2)


def yaw_matrix(cos: torch.Tensor, sin: torch.Tensor) -> torch.Tensor:
    zero, one = torch.zeros_like(cos), torch.ones_like(cos)
    return torch.stack([
        torch.stack([cos, zero, sin], -1),
        torch.stack([zero, one, zero], -1),
        torch.stack([-sin, zero, cos], -1),
    ], -2)


class MDOTGenerator(nn.Module):
    """Encoder (local beat features + causal global context + noise + style) and GRU decoder."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        c = config
        self.local = nn.Sequential(
            nn.Linear(c.frames_per_beat * c.music_dim + 1, 256), nn.ReLU(),
            nn.Linear(256, c.local_dim), nn.ReLU(),
        )
        rnn = nn.GRU if c.context_cell == "gru" else nn.LSTM
        self.context = rnn(c.local_dim, c.context_dim, batch_first=True)
        self.style = nn.Embedding(c.num_styles, c.style_dim)
        self.head = nn.Linear(c.local_dim + c.context_dim + c.noise_dim + c.style_dim, c.latent_dim)
        self.decoder_init = nn.Linear(c.latent_dim + c.decoder_dim, c.decoder_dim)
        self.cell = nn.GRUCell(POSE_DIM + c.latent_dim, c.decoder_dim)
        self.out = nn.Linear(c.decoder_dim, POSE_DIM)
        with torch.no_grad():  # start close to holding the previous pose
            self.out.weight.mul_(0.1)
            self.out.bias.zero_()
        # Music normalisation (set from the training data; saved in the checkpoint's normalisation).
        self.register_buffer("music_mean", torch.zeros(c.music_dim), persistent=False)
        self.register_buffer("music_std", torch.ones(c.music_dim), persistent=False)

    # ------------------------------------------------------------------ encoder pieces
    def local_features(self, music: torch.Tensor, duration_s: torch.Tensor) -> torch.Tensor:
        """``music (..., frames, dim)`` raw features, ``duration_s (...)`` -> ``(..., local_dim)``."""
        x = (music - self.music_mean) / self.music_std
        x = torch.cat([x.flatten(-2), torch.log(duration_s.clamp_min(1e-3)).unsqueeze(-1)], -1)
        return self.local(x)

    def _zero_context(self, batch: int, like: torch.Tensor):
        h = like.new_zeros(1, batch, self.config.context_dim)
        return (h, h.clone()) if self.config.context_cell == "lstm" else h

    def warm_context(self, music: torch.Tensor | None, duration_s: torch.Tensor | None,
                     lengths: torch.Tensor | None, batch: int, like: torch.Tensor):
        """Context state after a left-aligned warm-up of ``lengths[b]`` beats (``music (B, H, frames, dim)``).

        Equivalent to streaming those beats one by one from a fresh state; ``lengths`` may be 0.
        """
        state = self._zero_context(batch, like)
        if music is None or music.shape[1] == 0 or lengths is None or int(lengths.max()) == 0:
            return state
        e = self.local_features(music, duration_s)
        packed = nn.utils.rnn.pack_padded_sequence(e, lengths.clamp_min(1).cpu(), batch_first=True,
                                                   enforce_sorted=False)
        _, state = self.context(packed)
        keep = (lengths > 0).to(like.dtype).view(1, -1, 1)
        if isinstance(state, tuple):
            return tuple(s * keep for s in state)
        return state * keep

    # ------------------------------------------------------------------ decoder
    def _decode_beat(self, latent: torch.Tensor, decoder: torch.Tensor, last_rot: torch.Tensor,
                     last_trans: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Decode one beat from ``latent (B, latent_dim)``, continuing from the last pose (world frame).

        Returns rotations ``(B, frames, 24, 3, 3)``, root translation ``(B, frames, 3)`` and the
        decoder state.

        Each frame feeds back the Gram-Schmidt-normalised 6D (the first two columns of the rotation
        matrix :func:`mdot_live.core.rotations.sixd_to_matrix` would build); the matrices are built once
        per beat from them (the third columns as cross products), which is the same arithmetic as a
        6D -> matrix -> 6D round trip per frame with fewer, larger operations.
        """
        b = latent.shape[0]
        j6 = NUM_JOINTS * 6
        cos, sin = heading_frame(last_rot[:, 0])
        yaw = yaw_matrix(cos, sin)  # (B, 3, 3): canonical -> world
        origin = last_trans * last_trans.new_tensor([1.0, 0.0, 1.0])
        root_can = yaw.transpose(-1, -2) @ last_rot[:, 0]
        rot = torch.cat([root_can.unsqueeze(1), last_rot[:, 1:]], 1)
        trans = last_trans * last_trans.new_tensor([0.0, 1.0, 0.0])
        prev = torch.cat([R.matrix_to_6d(rot).reshape(b, -1), trans], -1)
        h = torch.tanh(self.decoder_init(torch.cat([latent, decoder], -1)))
        step = self.config.max_translation_step_m
        w_ih, w_out, b_out = self.cell.weight_ih, self.out.weight, self.out.bias
        # The GRU's input is [previous frame, latent]: the latent's share of the input projection is
        # the same for every frame, so it is computed once and enters as the input bias.
        w_prev = w_ih[:, :POSE_DIM]
        latent_in = F.linear(latent, w_ih[:, POSE_DIM:], self.cell.bias_ih)
        sixes, transes = [], []
        for _ in range(self.config.frames_per_beat):
            h = torch.gru_cell(prev, h, w_prev, self.cell.weight_hh, latent_in, self.cell.bias_hh)
            delta = F.linear(h, w_out, b_out)
            six = _orthonormal_6d((prev[:, :j6] + delta[:, :j6]).view(b, NUM_JOINTS, 2, 3))
            trans = prev[:, j6:] + step * torch.tanh(delta[:, j6:] / step)
            prev = torch.cat([six.view(b, j6), trans], -1)
            sixes.append(six)
            transes.append(trans)
        cols = torch.stack(sixes, 1)  # (B, frames, 24, 2, 3): columns 0 and 1
        rot = torch.stack([cols[..., 0, :], cols[..., 1, :],
                           torch.linalg.cross(cols[..., 0, :], cols[..., 1, :], dim=-1)], -1)
        trans = torch.stack(transes, 1)
        root_world = yaw.unsqueeze(1) @ rot[:, :, 0]
        rot = torch.cat([root_world.unsqueeze(2), rot[:, :, 1:]], 2)
        trans = (yaw.unsqueeze(1) @ trans.unsqueeze(-1)).squeeze(-1) + origin.unsqueeze(1)
        return rot, trans, h

    def _latent(self, e: torch.Tensor, g: torch.Tensor, noise: torch.Tensor, style: torch.Tensor) -> torch.Tensor:
        parts = [e, g, noise] if self.config.noise_dim else [e, g]
        return torch.tanh(self.head(torch.cat(parts + [self.style(style)], -1)))

    # ------------------------------------------------------------------ batch forward (training)
    def forward(self, music: torch.Tensor, duration_s: torch.Tensor, noise: torch.Tensor, style: torch.Tensor,
                seed_rotations: torch.Tensor, seed_translation: torch.Tensor, *,
                context_music: torch.Tensor | None = None, context_duration_s: torch.Tensor | None = None,
                context_lengths: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Generate N consecutive beats for a batch.

        Parameters
        ----------
        music : tensor, shape (B, N, frames, dim)
            For generated beat ``i``: the raw features of the interval that just ended (beat i-1 to i).
        duration_s : tensor, shape (B, N)
            Duration of each generated (coming) interval, seconds.
        noise : tensor, shape (B, N, noise_dim)
        style : long tensor, shape (B,)
        seed_rotations : tensor, shape (B, 24, 3, 3)
            The pose just before the first generated beat; ``seed_translation (B, 3)`` metres.
        context_music, context_duration_s, context_lengths : optional
            Earlier beats' inputs ``(B, H, frames, dim)``, ``(B, H)`` and their counts ``(B,)``
            (left-aligned), run through the context RNN first.

        Returns
        -------
        rotations : tensor, shape (B, N, frames, 24, 3, 3)
        root_translation : tensor, shape (B, N, frames, 3)
        """
        b, n = music.shape[:2]
        ctx = self.warm_context(context_music, context_duration_s, context_lengths, b, music)
        e = self.local_features(music, duration_s)  # (B, N, local)
        g, _ = self.context(e, ctx)  # (B, N, context)
        s = style.unsqueeze(1).expand(b, n)
        latent = self._latent(e, g, noise[..., : self.config.noise_dim], s)
        decoder = music.new_zeros(b, self.config.decoder_dim)
        rot, trans = seed_rotations, seed_translation
        out_r, out_t = [], []
        for i in range(n):
            beat_r, beat_t, decoder = self._decode_beat(latent[:, i], decoder, rot, trans)
            rot, trans = beat_r[:, -1], beat_t[:, -1]
            out_r.append(beat_r)
            out_t.append(beat_t)
        return torch.stack(out_r, 1), torch.stack(out_t, 1)

    # ------------------------------------------------------------------ streaming (live)
    def init_state(self, seed_rotations: torch.Tensor, seed_translation: torch.Tensor) -> ModelState:
        """Fresh state whose first beat continues from the seed pose ``(B, 24, 3, 3)``, ``(B, 3)``."""
        b = seed_rotations.shape[0]
        return ModelState(context=self._zero_context(b, seed_translation),
                          decoder=seed_translation.new_zeros(b, self.config.decoder_dim),
                          rotations=seed_rotations, root_translation=seed_translation, beats=0)

    def step(self, state: ModelState, music: torch.Tensor, duration_s: torch.Tensor, noise: torch.Tensor,
             style: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, ModelState]:
        """One beat: ``music (B, frames, dim)`` of the interval that just ended -> the coming 10 poses.

        Returns rotations ``(B, frames, 24, 3, 3)``, root translation ``(B, frames, 3)``, new state.
        """
        e = self.local_features(music, duration_s)  # (B, local)
        g, ctx = self.context(e.unsqueeze(1), state.context)
        latent = self._latent(e, g[:, 0], noise[..., : self.config.noise_dim], style)
        rot, trans, decoder = self._decode_beat(latent, state.decoder, state.rotations, state.root_translation)
        new = ModelState(context=ctx, decoder=decoder, rotations=rot[:, -1], root_translation=trans[:, -1],
                         beats=state.beats + 1)
        return rot, trans, new
