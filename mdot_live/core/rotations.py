"""Rotation conversions and the SO(3) geodesic, for numpy arrays and torch tensors alike.

Every function takes batched input (any leading shape) and returns the same array type it was
given; the torch paths are differentiable. Matrices act on column vectors (``v' = R @ v``).

Representations
- matrix ``(..., 3, 3)``
- 6D ``(..., 6)``: the first two columns of the matrix, ``[r00, r10, r20, r01, r11, r21]``
  (Zhou et al. 2019, the paper's eq. 1), mapped back by Gram-Schmidt.
- axis-angle ``(..., 3)``: unit axis times angle in radians (SMPL / AIST++ ``smpl_poses``).
- quaternion ``(..., 4)``: ``(w, x, y, z)``, scalar first.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

__all__ = ["axis_angle_to_matrix", "geodesic", "geodesic_cos_sin", "matrix_to_6d", "matrix_to_axis_angle", "matrix_to_quaternion", "quaternion_to_axis_angle", "quaternion_to_matrix", "rotation_between", "sixd_to_matrix", "slerp", "slerp_matrix"]

Array = Any  # np.ndarray or torch.Tensor; the output type follows the input

_EPS = 1e-8


def _is_torch(x: Array) -> bool:
    return isinstance(x, torch.Tensor)


def _norm(x: Array, keepdim: bool = True) -> Array:
    if _is_torch(x):
        return torch.sqrt((x * x).sum(-1, keepdim=keepdim) + _EPS * _EPS)
    return np.sqrt((x * x).sum(-1, keepdims=keepdim) + _EPS * _EPS)


def _dot(a: Array, b: Array) -> Array:
    """Inner product over the last axis, kept as a size-1 axis."""
    return (a * b).sum(-1, keepdim=True) if _is_torch(a) else (a * b).sum(-1, keepdims=True)


def _stack(xs: list, axis: int) -> Array:
    return torch.stack(xs, dim=axis) if _is_torch(xs[0]) else np.stack(xs, axis=axis)


def _cross(a: Array, b: Array) -> Array:
    return torch.linalg.cross(a, b, dim=-1) if _is_torch(a) else np.cross(a, b)


def _clip(x: Array, lo: float, hi: float) -> Array:
    return torch.clamp(x, lo, hi) if _is_torch(x) else np.clip(x, lo, hi)


def _transpose(m: Array) -> Array:
    return m.transpose(-1, -2) if _is_torch(m) else np.swapaxes(m, -1, -2)


def _lib(x: Array):
    return torch if _is_torch(x) else np


# --------------------------------------------------------------------------- 6D

def matrix_to_6d(m: Array) -> Array:
    """Rotation matrices ``(..., 3, 3)`` -> 6D ``(..., 6)`` (first two columns, column-major)."""
    cols = m[..., :, :2]
    cols = _transpose(cols)  # (..., 2, 3): column 0 then column 1
    return cols.reshape(*cols.shape[:-2], 6)


def sixd_to_matrix(d6: Array) -> Array:
    """6D ``(..., 6)`` -> rotation matrices ``(..., 3, 3)`` by Gram-Schmidt.

    Any 6-vector whose halves are not parallel maps to a proper rotation, so a network can
    output it unconstrained.
    """
    a1, a2 = d6[..., 0:3], d6[..., 3:6]
    b1 = a1 / _norm(a1)
    b2 = a2 - _dot(b1, a2) * b1
    b2 = b2 / _norm(b2)
    b3 = _cross(b1, b2)
    return _stack([b1, b2, b3], axis=-1)


# --------------------------------------------------------------------------- axis-angle

def axis_angle_to_matrix(aa: Array) -> Array:
    """Axis-angle ``(..., 3)`` (radians) -> matrices ``(..., 3, 3)`` (Rodrigues, exact at 0)."""
    lib = _lib(aa)
    theta2 = (aa * aa).sum(-1)
    theta = lib.sqrt(theta2 + _EPS * _EPS)
    small = theta2 < 1e-8
    # sin(t)/t and (1-cos t)/t^2 with Taylor expansions near 0 (keeps gradients finite).
    safe_t = lib.where(small, lib.ones_like(theta), theta)
    a = lib.where(small, 1.0 - theta2 / 6.0, lib.sin(safe_t) / safe_t)
    b = lib.where(small, 0.5 - theta2 / 24.0, (1.0 - lib.cos(safe_t)) / (safe_t * safe_t))
    x, y, z = aa[..., 0], aa[..., 1], aa[..., 2]
    zero = lib.zeros_like(x)
    k = _stack([_stack([zero, -z, y], -1), _stack([z, zero, -x], -1), _stack([-y, x, zero], -1)], -2)
    eye = lib.eye(3, dtype=aa.dtype) if not _is_torch(aa) else torch.eye(3, dtype=aa.dtype, device=aa.device)
    return eye + a[..., None, None] * k + b[..., None, None] * (k @ k)


def matrix_to_axis_angle(m: Array) -> Array:
    """Matrices ``(..., 3, 3)`` -> axis-angle ``(..., 3)``, angle in [0, pi] (via quaternions)."""
    return quaternion_to_axis_angle(matrix_to_quaternion(m))


def quaternion_to_axis_angle(q: Array) -> Array:
    """Quaternions ``(..., 4)`` (w, x, y, z) -> axis-angle ``(..., 3)`` with angle in [0, pi]."""
    lib = _lib(q)
    q = q * lib.where(q[..., :1] < 0, -lib.ones_like(q[..., :1]), lib.ones_like(q[..., :1]))
    v = q[..., 1:]
    s = _norm(v, keepdim=False)
    angle = 2.0 * lib.arctan2(s, q[..., 0]) if not _is_torch(q) else 2.0 * torch.atan2(s, q[..., 0])
    small = s < 1e-6
    safe_s = lib.where(small, lib.ones_like(s), s)
    scale = lib.where(small, 2.0 / lib.clip(q[..., 0], 1e-6, None) if not _is_torch(q) else 2.0 / q[..., 0].clamp_min(1e-6), angle / safe_s)
    return v * scale[..., None]


# --------------------------------------------------------------------------- quaternion

def quaternion_to_matrix(q: Array) -> Array:
    """Quaternions ``(..., 4)`` (w, x, y, z; normalised here) -> matrices ``(..., 3, 3)``."""
    q = q / _norm(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r0 = _stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1)
    r1 = _stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1)
    r2 = _stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)
    return _stack([r0, r1, r2], -2)


def matrix_to_quaternion(m: Array) -> Array:
    """Matrices ``(..., 3, 3)`` -> unit quaternions ``(..., 4)`` (w, x, y, z) with w >= 0.

    Uses the numerically stable branch per element (largest of the four squared components).
    """
    lib = _lib(m)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    relu = (lambda t: torch.clamp_min(t, 0.0)) if _is_torch(m) else (lambda t: np.maximum(t, 0.0))
    sq = _stack([
        1.0 + m00 + m11 + m22,
        1.0 + m00 - m11 - m22,
        1.0 - m00 + m11 - m22,
        1.0 - m00 - m11 + m22,
    ], -1)
    abs4 = 0.5 * lib.sqrt(relu(sq) + 1e-12)  # |w|, |x|, |y|, |z|
    # Candidate quaternions, each scaled by 4*|component| of its branch.
    c0 = _stack([sq[..., 0], m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1)
    c1 = _stack([m[..., 2, 1] - m[..., 1, 2], sq[..., 1], m[..., 1, 0] + m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0]], -1)
    c2 = _stack([m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] + m[..., 0, 1], sq[..., 2], m[..., 2, 1] + m[..., 1, 2]], -1)
    c3 = _stack([m[..., 1, 0] - m[..., 0, 1], m[..., 2, 0] + m[..., 0, 2], m[..., 1, 2] + m[..., 2, 1], sq[..., 3]], -1)
    cand = _stack([c0, c1, c2, c3], -2)  # (..., 4 branches, 4)
    denom = 2.0 * abs4
    denom = torch.clamp_min(denom, 0.1) if _is_torch(m) else np.maximum(denom, 0.1)
    cand = cand / denom[..., None]
    if _is_torch(m):
        best = abs4.argmax(-1)
        q = torch.gather(cand, -2, best[..., None, None].expand(*best.shape, 1, 4)).squeeze(-2)
    else:
        best = abs4.argmax(-1)
        q = np.take_along_axis(cand, best[..., None, None].repeat(4, -1), axis=-2)[..., 0, :]
    q = q / _norm(q)
    sign = lib.where(q[..., :1] < 0, -lib.ones_like(q[..., :1]), lib.ones_like(q[..., :1]))
    return q * sign


# --------------------------------------------------------------------------- slerp

def slerp(q0: Array, q1: Array, t: Array | float) -> Array:
    """Spherical interpolation of quaternions ``(..., 4)`` at fraction ``t`` (broadcast).

    Takes the short way round (flips ``q1`` when ``q0 . q1 < 0``); falls back to normalised
    linear interpolation for nearly equal rotations.
    """
    lib = _lib(q0)
    if not _is_torch(q0):
        t = np.asarray(t, dtype=q0.dtype)
    elif not isinstance(t, torch.Tensor):
        t = torch.as_tensor(t, dtype=q0.dtype, device=q0.device)
    dot = _dot(q0, q1)
    q1 = lib.where(dot < 0, -q1, q1)
    dot = lib.abs(dot)
    dot = _clip(dot, -1.0, 1.0)
    t = t[..., None] if t.ndim > 0 and t.shape[-1:] != (1,) else t
    omega = lib.arccos(dot) if not _is_torch(q0) else torch.acos(dot.clamp(max=1.0 - 1e-7))
    so = lib.sin(omega)
    near = dot > 0.9995
    safe_so = lib.where(near, lib.ones_like(so), so)
    w0 = lib.where(near, 1.0 - t, lib.sin((1.0 - t) * omega) / safe_so)
    w1 = lib.where(near, t, lib.sin(t * omega) / safe_so)
    q = w0 * q0 + w1 * q1
    return q / _norm(q)


def slerp_matrix(r0: Array, r1: Array, t: Array | float) -> Array:
    """Slerp between rotation matrices ``(..., 3, 3)`` at fraction ``t``."""
    return quaternion_to_matrix(slerp(matrix_to_quaternion(r0), matrix_to_quaternion(r1), t))


# --------------------------------------------------------------------------- geodesic

def geodesic_cos_sin(a: Array, b: Array) -> tuple[Array, Array]:
    """cos and sin of the angle of ``a^T b`` for matrices ``(..., 3, 3)``.

    ``cos = (tr(a^T b) - 1) / 2`` and ``sin = |vee(M - M^T)| / 2`` with ``M = a^T b``.
    """
    m = _transpose(a) @ b
    cos = 0.5 * (m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2] - 1.0)
    v = _stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1)
    sin = 0.5 * _norm(v, keepdim=False)
    return cos, sin


def geodesic(a: Array, b: Array) -> Array:
    """SO(3) geodesic distance ``arccos((tr(a^T b) - 1) / 2)`` in radians, shape ``(...)``.

    Computed as ``atan2(sin, cos)`` so that the value is exact and the gradient stays finite at
    0 and near pi, where the derivative of arccos is infinite.
    """
    cos, sin = geodesic_cos_sin(a, b)
    return torch.atan2(sin, cos) if _is_torch(a) else np.arctan2(sin, cos)


# --------------------------------------------------------------------------- helpers

def rotation_between(u: Array, v: Array) -> Array:
    """Smallest rotation taking direction ``u`` to direction ``v`` (``(..., 3)`` each).

    For opposite vectors an arbitrary perpendicular axis is used.
    """
    lib = _lib(u)
    u = u / _norm(u)
    v = v / _norm(v)
    w = 1.0 + (u * v).sum(-1)
    axis = _cross(u, v)
    # Antiparallel: pick any axis perpendicular to u.
    alt = _cross(u, lib.ones_like(u) * (lib.asarray([1.0, 0.0, 0.0], dtype=u.dtype) if not _is_torch(u)
                                         else torch.tensor([1.0, 0.0, 0.0], dtype=u.dtype, device=u.device)))
    alt2 = _cross(u, lib.ones_like(u) * (lib.asarray([0.0, 1.0, 0.0], dtype=u.dtype) if not _is_torch(u)
                                          else torch.tensor([0.0, 1.0, 0.0], dtype=u.dtype, device=u.device)))
    alt = lib.where((_norm(alt) < 1e-3), alt2, alt)
    anti = (w < 1e-6)[..., None]
    q_vec = lib.where(anti, alt / _norm(alt), axis)
    q_w = lib.where(anti[..., 0], lib.zeros_like(w), w)
    q = lib.concatenate([q_w[..., None], q_vec], -1) if not _is_torch(u) else torch.cat([q_w[..., None], q_vec], -1)
    return quaternion_to_matrix(q)
