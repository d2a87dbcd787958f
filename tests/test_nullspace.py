"""Hand-computed checks of Eq 15 and 20-25 (rwoa.control.nullspace)."""

import math

import numpy as np
import pytest

from rwoa.control.nullspace import (
    cosine_blend,
    damped_pinv,
    delta_v,
    nullspace_avoidance,
    safety_velocity,
)


def test_delta_v_hand_values():
    # Eq 22 with d_m = 0.1: d0 = 0.05 -> (0.1/0.05)^2 - 1 = 3.
    assert delta_v(0.05, 0.1) == pytest.approx(3.0)
    assert delta_v(0.1, 0.1) == 0.0
    assert delta_v(0.2, 0.1) == 0.0
    assert delta_v(0.01, 0.1, max_value=8.0) == 8.0  # 99 capped
    assert delta_v(-0.02, 0.1, max_value=8.0) == 8.0  # penetration


def test_delta_h_hand_values():
    # Eq 24 with d_m = 0.1, d_i = 0.3: midpoint 0.2 -> (1 + cos(pi/2))/2 = 0.5.
    assert cosine_blend(0.05, 0.1, 0.3) == 1.0
    assert cosine_blend(0.1, 0.1, 0.3) == 1.0
    assert cosine_blend(0.2, 0.1, 0.3) == pytest.approx(0.5)
    assert cosine_blend(0.15, 0.1, 0.3) == pytest.approx(0.5 * (1 + math.cos(math.pi / 4)))
    assert cosine_blend(0.3, 0.1, 0.3) == 0.0


def test_safety_velocity_eq25():
    n = np.array([0.0, 0.6, 0.8])
    # d_s = 0.02, d_k = 0.06, |d_e| = 0.04 -> sigma_v = 0.5; v_b = 0.4 -> 0.2 n.
    np.testing.assert_allclose(safety_velocity(n, 0.04, 0.4, 0.02, 0.06), 0.2 * n)
    np.testing.assert_allclose(safety_velocity(n, 0.01, 0.4, 0.02, 0.06), 0.4 * n)
    np.testing.assert_allclose(safety_velocity(n, 0.07, 0.4, 0.02, 0.06), np.zeros(3))


def test_damped_pinv_is_moore_penrose_away_from_singularity():
    rng = np.random.default_rng(0)
    jacobian = rng.normal(size=(6, 7))
    inverse = damped_pinv(jacobian, max_damping=0.05, threshold=1e-3)
    assert inverse.damping == 0.0
    np.testing.assert_allclose(inverse.pinv, np.linalg.pinv(jacobian), atol=1e-9)


def test_damped_pinv_bounded_at_singularity():
    jacobian = np.zeros((6, 7))
    jacobian[:5, :5] = np.eye(5)  # rank 5: s_min = 0
    inverse = damped_pinv(jacobian, max_damping=0.05, threshold=0.04)
    assert inverse.damping == pytest.approx(0.05)
    assert np.isfinite(inverse.pinv).all()
    assert np.abs(inverse.pinv).max() <= 1.0 + 1e-9


def test_eq21_scalar_and_nullspace_term_hand_case():
    # 3-joint planar-like toy: task J = [1 0 0] (1-D task), critical point J0 rows.
    jacobian = np.array([[1.0, 0.0, 0.0]])
    pinv = np.linalg.pinv(jacobian)
    x_dot = np.array([0.5])
    q_task = pinv @ x_dot  # [0.5, 0, 0]
    point_jacobian = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 2.0], [0.0, 0.0, 0.0]])
    normal = np.array([1.0, 0.0, 0.0])
    # J_d0 = n0^T J0 = [1, 1, 0]; N = diag(0, 1, 1); J_d0 N = [0, 1, 0].
    # Eq 21 scalar: v0 - J_d0 J^# x_dot = 0.3 - 0.5 = -0.2; (J_d0 N)^# = [0, 1, 0]^T.
    term = nullspace_avoidance(pinv, jacobian, q_task, point_jacobian, normal, 0.3, 1.0, 0.0)
    np.testing.assert_allclose(term, [0.0, -0.2, 0.0])
    dq = q_task + term
    assert jacobian @ dq == pytest.approx(x_dot)  # the task is untouched
    assert normal @ point_jacobian @ dq == pytest.approx(0.3)  # critical point gets v0
    half = nullspace_avoidance(pinv, jacobian, q_task, point_jacobian, normal, 0.3, 0.5, 0.0)
    np.testing.assert_allclose(half, 0.5 * term)  # delta_h scales the homogeneous term


def test_damped_pinv_matches_the_svd_in_the_damped_range():
    """lambda^2 = (1 - (s_min/threshold)^2) max_damping^2 and J^# = V diag(s/(s^2 +
    lambda^2)) U^T, through np.linalg.svd."""
    rng = np.random.default_rng(4)
    for _ in range(20):
        u, _, vt = np.linalg.svd(rng.normal(size=(6, 7)))
        s = np.sort(rng.uniform(0.0, 1.0, size=6))[::-1]
        s[-1] = rng.uniform(0.0, 0.04)  # below the threshold
        jacobian = u @ np.diag(s) @ vt[:6]
        inverse = damped_pinv(jacobian, max_damping=0.05, threshold=0.04)
        lam2 = (1 - (s[-1] / 0.04) ** 2) * 0.05**2
        assert inverse.damping == pytest.approx(np.sqrt(lam2), rel=1e-9)
        assert inverse.min_singular_value == pytest.approx(s[-1], abs=1e-8)
        expected = vt[:6].T @ np.diag(s / (s**2 + lam2)) @ u.T
        np.testing.assert_allclose(inverse.pinv, expected, atol=1e-9)
