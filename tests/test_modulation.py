"""DS modulation around moving obstacles (paper Eq 3, 7-11; rwoa.modulation)."""

import subprocess
import sys
import warnings
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rwoa._layout import ROW_SIZE
from rwoa.errors import InvalidInput
from rwoa.modulation import (
    DEFAULT_ESCAPE_SPEED,
    PackedObstacles,
    combined_modulation_matrix,
    modulated_velocity,
    modulated_velocity_batch,
    modulation_matrix,
    modulation_terms,
    obstacle_rows,
    obstacle_weights,
    pack_obstacles,
    velocity_shift,
)
from rwoa.obstacles import ConstantVelocity, MovingObstacle, Obstacle

UNIT_SPHERE = Obstacle(center=np.zeros(3), axes=np.ones(3))


def random_obstacle(rng, moving=False, **overrides):
    fields = dict(
        center=rng.uniform(-2, 2, 3),
        axes=rng.uniform(0.2, 0.6, 3),
        powers=rng.integers(1, 3, 3),
        orientation=rng.normal(size=4),
        margin=rng.uniform(1.0, 1.4),
        reactivity=rng.uniform(0.5, 2.0),
        smoothing=rng.uniform(0.3, 2.0),
    )
    if moving:
        fields.update(linear_velocity=rng.normal(size=3), angular_velocity=rng.normal(size=3))
    fields.update(overrides)
    return Obstacle(**fields)


def surface_point(obstacle, direction):
    """The point of the margin surface (Gamma = 1) along ``direction`` from the center, for
    an obstacle with equal powers (Gamma is then homogeneous of degree 2p)."""
    power = obstacle.powers[0]
    assert np.all(obstacle.powers == power)
    probe = obstacle.center + direction
    return obstacle.center + direction * obstacle.gamma(probe) ** (-1 / (2 * power))


def unit(v):
    return v / np.linalg.norm(v)


# --- Eq 8: one matrix by hand ------------------------------------------------------------


