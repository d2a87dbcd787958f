"""Superquadric obstacles (paper Eq 4-6) and motion models (rwoa.obstacles)."""

import numpy as np
import pytest

from rwoa.errors import InvalidInput
from rwoa.obstacles import (
    ConstantAngularVelocity,
    ConstantVelocity,
    Motion,
    MovingObstacle,
    Obstacle,
    Sinusoid,
    Static,
    Waypoints,
    obstacles_at,
)
from rwoa.rotations import exp_so3, log_so3, quat_wxyz_to_matrix

# 90 degrees about z: the obstacle's x axis points along world y, its y axis along -x.
QUAT_Z90 = (np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4))
CENTER = np.array([1.0, 0.0, 0.0])
AXES = np.array([1.0, 2.0, 3.0])
# world offset d = (0.5, 0.4, 0.6) -> local offset R^T d = (d_y, -d_x, d_z) = (0.4, -0.5, 0.6)
POINT = CENTER + np.array([0.5, 0.4, 0.6])


def random_obstacle(rng, **overrides):
    fields = dict(
        center=rng.uniform(-1, 1, 3),
        axes=rng.uniform(0.2, 1.0, 3),
        powers=rng.integers(1, 4, 3),
        orientation=rng.normal(size=4),
        margin=rng.uniform(1.0, 1.5, 3),
    )
    fields.update(overrides)
    return Obstacle(**fields)


# --- Eq 5-6 by hand ---------------------------------------------------------------------


def test_rotated_ellipsoid_by_hand():
    obstacle = Obstacle(center=CENTER, axes=AXES, orientation=QUAT_Z90)
    np.testing.assert_allclose(obstacle.to_local(POINT), [0.4, -0.5, 0.6], atol=1e-15)
    # (0.4 / 1)^2 + (0.5 / 2)^2 + (0.6 / 3)^2
    assert obstacle.gamma(POINT, with_margin=False) == pytest.approx(0.16 + 0.0625 + 0.04)
    # local gradient 2 x~ / a^2 = (0.8, -0.25, 2 * 0.6 / 9); world = R local = (0.25, 0.8, .)
    np.testing.assert_allclose(
        obstacle.normal(POINT, with_margin=False), [0.25, 0.8, 1.2 / 9], atol=1e-15
    )


def test_rotated_superquadric_p2_by_hand():
    obstacle = Obstacle(center=CENTER, axes=AXES, powers=2, orientation=QUAT_Z90)
    np.testing.assert_array_equal(obstacle.powers, [2, 2, 2])
    # (0.4)^4 + (0.25)^4 + (0.2)^4
    assert obstacle.gamma(POINT) == pytest.approx(0.0256 + 0.00390625 + 0.0016)
    # local gradient 4 x~^3 / a^4 = (0.256, -0.5 / 16, 4 * 0.216 / 81)
    np.testing.assert_allclose(obstacle.normal(POINT), [0.5 / 16, 0.256, 0.864 / 81], atol=1e-15)


def test_margin_scales_the_obstacle_by_hand():
    obstacle = Obstacle(center=CENTER, axes=AXES, orientation=QUAT_Z90, margin=2.0)
    np.testing.assert_allclose(obstacle.scaled_axes(), 2 * AXES)
    np.testing.assert_allclose(obstacle.scaled_axes(with_margin=False), AXES)
    # Gamma of x~ / eta with p = 1: a quarter of the unscaled value
    assert obstacle.gamma(POINT) == pytest.approx(0.2625 / 4)
    assert obstacle.gamma(POINT, with_margin=False) == pytest.approx(0.2625)
    np.testing.assert_allclose(obstacle.normal(POINT), np.array([0.25, 0.8, 1.2 / 9]) / 4)


def test_per_axis_margin():
    obstacle = Obstacle(center=np.zeros(3), axes=[1.0, 1.0, 1.0], margin=[2.0, 1.0, 1.0])
    assert obstacle.gamma([2.0, 0.0, 0.0]) == pytest.approx(1.0)
    assert obstacle.gamma([0.0, 2.0, 0.0]) == pytest.approx(4.0)


