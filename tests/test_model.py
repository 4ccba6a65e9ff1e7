"""The generator network: streaming equals batch, continuity across beats, heading invariance."""

from __future__ import annotations

import pytest
import torch

from mdot_live.core import rotations as R
from mdot_live.core.errors import ConfigError
from mdot_live.dance.model import MDOTGenerator, ModelConfig, heading_frame


# The comparisons run in float64: the residual decoder accumulates float32 rounding over frames.
DT = torch.float64


def _inputs(b=3, n=5, dim=7, noise=4, seed=0):
    gen = torch.Generator().manual_seed(seed)
    music = torch.randn(b, n, 10, dim, generator=gen, dtype=DT)
    dur = 0.3 + torch.rand(b, n, generator=gen, dtype=DT)
    z = torch.randn(b, n, noise, generator=gen, dtype=DT)
    style = torch.arange(b) % 4
    seed_rot = R.axis_angle_to_matrix(0.4 * torch.randn(b, 24, 3, generator=gen, dtype=DT))
    seed_trans = torch.randn(b, 3, generator=gen, dtype=DT)
    return music, dur, z, style, seed_rot, seed_trans


def _model(cell="gru", noise=4, dim=7):
    torch.manual_seed(0)
    model = MDOTGenerator(ModelConfig(music_dim=dim, noise_dim=noise, local_dim=16, context_dim=16, latent_dim=16,
                                      decoder_dim=32, context_cell=cell)).to(DT)
    with torch.no_grad():  # make the decoder move visibly so the comparisons mean something
        model.out.weight.mul_(20.0)
    return model


