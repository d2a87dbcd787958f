"""The compiled task velocity's helpers (rwoa.control.task): the SO(3) log compiled from
rwoa.rotations' one source, and the re-anchoring of Eq 28's reference."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rwoa.control import task
from rwoa.rotations import exp_so3, log_so3


def test_compiled_log_so3_is_the_rotations_source_compiled():
    rng = np.random.default_rng(3)
    axes = rng.normal(size=(300, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate(
        [
            rng.uniform(0, np.pi, 100),
            rng.uniform(0, 1e-6, 50),  # the small-angle branch
            np.pi - rng.uniform(0, 1e-2, 100),  # the branch near pi
            np.full(50, np.pi),
        ]
    )
    for axis, angle in zip(axes, angles, strict=True):
        rotation = exp_so3(angle * axis)
        compiled = task._log_so3(rotation)
        np.testing.assert_array_equal(compiled, log_so3(rotation))  # the same arithmetic
        if angle < np.pi - 1e-9:  # scipy as the independent reference (sign-free at pi)
            expected = Rotation.from_matrix(rotation).as_rotvec()
            np.testing.assert_allclose(compiled, expected, rtol=0, atol=1e-9)
    # exact half turns R = 2 u u^T - I: the axis comes from the symmetric part, and the
    # axes below tie its diagonal, so the column chosen (the first on ties) sets the sign
    for axis in ([1, 0, 0], [1, -1, 0], [1, 0, -1], [0, 1, -1], [1, -1, 1], [1, 1, 1]):
        u = np.array(axis) / np.linalg.norm(axis)
        rotation = 2 * np.outer(u, u) - np.eye(3)
        expected = log_so3(rotation)
        assert np.linalg.norm(expected) == pytest.approx(np.pi)
        assert abs(abs(expected @ u) - np.pi) < 1e-12  # along the axis, either sign
        np.testing.assert_array_equal(task._log_so3(rotation), expected)


def test_reanchored_moves_the_reference_onto_the_segment():
    ee = np.array([0.3, 0.1, 0.5])
    near = ee + np.array([0.01, 0.0, 0.0])
    np.testing.assert_array_equal(task.reanchored(near, ee, 0.05), near)  # within: kept
    far = ee + np.array([0.3, 0.4, 0.0])  # 0.5 m away
    moved = task.reanchored(far, ee, 0.05)
    np.testing.assert_allclose(moved, ee + 0.05 * np.array([0.6, 0.8, 0.0]), atol=1e-15)
    assert far[0] == ee[0] + 0.3  # a new array: the input is untouched