def test_regions_of_eq4():
    rng = np.random.default_rng(0)
    for _ in range(20):
        obstacle = random_obstacle(rng)
        direction = rng.normal(size=3)
        # Gamma is homogeneous of degree 2p along a ray for equal powers: find the surface
        # point by bisection and check the three regions around it.
        low, high = 0.0, 10.0
        for _ in range(100):
            mid = 0.5 * (low + high)
            if obstacle.gamma(obstacle.center + mid * direction) < 1.0:
                low = mid
            else:
                high = mid
        surface = obstacle.center + low * direction
        assert obstacle.gamma(surface) == pytest.approx(1.0, abs=1e-9)
        assert obstacle.gamma(obstacle.center + 0.9 * low * direction) < 1.0
        assert obstacle.gamma(obstacle.center + 1.1 * low * direction) > 1.0
        # the surface lies within the bounding sphere
        assert low * np.linalg.norm(direction) <= obstacle.bounding_radius() + 1e-9
    assert random_obstacle(rng).gamma(random_obstacle(rng).center) >= 0.0


@pytest.mark.parametrize("with_margin", [True, False])
def test_normal_is_the_gradient_of_gamma(with_margin):
    rng = np.random.default_rng(1)
    h = 1e-6
    for _ in range(30):
        obstacle = random_obstacle(rng)
        x = obstacle.center + rng.uniform(-1.5, 1.5, 3)
        finite_difference = np.array(
            [
                (
                    obstacle.gamma(x + h * e, with_margin=with_margin)
                    - obstacle.gamma(x - h * e, with_margin=with_margin)
                )
                / (2 * h)
                for e in np.eye(3)
            ]
        )
        normal = obstacle.normal(x, with_margin=with_margin)
        scale = max(1.0, np.abs(normal).max())
        np.testing.assert_allclose(normal, finite_difference, atol=1e-6 * scale)


def test_normal_points_outward_and_vanishes_only_at_the_center():
    rng = np.random.default_rng(2)
    obstacle = random_obstacle(rng)
    np.testing.assert_array_equal(obstacle.normal(obstacle.center), np.zeros(3))
    for offset in rng.normal(size=(50, 3)):
        assert obstacle.normal(obstacle.center + offset) @ offset > 0.0


@pytest.mark.parametrize("shape", [(3,), (7, 3), (2, 5, 3)])
def test_batch_shapes(shape):
    rng = np.random.default_rng(3)
    obstacle = random_obstacle(rng)
    x = rng.normal(size=shape)
    gamma = obstacle.gamma(x)
    normal = obstacle.normal(x)
    assert np.shape(gamma) == shape[:-1]
    assert normal.shape == shape
    assert obstacle.to_local(x).shape == shape
    assert obstacle.point_velocity(x).shape == shape
    flat = x.reshape(-1, 3)
    np.testing.assert_allclose(np.reshape(gamma, -1), [obstacle.gamma(p) for p in flat], rtol=1e-14)
    np.testing.assert_allclose(
        normal.reshape(-1, 3), [obstacle.normal(p) for p in flat], rtol=1e-14
    )


def test_gamma_rejects_bad_points():
    obstacle = Obstacle(center=np.zeros(3), axes=np.ones(3))
    for bad in ([0.0, 0.0], [np.nan, 0.0, 0.0], 1.0):
        with pytest.raises(InvalidInput, match="x"):
            obstacle.gamma(bad)
        with pytest.raises(InvalidInput, match="x"):
            obstacle.normal(bad)


def test_point_velocity_by_hand():
    obstacle = Obstacle(
        center=[1.0, 0.0, 0.0],
        axes=np.ones(3),
        linear_velocity=[0.1, 0.0, 0.0],
        angular_velocity=[0.0, 0.0, 2.0],
    )
    # v + w x (x - c) = (0.1, 0, 0) + (0, 0, 2) x (0, 1, 0) = (0.1 - 2, 0, 0)
    np.testing.assert_allclose(obstacle.point_velocity([1.0, 1.0, 0.0]), [-1.9, 0.0, 0.0])
    assert obstacle.is_moving
    assert not Obstacle(center=np.zeros(3), axes=np.ones(3)).is_moving


def test_bounding_radius():
    ellipsoid = Obstacle(center=np.zeros(3), axes=[1.0, 2.0, 3.0], margin=1.5)
    assert ellipsoid.bounding_radius() == pytest.approx(4.5)
    assert ellipsoid.bounding_radius(with_margin=False) == pytest.approx(3.0)
    box_like = Obstacle(center=np.zeros(3), axes=[1.0, 2.0, 2.0], powers=4)
    assert box_like.bounding_radius() == pytest.approx(3.0)
    # the corner direction of a p = 4 superquadric reaches beyond its largest axis
    corner = np.array([1.0, 2.0, 2.0]) * (1 / 3) ** (1 / 8)
    assert box_like.gamma(corner) == pytest.approx(1.0)
    assert np.linalg.norm(corner) > 2.0


