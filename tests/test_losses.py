"""MDOT-Net objectives: cost matrices against the direct formula, OT and GW against POT, properties."""

from __future__ import annotations

import numpy as np
import ot
import pytest
import torch

from mdot_live.core import rotations as R
from training import losses as L


def _random_rotations(gen: torch.Generator, *shape: int) -> torch.Tensor:
    return R.sixd_to_matrix(torch.randn(*shape, 6, generator=gen, dtype=torch.float64)).float()


def _beats(gen: torch.Generator, m: int, frames: int = 10, joints: int = 24, spread: float = 1.0,
           offset: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
    aa = spread * torch.randn(m, frames, joints, 3, generator=gen) + offset
    rot = R.axis_angle_to_matrix(aa)
    trans = torch.randn(m, frames, 3, generator=gen) * spread + offset
    return rot, trans


@pytest.mark.parametrize("method", ["trace", "atan2"])
def test_rotation_cost_matches_direct_formula(method):
    gen = torch.Generator().manual_seed(0)
    a = _random_rotations(gen, 7, 10, 24)
    b = _random_rotations(gen, 5, 10, 24)
    b[0] = a[0]  # identical pair: cost 0
    fast = L.rotation_cost_matrix(a, b, method=method)
    ref = L.rotation_cost_matrix(a.double(), b.double(), method="direct")
    assert fast.shape == (7, 5)
    torch.testing.assert_close(fast.double(), ref, rtol=1e-4, atol=2e-3)
    assert float(fast[0, 0]) < 2e-3


@pytest.mark.parametrize("method", ["trace", "atan2"])
def test_rotation_cost_gradient_matches_direct(method):
    # The formulas differ off SO(3), so compare gradients with respect to 6D parameters (on-manifold).
    gen = torch.Generator().manual_seed(1)
    pa = torch.randn(4, 3, 5, 6, generator=gen, dtype=torch.float64, requires_grad=True)
    pb = torch.randn(6, 3, 5, 6, generator=gen, dtype=torch.float64, requires_grad=True)
    w = torch.rand(4, 6, generator=gen, dtype=torch.float64)

    def grads(m):
        c = L.rotation_cost_matrix(R.sixd_to_matrix(pa), R.sixd_to_matrix(pb), method=m)
        return torch.autograd.grad((c * w).sum(), (pa, pb))

    for g, ref in zip(grads(method), grads("direct")):
        torch.testing.assert_close(g, ref, rtol=1e-5, atol=1e-7)


def test_rotation_cost_gradient_finite_at_zero_and_pi():
    eye = torch.eye(3).expand(2, 1, 1, 3, 3).clone()
    flip = torch.diag(torch.tensor([1.0, -1.0, -1.0])).expand(1, 1, 1, 3, 3).clone()  # angle pi
    a = torch.cat([eye[:1], flip]).requires_grad_(True)
    c = L.rotation_cost_matrix(a, eye[:1])
    c.sum().backward()
    assert torch.isfinite(a.grad).all()
    c = c.detach()
    assert float(c[0, 0]) == pytest.approx(0.0, abs=1e-6)
    assert float(c[1, 0]) == pytest.approx(np.pi**2, rel=1e-4)


def test_unknown_method_raises():
    a = torch.eye(3).expand(1, 1, 1, 3, 3)
    with pytest.raises(ValueError, match="unknown rotation cost method"):
        L.rotation_cost_matrix(a, a, method="chordal")


def test_translation_cost_is_l1_over_frames():
    a = torch.tensor([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]])
    b = torch.tensor([[[0.0, 1.0, 0.0], [0.0, 0.0, -2.0]]])
    assert float(L.translation_cost_matrix(a, b)[0, 0]) == pytest.approx(1.0 + 3.0)