@pytest.mark.parametrize("cell", ["gru", "lstm"])
def test_streaming_equals_batch(cell):
    model = _model(cell)
    music, dur, z, style, seed_rot, seed_trans = _inputs()
    rot, trans = model(music, dur, z, style, seed_rot, seed_trans)
    state = model.init_state(seed_rot, seed_trans)
    for i in range(music.shape[1]):
        r, t, state = model.step(state, music[:, i], dur[:, i], z[:, i], style)
        torch.testing.assert_close(r, rot[:, i], atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(t, trans[:, i], atol=1e-5, rtol=1e-5)
    assert state.beats == music.shape[1]
    # float32, as shipped: the same up to rounding
    model32 = model.float()
    rot32, _ = model32(*(x.float() if x.is_floating_point() else x for x in (music, dur, z, style, seed_rot, seed_trans)))
    torch.testing.assert_close(rot32[:, :2].double(), rot[:, :2], atol=5e-3, rtol=0)  # chaotic later: 20x weights
    assert float((rot[:, 1:] - rot[:, :-1]).detach().abs().max()) > 1e-2  # the output is not trivially constant


def test_warm_context_equals_streaming_the_warm_up_beats():
    model = _model()
    music, dur, z, style, seed_rot, seed_trans = _inputs(n=6)
    lengths = torch.tensor([0, 2, 3])
    ctx_music, ctx_dur = music[:, :3], dur[:, :3]
    rot, _ = model(music[:, 3:], dur[:, 3:], z[:, 3:], style, seed_rot, seed_trans,
                   context_music=ctx_music, context_duration_s=ctx_dur, context_lengths=lengths)
    for b in range(3):
        state = model.init_state(seed_rot[b:b + 1], seed_trans[b:b + 1])
        state.context = model.warm_context(None, None, None, 1, seed_trans)
        for i in range(int(lengths[b])):  # run the context RNN over the warm-up beats
            e = model.local_features(ctx_music[b:b + 1, i], ctx_dur[b:b + 1, i])
            _, state.context = model.context(e.unsqueeze(1), state.context)
        for i in range(3):
            r, _, state = model.step(state, music[b:b + 1, 3 + i], dur[b:b + 1, 3 + i], z[b:b + 1, 3 + i], style[b:b + 1])
            torch.testing.assert_close(r[0], rot[b, i], atol=1e-5, rtol=1e-5)


def test_output_is_rotations_and_continues_from_previous_pose():
    model = _model()
    model.out.weight.data.mul_(0.05)  # small steps: consecutive frames must then be close
    music, dur, z, style, seed_rot, seed_trans = _inputs()
    rot, trans = model(music, dur, z, style, seed_rot, seed_trans)
    rot, trans = rot.detach(), trans.detach()
    eye = torch.eye(3, dtype=DT).expand_as(rot)
    torch.testing.assert_close(rot.transpose(-1, -2) @ rot, eye, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(torch.linalg.det(rot), torch.ones(rot.shape[:-2], dtype=DT), atol=1e-5, rtol=1e-5)
    flat_r = torch.cat([seed_rot.unsqueeze(1), rot.flatten(1, 2)], 1)
    flat_t = torch.cat([seed_trans.unsqueeze(1), trans.flatten(1, 2)], 1)
    step_r = R.geodesic(flat_r[:, 1:], flat_r[:, :-1]).amax(-1)  # (B, frames)
    step_t = (flat_t[:, 1:] - flat_t[:, :-1]).norm(dim=-1)
    # no jump at a beat boundary (frame index 10, 20, ...) compared with steps inside beats
    assert float(step_r.max()) < 0.5 and float(step_t.max()) < 0.2
    boundary = step_r[:, ::10]
    assert float(boundary.max()) < 3 * float(step_r.mean()) + 1e-3


def test_heading_and_floor_position_do_not_change_the_dance():
    model = _model()
    music, dur, z, style, seed_rot, seed_trans = _inputs()
    rot, trans = model(music, dur, z, style, seed_rot, seed_trans)
    yaw = R.axis_angle_to_matrix(torch.tensor([0.0, 1.1, 0.0], dtype=DT)).expand(3, 3, 3)
    seed_rot2 = seed_rot.clone()
    seed_rot2[:, 0] = yaw @ seed_rot[:, 0]
    shift = torch.tensor([2.0, 0.0, -1.0], dtype=DT)
    rot2, trans2 = model(music, dur, z, style, seed_rot2, seed_trans + shift)
    # the dance turns with its start pose and moves with it on the floor
    torch.testing.assert_close(rot2[..., 1:, :, :], rot[..., 1:, :, :], atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(rot2[..., 0, :, :], yaw[0] @ rot[..., 0, :, :], atol=1e-4, rtol=1e-4)
    rel = trans - seed_trans[:, None, None]
    rel2 = trans2 - (seed_trans + shift)[:, None, None]
    torch.testing.assert_close(rel2, (yaw[0] @ rel.unsqueeze(-1))[..., 0], atol=1e-4, rtol=1e-4)


def test_heading_frame_of_a_yaw_rotation():
    rot = R.axis_angle_to_matrix(torch.tensor([[0.0, 0.7, 0.0]]))
    cos, sin = heading_frame(rot)
    assert float(cos[0]) == pytest.approx(torch.cos(torch.tensor(0.7)).item(), abs=1e-6)
    assert float(sin[0]) == pytest.approx(torch.sin(torch.tensor(0.7)).item(), abs=1e-6)


def test_no_noise_config_is_deterministic():
    model = _model(noise=0)
    music, dur, _, style, seed_rot, seed_trans = _inputs(noise=0)
    a, _ = model(music, dur, torch.randn(3, 5, 0, dtype=DT), style, seed_rot, seed_trans)
    b, _ = model(music, dur, torch.randn(3, 5, 0, dtype=DT), style, seed_rot, seed_trans)
    torch.testing.assert_close(a, b)


def test_bad_config_raises():
    with pytest.raises(ConfigError, match="context_cell"):
        ModelConfig(music_dim=5, context_cell="transformer")
    with pytest.raises(ConfigError, match="unknown model config"):
        ModelConfig.from_dict({"music_dim": 5, "layers": 3})
