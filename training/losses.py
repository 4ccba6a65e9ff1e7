r"""MDOT-Net's objectives: dance cost matrices, entropic OT (Sinkhorn) and entropic Gromov-Wasserstein.

Paper: Wu, Lu & Cheng, "Music-to-Dance Generation with Optimal Transport" (MDOT-Net), sections
3.2-3.3, equations (5)-(10), Algorithms 1-2.

Numerical choices (documented in ``docs/training.md``)
- **Probability marginals.** Both batches carry uniform weights ``1/m`` (POT's convention), so an
  OT value is the mean cost under the plan and a GW value the mean squared distortion. The paper
  writes marginals of mass ``m``; its values are ``m`` (OT) and ``m**2`` (GW) times ours.
- **Log domain.** Every Sinkhorn loop runs on potentials with ``logsumexp``, so ``exp(-C/eps)``
  never underflows, whatever the scale of the costs (tested for costs 1e-3 to 1e4).
- **Relative regularisation.** Dance costs are in the hundreds (240 squared geodesics per beat),
  so the paper's ``eps = 0.1`` on raw costs would be unregularised OT that 30 iterations cannot
  solve. :func:`unbiased_ot` divides all six cost matrices of eq. (8) by one detached scale (the
  mean data-data cost) and multiplies the result back: ``eps`` is relative to the typical cost.
  :func:`gw_loss` divides each of its two matrices by its own (differentiable) mean, which makes
  GW invariant to the scale of the learned music embedding ``f`` (so ascending GW cannot simply
  inflate ``f``) and to a global shrinking of the dances.
- **Iteration order.** Sinkhorn updates the column potential first, then the row potential, as
  POT does (the paper's Algorithm 1 updates rows first); after ``L`` iterations our plans equal
  POT's to float precision, converged or not.
- **Gradients.** OT back-propagates through the ``L`` Sinkhorn iterations (Genevay et al. 2018,
  the paper's [12]); GW uses the envelope theorem (the plan is held fixed), which is POT's own
  choice for GW and avoids differentiating 20 x 30 nested iterations.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

__all__ = [
    "rotation_cost_matrix",
    "translation_cost_matrix",
    "dance_cost_matrix",
    "music_cost_matrix",
    "sinkhorn_plan",
    "sinkhorn_loss",
    "unbiased_ot",
    "gw_plan",
    "gw_value",
    "gw_loss",
    "OTTerms",
]

_CHUNK = 24  # rotations per chunk (one frame of 24 joints)
_SIN_FLOOR = 1e-4  # d(theta^2)/d(cos) = -2 theta / sin(theta): bounded by 2 pi / 1e-4 near theta = pi


# --------------------------------------------------------------------------- cost matrices

class _SquaredGeodesicTrace(torch.autograd.Function):
    """Sum over poses of ``arccos((tr(A^T B) - 1) / 2)^2`` for all pairs, with a hand-written backward.

    ``a`` is ``(P, m, 9)`` and ``b`` ``(P, n, 9)``: P rotations per sample, flattened. The traces
    of all pairs are one batched matmul; the backward is two more, using the derivative
    ``d(theta^2)/d(tr) = -theta / sin(theta)`` saved from the forward. Rotations are processed in
    chunks of ``_CHUNK`` so the ``(chunk, m, n)`` temporaries stay in cache.
    """

    @staticmethod
    def forward(ctx, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:  # noqa: D401
        p, m, n = a.shape[0], a.shape[1], b.shape[1]
        out = a.new_zeros(m, n)
        deriv = a.new_empty(p, m, n)
        bt = b.transpose(1, 2)
        for lo in range(0, p, _CHUNK):
            hi = min(p, lo + _CHUNK)
            cos = torch.bmm(a[lo:hi], bt[lo:hi]).sub_(1.0).mul_(0.5).clamp_(-1.0, 1.0)
            theta = torch.acos(cos)
            out += (theta * theta).sum(0)
            # d(theta^2)/d(trace) = 2 theta * (-1 / sin) * 1/2; theta/sin -> 1 as theta -> 0 (and the
            # tangent part of d(trace)/dR vanishes there, so the floor on sin costs nothing).
            sin = cos.square_().neg_().add_(1.0).clamp_min_(_SIN_FLOOR * _SIN_FLOOR).sqrt_()
            torch.div(theta, sin, out=deriv[lo:hi])
        deriv.neg_()
        ctx.save_for_backward(a, b, deriv)
        return out

    @staticmethod
    def backward(ctx, grad_out: torch.Tensor):
        a, b, deriv = ctx.saved_tensors
        need_a, need_b = ctx.needs_input_grad[:2]
        grad_a = torch.empty_like(a) if need_a else None
        grad_b = torch.empty_like(b) if need_b else None
        g = grad_out.unsqueeze(0)
        for lo in range(0, a.shape[0], _CHUNK):
            hi = min(a.shape[0], lo + _CHUNK)
            w = deriv[lo:hi] * g  # (chunk, m, n)
            if need_a:
                torch.bmm(w, b[lo:hi], out=grad_a[lo:hi])
            if need_b:
                torch.bmm(w.transpose(1, 2), a[lo:hi], out=grad_b[lo:hi])
        return grad_a, grad_b


def _flatten_rotations(rot: torch.Tensor) -> torch.Tensor:
    """``(m, ..., 3, 3)`` -> ``(P, m, 9)`` with P the number of rotations per sample."""
    m = rot.shape[0]
    return rot.reshape(m, -1, 9).transpose(0, 1).contiguous()


def _skew_pairs(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``vee(M - M^T)`` with ``M = A^T B`` for all pairs: three bilinear forms, three matmuls.

    With ``M_uv = sum_c A_cu B_cv``, the component ``M_21 - M_12 = sum_c (A_c2 B_c1 - A_c1 B_c2)``
    is linear in A for fixed B, so it is a matmul of rearranged columns. Returns ``(3, P, m, n)``.
    """
    a3 = a.reshape(*a.shape[:2], 3, 3)  # (P, m, c, u)
    b3 = b.reshape(*b.shape[:2], 3, 3)
    comps = []
    for u, v in ((2, 1), (0, 2), (1, 0)):  # (M_uv - M_vu) for the x, y, z components
        lhs = torch.cat([a3[..., :, u], -a3[..., :, v]], -1)  # (P, m, 6)
        rhs = torch.cat([b3[..., :, v], b3[..., :, u]], -1)
        comps.append(torch.bmm(lhs, rhs.transpose(1, 2)))
    return torch.stack(comps, 0)