def test_orientation_accepts_a_rotation_matrix():
    rotation = exp_so3([0.2, -0.4, 1.0])
    obstacle = Obstacle(center=np.zeros(3), axes=np.ones(3), orientation=rotation)
    np.testing.assert_allclose(obstacle.rotation, rotation, atol=1e-15)
    np.testing.assert_allclose(quat_wxyz_to_matrix(obstacle.orientation), rotation, atol=1e-14)
    assert obstacle.orientation[0] >= 0
    from_quat = Obstacle(center=np.zeros(3), axes=np.ones(3), orientation=obstacle.orientation)
    np.testing.assert_allclose(from_quat.rotation, rotation, atol=1e-14)


GOOD = dict(center=np.zeros(3), axes=np.ones(3))


@pytest.mark.parametrize(
    "field, value",
    [
        ("axes", [1.0, 0.0, 1.0]),
        ("axes", [1.0, -1.0, 1.0]),
        ("axes", [1.0, np.nan, 1.0]),
        ("axes", [1.0, np.inf, 1.0]),
        ("axes", [1.0, 1.0]),
        ("powers", 1.5),
        ("powers", [1, 2, 2.5]),
        ("powers", 0),
        ("powers", [1, -1, 1]),
        ("powers", [1, 1]),
        ("powers", np.nan),
        ("margin", 0.5),
        ("margin", [1.0, 0.99, 1.0]),
        ("margin", np.nan),
        ("margin", [1.0, 1.0]),
        ("reactivity", 0.0),
        ("reactivity", -1.0),
        ("reactivity", np.nan),
        ("reactivity", np.inf),
        ("smoothing", 0.0),
        ("smoothing", -2.0),
        ("smoothing", np.nan),
        ("orientation", [0.0, 0.0, 0.0, 0.0]),
        ("orientation", [np.nan, 0.0, 0.0, 1.0]),
        ("orientation", [np.inf, 0.0, 0.0, 0.0]),
        ("orientation", [1.0, 0.0, 0.0]),
        ("orientation", 2.0 * np.eye(3)),
        ("orientation", np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])),
        ("orientation", np.diag([1.0, 1.0, -1.0])),
        ("center", [0.0, np.nan, 0.0]),
        ("center", [0.0, 0.0, np.inf]),
        ("center", [0.0, 0.0]),
        ("linear_velocity", [np.nan, 0.0, 0.0]),
        ("linear_velocity", [0.0, -np.inf, 0.0]),
        ("angular_velocity", [0.0, 0.0, np.nan]),
        ("angular_velocity", [0.0, 0.0]),
    ],
)
def test_bad_obstacle_inputs_are_rejected(field, value):
    fields = dict(GOOD)
    fields[field] = value
    with pytest.raises(InvalidInput, match=field) as error:
        Obstacle(**fields)
    assert error.value.field == field


def test_fields_are_normalized():
    obstacle = Obstacle(center=[0, 0, 0], axes=[1, 2, 3], powers=[1.0, 2.0, 3.0], margin=1.2)
    assert obstacle.powers.dtype.kind == "i"
    np.testing.assert_array_equal(obstacle.margin, [1.2, 1.2, 1.2])
    assert obstacle.center.dtype == float
    with pytest.raises(AttributeError):
        obstacle.reactivity = 2.0  # frozen


# --- motion models -------------------------------------------------------------------


def finite_difference_velocities(motion, t, h=1e-5):
    after, before = motion.state(t + h), motion.state(t - h)
    linear = (after.center - before.center) / (2 * h)
    angular = log_so3(after.rotation @ before.rotation.T) / (2 * h)
    return linear, angular


MOTIONS = {
    "static": Static(center=[1.0, 2.0, 3.0], orientation=QUAT_Z90),
    "constant_velocity": ConstantVelocity(
        start=[0.0, 1.0, 0.0],
        velocity=[1.0, -0.5, 0.2],
        angular_velocity=[0.3, 0.0, -0.8],
        orientation=(0.9, 0.1, 0.3, 0.2),
    ),
    "constant_velocity_no_spin": ConstantVelocity(start=[0, 0, 0], velocity=[2.0, 0.0, 0.0]),
    "constant_angular_velocity": ConstantAngularVelocity(
        center=[0.5, 0.5, 0.5], angular_velocity=[0.0, 1.5, 0.5], orientation=QUAT_Z90
    ),
    "waypoints": Waypoints(
        times=[0.0, 1.0, 3.0, 4.0],
        positions=[[0, 0, 0], [1, 0, 0], [1, 2, 0], [1, 2, -1]],
    ),
    "sinusoid": Sinusoid(
        center=[0.0, 0.0, 1.0], amplitude=[0.2, 0.0, 0.1], frequency=0.5, phase=[0.0, 0.0, 1.0]
    ),
}