def test_sinkhorn_matches_pot_log_domain():
    gen = torch.Generator().manual_seed(2)
    cost = torch.rand(2, 16, 12, generator=gen, dtype=torch.float64) * 3.0
    ours = L.sinkhorn_loss(cost, 0.1, 30)
    for k in range(2):
        a, b = torch.full((16,), 1 / 16, dtype=torch.float64), torch.full((12,), 1 / 12, dtype=torch.float64)
        ref = ot.sinkhorn2(a, b, cost[k], 0.1, method="sinkhorn_log", numItermax=30, stopThr=0.0)
        assert float(ours[k]) == pytest.approx(float(ref), rel=1e-4)


def test_sinkhorn_matches_pot_unconverged_and_gradient():
    gen = torch.Generator().manual_seed(3)
    cost = (torch.rand(10, 10, generator=gen, dtype=torch.float64) * 50).requires_grad_(True)
    ours = L.sinkhorn_loss(cost, 0.1, 5)  # far from converged: the iteration order must match
    (g_ours,) = torch.autograd.grad(ours, cost)
    u = torch.full((10,), 0.1, dtype=torch.float64)
    ref = ot.sinkhorn2(u, u, cost, 0.1, method="sinkhorn_log", numItermax=5, stopThr=0.0)
    (g_ref,) = torch.autograd.grad(ref, cost)
    assert float(ours) == pytest.approx(float(ref), rel=1e-4)
    torch.testing.assert_close(g_ours, g_ref, rtol=1e-4, atol=1e-8)


@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e2, 1e4])
def test_losses_and_gradients_finite_for_any_cost_scale(scale):
    gen = torch.Generator().manual_seed(4)
    mats = [(torch.rand(32, 32, generator=gen) * scale).requires_grad_(True) for _ in range(6)]
    terms = L.unbiased_ot(*mats, eps=0.1, n_iter=30)
    raw = L.sinkhorn_loss(mats[0], 0.1, 30)  # un-normalised log domain too
    gw = L.gw_loss(mats[4], mats[5], eps=0.5, n_outer=20, n_iter=30)
    grads = torch.autograd.grad(terms.value + raw + gw, mats)
    assert torch.isfinite(terms.value) and torch.isfinite(raw) and torch.isfinite(gw)
    assert all(torch.isfinite(g).all() for g in grads)


def test_gw_matches_pot():
    gen = torch.Generator().manual_seed(5)
    x = torch.randn(20, 3, generator=gen, dtype=torch.float64)
    y = torch.randn(20, 2, generator=gen, dtype=torch.float64)
    c = torch.cdist(x, x[torch.randperm(20, generator=gen)])  # two batches: not symmetric
    d = torch.cdist(y, y, p=1.0)
    ours = L.gw_loss(c, d, eps=0.5, n_outer=20, n_iter=30, normalize=False)
    p = torch.full((20,), 1 / 20, dtype=torch.float64)
    with pytest.warns(UserWarning, match="did not converge"):  # POT warns: L = 30 is a fixed budget
        ref = ot.gromov.entropic_gromov_wasserstein2(
            c, d, p, p, loss_fun="square_loss", epsilon=2 * 0.5, symmetric=True, max_iter=20, tol=0.0,
            numItermax=30, stopThr=0.0)
    assert float(ours) == pytest.approx(float(ref), rel=1e-4)


def test_unbiased_ot_near_zero_for_same_distribution_and_larger_when_shifted():
    gen = torch.Generator().manual_seed(6)

    def cost(a, b):
        return L.dance_cost_matrix(a[0], a[1], b[0], b[1], translation_weight=1.0)

    def value(offset):
        g, h = _beats(gen, 64, spread=0.4), _beats(gen, 64, spread=0.4)
        x, y = _beats(gen, 64, spread=0.4, offset=offset), _beats(gen, 64, spread=0.4, offset=offset)
        return float(L.unbiased_ot(cost(g, x), cost(h, x), cost(g, y), cost(h, y), cost(g, h), cost(x, y),
                                   eps=0.1, n_iter=30).value)

    same, shifted = value(0.0), value(0.3)
    typical = float(cost(_beats(gen, 64, spread=0.4), _beats(gen, 64, spread=0.4)).mean())
    assert abs(same) < 0.05 * typical
    assert shifted > 10 * abs(same)


