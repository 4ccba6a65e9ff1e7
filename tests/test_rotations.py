"""Round trips and properties of every rotation conversion, for numpy and torch."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mdot_live.core import rotations as R

finite = st.floats(-4.0, 4.0, allow_nan=False, width=64)
axis_angles = arrays(np.float64, (8, 3), elements=finite)


def _random_matrices(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return R.quaternion_to_matrix(rng.normal(size=(n, 4)))


def _backends(x: np.ndarray):
    return [x, torch.tensor(x)]


def _np(x):
    return x.detach().numpy() if isinstance(x, torch.Tensor) else x


def test_matrices_are_proper_rotations():
    m = _random_matrices(500)
    assert np.allclose(m @ np.swapaxes(m, -1, -2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(m), 1.0)


@pytest.mark.parametrize("backend", [0, 1])
def test_sixd_round_trip(backend):
    m = _backends(_random_matrices(200))[backend]
    d6 = R.matrix_to_6d(m)
    assert d6.shape == (200, 6)
    assert np.allclose(_np(R.sixd_to_matrix(d6)), _np(m), atol=1e-12)


def test_sixd_first_columns_layout():
    m = _random_matrices(3)
    d6 = R.matrix_to_6d(m)
    assert np.allclose(d6[:, :3], m[:, :, 0]) and np.allclose(d6[:, 3:], m[:, :, 1])


def test_sixd_gram_schmidt_of_arbitrary_vectors_is_rotation():
    rng = np.random.default_rng(1)
    m = R.sixd_to_matrix(rng.normal(size=(100, 6)) * 5)
    assert np.allclose(m @ np.swapaxes(m, -1, -2), np.eye(3), atol=1e-10)
    assert np.allclose(np.linalg.det(m), 1.0)


@settings(max_examples=60, deadline=None)
@given(axis_angles)
def test_axis_angle_round_trip(aa):
    m = R.axis_angle_to_matrix(aa)
    back = R.axis_angle_to_matrix(R.matrix_to_axis_angle(m))
    assert np.allclose(back, m, atol=1e-9)
    angle = np.linalg.norm(R.matrix_to_axis_angle(m), axis=-1)
    assert np.all(angle <= np.pi + 1e-9)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, (8, 4), elements=st.floats(-1, 1, width=64)).filter(
    lambda q: np.all(np.linalg.norm(q, axis=-1) > 0.1)))
def test_quaternion_round_trip(q):
    m = R.quaternion_to_matrix(q)
    q2 = R.matrix_to_quaternion(m)
    qn = q / np.linalg.norm(q, axis=-1, keepdims=True)
    assert np.allclose(np.abs((q2 * qn).sum(-1)), 1.0, atol=1e-9)  # same up to sign
    assert np.all(q2[:, 0] >= 0)


def test_torch_matches_numpy():
    m = _random_matrices(50)
    mt = torch.tensor(m)
    for fn in (R.matrix_to_quaternion, R.matrix_to_axis_angle, R.matrix_to_6d):
        assert np.allclose(fn(mt).numpy(), fn(m), atol=1e-12)


def test_axis_angle_known_value():
    m = R.axis_angle_to_matrix(np.array([0.0, 0.0, np.pi / 2]))
    assert np.allclose(m @ np.array([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0])


def test_slerp_endpoints_midpoint_and_constant_speed():
    q0 = R.matrix_to_quaternion(np.eye(3))
    q1 = R.matrix_to_quaternion(R.axis_angle_to_matrix(np.array([0.0, 1.2, 0.0])))
    ts = np.linspace(0, 1, 7)
    qs = R.slerp(np.broadcast_to(q0, (7, 4)), np.broadcast_to(q1, (7, 4)), ts)
    assert np.allclose(qs[0], q0) and np.allclose(qs[-1], q1)
    angles = np.linalg.norm(R.quaternion_to_axis_angle(qs), axis=-1)
    assert np.allclose(angles, 1.2 * ts, atol=1e-9)


def test_slerp_takes_short_way():
    q0 = R.matrix_to_quaternion(np.eye(3))
    q1 = -R.matrix_to_quaternion(R.axis_angle_to_matrix(np.array([0.3, 0.0, 0.0])))
    mid = R.slerp(q0, q1, 0.5)
    assert np.isclose(np.linalg.norm(R.quaternion_to_axis_angle(mid)), 0.15)


def test_geodesic_known_angles():
    for angle in (0.0, 0.3, 1.5, 3.0, np.pi):
        m = R.axis_angle_to_matrix(np.array([angle, 0.0, 0.0]))
        assert np.isclose(R.geodesic(np.eye(3), m), angle, atol=1e-7)


def test_geodesic_matches_arccos_formula_and_is_symmetric():
    a, b = _random_matrices(100, 1), _random_matrices(100, 2)
    ref = np.arccos(np.clip((np.trace(np.swapaxes(a, -1, -2) @ b, axis1=-2, axis2=-1) - 1) / 2, -1, 1))
    assert np.allclose(R.geodesic(a, b), ref, atol=1e-7)
    assert np.allclose(R.geodesic(a, b), R.geodesic(b, a), atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-6, 1.0, np.pi - 1e-6, np.pi])
def test_geodesic_gradients_are_finite(angle):
    target = torch.tensor(R.axis_angle_to_matrix(np.array([0.0, angle, 0.0])))
    for power in (1, 2):
        x = torch.eye(3, dtype=torch.float64).requires_grad_(True)
        (R.geodesic(x, target) ** power).backward()
        assert torch.isfinite(x.grad).all()
    x32 = torch.eye(3).requires_grad_(True)
    R.geodesic(x32, target.float()).backward()
    assert torch.isfinite(x32.grad).all()


def test_rotation_between_maps_directions():
    rng = np.random.default_rng(3)
    u, v = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    r = R.rotation_between(u, v)
    got = (r @ u[..., None])[..., 0]
    assert np.allclose(got / np.linalg.norm(got, axis=-1, keepdims=True),
                       v / np.linalg.norm(v, axis=-1, keepdims=True), atol=1e-9)
    flip = R.rotation_between(np.array([0.0, 1.0, 0.0]), np.array([0.0, -1.0, 0.0]))
    assert np.allclose(flip @ np.array([0.0, 1.0, 0.0]), [0.0, -1.0, 0.0])