@pytest.mark.parametrize("name", sorted(MOTIONS))
def test_velocities_match_finite_differences(name):
    motion = MOTIONS[name]
    assert isinstance(motion, Motion)
    for t in (-0.5, 0.3, 0.5, 1.7, 2.2, 3.5, 5.0):  # away from the waypoints' knots
        state = motion.state(t)
        linear, angular = finite_difference_velocities(motion, t)
        np.testing.assert_allclose(state.linear_velocity, linear, atol=1e-6)
        np.testing.assert_allclose(state.angular_velocity, angular, atol=1e-6)
        rotation = state.rotation
        np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)


def test_constant_velocity_by_hand():
    motion = MOTIONS["constant_velocity_no_spin"]
    np.testing.assert_allclose(motion.state(1.5).center, [3.0, 0.0, 0.0])
    spin = ConstantAngularVelocity(center=np.zeros(3), angular_velocity=[0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(spin.state(1.0).rotation, quat_wxyz_to_matrix(QUAT_Z90), atol=1e-14)


def test_waypoints_by_hand():
    motion = MOTIONS["waypoints"]
    np.testing.assert_allclose(motion.state(-1.0).center, [0, 0, 0])
    np.testing.assert_allclose(motion.state(-1.0).linear_velocity, [0, 0, 0])
    np.testing.assert_allclose(motion.state(2.0).center, [1.0, 1.0, 0.0])
    np.testing.assert_allclose(motion.state(2.0).linear_velocity, [0.0, 1.0, 0.0])
    # at a knot: the velocity of the segment that starts there, the first knot included
    np.testing.assert_allclose(motion.state(0.0).linear_velocity, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(motion.state(1.0).linear_velocity, [0.0, 1.0, 0.0])
    np.testing.assert_allclose(motion.state(1.0).center, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(motion.state(4.0).linear_velocity, [0, 0, 0])
    np.testing.assert_allclose(motion.state(9.0).center, [1, 2, -1])


def test_sinusoid_by_hand():
    motion = Sinusoid(center=[0.0, 0.0, 0.0], amplitude=[1.0, 0.0, 0.0], frequency=0.25)
    np.testing.assert_allclose(motion.state(1.0).center, [1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(motion.state(0.0).linear_velocity, [np.pi / 2, 0.0, 0.0])


@pytest.mark.parametrize(
    "build, field",
    [
        (lambda: Waypoints(times=[0.0, 0.0], positions=np.zeros((2, 3))), "times"),
        (lambda: Waypoints(times=[0.0], positions=np.zeros((1, 3))), "times"),
        (lambda: Waypoints(times=[0.0, 1.0], positions=np.zeros((3, 3))), "positions"),
        (lambda: Sinusoid(center=np.zeros(3), amplitude=np.ones(3), frequency=0.0), "frequency"),
        (lambda: ConstantVelocity(start=np.zeros(3), velocity=[np.nan, 0, 0]), "velocity"),
        (lambda: Static(center=[0.0, 0.0]), "center"),
        (lambda: Static(center=np.zeros(3), orientation=np.zeros(4)), "orientation"),
    ],
)
def test_bad_motion_inputs_are_rejected(build, field):
    with pytest.raises(InvalidInput, match=field):
        build()


def test_moving_obstacle_snapshot():
    shape = Obstacle(
        center=[9.0, 9.0, 9.0], axes=[0.3, 0.2, 0.1], powers=[1, 2, 1], margin=1.2, smoothing=0.5
    )
    motion = MOTIONS["constant_velocity"]
    moving = MovingObstacle(shape=shape, motion=motion)
    t = 0.7
    snapshot = moving.at(t)
    state = motion.state(t)
    np.testing.assert_allclose(snapshot.center, state.center)
    np.testing.assert_allclose(snapshot.rotation, state.rotation)
    np.testing.assert_allclose(
        quat_wxyz_to_matrix(snapshot.orientation), state.rotation, atol=1e-14
    )
    np.testing.assert_allclose(snapshot.linear_velocity, state.linear_velocity)
    np.testing.assert_allclose(snapshot.angular_velocity, state.angular_velocity)
    np.testing.assert_array_equal(snapshot.axes, shape.axes)
    np.testing.assert_array_equal(snapshot.powers, shape.powers)
    np.testing.assert_array_equal(snapshot.margin, shape.margin)
    assert snapshot.smoothing == 0.5
    # the snapshot's geometry moves with it
    local = np.array([0.1, -0.05, 0.02])
    world = state.center + state.rotation @ local
    np.testing.assert_allclose(snapshot.to_local(world), local, atol=1e-14)
    assert snapshot.gamma(world) == pytest.approx(shape.gamma(shape.center + local))
    # the material point velocity matches the motion of that point
    h = 1e-6
    after, before = moving.at(t + h), moving.at(t - h)
    moved = (after.center + after.rotation @ local - before.center - before.rotation @ local) / (
        2 * h
    )
    np.testing.assert_allclose(snapshot.point_velocity(world), moved, atol=1e-6)
    assert [o.center.tolist() for o in obstacles_at([moving, moving], t)] == [
        snapshot.center.tolist()
    ] * 2


def test_moving_obstacle_rejects_bad_parts():
    shape = Obstacle(center=np.zeros(3), axes=np.ones(3))
    with pytest.raises(InvalidInput, match="shape"):
        MovingObstacle(shape="sphere", motion=MOTIONS["static"])
    with pytest.raises(InvalidInput, match="motion"):
        MovingObstacle(shape=shape, motion=lambda t: None)


def test_finite_difference_rotation_derivative_of_constant_velocity():
    # (R(t+h) R(t-h)^T) = exp(2 h [w]) exactly for a constant world-frame angular velocity
    motion = MOTIONS["constant_velocity"]
    h = 0.01
    relative = motion.state(1.0 + h).rotation @ motion.state(1.0 - h).rotation.T
    np.testing.assert_allclose(relative, exp_so3(2 * h * motion.angular_velocity), atol=1e-14)


# --- the kernel row (the modulation's packed parameters) --------------------------------


def test_kernel_row_holds_the_parameters_in_the_kernels_layout():
    from rwoa import _layout as k

    rng = np.random.default_rng(4)
    obstacle = random_obstacle(
        rng,
        linear_velocity=rng.normal(size=3),
        angular_velocity=rng.normal(size=3),
        reactivity=1.7,
        smoothing=0.4,
    )
    row = obstacle.kernel_row
    assert row.shape == (k.ROW_SIZE,) and row.dtype == float
    assert not row.flags.writeable
    np.testing.assert_array_equal(row[k.CENTER : k.CENTER + 3], obstacle.center)
    np.testing.assert_array_equal(row[k.ROTATION : k.ROTATION + 9], obstacle.rotation.ravel())
    np.testing.assert_array_equal(
        row[k.LINEAR_VELOCITY : k.LINEAR_VELOCITY + 3], obstacle.linear_velocity
    )
    np.testing.assert_array_equal(
        row[k.ANGULAR_VELOCITY : k.ANGULAR_VELOCITY + 3], obstacle.angular_velocity
    )
    np.testing.assert_array_equal(row[k.SCALED_AXES : k.SCALED_AXES + 3], obstacle.scaled_axes())
    np.testing.assert_array_equal(row[k.POWERS : k.POWERS + 3], obstacle.powers)
    assert row[k.REACTIVITY] == 1.7
    assert row[k.SMOOTHING] == 0.4
    np.testing.assert_array_equal(row[k.TRUE_AXES : k.TRUE_AXES + 3], obstacle.axes)


def test_with_pose_matches_a_validated_snapshot():
    from rwoa import _layout as k

    rng = np.random.default_rng(5)
    shape = random_obstacle(rng, reactivity=0.8, smoothing=1.5)
    center, linear, angular = rng.normal(size=(3, 3))
    rotation = exp_so3(rng.normal(size=3))
    before = shape.kernel_row.copy()
    fast = shape.with_pose(center, rotation, linear, angular)
    slow = Obstacle(
        center=center,
        axes=shape.axes,
        powers=shape.powers,
        orientation=rotation,
        linear_velocity=linear,
        angular_velocity=angular,
        margin=shape.margin,
        reactivity=shape.reactivity,
        smoothing=shape.smoothing,
    )
    np.testing.assert_array_equal(fast.kernel_row, slow.kernel_row)
    assert not fast.kernel_row.flags.writeable
    np.testing.assert_array_equal(
        shape.kernel_row[k.SCALED_AXES :], fast.kernel_row[k.SCALED_AXES :]
    )
    # every field of the validated snapshot, the orientation as a quaternion
    for name in (
        "center",
        "axes",
        "powers",
        "orientation",
        "rotation",
        "linear_velocity",
        "angular_velocity",
        "margin",
        "reactivity",
        "smoothing",
    ):
        np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), atol=1e-15)
    assert fast.shape_key == slow.shape_key
    assert fast.orientation.shape == (4,) and fast.orientation[0] >= 0
    assert fast.axes is shape.axes  # the validated shape is shared
    np.testing.assert_array_equal(shape.kernel_row, before)  # the shape itself is unchanged
    assert shape.kernel_row is not fast.kernel_row
    with pytest.raises(AttributeError):
        fast.center = np.zeros(3)  # frozen like any snapshot
    with pytest.raises(AttributeError, match="no_such_field"):
        fast.no_such_field  # noqa: B018
    assert Obstacle(center=np.zeros(3), axes=np.ones(3)).orientation.tolist() == [1, 0, 0, 0]


def test_one_orientation_convention_everywhere():
    # a quaternion (w, x, y, z) with w >= 0 in `orientation`, its matrix in `rotation`;
    # either accepted on input, by obstacles and motion models alike
    rotation = exp_so3([0.2, -0.4, 1.0])
    quaternion = -Obstacle(center=np.zeros(3), axes=np.ones(3), orientation=rotation).orientation
    for orientation in (rotation, quaternion):
        for thing in (
            Obstacle(center=np.zeros(3), axes=np.ones(3), orientation=orientation),
            Static(center=np.zeros(3), orientation=orientation),
            ConstantVelocity(start=np.zeros(3), velocity=np.ones(3), orientation=orientation),
            ConstantAngularVelocity(
                center=np.zeros(3), angular_velocity=np.ones(3), orientation=orientation
            ),
            Waypoints(times=[0.0, 1.0], positions=np.zeros((2, 3)), orientation=orientation),
            Sinusoid(
                center=np.zeros(3), amplitude=np.ones(3), frequency=1.0, orientation=orientation
            ),
        ):
            assert thing.orientation.shape == (4,) and thing.orientation[0] >= 0
            np.testing.assert_allclose(thing.orientation, -quaternion, atol=1e-14)
            np.testing.assert_allclose(thing.rotation, rotation, atol=1e-14)
    np.testing.assert_array_equal(MOTIONS["static"].state(3.0).rotation, MOTIONS["static"].rotation)


def test_motions_without_spin_keep_their_orientation():
    for motion in (
        ConstantVelocity(start=np.zeros(3), velocity=[1.0, 0, 0], orientation=QUAT_Z90),
        ConstantAngularVelocity(center=np.zeros(3), angular_velocity=np.zeros(3)),
    ):
        assert motion.state(2.5).rotation is motion.rotation


@pytest.mark.parametrize("name", ["constant_velocity", "constant_angular_velocity"])
def test_spin_is_the_exponential_map(name):
    motion = MOTIONS[name]
    for t in (-3.0, -1e-7, 0.0, 1e-12, 0.4, 2.0, 50.0):
        np.testing.assert_allclose(
            motion.state(t).rotation,
            exp_so3(motion.angular_velocity * t) @ motion.rotation,
            atol=1e-13,
        )


@pytest.mark.parametrize("name", sorted(MOTIONS))
def test_snapshots_have_the_orientation_of_their_rotation(name):
    # constant orientations travel with the state (no conversion each step); spinning
    # ones are converted from the rotation: the same quaternion either way
    shape = Obstacle(center=np.zeros(3), axes=[0.3, 0.2, 0.1])
    motion = MOTIONS[name]
    for t in (0.0, 0.7, 3.5):
        state = motion.state(t)
        spinning = bool(np.any(state.angular_velocity))
        assert (state.orientation is None) == spinning
        snapshot = MovingObstacle(shape=shape, motion=motion).at(t)
        converted = shape.with_pose(*state[:4])
        np.testing.assert_allclose(snapshot.orientation, converted.orientation, atol=1e-15)
        np.testing.assert_allclose(
            quat_wxyz_to_matrix(snapshot.orientation), state.rotation, atol=1e-14
        )
