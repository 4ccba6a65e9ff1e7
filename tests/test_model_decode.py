"""The decoder's per-frame 6D feedback: the fast path equals the 6D -> matrix -> 6D round trip.

:meth:`MDOTGenerator._decode_beat` feeds back the Gram-Schmidt-normalised 6D and builds the
matrices once per beat; the reference below is the per-frame round trip through
:func:`mdot_live.core.rotations.sixd_to_matrix` and :func:`mdot_live.core.rotations.matrix_to_6d` it
replaced. Outputs of ``forward`` and ``step``, and training's gradients, must agree.
"""

from __future__ import annotations

import types

import numpy as np
import pytest
import torch

from mdot_live.core import rotations as R
from mdot_live.dance.model import MDOTGenerator, ModelConfig, yaw_matrix, heading_frame
from mdot_live.core.skeleton import NUM_JOINTS


def _round_trip_decode_beat(self, latent, decoder, last_rot, last_trans):
    """The decoder as first written: a matrix and back to 6D at every frame."""
    b = latent.shape[0]
    cos, sin = heading_frame(last_rot[:, 0])
    yaw = yaw_matrix(cos, sin)
    origin = last_trans * last_trans.new_tensor([1.0, 0.0, 1.0])
    root_can = yaw.transpose(-1, -2) @ last_rot[:, 0]
    rot = torch.cat([root_can.unsqueeze(1), last_rot[:, 1:]], 1)
    trans = last_trans * last_trans.new_tensor([0.0, 1.0, 0.0])
    prev = torch.cat([R.matrix_to_6d(rot).reshape(b, -1), trans], -1)
    h = torch.tanh(self.decoder_init(torch.cat([latent, decoder], -1)))
    rots, transes = [], []
    for _ in range(self.config.frames_per_beat):
        h = self.cell(torch.cat([prev, latent], -1), h)
        delta = self.out(h)
        six = prev[:, :NUM_JOINTS * 6] + delta[:, :NUM_JOINTS * 6]
        rot = R.sixd_to_matrix(six.reshape(b, NUM_JOINTS, 6))
        step = self.config.max_translation_step_m
        trans = prev[:, NUM_JOINTS * 6:] + step * torch.tanh(delta[:, NUM_JOINTS * 6:] / step)
        prev = torch.cat([R.matrix_to_6d(rot).reshape(b, -1), trans], -1)
        rots.append(rot)
        transes.append(trans)
    rot = torch.stack(rots, 1)
    trans = torch.stack(transes, 1)
    root_world = yaw.unsqueeze(1) @ rot[:, :, 0]
    rot = torch.cat([root_world.unsqueeze(2), rot[:, :, 1:]], 2)
    trans = (yaw.unsqueeze(1) @ trans.unsqueeze(-1)).squeeze(-1) + origin.unsqueeze(1)
    return rot, trans, h


def _with_round_trip(model: MDOTGenerator) -> MDOTGenerator:
    ref = MDOTGenerator(model.config).to(next(model.parameters()).dtype)
    ref.load_state_dict(model.state_dict())
    ref.music_mean.copy_(model.music_mean)
    ref.music_std.copy_(model.music_std)
    ref._decode_beat = types.MethodType(_round_trip_decode_beat, ref)
    return ref


def _random_model(dtype, scale=20.0):
    torch.manual_seed(0)
    model = MDOTGenerator(ModelConfig(music_dim=7, noise_dim=4, local_dim=16, context_dim=16, latent_dim=16,
                                      decoder_dim=32)).to(dtype)
    with torch.no_grad():  # large decoder steps: far from the identity, so a wrong 6D would show
        model.out.weight.mul_(scale)
    return model


def _inputs(dtype, b=3, n=4, dim=7, noise=4):
    gen = torch.Generator().manual_seed(1)
    music = torch.randn(b, n, 10, dim, generator=gen, dtype=dtype)
    dur = 0.3 + torch.rand(b, n, generator=gen, dtype=dtype)
    z = torch.randn(b, n, noise, generator=gen, dtype=dtype)
    style = torch.arange(b) % 4
    seed_rot = R.axis_angle_to_matrix(0.4 * torch.randn(b, NUM_JOINTS, 3, generator=gen, dtype=dtype))
    seed_trans = torch.randn(b, 3, generator=gen, dtype=dtype)
    return music, dur, z, style, seed_rot, seed_trans


