"""Quaternions, rotation matrices and the SO(3) exp/log maps (rwoa.rotations)."""

import numpy as np
import pytest

from rwoa.errors import InvalidInput
from rwoa.rotations import (
    as_rotation_matrix,
    exp_so3,
    log_so3,
    matrix_to_quat_wxyz,
    quat_wxyz_to_matrix,
    skew,
)


def random_unit_vectors(rng: np.random.Generator, count: int):
    v = rng.normal(size=(count, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def random_quaternions(rng: np.random.Generator, count: int):
    q = rng.normal(size=(count, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_quaternion_of_a_known_rotation():
    # 90 deg about z: x -> y, y -> -x
    half = np.pi / 4
    rotation = quat_wxyz_to_matrix([np.cos(half), 0.0, 0.0, np.sin(half)])
    np.testing.assert_allclose(rotation, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)


def test_quaternion_matrix_round_trip():
    rng = np.random.default_rng(0)
    for q in random_quaternions(rng, 200):
        rotation = quat_wxyz_to_matrix(q)
        np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-14)
        assert np.linalg.det(rotation) == pytest.approx(1.0, abs=1e-14)
        back = matrix_to_quat_wxyz(rotation)
        assert back[0] >= 0
        expected = q if q[0] >= 0 else -q  # q and -q are the same rotation
        np.testing.assert_allclose(back, expected, atol=1e-12)
        np.testing.assert_allclose(quat_wxyz_to_matrix(back), rotation, atol=1e-14)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_matrix_to_quaternion_at_half_turns(axis: list[int]):
    # trace = -1: every branch of the conversion other than the trace > 0 one
    rotation = exp_so3(np.pi * np.eye(3)[axis])
    q = matrix_to_quat_wxyz(rotation)
    np.testing.assert_allclose(quat_wxyz_to_matrix(q), rotation, atol=1e-14)
    assert abs(q[1 + axis]) == pytest.approx(1.0, abs=1e-14)


def test_quaternion_is_normalized_and_bad_ones_rejected():
    np.testing.assert_allclose(quat_wxyz_to_matrix([2.0, 0, 0, 0]), np.eye(3))
    for bad in ([0, 0, 0, 0], [np.nan, 1, 0, 0], [np.inf, 0, 0, 0], [1, 0, 0]):
        with pytest.raises(InvalidInput, match="orientation"):
            quat_wxyz_to_matrix(bad)


def test_as_rotation_matrix_checks_matrices():
    rotation = exp_so3([0.3, -0.2, 0.1])
    np.testing.assert_array_equal(as_rotation_matrix(rotation), rotation)
    for bad in (2 * np.eye(3), np.diag([1.0, 1.0, -1.0]), np.full((3, 3), np.nan), np.eye(2)):
        with pytest.raises(InvalidInput, match="orientation"):
            as_rotation_matrix(bad)


def test_skew_is_the_cross_product():
    rng = np.random.default_rng(1)
    for v, u in rng.normal(size=(20, 2, 3)):
        np.testing.assert_allclose(skew(v) @ u, np.cross(v, u), atol=1e-15)


def test_exp_of_a_known_vector():
    np.testing.assert_allclose(
        exp_so3([0, 0, np.pi / 2]), [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15
    )
    np.testing.assert_array_equal(exp_so3(np.zeros(3)), np.eye(3))


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-8, 1e-6, 1e-3, 0.5, 2.0, 3.0])
def test_log_exp_round_trip(angle: float):
    rng = np.random.default_rng(2)
    for axis in random_unit_vectors(rng, 50):
        vector = angle * axis
        rotation = exp_so3(vector)
        np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-14)
        np.testing.assert_allclose(log_so3(rotation), vector, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("gap", [1e-1, 1e-2, 5e-3, 1e-4, 1e-6, 1e-9, 1e-12])
def test_log_exp_round_trip_near_pi(gap: float):
    rng = np.random.default_rng(3)
    for axis in random_unit_vectors(rng, 50):
        vector = (np.pi - gap) * axis
        np.testing.assert_allclose(log_so3(exp_so3(vector)), vector, atol=1e-13)


def test_log_at_pi_gives_a_valid_half_turn():
    rng = np.random.default_rng(4)
    for axis in random_unit_vectors(rng, 50):
        rotation = exp_so3(np.pi * axis)
        vector = log_so3(rotation)
        assert np.linalg.norm(vector) == pytest.approx(np.pi, abs=1e-14)
        # at pi, axis and -axis are the same rotation
        assert min(np.abs(vector - np.pi * axis).max(), np.abs(vector + np.pi * axis).max()) < 1e-13
        np.testing.assert_allclose(exp_so3(vector), rotation, atol=1e-14)


def test_exp_log_round_trip_on_random_rotations():
    rng = np.random.default_rng(5)
    for q in random_quaternions(rng, 200):
        rotation = quat_wxyz_to_matrix(q)
        vector = log_so3(rotation)
        assert np.linalg.norm(vector) <= np.pi + 1e-12
        np.testing.assert_allclose(exp_so3(vector), rotation, atol=1e-13)


def test_exp_derivative_is_the_angular_velocity():
    # d/dt exp([w] t) at t = 0 is [w]
    w = np.array([0.4, -1.1, 0.7])
    h = 1e-6
    derivative = (exp_so3(w * h) - exp_so3(-w * h)) / (2 * h)
    np.testing.assert_allclose(derivative, skew(w), atol=1e-9)