def rotation_cost_matrix(rot_a: torch.Tensor, rot_b: torch.Tensor, *, method: str = "trace") -> torch.Tensor:
    r"""Rotational cost :math:`c_R` of eq. (5) between every pair of two batches of dances.

    .. math::
        C_{ik} = \sum_{t=1}^{T} \sum_{j=1}^{J}
                 \arccos\left[\frac{\operatorname{Tr}(\tilde R_{t,j}^{(i)T} R_{t,j}^{(k)}) - 1}{2}\right]^2

    where :math:`\tilde R^{(i)}_{t,j}` is joint :math:`j` at frame :math:`t` of sample :math:`i`.
    Since :math:`\operatorname{Tr}(A^T B)` is the dot product of the flattened matrices, the traces
    of all pairs are one batched matrix product.

    Parameters
    ----------
    rot_a : tensor, shape (m, T, J, 3, 3)
        Rotation matrices of the first batch (any trailing layout of rotations per sample).
    rot_b : tensor, shape (n, T, J, 3, 3)
        Rotation matrices of the second batch, same layout.
    method : {"trace", "atan2", "direct"}
        ``"trace"`` (default): arccos of the traces, one matmul forward and two backward, with a
        gradient bounded near :math:`\theta = \pi`. ``"atan2"``: :math:`\operatorname{atan2}
        (\|\operatorname{vee}(M - M^T)\|, \operatorname{Tr} M - 1)`, four matmuls, exact near 0
        and :math:`\pi`. ``"direct"``: the pairwise geodesic of :mod:`mdot_live.core.rotations`
        (memory ``m n T J``; the reference for tests).

    Returns
    -------
    cost : tensor, shape (m, n)
        In squared radians.

    References
    ----------
    .. [1] Wu, Lu & Cheng, MDOT-Net, eq. (5).
    """
    if rot_a.shape[1:] != rot_b.shape[1:]:
        raise ValueError(f"rotation batches differ in layout: {tuple(rot_a.shape)} vs {tuple(rot_b.shape)}")
    if method == "trace":
        return _SquaredGeodesicTrace.apply(_flatten_rotations(rot_a), _flatten_rotations(rot_b))
    if method == "atan2":
        a, b = _flatten_rotations(rot_a), _flatten_rotations(rot_b)
        cos = (torch.bmm(a, b.transpose(1, 2)) - 1.0) * 0.5
        skew = _skew_pairs(a, b)
        sin = 0.5 * torch.sqrt((skew * skew).sum(0) + 1e-12)
        theta = torch.atan2(sin, cos)
        return (theta * theta).sum(0)
    if method == "direct":
        from mdot_live.core.rotations import geodesic

        m, n = rot_a.shape[0], rot_b.shape[0]
        a = rot_a.reshape(m, 1, -1, 3, 3)
        b = rot_b.reshape(1, n, -1, 3, 3)
        theta = geodesic(a.expand(m, n, *a.shape[2:]), b.expand(m, n, *b.shape[2:]))
        return (theta * theta).sum(-1)
    raise ValueError(f"unknown rotation cost method {method!r}; expected 'trace', 'atan2' or 'direct'")