def test_gw_unchanged_under_isometry_of_embedding():
    gen = torch.Generator().manual_seed(7)
    rot, trans = _beats(gen, 32, frames=4)
    rot2, trans2 = _beats(gen, 32, frames=4)
    c = L.dance_cost_matrix(rot, trans, rot2, trans2)
    emb, emb2 = torch.randn(32, 8, generator=gen), torch.randn(32, 8, generator=gen)
    perm = torch.randperm(8, generator=gen)
    signs = torch.where(torch.rand(8, generator=gen) < 0.5, -1.0, 1.0)
    shift = torch.randn(8, generator=gen)

    def iso(e):  # an L1 isometry: coordinate permutation, sign flips, translation
        return e[:, perm] * signs + shift

    base = L.gw_loss(c, L.music_cost_matrix(emb, emb2), eps=0.5, n_outer=20, n_iter=30)
    moved = L.gw_loss(c, L.music_cost_matrix(iso(emb), iso(emb2)), eps=0.5, n_outer=20, n_iter=30)
    scaled = L.gw_loss(c, L.music_cost_matrix(3 * emb, 3 * emb2), eps=0.5, n_outer=20, n_iter=30)
    other = L.gw_loss(c, L.music_cost_matrix(torch.randn(32, 8, generator=gen) ** 3, emb2), eps=0.5,
                      n_outer=20, n_iter=30)
    assert float(moved) == pytest.approx(float(base), rel=1e-5)
    assert float(scaled) == pytest.approx(float(base), rel=1e-5)
    assert abs(float(other) - float(base)) > 1e-3 * float(base)


def test_gw_smaller_for_matching_structure():
    gen = torch.Generator().manual_seed(8)
    z = torch.randn(40, 2, generator=gen)
    z2 = torch.randn(40, 2, generator=gen)
    c = torch.cdist(z, z2, p=1.0)
    # eps is relative to the mean-normalised costs: 0.01 is sharp enough to find the correspondence.
    matched = L.gw_loss(c, torch.cdist(2 * z, 2 * z2, p=1.0), eps=0.01, n_outer=20, n_iter=30)
    unrelated = L.gw_loss(c, torch.cdist(torch.randn(40, 2, generator=gen), torch.randn(40, 2, generator=gen), p=1.0),
                          eps=0.01, n_outer=20, n_iter=30)
    assert float(matched) < 0.6 * float(unrelated)


def test_velocity_cost_sees_the_order_of_poses():
    gen = torch.Generator().manual_seed(5)
    rot, trans = _beats(gen, 6, frames=12, spread=0.3)
    rev_rot, rev_trans = rot.flip(1), trans.flip(1)
    perm = torch.randperm(12, generator=gen)
    shuf_rot, shuf_trans = rot[:, perm], trans[:, perm]
    plain = L.dance_cost_matrix(rot, trans, shuf_rot, shuf_trans, translation_weight=1.0)
    with_v = L.dance_cost_matrix(rot, trans, shuf_rot, shuf_trans, translation_weight=1.0, velocity_weight=2.0)
    step_a, step_b = L.frame_steps(rot, trans), L.frame_steps(shuf_rot, shuf_trans)
    expected_v = L.dance_cost_matrix(*step_a, *step_b, translation_weight=1.0)
    torch.testing.assert_close(with_v, plain + 2.0 * expected_v)
    # a dance against itself costs nothing, with or without the step term
    self_cost = L.dance_cost_matrix(rot, trans, rot, trans, translation_weight=1.0, velocity_weight=2.0).diagonal()
    assert float(self_cost.abs().max()) < 1e-2
    # shuffling the frames keeps the pose set but not the motion: the step term grows
    assert float(expected_v.diagonal().min()) > 1.0
    # the steps of a time-reversed dance are the inverse rotations in reverse order
    rev_steps = L.frame_steps(rev_rot, rev_trans)[0]
    torch.testing.assert_close(rev_steps, step_a[0].flip(1).transpose(-1, -2), atol=1e-5, rtol=0)
