"""The DS protocol, LinearDS and CallableDS (paper Eq 1-2; rwoa.ds.base)."""

from typing import Any

import numpy as np
import pytest

from rwoa.ds import CallableDS, DynamicalSystem, LinearDS
from rwoa.errors import InvalidInput


def test_linear_ds_scalar_gain_by_hand():
    ds = LinearDS(attractor=[1.0, 2.0, 3.0], gain=2.0)
    np.testing.assert_allclose(ds(np.array([2.0, 2.0, 1.0])), [-2.0, 0.0, 4.0])
    assert ds.gain == 2.0
    assert isinstance(ds, DynamicalSystem)


def test_linear_ds_matrix_gain_by_hand():
    gain = np.array([[2.0, 1.0, 0.0], [-1.0, 1.0, 0.0], [0.0, 0.0, 3.0]])  # not symmetric
    ds = LinearDS(attractor=np.zeros(3), gain=gain)
    x = np.array([1.0, 0.0, -1.0])
    np.testing.assert_allclose(ds(x), [-2.0, 1.0, 3.0])
    np.testing.assert_array_equal(ds.gain, gain)


def test_attractor_is_a_fixed_point():
    rng = np.random.default_rng(0)
    for gain in (0.5, np.diag([1.0, 2.0, 3.0]), np.eye(3) + 0.3 * np.triu(np.ones((3, 3)), 1)):
        attractor = rng.normal(size=3)
        ds = LinearDS(attractor=attractor, gain=gain)
        np.testing.assert_array_equal(ds(attractor), np.zeros(3))


def test_linear_ds_converges_when_integrated():
    # Eq 2 with explicit Euler steps
    ds = LinearDS(
        attractor=[0.5, -0.5, 1.0], gain=np.array([[1.0, 2.0, 0], [-2.0, 1.0, 0], [0, 0, 1]])
    )
    x = np.array([3.0, 2.0, -1.0])
    for _ in range(2000):
        x = x + 0.01 * ds(x)
    np.testing.assert_allclose(x, ds.attractor, atol=1e-6)


@pytest.mark.parametrize(
    "gain",
    [
        0.0,
        -1.0,
        np.nan,
        np.inf,
        -np.eye(3),
        np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),  # skew part only
        np.eye(2),
        np.ones(3),
        "fast",
    ],
)
def test_bad_gains_are_rejected(gain: Any):
    with pytest.raises(InvalidInput, match="gain"):
        LinearDS(attractor=np.zeros(3), gain=gain)


@pytest.mark.parametrize("attractor", [[], 1.0, [[0.0, 0.0]], [np.nan, 0.0, 0.0]])
def test_bad_attractors_are_rejected(attractor: Any):
    with pytest.raises(InvalidInput, match="attractor"):
        LinearDS(attractor=attractor)


@pytest.mark.parametrize("shape", [(3,), (5, 3), (2, 4, 3)])
def test_linear_ds_batch_shapes(shape: tuple[int, ...]):
    rng = np.random.default_rng(1)
    ds = LinearDS(attractor=rng.normal(size=3), gain=np.diag([1.0, 2.0, 0.5]))
    x = rng.normal(size=shape)
    out = ds(x)
    assert out.shape == shape
    flat = x.reshape(-1, 3)
    expected = np.stack([ds(p) for p in flat]).reshape(shape)
    np.testing.assert_allclose(out, expected)


def test_other_dimensions():
    ds = LinearDS(attractor=[1.0, -1.0], gain=3.0)
    np.testing.assert_allclose(ds(np.array([[2.0, -1.0], [1.0, 0.0]])), [[-3.0, 0.0], [0.0, -3.0]])


def test_callable_ds_wraps_a_vectorized_function():
    ds = CallableDS(function=lambda x: -2.0 * x, attractor=np.zeros(3))
    assert isinstance(ds, DynamicalSystem)
    x = np.arange(12.0).reshape(4, 3)
    np.testing.assert_allclose(ds(x), -2.0 * x)
    np.testing.assert_allclose(ds(x[0]), -2.0 * x[0])


def test_callable_ds_point_by_point():
    calls = []

    def single(p: np.ndarray):
        assert p.shape == (3,)
        calls.append(p)
        return np.array([p[1], -p[0], 0.0])

    ds = CallableDS(function=single, attractor=np.zeros(3), vectorized=False)
    x = np.arange(18.0).reshape(2, 3, 3)
    out = ds(x)
    assert out.shape == (2, 3, 3)
    assert len(calls) == 6
    np.testing.assert_allclose(out[1, 2], [x[1, 2, 1], -x[1, 2, 0], 0.0])


def test_callable_ds_rejects_bad_functions_and_outputs():
    with pytest.raises(InvalidInput, match="function"):
        CallableDS(function=3.0, attractor=np.zeros(3))
    wrong_shape = CallableDS(function=lambda x: x[..., :2], attractor=np.zeros(3))
    with pytest.raises(InvalidInput, match="function"):
        wrong_shape(np.zeros(3))
    not_finite = CallableDS(function=lambda x: x / 0.0 * np.nan, attractor=np.zeros(3))
    with pytest.raises(InvalidInput, match="function"):
        with np.errstate(all="ignore"):
            not_finite(np.ones(3))
    ds = CallableDS(function=lambda x: -x, attractor=np.zeros(3))
    with pytest.raises(InvalidInput, match="x"):
        ds(np.zeros(2))
    with pytest.raises(InvalidInput, match="x"):
        ds(np.array([np.nan, 0.0, 0.0]))