# float32 as shipped (the default weight scale: 0.1 rad-sized steps between frames); float64 with
# 20x decoder weights, where float32 rounding would grow chaotically over the frames (the latent's
# share of the GRU input is added in a different order), to show the arithmetic is the same.
@pytest.mark.parametrize("dtype,scale,tol", [(torch.float32, 1.0, 1e-5), (torch.float64, 20.0, 1e-9)])
def test_forward_and_step_equal_the_round_trip(dtype, scale, tol):
    model = _random_model(dtype, scale)
    ref = _with_round_trip(model)
    args = _inputs(dtype)
    with torch.no_grad():
        rot, trans = model(*args)
        rot_ref, trans_ref = ref(*args)
        torch.testing.assert_close(rot, rot_ref, atol=tol, rtol=0)
        torch.testing.assert_close(trans, trans_ref, atol=tol, rtol=0)
        music, dur, z, style, seed_rot, seed_trans = args
        state, state_ref = model.init_state(seed_rot, seed_trans), ref.init_state(seed_rot, seed_trans)
        for i in range(music.shape[1]):
            r, t, state = model.step(state, music[:, i], dur[:, i], z[:, i], style)
            r_ref, t_ref, state_ref = ref.step(state_ref, music[:, i], dur[:, i], z[:, i], style)
            torch.testing.assert_close(r, r_ref, atol=tol, rtol=0)
            torch.testing.assert_close(t, t_ref, atol=tol, rtol=0)
            torch.testing.assert_close(state.decoder, state_ref.decoder, atol=tol, rtol=0)
    assert float((rot[:, :, 1:] - rot[:, :, :-1]).abs().max()) > 5e-2  # the decoder moves: not trivially equal
    eye = torch.eye(3, dtype=dtype).expand_as(rot)
    torch.testing.assert_close(rot.transpose(-1, -2) @ rot, eye, atol=1e-5, rtol=0)


def test_training_gradients_equal_the_round_trip():
    model = _random_model(torch.float64)
    ref = _with_round_trip(model)
    args = _inputs(torch.float64)
    target = torch.randn(3, 4, 10, NUM_JOINTS, 3, 3, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    grads = []
    for m in (model, ref):
        rot, trans = m(*args)
        loss = ((rot - target) ** 2).mean() + (trans ** 2).mean()
        m.zero_grad()
        loss.backward()
        grads.append({k: p.grad.clone() for k, p in m.named_parameters() if p.grad is not None})
    assert grads[0].keys() == grads[1].keys()
    trained = {"cell.weight_ih", "cell.weight_hh", "out.weight", "decoder_init.weight", "local.0.weight"}
    assert trained <= grads[0].keys()
    for k in grads[0]:
        torch.testing.assert_close(grads[0][k], grads[1][k], atol=1e-8, rtol=1e-6, msg=k)
    assert float(grads[0]["out.weight"].abs().max()) > 0 and float(grads[0]["cell.weight_hh"].abs().max()) > 0


def test_shipped_checkpoint_steps_equal_the_round_trip():
    from mdot_live.dance.generator import DEFAULT_CHECKPOINT, Generator

    if not DEFAULT_CHECKPOINT.exists():
        pytest.skip("no shipped checkpoint")
    gen = Generator.load()
    model, ref = gen.model, _with_round_trip(gen.model).eval()
    rng = np.random.default_rng(0)
    style = gen.styles[0]
    rot0, trans0 = gen.seed_poses[style]
    state, state_ref = model.init_state(rot0[:1], trans0[:1]), ref.init_state(rot0[:1], trans0[:1])
    mean, std = model.music_mean.numpy(), model.music_std.numpy()
    moved = 0.0
    with torch.inference_mode():
        for beat in range(12):
            music = torch.from_numpy((mean + std * rng.standard_normal((10, mean.size))).astype(np.float32))[None]
            dur = torch.tensor([0.4 + 0.05 * (beat % 3)])
            z = torch.randn(1, gen.config.noise_dim, generator=torch.Generator().manual_seed(beat))
            sid = torch.tensor([0])
            r, t, state = model.step(state, music, dur, z, sid)
            r_ref, t_ref, state_ref = ref.step(state_ref, music, dur, z, sid)
            torch.testing.assert_close(r, r_ref, atol=1e-5, rtol=0)
            torch.testing.assert_close(t, t_ref, atol=1e-5, rtol=0)
            moved = max(moved, float((r[:, -1] - r[:, 0]).abs().max()))
    assert moved > 1e-2