def test_one_matrix_by_hand():
    # unit sphere at the origin, point (2, 0, 0), sigma = 1: Gamma = 4, a = 1/4
    terms = modulation_terms([2.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [UNIT_SPHERE])
    assert terms.gammas[0] == pytest.approx(4.0)
    np.testing.assert_allclose(terms.normals[0], [1.0, 0.0, 0.0])
    assert terms.weights[0] == 1.0
    assert terms.radial[0] == pytest.approx(0.75)
    assert terms.tangential[0] == pytest.approx(1.25)
    expected = np.diag([0.75, 1.25, 1.25])
    np.testing.assert_allclose(terms.matrices[0], expected)
    np.testing.assert_allclose(terms.combined_matrix, expected)
    np.testing.assert_allclose(modulation_matrix([2.0, 0.0, 0.0], 4.0), expected)
    np.testing.assert_allclose(terms.shift, 0.0)
    np.testing.assert_allclose(terms.escape, 0.0)
    np.testing.assert_allclose(
        modulated_velocity([2, 0, 0], [-1, 1, 0], [UNIT_SPHERE]), [-0.75, 1.25, 0]
    )


def test_reactivity_and_margin_by_hand():
    # sigma = 2: a = 1 / 4^(1/2) = 1/2
    sphere = Obstacle(center=np.zeros(3), axes=np.ones(3), reactivity=2.0)
    np.testing.assert_allclose(
        modulated_velocity([2.0, 0.0, 0.0], [-1.0, 1.0, 0.0], [sphere]), [-0.5, 1.5, 0.0]
    )
    # eta = 1.6 gives Gamma = (2 / 1.6)^2 = 1.5625, a = 0.64
    sphere = Obstacle(center=np.zeros(3), axes=np.ones(3), margin=1.6)
    np.testing.assert_allclose(
        modulated_velocity([0.0, 2.0, 0.0], [1.0, -1.0, 0.0], [sphere]), [1.64, -0.36, 0.0]
    )


def test_tail_effect_by_hand():
    # moving away (n^T f >= 0): lambda_r = 1, the tangential part is still stretched
    np.testing.assert_allclose(
        modulated_velocity([2.0, 0.0, 0.0], [1.0, 1.0, 0.0], [UNIT_SPHERE]), [1.0, 1.25, 0.0]
    )
    matrix = modulation_matrix([1, 0, 0], 4.0, relative_velocity=[1.0, 0.0, 0.0])
    np.testing.assert_allclose(matrix, np.diag([1.0, 1.25, 1.25]))
    # exactly tangential counts as not approaching
    terms = modulation_terms([2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [UNIT_SPHERE])
    assert not terms.approaching[0]
    assert terms.radial[0] == 1.0


def test_modulation_matrix_weight_scales_every_eigenvalue():
    # design.md: omega on lambda_r and lambda_t, as in [14]
    matrix = modulation_matrix([0, 0, 3.0], gamma=2.0, weight=0.5, reactivity=1.0)
    np.testing.assert_allclose(matrix, np.diag([1.25, 1.25, 0.75]))
    np.testing.assert_allclose(modulation_matrix([0, 0, 1.0], gamma=2.0, weight=0.0), np.eye(3))


def test_modulation_matrix_batches_and_rejects_bad_input():
    rng = np.random.default_rng(0)
    normals = rng.normal(size=(4, 5, 3))
    gammas = rng.uniform(1, 5, (4, 5))
    matrices = modulation_matrix(normals, gammas, weight=0.7, reactivity=1.5)
    assert matrices.shape == (4, 5, 3, 3)
    np.testing.assert_allclose(
        matrices[2, 3], modulation_matrix(normals[2, 3], gammas[2, 3], 0.7, 1.5)
    )
    for kwargs, field in [
        (dict(normal=np.zeros(3), gamma=2.0), "normal"),
        (dict(normal=[1.0, 0.0], gamma=2.0), "normal"),
        (dict(normal=[1.0, 0, 0], gamma=-1.0), "gamma"),
        (dict(normal=[1.0, 0, 0], gamma=np.nan), "gamma"),
        (dict(normal=[1.0, 0, 0], gamma=2.0, weight=1.5), "weight"),
        (dict(normal=[1.0, 0, 0], gamma=2.0, reactivity=0.0), "reactivity"),
        (dict(normal=[1.0, 0, 0], gamma=2.0, relative_velocity=[1.0]), "relative_velocity"),
    ]:
        with pytest.raises(InvalidInput, match=field):
            modulation_matrix(**kwargs)


# --- Eq 7-8: the closed form is the printed E D E^-1 ------------------------------------


def printed_basis(normal):
    """E of Eq 8 with the tangent vectors of Eq 7, as printed."""
    n1, n2, n3 = normal
    return np.column_stack([normal, [n2, -n1, 0.0], [n3, 0.0, -n1]])


def test_closed_form_equals_printed_eq8():
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(200):
        obstacle = random_obstacle(rng)
        x = obstacle.center + rng.uniform(-2, 2, 3)
        gamma = obstacle.gamma(x)
        if gamma <= 1.0:
            continue
        normal = obstacle.normal(x)
        basis = printed_basis(normal)
        if np.linalg.cond(basis) > 1e8:
            continue
        radial = 1 - 1 / gamma ** (1 / obstacle.reactivity)
        tangential = 1 + 1 / gamma ** (1 / obstacle.reactivity)
        printed = basis @ np.diag([radial, tangential, tangential]) @ np.linalg.inv(basis)
        closed = modulation_matrix(normal, gamma, 1.0, obstacle.reactivity)
        np.testing.assert_allclose(closed, printed, atol=1e-9)
        terms = modulation_terms(x, -x, [obstacle])
        if terms.approaching[0]:
            np.testing.assert_allclose(terms.combined_matrix, printed, atol=1e-9)
        checked += 1
    assert checked > 100


def test_closed_form_is_finite_where_the_printed_basis_is_singular():
    # straight above a (rotation-free) obstacle: n = (0, 0, n3), so n1 = 0 and e1 = 0
    obstacle = Obstacle(center=[0.5, -0.5, 0.0], axes=[0.3, 0.4, 0.5])
    x = np.array([0.5, -0.5, 1.0])
    normal = obstacle.normal(x)
    assert normal[0] == 0.0
    assert np.linalg.matrix_rank(printed_basis(normal)) < 3
    terms = modulation_terms(x, [0.0, 0.0, -1.0], [obstacle])
    a = 1 / obstacle.gamma(x)
    np.testing.assert_allclose(terms.combined_matrix, np.diag([1 + a, 1 + a, 1 - a]))
    velocity = modulated_velocity(x, [0.2, 0.1, -1.0], [obstacle])
    np.testing.assert_allclose(velocity, [0.2 * (1 + a), 0.1 * (1 + a), -(1 - a)])


# --- Eq 9: weights by hand ---------------------------------------------------------------


def test_weights_by_hand():
    np.testing.assert_allclose(obstacle_weights([7.0]), [1.0])
    # Gamma = (3, 5): g = (2, 4); omega_1 = 4 / 6, omega_2 = 2 / 6
    np.testing.assert_allclose(obstacle_weights([3.0, 5.0]), [2 / 3, 1 / 3])
    # Gamma = (2, 3, 5): g = (1, 2, 4)
    # omega_1 = 2/3 * 4/5, omega_2 = 1/3 * 4/6, omega_3 = 1/5 * 2/6
    np.testing.assert_allclose(obstacle_weights([2.0, 3.0, 5.0]), [8 / 15, 2 / 9, 1 / 15])


def test_weights_on_and_inside_a_margin():
    # on a surface: the limit of Eq 9
    np.testing.assert_allclose(obstacle_weights([1.0, 3.0, 4.0]), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(
        obstacle_weights([3.0, 1.0 + 1e-12, 4.0]), [0.0, 1.0, 0.0], atol=1e-11
    )
    # inside one or several: the deepest (smallest Gamma), the first on ties
    np.testing.assert_allclose(obstacle_weights([0.5, 3.0, 0.2]), [0.0, 0.0, 1.0])
    np.testing.assert_allclose(obstacle_weights([0.5, 0.5]), [1.0, 0.0])
    np.testing.assert_allclose(obstacle_weights([0.0, 2.0]), [1.0, 0.0])


def test_weights_batch_far_and_bad():
    rng = np.random.default_rng(2)
    gammas = rng.uniform(0.5, 10.0, (6, 4, 3))
    weights = obstacle_weights(gammas)
    assert weights.shape == gammas.shape
    for index in np.ndindex(6, 4):
        np.testing.assert_allclose(weights[index], obstacle_weights(gammas[index]))
    assert np.all((weights >= 0) & (weights <= 1))
    # an infinitely far obstacle has no weight, and gives all to the other
    np.testing.assert_allclose(obstacle_weights([np.inf, 3.0]), [0.0, 1.0], atol=1e-200)
    np.testing.assert_allclose(obstacle_weights([1e300, 1e300]), [0.5, 0.5])
    for bad in ([np.nan, 2.0], [-1.0, 2.0], 3.0):
        with pytest.raises(InvalidInput, match="gammas"):
            obstacle_weights(bad)
    assert obstacle_weights(np.zeros((2, 0))).shape == (2, 0)


def test_terms_weights_match_eq9_for_many_obstacles():
    rng = np.random.default_rng(3)
    obstacles = [random_obstacle(rng) for _ in range(4)]
    x = np.array([3.0, 3.0, 3.0])
    terms = modulation_terms(x, -x, obstacles)
    gammas = [o.gamma(x) for o in obstacles]
    np.testing.assert_allclose(terms.gammas, gammas, rtol=1e-12)
    excess = np.array(gammas) - 1
    by_hand = [
        np.prod([excess[i] / (excess[k] + excess[i]) for i in range(4) if i != k]) for k in range(4)
    ]
    np.testing.assert_allclose(terms.weights, by_hand, rtol=1e-12)


# --- Eq 10: the ordered product -------------------------------------------------------------


def test_combined_matrix_is_the_ordered_product():
    rng = np.random.default_rng(4)
    obstacles = [random_obstacle(rng) for _ in range(3)]
    x = np.array([2.5, -2.5, 2.5])
    f = np.array([-1.0, 0.5, 0.2])
    terms = modulation_terms(x, f, obstacles)
    m1, m2, m3 = terms.matrices
    np.testing.assert_allclose(terms.combined_matrix, m1 @ m2 @ m3, atol=1e-14)
    assert np.abs(m1 @ m2 - m2 @ m1).max() > 1e-6  # the order matters
    for k, obstacle in enumerate(obstacles):
        np.testing.assert_allclose(
            terms.matrices[k],
            modulation_matrix(
                terms.normals[k],
                terms.gammas[k],
                terms.weights[k],
                obstacle.reactivity,
                relative_velocity=f - terms.shift,
            ),
            atol=1e-14,
        )
    np.testing.assert_allclose(combined_modulation_matrix(np.zeros((0, 3, 3))), np.eye(3))
    with pytest.raises(InvalidInput, match="matrices"):
        combined_modulation_matrix(np.eye(3))


def test_velocity_is_eq3_from_its_terms():
    rng = np.random.default_rng(5)
    for _ in range(20):
        obstacles = [random_obstacle(rng, moving=True) for _ in range(3)]
        x = rng.uniform(-3, 3, 3)
        f = rng.normal(size=3)
        terms = modulation_terms(x, f, obstacles)
        expected = terms.combined_matrix @ (f - terms.shift) + terms.shift + terms.escape
        np.testing.assert_allclose(terms.velocity, expected, atol=1e-12)
        np.testing.assert_allclose(modulated_velocity(x, f, obstacles), expected, atol=1e-12)


# --- Eq 11: the shift -----------------------------------------------------------------------


def test_shift_of_a_rotating_obstacle_by_hand():
    obstacle = Obstacle(
        center=[1.0, 0.0, 0.0],
        axes=np.ones(3),
        margin=1.5,
        smoothing=0.5,
        linear_velocity=[0.1, 0.0, 0.0],
        angular_velocity=[0.0, 0.0, 2.0],
    )
    x = np.array([1.0, 2.0, 0.0])
    gamma = (2.0 / 1.5) ** 2
    # the material point's velocity v + w x (x - c) = (0.1, 0, 0) + (0, 0, 2) x (0, 2, 0)
    point_velocity = np.array([0.1 - 4.0, 0.0, 0.0])
    expected = np.exp(-(gamma - 1) / 0.5) * point_velocity
    np.testing.assert_allclose(velocity_shift(x, [obstacle]), expected)
    terms = modulation_terms(x, [0.0, 0.0, 0.0], [obstacle])
    np.testing.assert_allclose(terms.shift, expected)
    # not the printed w x (x~ / eta)
    printed = np.exp(-(gamma - 1) / 0.5) * (
        np.array([0.1, 0, 0]) + np.cross([0, 0, 2.0], [0, 2 / 1.5, 0])
    )
    assert np.abs(terms.shift - printed).max() > 0.1


def test_shift_sums_over_obstacles_with_weights():
    a = Obstacle(center=[0.0, 0.0, 0.0], axes=np.ones(3), linear_velocity=[1.0, 0.0, 0.0])
    b = Obstacle(center=[4.0, 0.0, 0.0], axes=np.ones(3), angular_velocity=[0.0, 1.0, 0.0])
    x = np.array([2.0, 0.0, 0.0])  # Gamma = 4 for both: omega = 1/2 each
    expected = 0.5 * np.exp(-3.0) * (np.array([1.0, 0, 0]) + np.cross([0, 1.0, 0], [-2.0, 0, 0]))
    np.testing.assert_allclose(velocity_shift(x, [a, b]), expected)
    batch = velocity_shift(np.stack([x, x, [9.0, 9.0, 9.0]]), [a, b])
    np.testing.assert_allclose(batch[:2], [expected, expected])
    np.testing.assert_allclose(velocity_shift(x, []), np.zeros(3))


def test_shift_on_the_surface_is_the_surface_point_velocity():
    obstacle = Obstacle(
        center=np.zeros(3),
        axes=[0.5, 0.4, 0.3],
        margin=1.2,
        linear_velocity=[0.3, 0.0, -0.2],
        angular_velocity=[1.0, 2.0, 0.0],
    )
    other = Obstacle(center=[3.0, 0, 0], axes=np.ones(3), linear_velocity=[5.0, 5.0, 5.0])
    x = surface_point(obstacle, np.array([0.2, 0.3, 0.4]))
    np.testing.assert_allclose(
        velocity_shift(x, [obstacle, other]), obstacle.point_velocity(x), atol=1e-9
    )


# --- far away ------------------------------------------------------------------------------


def test_far_from_all_obstacles_nothing_changes():
    rng = np.random.default_rng(6)
    obstacles = [random_obstacle(rng, moving=True) for _ in range(3)]
    f = np.array([0.3, -0.2, 0.5])
    deviations = []
    for distance in (1e1, 1e2, 1e3, 1e4):
        x = distance * unit(np.array([1.0, 2.0, 3.0]))
        terms = modulation_terms(x, f, obstacles)
        deviations.append(np.abs(terms.combined_matrix - np.eye(3)).max())
        assert np.abs(terms.shift).max() < 1e-12
        np.testing.assert_allclose(modulated_velocity(x, f, obstacles), f, atol=deviations[-1])
    assert deviations[-1] < 1e-6
    assert all(later < earlier for earlier, later in zip(deviations, deviations[1:], strict=False))


@pytest.mark.filterwarnings("error")
def test_extremely_far_points_stay_finite():
    box = Obstacle(center=np.zeros(3), axes=[0.1, 0.1, 0.1], powers=[40, 40, 1])
    # 10 m is 100 semi-axes: 100^80 = 1e160 does not overflow; the farther points do
    np.testing.assert_allclose(modulated_velocity([10.0, 0, 0], [1.0, 0, 0], [box]), [1.0, 0, 0])
    ball = Obstacle(center=[1.0, 0, 0], axes=np.ones(3), linear_velocity=[1.0, 0, 0])
    f = np.array([1.0, 2.0, 3.0])
    for x in ([1e3, 0, 0], [1e30, -1e30, 0], [0, 0, 1e150], [0, 0, 1e300]):
        for obstacles in ([box], [ball], [box, ball]):
            velocity = modulated_velocity(np.array(x, dtype=float), f, obstacles)
            np.testing.assert_allclose(velocity, f, rtol=1e-5)


# --- the batch and the inputs -----------------------------------------------------------------


def test_batch_equals_single_point():
    rng = np.random.default_rng(7)
    for n_obstacles in (1, 2, 5, 20, 40):
        obstacles = [random_obstacle(rng, moving=True) for _ in range(n_obstacles)]
        packed = pack_obstacles(obstacles)
        x = rng.uniform(-3, 3, (4, 25, 3))
        for k in range(min(n_obstacles, 5)):  # inside margins
            x[1, k] = obstacles[k].center + 0.3 * obstacles[k].rotation @ (
                rng.uniform(-1, 1, 3) * obstacles[k].scaled_axes()
            )
        x[0, 0] = obstacles[0].center  # an exact center
        x[0, 1] = obstacles[0].center + 1e-9  # next to it
        x[0, 2] = surface_point(random_obstacle(rng, powers=[2, 2, 2]), np.ones(3))
        f = rng.normal(size=x.shape)
        f[2] = 0.0
        batch = modulated_velocity_batch(x, f, packed)
        assert batch.shape == x.shape
        flat_x, flat_f = x.reshape(-1, 3), f.reshape(-1, 3)
        single = np.array(
            [modulated_velocity(p, v, obstacles) for p, v in zip(flat_x, flat_f, strict=True)]
        )
        np.testing.assert_allclose(batch.reshape(-1, 3), single, rtol=1e-9, atol=1e-12)
        terms = [
            modulation_terms(p, v, packed).velocity
            for p, v in zip(flat_x[:30], flat_f[:30], strict=True)
        ]
        np.testing.assert_allclose(single[:30], terms, rtol=1e-9, atol=1e-12)


def test_no_obstacles_returns_the_ds_velocity():
    f = np.array([0.1, 0.2, 0.3])
    np.testing.assert_array_equal(modulated_velocity([1.0, 2.0, 3.0], f, []), f)
    np.testing.assert_array_equal(
        modulated_velocity_batch(np.ones((4, 3)), np.ones((4, 3)), []), np.ones((4, 3))
    )
    terms = modulation_terms([1.0, 2.0, 3.0], f, pack_obstacles([]))
    np.testing.assert_array_equal(terms.velocity, f)
    np.testing.assert_array_equal(terms.combined_matrix, np.eye(3))


def test_pack_obstacles():
    rng = np.random.default_rng(9)
    obstacles = [random_obstacle(rng, moving=True) for _ in range(3)]
    packed = pack_obstacles(obstacles)
    assert isinstance(packed, PackedObstacles)
    assert pack_obstacles(packed) is packed
    np.testing.assert_array_equal(packed.rows, [o.kernel_row for o in obstacles])
    assert not packed.rows.flags.writeable
    assert obstacle_rows(packed) is packed.rows
    np.testing.assert_array_equal(obstacle_rows(obstacles), packed.rows)
    np.testing.assert_array_equal(obstacle_rows(iter(obstacles)), packed.rows)
    assert obstacle_rows([]).shape == (0, ROW_SIZE)
    assert pack_obstacles([]).rows.shape == (0, ROW_SIZE)
    x = rng.normal(size=3)
    np.testing.assert_array_equal(
        modulated_velocity(x, -x, packed), modulated_velocity(x, -x, obstacles)
    )
    for bad in (UNIT_SPHERE, [UNIT_SPHERE, "sphere"], 3):
        with pytest.raises(InvalidInput, match="obstacles"):
            pack_obstacles(bad)
        with pytest.raises(InvalidInput, match="obstacles"):
            obstacle_rows(bad)


def test_bad_inputs_are_rejected():
    obstacles = [UNIT_SPHERE]
    for function in (modulated_velocity, modulation_terms):
        for x, f, field in [
            ([1.0, 2.0], [0.0, 0.0, 0.0], "x"),
            ([np.nan, 2.0, 3.0], [0.0, 0.0, 0.0], "x"),
            ([np.inf, 2.0, 3.0], [0.0, 0.0, 0.0], "x"),
            ([1.0, 2.0, 3.0], [0.0, np.nan, 0.0], "f_x"),
            ([1.0, 2.0, 3.0], [0.0, -np.inf, 0.0], "f_x"),
            ([1.0, 2.0, 3.0], np.zeros((2, 3)), "f_x"),
        ]:
            with pytest.raises(InvalidInput, match=field):
                function(np.array(x), np.array(f), obstacles)
        with pytest.raises(InvalidInput, match="escape_speed"):
            function(np.ones(3), np.ones(3), obstacles, escape_speed=-1.0)
        with pytest.raises(InvalidInput, match="obstacles"):
            function(np.ones(3), np.ones(3), UNIT_SPHERE)
    with pytest.raises(InvalidInput, match="f_x"):
        modulated_velocity_batch(np.ones((3, 3)), np.ones((2, 3)), obstacles)
    with pytest.raises(InvalidInput, match="x"):
        modulated_velocity_batch(np.full((2, 3), np.nan), np.ones((2, 3)), obstacles)


# --- the kernels against Eq 3-11 written out literally ------------------------------------------

GAMMA_MAX = 1e250  # Gamma is clamped here far away (module docstring)


def exact_gamma_and_normal(obstacle, x):
    """Eq 5-6 with margin at x, in exact rational arithmetic from u = x~ / (eta a), so
    that nothing under- or overflows: Gamma (clamped to GAMMA_MAX) and the unit normal
    (at the exact center: the shortest margin-scaled axis, the first on ties)."""
    scaled = obstacle.scaled_axes()
    u = [Fraction(float(value)) for value in obstacle.to_local(x) / scaled]
    powers = [int(p) for p in obstacle.powers]
    gamma = sum(u_i ** (2 * p_i) for u_i, p_i in zip(u, powers, strict=True))
    gradient = [  # d Gamma / d x~_i = 2 p_i u_i^(2 p_i - 1) / (eta_i a_i)
        Fraction(2 * p_i) / Fraction(float(a_i)) * u_i ** (2 * p_i - 1)
        for u_i, p_i, a_i in zip(u, powers, scaled, strict=True)
    ]
    largest = max(abs(g) for g in gradient)
    if largest == 0:
        local = np.eye(3)[np.argmin(scaled)]
    else:
        local = np.array([float(g / largest) for g in gradient])
    normal = obstacle.rotation @ local
    return float(min(gamma, Fraction(GAMMA_MAX))), normal / np.linalg.norm(normal)


def literal_weights(gammas):
    """Eq 9; on or inside a margin the deepest obstacle (the first on ties) gets 1."""
    n = len(gammas)
    if n == 1:
        return [1.0]
    if min(gammas) <= 1.0:
        return [1.0 if k == int(np.argmin(gammas)) else 0.0 for k in range(n)]
    g = [gamma - 1.0 for gamma in gammas]
    return [float(np.prod([g[i] / (g[k] + g[i]) for i in range(n) if i != k])) for k in range(n)]


def literal_velocity(x, f, obstacles, escape_speed, seen):
    """Eq 3-11 literally, one obstacle at a time, as design.md section 3 reads them:
    ``M_k = lambda_t I + (lambda_r - lambda_t) n n^T`` with omega on every eigenvalue
    ([14]), the tail effect on the velocity relative to the shift, Eq 11 with the
    material-point velocity, and the rules inside a margin (rwoa.modulation). Counts the
    branches it takes in ``seen``."""
    if not obstacles:
        return f.copy()
    geometry = [exact_gamma_and_normal(o, x) for o in obstacles]
    gammas = [gamma for gamma, _ in geometry]
    normals = [normal for _, normal in geometry]
    weights = literal_weights(gammas)
    shift = np.zeros(3)  # Eq 11
    for o, gamma, weight in zip(obstacles, gammas, weights, strict=True):
        if weight > 0.0 and o.is_moving:
            factor = np.exp(-(max(gamma, 1.0) - 1.0) / o.smoothing) * weight
            point_velocity = o.linear_velocity + np.cross(o.angular_velocity, x - o.center)
            shift = shift + factor * point_velocity
    relative = f - shift  # the velocity being modulated
    matrix = np.eye(3)  # Eq 10: M_1 M_2 ... M_N
    for o, gamma, weight, normal in zip(obstacles, gammas, weights, normals, strict=True):
        a = weight / np.float64(max(gamma, 1.0)) ** (1.0 / o.reactivity)  # Eq 8 as in [14]
        approaching = normal @ relative < 0.0
        radial = 1.0 - a if approaching else 1.0  # tail effect
        tangential = 1.0 + a
        matrix = matrix @ (
            tangential * np.eye(3) + (radial - tangential) * np.outer(normal, normal)
        )
        seen["approaching" if approaching else "tail"] += weight > 0.0
    velocity = matrix @ relative + shift
    deepest = int(np.argmin(gammas))
    if gammas[deepest] <= 1.0:  # the escape velocity
        depth = 1.0 - gammas[deepest] ** (1.0 / obstacles[deepest].reactivity)
        speed = max(np.linalg.norm(relative), escape_speed)
        velocity = velocity + depth * speed * normals[deepest]
        seen["inside"] += 1
        seen["at a center"] += gammas[deepest] == 0.0
    seen["moving"] += bool(np.any(shift))
    seen["several"] += len(obstacles) > 1 and gammas[deepest] > 1.0
    seen["clamped"] += max(gammas) == GAMMA_MAX
    return velocity


def log_scale_normal(obstacle, x):
    """Whether the kernels recompute the normal at x in log scale (its gradient under-
    or overflows)."""
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        length = np.linalg.norm(obstacle.normal(x))
    return not 1e-150 < length < 1e150


def surface_by_bisection(obstacle, direction):
    """The margin surface point (Gamma = 1) along ``direction`` from the center, for any
    powers (Gamma grows along every ray from the center)."""
    low, high = 0.0, 1.0
    while obstacle.gamma(obstacle.center + high * direction) < 1.0:
        high *= 2.0
    for _ in range(80):
        mid = 0.5 * (low + high)
        if obstacle.gamma(obstacle.center + mid * direction) < 1.0:
            low = mid
        else:
            high = mid
    return obstacle.center + low * direction


def random_points(rng, obstacles):
    """Points of every kind around ``obstacles``: outside, inside margins, on and next to
    margin surfaces, at and next to centers, far to extremely far."""
    found = list(rng.uniform(-3, 3, (12, 3)))
    for obstacle in obstacles[:4]:
        local = rng.uniform(-1, 1, 3) / np.sqrt(3) * rng.choice([0.2, 0.9, 0.999])
        found.append(obstacle.center + obstacle.rotation @ (local * obstacle.scaled_axes()))
        surface = surface_by_bisection(obstacle, rng.normal(size=3))
        found.append(surface)
        found.append(
            obstacle.center + (1 + rng.choice([-1e-9, 1e-9])) * (surface - obstacle.center)
        )
        found.append(obstacle.center.copy())
        found.append(obstacle.center + rng.choice([1e-9, 1e-200]) * rng.normal(size=3))
    for distance in (1e1, 1e3, 1e30, 1e150, 1e300):
        found.append(distance * unit(rng.normal(size=3)))
    return np.array(found)


def random_velocities(rng, count):
    f = rng.normal(size=(count, 3)) * rng.choice([1.0, 10.0], (count, 1))
    f[rng.random(count) < 0.25] = 0.0
    return f


def velocity_scale(x, f, obstacles, escape_speed):
    """What rounding errors of Eq 3 at points (P, 3) are relative to: |f|, each obstacle's
    weighted terms in Eq 11 and the escape speed floor. (P,)

    The kernels sum Eq 11 as ``F v + (F w) x x - F (w x c)`` (nine sums for any N), whose
    rounding is relative to ``|v| + |w| (|x| + |c|)``, not to the point velocity
    ``|v + w x (x - c)|`` (which is small near the center of a spinning obstacle)."""
    with np.errstate(over="ignore", invalid="ignore"):
        gammas = np.stack([o.gamma(x) for o in obstacles], axis=-1)  # (P, N)
        gammas = np.nan_to_num(gammas, nan=np.inf)
        weights = obstacle_weights(np.minimum(gammas, 1e250))
        smoothing = np.array([o.smoothing for o in obstacles])
        factors = weights * np.exp(-(np.maximum(gammas, 1.0) - 1.0) / smoothing)
        speeds = np.stack(
            [
                np.linalg.norm(o.linear_velocity)
                + np.linalg.norm(o.angular_velocity)
                * (np.linalg.norm(x, axis=-1) + np.linalg.norm(o.center))
                for o in obstacles
            ],
            axis=-1,
        )
        terms = np.where(factors > 0, factors * speeds, 0.0).sum(axis=-1)
    return np.linalg.norm(f, axis=-1) + terms + escape_speed


def random_obstacle_set(rng):
    n_obstacles = rng.choice(
        [1, 1, 2, 3, 5, 8, 13, 40], p=[0.2, 0.1, 0.2, 0.15, 0.15, 0.1, 0.07, 0.03]
    )
    unit_reactivity = rng.random() < 0.4
    obstacles = []
    for _ in range(n_obstacles):
        overrides = {}
        if unit_reactivity:
            overrides["reactivity"] = 1.0
        if rng.random() < 0.15:
            overrides["powers"] = rng.integers(1, 6, 3)
        kind = rng.integers(4)  # static, moving, only translating, only rotating
        obstacle = random_obstacle(rng, moving=kind > 0, **overrides)
        if kind == 2:
            obstacle = obstacle.with_pose(
                obstacle.center, obstacle.rotation, obstacle.linear_velocity, np.zeros(3)
            )
        elif kind == 3:
            obstacle = obstacle.with_pose(
                obstacle.center, obstacle.rotation, np.zeros(3), obstacle.angular_velocity
            )
        obstacles.append(obstacle)
    return obstacles


def test_kernels_equal_eq3_to_11_written_out():
    rng = np.random.default_rng(20)
    seen = dict.fromkeys(
        ["approaching", "tail", "inside", "at a center", "moving", "several", "clamped"], 0
    )
    log_scale = cases = 0
    worst = 0.0
    for _ in range(120):
        obstacles = random_obstacle_set(rng)
        packed = pack_obstacles(obstacles)
        x = random_points(rng, obstacles)
        f = random_velocities(rng, len(x))
        escape_speed = DEFAULT_ESCAPE_SPEED if rng.random() < 0.7 else rng.choice([0.0, 0.5])
        with np.errstate(over="ignore", under="ignore", invalid="ignore"):
            literal = np.array(
                [
                    literal_velocity(p, v, obstacles, escape_speed, seen)
                    for p, v in zip(x, f, strict=True)
                ]
            )
            log_scale += sum(log_scale_normal(o, p) for o in obstacles[:4] for p in x)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # the kernels never warn
            batch = modulated_velocity_batch(x, f, packed, escape_speed=escape_speed)
            single = np.array(
                [
                    modulated_velocity(p, v, obstacles, escape_speed=escape_speed)
                    for p, v in zip(x, f, strict=True)
                ]
            )
        np.testing.assert_array_equal(batch, single)  # the same compiled code
        assert np.all(np.isfinite(single))
        error = np.abs(single - literal).max(axis=1)
        ratio = error / np.maximum(velocity_scale(x, f, obstacles, escape_speed), 1e-300)
        worst = max(worst, ratio.max())
        cases += len(x)
    assert cases > 3000
    assert worst <= 1e-12, worst
    # every rule was exercised
    assert log_scale > 100
    assert min(seen.values()) > 50, seen


def test_kernel_inputs_of_every_form_agree():
    rng = np.random.default_rng(21)
    obstacles = [random_obstacle(rng, moving=True) for _ in range(4)]
    x, f = np.array([0.3, -2.0, 1.5]), np.array([1.0, 0.5, -0.2])
    expected = modulated_velocity(x, f, obstacles)
    for same in (tuple(obstacles), iter(obstacles), pack_obstacles(obstacles)):
        np.testing.assert_array_equal(modulated_velocity(x, f, same), expected)
    strided = np.stack([x, f], axis=1)  # columns: non-contiguous (3,) views
    np.testing.assert_array_equal(
        modulated_velocity(strided[:, 0], strided[:, 1], obstacles), expected
    )
    np.testing.assert_array_equal(modulated_velocity(x.tolist(), tuple(f), obstacles), expected)
    np.testing.assert_array_equal(modulated_velocity([0, 0, 3], [0, 0, 0], []), [0.0, 0.0, 0.0])
    batch = modulated_velocity_batch(np.tile(x, (2, 1)).T.copy().T, np.tile(f, (2, 1)), obstacles)
    np.testing.assert_array_equal(batch, [expected, expected])


def test_importing_compiles_nothing():
    code = (
        "import sys, rwoa\n"
        "assert 'numba' not in sys.modules\n"
        "from rwoa.modulation import _kernels\n"
        "assert not _kernels.modulate_point.signatures\n"
        "assert not _kernels.modulate_points.signatures\n"
        "assert not _kernels.terms.signatures\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


# --- impenetrability on the margin surface -------------------------------------------------------


def test_static_surface_is_impenetrable():
    rng = np.random.default_rng(10)
    for _ in range(50):
        obstacle = random_obstacle(rng, powers=rng.integers(1, 3) * np.ones(3))
        neighbour = random_obstacle(rng, center=obstacle.center + [3.0, 0, 0])
        x = surface_point(obstacle, rng.normal(size=3))
        f = rng.normal(size=3)
        velocity = modulated_velocity(x, f, [neighbour, obstacle])
        normal = unit(obstacle.normal(x))
        assert normal @ velocity >= -1e-9
        if normal @ f < 0:  # approaching: the normal component is removed exactly
            assert normal @ velocity == pytest.approx(0.0, abs=1e-9)
            # the neighbour has no weight on the surface: M = M_obstacle
            np.testing.assert_allclose(velocity, 2 * (f - (normal @ f) * normal), atol=1e-9)


def test_moving_rotating_surface_is_impenetrable():
    rng = np.random.default_rng(11)
    for _ in range(100):
        power = rng.integers(1, 3)
        obstacle = random_obstacle(rng, moving=True, powers=power * np.ones(3))
        neighbour = random_obstacle(rng, moving=True, center=obstacle.center + [0, 0, 3.5])
        x = surface_point(obstacle, rng.normal(size=3))
        f = 2 * rng.normal(size=3)
        for obstacles in ([obstacle], [obstacle, neighbour], [neighbour, obstacle]):
            velocity = modulated_velocity(x, f, obstacles)
            normal = unit(obstacle.normal(x))
            relative = velocity - obstacle.point_velocity(x)
            assert normal @ relative >= -1e-9


# --- inside a margin and degenerate inputs --------------------------------------------------------


def test_inside_is_finite_outward_and_bounded():
    rng = np.random.default_rng(12)
    for _ in range(200):
        obstacle = random_obstacle(rng, moving=bool(rng.integers(2)))
        neighbour = random_obstacle(rng, moving=True, center=obstacle.center + [3.0, 0, 0])
        x = obstacle.center + obstacle.rotation @ (
            rng.uniform(-0.5, 0.5, 3) * obstacle.scaled_axes()
        )
        if obstacle.gamma(x) >= 1.0:
            continue
        f = rng.normal(size=3) * rng.choice([0.0, 1.0, 10.0])
        velocity = modulated_velocity(x, f, [neighbour, obstacle])
        assert np.all(np.isfinite(velocity))
        normal = unit(obstacle.normal(x))
        point_velocity = obstacle.point_velocity(x)
        relative_in = f - point_velocity
        relative_out = velocity - point_velocity
        assert normal @ relative_out > 0.0
        bound = 3 * np.linalg.norm(relative_in) + DEFAULT_ESCAPE_SPEED
        assert np.linalg.norm(relative_out) <= bound + 1e-9


def test_inside_by_hand():
    # unit sphere, Gamma = 0.25 at (0.5, 0, 0): delta = 1 - 0.25 = 0.75
    x = np.array([0.5, 0.0, 0.0])
    # approaching: the normal part is removed (lambda_r = 0), the tangential one doubled,
    # and the escape velocity 0.75 * |f| pushes out along n
    f = np.array([-1.0, 1.0, 0.0])
    np.testing.assert_allclose(
        modulated_velocity(x, f, [UNIT_SPHERE]), [0.75 * np.sqrt(2), 2.0, 0.0]
    )
    # f = 0: the escape speed floor
    np.testing.assert_allclose(
        modulated_velocity(x, np.zeros(3), [UNIT_SPHERE]), [0.75 * DEFAULT_ESCAPE_SPEED, 0, 0]
    )
    np.testing.assert_allclose(
        modulated_velocity(x, np.zeros(3), [UNIT_SPHERE], escape_speed=0.4), [0.3, 0, 0]
    )
    terms = modulation_terms(x, f, [UNIT_SPHERE])
    np.testing.assert_allclose(terms.escape, [0.75 * np.sqrt(2), 0, 0])


def test_continuous_across_the_surface():
    rng = np.random.default_rng(13)
    for _ in range(30):
        obstacle = random_obstacle(rng, moving=True, powers=np.full(3, rng.integers(1, 3)))
        direction = rng.normal(size=3)
        surface = surface_point(obstacle, direction) - obstacle.center
        f = rng.normal(size=3)
        just_in = modulated_velocity(obstacle.center + (1 - 1e-9) * surface, f, [obstacle])
        just_out = modulated_velocity(obstacle.center + (1 + 1e-9) * surface, f, [obstacle])
        np.testing.assert_allclose(just_in, just_out, atol=1e-6)


@pytest.mark.filterwarnings("error")
def test_never_nan_at_the_center_and_with_zero_velocity():
    rng = np.random.default_rng(14)
    obstacles = [
        UNIT_SPHERE,
        Obstacle(
            center=[1.0, 2.0, 3.0], axes=[0.2, 0.1, 0.3], powers=2, orientation=rng.normal(size=4)
        ),
        Obstacle(
            center=[-1.0, 0.0, 0.0],
            axes=[0.2, 0.3, 0.4],
            powers=[1, 2, 3],
            angular_velocity=[0, 0, 1.0],
        ),
        Obstacle(center=[0.0, -2.0, 0.0], axes=[0.2, 0.3, 0.4], powers=12),
    ]
    for obstacle in obstacles:
        for f in (np.zeros(3), np.array([0.0, 0.0, -1.0])):
            velocity = modulated_velocity(obstacle.center, f, [obstacle])
            assert np.all(np.isfinite(velocity))
            assert np.linalg.norm(velocity - obstacle.point_velocity(obstacle.center)) > 0
        # at the center the escape is along the shortest margin axis
        velocity = modulated_velocity(obstacle.center, np.zeros(3), [obstacle])
        shortest = obstacle.rotation[:, np.argmin(obstacle.scaled_axes())]
        assert abs(
            unit(velocity - obstacle.point_velocity(obstacle.center)) @ shortest
        ) == pytest.approx(1.0)
        # a point so close to the center that the gradient underflows
        near = obstacle.center + 1e-200
        assert np.all(np.isfinite(modulated_velocity(near, np.ones(3), [obstacle])))
    # f = 0 outside, near obstacles: static gives 0, moving gives the modulated shift
    assert np.all(modulated_velocity([1.2, 0.0, 0.0], np.zeros(3), [UNIT_SPHERE]) == 0.0)
    coming = Obstacle(center=np.zeros(3), axes=np.ones(3), linear_velocity=[1.0, 0, 0])
    velocity = modulated_velocity([1.2, 0.0, 0.0], np.zeros(3), [coming])
    assert np.all(np.isfinite(velocity)) and velocity[0] > 0  # pushed ahead of it
    leaving = Obstacle(center=np.zeros(3), axes=np.ones(3), linear_velocity=[-1.0, 0, 0])
    np.testing.assert_allclose(
        modulated_velocity([1.2, 0, 0], np.zeros(3), [leaving]), 0, atol=1e-15
    )
    batch = modulated_velocity_batch(
        np.array([o.center for o in obstacles]), np.zeros((4, 3)), obstacles
    )
    assert np.all(np.isfinite(batch))


def test_exactly_on_the_surface():
    x = np.array([1.0, 0.0, 0.0])
    np.testing.assert_allclose(
        modulated_velocity(x, [-1.0, 0.5, 0.0], [UNIT_SPHERE]), [0.0, 1.0, 0.0]
    )
    np.testing.assert_allclose(
        modulated_velocity(x, [1.0, 0.5, 0.0], [UNIT_SPHERE]), [1.0, 1.0, 0.0]
    )


# --- integrated trajectories (hypothesis) -------------------------------------------------------
#
# The modulated flow of a linear DS goes around every obstacle and reaches the attractor,
# except from starts on the stable curve of a saddle: straight behind an obstacle on the
# line attractor -> obstacle, the DS velocity is normal to the surface, the modulation
# removes it and the point stops there (test_saddle_behind_an_obstacle_stalls). Starts near
# that line leave it only slowly. The property test therefore leaves out starts that see an
# obstacle center within CONE of the direction to the attractor; it also aims half of its
# starts just outside that cone, so that the trajectories graze the margins.

CONE = np.radians(5.0)
DT = 0.01  # Heun steps; at 0.02 the discretization cuts up to 1e-2 into grazed margins
STEPS = 1200  # 12 s of a unit-gain DS: e^-12 of the start distance, plus the detours


def attractor_hidden_behind(start, obstacles, attractor):
    to_attractor = attractor - start
    for obstacle in obstacles:
        to_center = obstacle.center - start
        if np.linalg.norm(to_center) >= np.linalg.norm(to_attractor):
            continue
        cosine = to_center @ to_attractor / np.linalg.norm(to_center) / np.linalg.norm(to_attractor)
        if cosine > np.cos(CONE):
            return True
    return False


def random_scene(rng, n_obstacles):
    """Static, rotated, non-overlapping obstacles (p = 1 and 2) around an attractor at the
    origin that lies outside every margin."""
    obstacles = []
    while len(obstacles) < n_obstacles:
        obstacle = Obstacle(
            center=rng.uniform(-1.8, 1.8, 3),
            axes=rng.uniform(0.15, 0.4, 3),
            powers=rng.integers(1, 3, 3),
            orientation=rng.normal(size=4),
            margin=rng.uniform(1.0, 1.3),
        )
        radius = obstacle.bounding_radius()
        if np.linalg.norm(obstacle.center) < radius + 0.3:
            continue
        if any(
            np.linalg.norm(obstacle.center - other.center) < radius + other.bounding_radius() + 0.2
            for other in obstacles
        ):
            continue
        obstacles.append(obstacle)
    return obstacles


def random_starts(rng, obstacles, count):
    starts = []
    while len(starts) < count:
        if len(starts) % 2 == 0:  # just outside the cone behind an obstacle: grazes it
            obstacle = obstacles[rng.integers(len(obstacles))]
            away = unit(obstacle.center)
            side = unit(np.cross(away, rng.normal(size=3)))
            angle = rng.uniform(CONE, 4 * CONE)
            start = obstacle.center + rng.uniform(0.6, 1.5) * (
                np.cos(angle) * away + np.sin(angle) * side
            )
        else:
            start = rng.uniform(-3, 3, 3)
        if min(o.gamma(start) for o in obstacles) <= 1.0:
            continue
        if attractor_hidden_behind(start, obstacles, np.zeros(3)):
            continue
        starts.append(start)
    return np.array(starts)


def integrate(starts, obstacles):
    """Heun (RK2) steps of the modulated DS x_dot = M (f - s) + s with f = -x, until every
    point is within 1e-3 of the attractor or STEPS. Returns the end points and the
    smallest Gamma met at any step."""
    packed = pack_obstacles(obstacles)
    x = starts.copy()
    smallest = np.inf
    for _ in range(STEPS):
        k1 = modulated_velocity_batch(x, -x, packed)
        guess = x + DT * k1
        k2 = modulated_velocity_batch(guess, -guess, packed)
        x = x + 0.5 * DT * (k1 + k2)
        smallest = min(smallest, min(o.gamma(x).min() for o in obstacles))
        if np.abs(x).max() < 1e-3:
            break
    return x, smallest


@settings(
    max_examples=10,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(n_obstacles=st.integers(1, 5), seed=st.integers(0, 2**32 - 1))
def test_trajectories_avoid_obstacles_and_reach_the_attractor(n_obstacles, seed):
    rng = np.random.default_rng(seed)
    obstacles = random_scene(rng, n_obstacles)
    starts = random_starts(rng, obstacles, 8)
    end, smallest_gamma = integrate(starts, obstacles)
    # 1e-2 in Gamma (< 1 mm here) is the Heun error of trajectories that graze a margin;
    # it shrinks with DT^2 (checked down to DT / 4)
    assert smallest_gamma >= 1.0 - 1e-2
    np.testing.assert_allclose(end, 0.0, atol=1e-3)


def test_saddle_behind_an_obstacle_stalls():
    # A known property of the method, not a bug: the stable curve of the saddle behind an
    # obstacle. Started exactly on the line attractor -> center, the flow stops on the margin.
    sphere = Obstacle(center=[1.0, 0.0, 0.0], axes=np.full(3, 0.3), margin=1.2)
    surface = 1.0 + 0.36
    end, smallest = integrate(np.array([[2.5, 0.0, 0.0]]), [sphere])
    np.testing.assert_allclose(end[0], [surface, 0.0, 0.0], atol=1e-3)
    assert smallest >= 1.0 - 1e-9
    np.testing.assert_allclose(modulated_velocity(end[0], -end[0], [sphere]), 0.0, atol=1e-3)
    # slightly off the line the flow escapes around the obstacle and converges, but late
    end, _ = integrate(np.array([[2.5, 0.01, 0.0]]), [sphere])
    np.testing.assert_allclose(end[0], 0.0, atol=1e-3)


@pytest.mark.parametrize("speed", [1.0, 2.0])  # Section VI: 1 m/s and 2 m/s
def test_trajectory_around_a_moving_rotating_obstacle(speed):
    # The obstacle comes head-on at the end effector, spinning. Euler steps, the obstacle's
    # snapshot updated each step (Eq 3 with the shift of Eq 11).
    rng = np.random.default_rng(15)
    shape = Obstacle(center=np.zeros(3), axes=[0.3, 0.25, 0.2], powers=[1, 2, 1], margin=1.2)
    attractor = np.array([3.0, 0.0, 0.0])
    dt = 0.005
    for _ in range(3):
        motion = ConstantVelocity(
            start=np.array([2.0, 0.0, 0.0]) + 0.05 * rng.normal(size=3),
            velocity=np.array([-speed, 0.0, 0.0]) + 0.1 * rng.normal(size=3),
            angular_velocity=2 * rng.normal(size=3),
        )
        moving = MovingObstacle(shape=shape, motion=motion)
        x = np.array([0.5, 0.0, 0.0])
        smallest = np.inf
        for step in range(1000):
            obstacle = moving.at(step * dt)
            smallest = min(smallest, obstacle.gamma(x))
            x = x + dt * modulated_velocity(x, attractor - x, [obstacle])
        assert smallest >= 1.0 - 1e-2
        assert smallest < 1.3  # it did come close
        np.testing.assert_allclose(x, attractor, atol=0.05)


def test_top_level_names():
    import rwoa

    assert rwoa.modulated_velocity is modulated_velocity
    assert rwoa.modulated_velocity_batch is modulated_velocity_batch
    with pytest.raises(AttributeError):
        rwoa.no_such_name  # noqa: B018