def translation_cost_matrix(trans_a: torch.Tensor, trans_b: torch.Tensor) -> torch.Tensor:
    r"""Translational cost :math:`c_T` of eq. (6) between every pair of two batches.

    .. math::
        C_{ik} = \sum_{t=1}^{T} \| \tilde T_t^{(i)} - T_t^{(k)} \|_1

    Parameters
    ----------
    trans_a : tensor, shape (m, T, 3)
        Root translations in metres.
    trans_b : tensor, shape (n, T, 3)

    Returns
    -------
    cost : tensor, shape (m, n), metres
    """
    return torch.cdist(trans_a.reshape(trans_a.shape[0], -1), trans_b.reshape(trans_b.shape[0], -1), p=1.0)


def frame_steps(rot: torch.Tensor, trans: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    r"""Frame-to-frame motion of a batch: :math:`R_t^T R_{t+1}` per joint and :math:`T_{t+1} - T_t`.

    Parameters
    ----------
    rot : tensor, shape (m, T, J, 3, 3)
    trans : tensor, shape (m, T, 3), metres

    Returns
    -------
    step_rot : tensor, shape (m, T - 1, J, 3, 3)
        Each joint's rotation from one frame to the next, in its parent's frame.
    step_trans : tensor, shape (m, T - 1, 3), metres
    """
    return rot[:, :-1].transpose(-1, -2) @ rot[:, 1:], trans[:, 1:] - trans[:, :-1]


def dance_cost_matrix(rot_a: torch.Tensor, trans_a: torch.Tensor, rot_b: torch.Tensor, trans_b: torch.Tensor, *,
                      translation_weight: float = 1.0, method: str = "trace",
                      velocity_weight: float = 0.0) -> torch.Tensor:
    r"""The dance cost :math:`c = c_R + w_T c_T + w_V c_V` (eqs. 5 and 6) between every pair of two batches.

    :math:`c_V` (not in the paper, off by default) is the same cost on the frame-to-frame steps of
    :func:`frame_steps`: :math:`c_R` of :math:`R_t^T R_{t+1}` plus :math:`w_T` times :math:`c_T` of
    :math:`T_{t+1} - T_t`. Pose costs alone do not see the order of poses within a window, so a
    generator can match the data's poses while moving between them faster or more jerkily than the
    data; :math:`c_V` makes the speed of every joint part of the distance.

    Parameters
    ----------
    rot_a, rot_b : tensor, shape (m, T, J, 3, 3) and (n, T, J, 3, 3)
    trans_a, trans_b : tensor, shape (m, T, 3) and (n, T, 3), metres
    translation_weight : float
        :math:`w_T` in squared radians per metre (the paper models the two parts separately and
        gives no weight).
    method : str
        Passed to :func:`rotation_cost_matrix`.
    velocity_weight : float
        :math:`w_V`, dimensionless (0: the paper's cost).

    Returns
    -------
    cost : tensor, shape (m, n)
    """
    cost = rotation_cost_matrix(rot_a, rot_b, method=method)
    if translation_weight:
        cost = cost + translation_weight * translation_cost_matrix(trans_a, trans_b)
    if velocity_weight:
        step_a, step_b = frame_steps(rot_a, trans_a), frame_steps(rot_b, trans_b)
        cost = cost + velocity_weight * dance_cost_matrix(*step_a, *step_b, translation_weight=translation_weight,
                                                          method=method)
    return cost


def music_cost_matrix(emb_a: torch.Tensor, emb_b: torch.Tensor) -> torch.Tensor:
    r"""Music cost of eq. (9): L1 distances of the learned embeddings, :math:`D_{jl} = \|f(y_j) - f(y'_l)\|_1`.

    Parameters
    ----------
    emb_a : tensor, shape (m, d)
    emb_b : tensor, shape (n, d)

    Returns
    -------
    cost : tensor, shape (m, n)
    """
    return torch.cdist(emb_a, emb_b, p=1.0)


# --------------------------------------------------------------------------- Sinkhorn (Algorithm 1)

def sinkhorn_plan(cost: torch.Tensor, eps: float, n_iter: int) -> torch.Tensor:
    r"""Entropic OT plan by ``n_iter`` log-domain Sinkhorn iterations (Algorithm 1), uniform marginals.

    .. math::
        \gamma^\star = \operatorname*{arg\,min}_{\gamma \in \Gamma} \langle \gamma, C \rangle
                       + \epsilon \sum_{ij} \gamma_{ij} \log \gamma_{ij},
        \qquad \Gamma = \{\gamma \ge 0 : \gamma 1 = 1/m,\ \gamma^T 1 = 1/n\}

    Iterates :math:`g \leftarrow \log b - \operatorname{LSE}_i(-C/\epsilon + f)`, then
    :math:`f \leftarrow \log a - \operatorname{LSE}_j(-C/\epsilon + g)` (POT's order) and returns
    :math:`\gamma = \exp(-C/\epsilon + f \oplus g)`.

    Parameters
    ----------
    cost : tensor, shape (..., m, n)
        Cost matrices (a leading batch axis solves several problems at once).
    eps : float
        Entropic regularisation, in the units of ``cost``.
    n_iter : int
        Number of iterations L (fixed; no early stop, so the work per step is constant).

    Returns
    -------
    plan : tensor, shape (..., m, n)
        Differentiable with respect to ``cost`` through the iterations.

    References
    ----------
    .. [1] Cuturi, "Sinkhorn distances", NeurIPS 2013 (the paper's [7]).
    .. [2] Wu, Lu & Cheng, MDOT-Net, eq. (7) and Algorithm 1.
    """
    m, n = cost.shape[-2:]
    log_k = cost / (-eps)
    log_a = -torch.log(torch.tensor(float(m), dtype=cost.dtype))
    log_b = -torch.log(torch.tensor(float(n), dtype=cost.dtype))
    f = torch.zeros(cost.shape[:-1], dtype=cost.dtype, device=cost.device)
    g = torch.zeros(*cost.shape[:-2], n, dtype=cost.dtype, device=cost.device)
    for _ in range(n_iter):
        g = log_b - torch.logsumexp(log_k + f.unsqueeze(-1), dim=-2)
        f = log_a - torch.logsumexp(log_k + g.unsqueeze(-2), dim=-1)
    return torch.exp(log_k + f.unsqueeze(-1) + g.unsqueeze(-2))


def sinkhorn_loss(cost: torch.Tensor, eps: float, n_iter: int) -> torch.Tensor:
    r"""Entropic OT value :math:`OT_\epsilon = \sum_{ij} \gamma^\star_{ij} C_{ij}` (Algorithm 1's output).

    Equals ``ot.sinkhorn2(a, b, cost, eps, method="sinkhorn_log", numItermax=n_iter, stopThr=0)``
    with uniform ``a``, ``b``.

    Parameters
    ----------
    cost : tensor, shape (..., m, n)
    eps : float
    n_iter : int

    Returns
    -------
    value : tensor, shape (...)
    """
    return (sinkhorn_plan(cost, eps, n_iter) * cost).sum((-2, -1))


@dataclass
class OTTerms:
    """The unbiased OT estimate of eq. (8) and the scale its costs were divided by."""

    value: torch.Tensor
    scale: torch.Tensor


def unbiased_ot(c_gx: torch.Tensor, c_hx: torch.Tensor, c_gy: torch.Tensor, c_hy: torch.Tensor,
                c_gh: torch.Tensor, c_xy: torch.Tensor, *, eps: float, n_iter: int) -> OTTerms:
    r"""Unbiased mini-batch OT of eq. (8) from two generated batches (G, H) and two data batches (X, Y).

    .. math::
        \overline{OT}_\epsilon = OT_\epsilon(G, X) + OT_\epsilon(H, X) + OT_\epsilon(G, Y)
            + OT_\epsilon(H, Y) - 2\,OT_\epsilon(G, H) - 2\,OT_\epsilon(X, Y)

    with :math:`G = \tilde{\mathbf X}`, :math:`H = \tilde{\mathbf X}'`, :math:`X = \mathbf X`,
    :math:`Y = \mathbf X'`. All six costs are divided by :math:`s = \operatorname{mean}(C_{XY})`
    (detached) before Sinkhorn and the value multiplied by :math:`s`, so ``eps`` is relative to the
    typical data-data cost (equivalently, the absolute regularisation is :math:`\epsilon s`).

    Parameters
    ----------
    c_gx, c_hx, c_gy, c_hy, c_gh, c_xy : tensor, shape (m, m)
        Dance cost matrices (:func:`dance_cost_matrix`) of the six pairs.
    eps : float
        Relative entropic regularisation :math:`\epsilon`.
    n_iter : int
        Sinkhorn iterations L.

    Returns
    -------
    OTTerms
        ``value`` (scalar tensor, in cost units) and ``scale`` :math:`s`.

    References
    ----------
    .. [1] Salimans et al., "Improving GANs using optimal transport", ICLR 2018 (the paper's [24]).
    .. [2] Wu, Lu & Cheng, MDOT-Net, eq. (8).
    """
    scale = c_xy.detach().mean().clamp_min(1e-12)
    stack = torch.stack([c_gx, c_hx, c_gy, c_hy, c_gh, c_xy]) / scale
    values = sinkhorn_loss(stack, eps, n_iter) * scale
    weights = torch.tensor([1.0, 1.0, 1.0, 1.0, -2.0, -2.0], dtype=values.dtype)
    return OTTerms(value=(values * weights).sum(), scale=scale)


# --------------------------------------------------------------------------- Gromov-Wasserstein (Algorithm 2)

def _gw_tensor(c: torch.Tensor, d: torch.Tensor, plan: torch.Tensor) -> torch.Tensor:
    r""":math:`E = C^2 p 1^T + 1 q^T (D^2)^T - 2 C \pi D^T`, i.e. :math:`E_{ij} = \sum_{kl} (C_{ik} - D_{jl})^2 \pi_{kl}`."""
    p = torch.full((c.shape[0], 1), 1.0 / c.shape[0], dtype=c.dtype)
    q = torch.full((d.shape[0], 1), 1.0 / d.shape[0], dtype=d.dtype)
    return (c * c) @ p + ((d * d) @ q).T - 2.0 * c @ plan @ d.T


def gw_plan(c: torch.Tensor, d: torch.Tensor, *, eps: float, n_outer: int, n_iter: int) -> torch.Tensor:
    r"""Entropic GW coupling by projected gradient (Algorithm 2), uniform marginals, log-domain Sinkhorn.

    .. math::
        \pi^{(l)} = \operatorname{Sinkhorn}_\varepsilon\big(E(\pi^{(l-1)})\big), \quad
        E_{ij} = \sum_{k,l} |C_{ik} - D_{jl}|^2 \pi_{kl}, \quad \pi^{(0)} = \tfrac{1}{m n} 1 1^T

    :math:`E` is the paper's Algorithm 2 matrix (half the gradient of the GW objective, so
    POT's ``epsilon`` equals :math:`2\varepsilon`). Runs without gradients.

    Parameters
    ----------
    c : tensor, shape (m, m)
        Dance cost matrix between the two generated batches.
    d : tensor, shape (n, n)
        Music cost matrix between the two music batches (eq. 9).
    eps : float
        :math:`\varepsilon`.
    n_outer : int
        Projection iterations M.
    n_iter : int
        Sinkhorn iterations L per projection.

    Returns
    -------
    plan : tensor, shape (m, n)

    References
    ----------
    .. [1] Peyré, Cuturi & Solomon, "Gromov-Wasserstein averaging of kernel and distance
           matrices", ICML 2016.
    .. [2] Wu, Lu & Cheng, MDOT-Net, eq. (10) and Algorithm 2.
    """
    with torch.no_grad():
        c, d = c.detach(), d.detach()
        plan = torch.full((c.shape[0], d.shape[0]), 1.0 / (c.shape[0] * d.shape[0]), dtype=c.dtype)
        for _ in range(n_outer):
            plan = sinkhorn_plan(_gw_tensor(c, d, plan), eps, n_iter)
    return plan


def gw_value(c: torch.Tensor, d: torch.Tensor, plan: torch.Tensor) -> torch.Tensor:
    r""":math:`\sum_{i,j,k,l} |C_{ik} - D_{jl}|^2 \pi_{ij} \pi_{kl}` for a given coupling (eq. 10's objective)."""
    return (_gw_tensor(c, d, plan) * plan).sum()


def gw_loss(c: torch.Tensor, d: torch.Tensor, *, eps: float, n_outer: int, n_iter: int,
            normalize: bool = True) -> torch.Tensor:
    r"""Entropic Gromov-Wasserstein distance of eq. (10) between dance costs and music costs.

    .. math::
        GW_\varepsilon = \sum_{i,j,k,l} \left|\hat C_{ik} - \hat D_{jl}\right|^2 \pi^\star_{ij} \pi^\star_{kl},
        \qquad \hat C = C / \operatorname{mean}(C),\ \hat D = D / \operatorname{mean}(D)

    with :math:`\pi^\star` from :func:`gw_plan`. The gradient holds :math:`\pi^\star` fixed
    (envelope theorem), flows into both :math:`C` (the generator descends it) and :math:`D` (the
    music embedding ascends it), and through the mean normalisation.

    Parameters
    ----------
    c : tensor, shape (m, m)
        :math:`c_R(\tilde x_i, \tilde x'_k)` between the two generated batches.
    d : tensor, shape (n, n)
        :math:`d(y_j, y'_l)` (eq. 9) between the two music batches.
    eps, n_outer, n_iter
        :math:`\varepsilon`, M and L of Algorithm 2.
    normalize : bool
        Divide each matrix by its mean first (default). ``False`` solves on the raw matrices.

    Returns
    -------
    value : scalar tensor
    """
    if normalize:
        c = c / c.mean().clamp_min(1e-12)
        d = d / d.mean().clamp_min(1e-12)
    plan = gw_plan(c, d, eps=eps, n_outer=n_outer, n_iter=n_iter)
    return gw_value(c, d, plan)
