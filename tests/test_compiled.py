"""The compiled evaluation (rwoa.robot._compiled) against the Pinocchio + coal path:
kinematics, GJK distances per shape kind, hill-climbing supports, critical points, the
coal fallback in penetration, and bad input."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from rwoa.errors import InvalidInput
from rwoa.geometry import superquadric_mesh
from rwoa.obstacles import Obstacle
from rwoa.robot import _compiled as K
from rwoa.robot import load_robot
from rwoa.robot._fast import FastEvaluator, hull_of
from rwoa.rotations import as_rotation_matrix

DISTANCE_TOLERANCE = 1e-6  # [m] both GJKs stop on a 1e-9 m duality gap; coal on hulls is
# seen up to 1e-7 m above the compiled distance (which, a point of the Minkowski
# difference, is never below the true one)
POINT_TOLERANCE = 2e-4  # [m] witness points converge as the square root of the gap


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos_left_arm", with_torso=True)


def random_rotation(rng):
    return as_rotation_matrix(rng.normal(size=4))


# --- GJK against coal, per shape kind ---------------------------------------------------
def robot_shape(kind, rng):
    """A (row, coal geometry, vertices, graph) of the given kind with random sizes."""
    row = np.zeros(K.SHAPE_COLUMNS)
    row[K.KIND] = kind
    vertices, graph = np.zeros((0, 3)), np.ones(1, np.int64)
    radius, half = rng.uniform(0.03, 0.1), rng.uniform(0.02, 0.15)
    sizes = rng.uniform(0.03, 0.12, 3)
    if kind == K.SPHERE:
        row[K.INFLATION] = radius
        geometry = coal.Sphere(radius)
    elif kind == K.CAPSULE:
        row[K.INFLATION], row[K.HALF_LENGTH] = radius, half
        geometry = coal.Capsule(radius, 2 * half)
    elif kind == K.CYLINDER:
        row[K.SIZE], row[K.HALF_LENGTH] = radius, half
        geometry = coal.Cylinder(radius, 2 * half)
    elif kind == K.BOX:
        row[K.SIZE : K.SIZE + 3] = sizes
        geometry = coal.Box(*(2 * sizes))
    elif kind == K.ELLIPSOID:
        row[K.SIZE : K.SIZE + 3] = sizes
        geometry = coal.Ellipsoid(*sizes)
    else:
        points = rng.normal(size=(60, 3)) * sizes
        hull = hull_of(points)
        vertices, graph = hull.vertices, _graph(hull)
        geometry = _coal_convex(points)
    return row, geometry, vertices, graph


def _graph(hull):
    count = hull.vertices.shape[0]
    return np.concatenate((hull.adjacency_start + count + 1, hull.adjacency)).astype(np.int64)


def _coal_convex(points):
    from rwoa.robot.distance import _convex_from_points

    return _convex_from_points(points)


def coal_distance(geometry_a, pose_a, geometry_b, pose_b):
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    request.gjk_tolerance = 1e-10
    result = coal.DistanceResult()
    coal.distance(
        geometry_a,
        coal.Transform3s(*pose_a),
        geometry_b,
        coal.Transform3s(*pose_b),
        request,
        result,
    )
    return result.min_distance, result.getNearestPoint1(), result.getNearestPoint2()


@pytest.mark.parametrize("kind", [K.SPHERE, K.CAPSULE, K.CYLINDER, K.BOX, K.ELLIPSOID, K.CONVEX])
@pytest.mark.parametrize("obstacle_kind", [K.ELLIPSOID, K.CONVEX])
def test_gjk_matches_coal_for_separated_shapes(kind, obstacle_kind):
    rng = np.random.default_rng(100 * kind + obstacle_kind)
    checked = 0
    for _ in range(40):
        row_a, geometry_a, vertices_a, graph_a = robot_shape(kind, rng)
        row_b, geometry_b, vertices_b, graph_b = robot_shape(obstacle_kind, rng)
        pose_a = (random_rotation(rng), rng.uniform(-0.3, 0.3, 3))
        pose_b = (random_rotation(rng), rng.uniform(-0.3, 0.3, 3))
        expected, on_a, on_b = coal_distance(geometry_a, pose_a, geometry_b, pose_b)
        if expected <= 1e-3:
            continue  # overlapping: coal's EPA answers those (tested below)
        points, simplex = np.empty(6), np.empty((4, 10))
        core, converged, _, _ = K.gjk(
            row_a, pose_a[0], pose_a[1], vertices_a, graph_a, 0,
            row_b, pose_b[0], pose_b[1], vertices_b, graph_b, 0, points, simplex,
        )  # fmt: skip
        assert converged
        distance = core - row_a[K.INFLATION]
        assert abs(distance - expected) < DISTANCE_TOLERANCE
        normal = (points[:3] - points[3:]) / core
        np.testing.assert_allclose(
            points[:3] - row_a[K.INFLATION] * normal, on_a, atol=POINT_TOLERANCE
        )
        np.testing.assert_allclose(points[3:], on_b, atol=POINT_TOLERANCE)
        checked += 1
    assert checked >= 15


def test_gjk_reports_overlapping_cores():
    rng = np.random.default_rng(3)
    row_a, _, vertices, graph = robot_shape(K.CAPSULE, rng)
    row_b, _, _, _ = robot_shape(K.ELLIPSOID, rng)
    points, simplex = np.empty(6), np.empty((4, 10))
    core, converged, _, _ = K.gjk(
        row_a, np.eye(3), np.zeros(3), vertices, graph, 0,
        row_b, random_rotation(rng), np.array([0.0, 0.01, 0.0]), vertices, graph, 0,
        points, simplex,
    )  # fmt: skip
    assert converged and core == 0.0


def test_hill_climbing_finds_the_support_vertex():
    rng = np.random.default_rng(4)
    vertices, faces = superquadric_mesh(np.array([0.1, 0.05, 0.2]), np.array([2, 2, 2]), 24)
    hull = hull_of(vertices)
    graph = _graph(hull)
    for _ in range(200):
        direction = rng.normal(size=3)
        start = int(rng.integers(hull.vertices.shape[0]))
        best = K._climb(hull.vertices, graph, 0, start, *direction)
        assert hull.vertices[best] @ direction == pytest.approx((hull.vertices @ direction).max())


# --- the whole evaluation against the exact path ----------------------------------------
SUPERQUADRICS = ((0.08, 0.06, 0.1), (0.05, 0.09, 0.07))


def scene(robot, rng, count=10, spread=0.3):
    q = rng.uniform(robot.q_lower, robot.q_upper)
    links = robot.body_links + robot.ee_links
    obstacles = []
    for k in range(count):
        point = robot.frame_pose(q, links[rng.integers(len(links))]).position
        axes = SUPERQUADRICS[k % 2] if k % 4 == 3 else rng.uniform(0.04, 0.12, 3)
        obstacles.append(
            Obstacle(
                center=point + rng.normal(scale=spread, size=3),
                axes=axes,
                powers=2 if k % 4 == 3 else 1,
                orientation=rng.normal(size=4),
            )
        )
    return q, obstacles


def assert_same_point(robot, q, mine, exact):
    assert (mine is None) == (exact is None)
    if mine is None:
        return
    assert abs(mine.distance - exact.distance) < DISTANCE_TOLERANCE
    if (mine.geometry, mine.obstacle_index) == (exact.geometry, exact.obstacle_index):
        np.testing.assert_allclose(mine.point_on_robot, exact.point_on_robot, atol=POINT_TOLERANCE)
        np.testing.assert_allclose(
            mine.point_on_obstacle, exact.point_on_obstacle, atol=POINT_TOLERANCE
        )
        np.testing.assert_allclose(mine.normal, exact.normal, atol=5e-3)
    # else: a tie within the tolerance, either pair is the closest
    assert abs(np.linalg.norm(mine.normal) - 1.0) < 1e-12
    np.testing.assert_allclose(
        mine.jacobian, robot.point_jacobian(q, mine.link, mine.point_on_robot), atol=1e-12
    )


@pytest.mark.parametrize("name", ["panda", "talos"])
def test_compiled_evaluation_matches_pinocchio_and_coal(name, panda, talos):
    robot = {"panda": panda, "talos": talos}[name]
    assert robot.compiled
    rng = np.random.default_rng(7)
    found = 0
    for _ in range(25):
        q, obstacles = scene(robot, rng)
        for influence in (0.05, 0.3):
            mine = robot.evaluate(q, obstacles, influence)
            exact = robot.evaluate_exact(q, obstacles, influence)
            np.testing.assert_allclose(mine.ee_position, exact.ee_position, atol=1e-12)
            np.testing.assert_allclose(mine.ee_rotation, exact.ee_rotation, atol=1e-12)
            np.testing.assert_allclose(mine.ee_jacobian, exact.ee_jacobian, atol=1e-12)
            assert_same_point(robot, q, mine.body, exact.body)
            assert_same_point(robot, q, mine.ee, exact.ee)
            found += (mine.body is not None) + (mine.ee is not None)
    assert found >= 40


def test_pairs_in_deep_contact_are_answered_by_coal(panda):
    q = panda.q_default
    hand = panda.frame_pose(q, "panda_hand").position
    elbow = panda.frame_pose(q, "panda_link4").position
    obstacles = [
        Obstacle(center=hand, axes=[0.05, 0.07, 0.06]),  # around the hand's core
        Obstacle(center=elbow + [0.0, 0.0, 0.25], axes=[0.05, 0.05, 0.05]),  # separated
    ]
    for pairs in (False, True):
        mine = panda.evaluate(q, obstacles, 0.3, pairs=pairs)
        exact = panda.evaluate_exact(q, obstacles, 0.3, pairs=pairs)
        assert mine.ee.distance < -0.05  # the core is inside: coal's EPA answered it
        assert mine.ee.distance == exact.ee.distance
        np.testing.assert_allclose(mine.ee.normal, exact.ee.normal, atol=1e-12)
        np.testing.assert_allclose(mine.ee.point_on_robot, exact.ee.point_on_robot, atol=1e-12)
        assert_same_point(panda, q, mine.ee, exact.ee)
        assert_same_point(panda, q, mine.body, exact.body)
        if pairs:
            assert len(mine.pairs) == len(exact.pairs)
            for pair, other in zip(mine.pairs, exact.pairs, strict=True):
                assert_same_point(panda, q, pair, other)


def test_critical_points_are_none_beyond_the_influence_distance(panda):
    q = panda.q_default
    far = [Obstacle(center=[2.0, 2.0, 2.0], axes=[0.1, 0.1, 0.1])]
    state = panda.evaluate(q, far, 0.3)
    assert state.body is None and state.ee is None
    assert panda.evaluate(q, [], 0.3).body is None


def test_results_do_not_alias_between_calls(panda):
    rng = np.random.default_rng(9)
    q, obstacles = scene(panda, rng, spread=0.1)
    first = panda.evaluate(q, obstacles, 0.3)
    kept = first.ee_position.copy(), first.ee_jacobian.copy()
    panda.evaluate(q + 0.1, obstacles, 0.3)
    np.testing.assert_array_equal(first.ee_position, kept[0])
    np.testing.assert_array_equal(first.ee_jacobian, kept[1])


def test_bad_input_gives_clear_errors(panda):
    q = panda.q_default.copy()
    obstacles = [Obstacle(center=[0.5, 0.0, 0.5], axes=[0.1, 0.1, 0.1])]
    bad = q.copy()
    bad[2] = np.nan
    with pytest.raises(InvalidInput, match="q"):
        panda.evaluate(bad, obstacles, 0.3)
    with pytest.raises(InvalidInput, match="q"):
        panda.evaluate(q[:5], obstacles, 0.3)
    with pytest.raises(InvalidInput, match="obstacles"):
        panda.evaluate(q, [object()], 0.3)
    with pytest.raises(InvalidInput, match="influence_distance"):
        panda.evaluate(q, obstacles, -1.0)
    # lists and integer arrays still work (through the checked path)
    np.testing.assert_allclose(
        panda.evaluate(list(q), obstacles, 0.3).ee_position,
        panda.evaluate(q, obstacles, 0.3).ee_position,
    )


def test_models_with_other_joint_types_keep_the_exact_path():
    model = pin.Model()
    model.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), "continuous")
    assert FastEvaluator.build(model, 0, engine=None) is None


@pytest.mark.parametrize("name", ["panda", "talos"])
def test_compiled_pairs_match_pinocchio_and_coal(name, panda, talos):
    robot = {"panda": panda, "talos": talos}[name]
    rng = np.random.default_rng(8)
    total = 0
    for _ in range(12):
        q, obstacles = scene(robot, rng)
        mine = robot.evaluate(q, obstacles, 0.3, pairs=True)
        exact = robot.evaluate_exact(q, obstacles, 0.3, pairs=True)
        assert [(p.geometry, p.obstacle_index) for p in mine.pairs] == [
            (p.geometry, p.obstacle_index) for p in exact.pairs
        ]
        for pair, other in zip(mine.pairs, exact.pairs, strict=True):
            assert_same_point(robot, q, pair, other)
        assert_same_point(robot, q, mine.body, exact.body)
        assert_same_point(robot, q, mine.ee, exact.ee)
        total += len(mine.pairs)
    assert total >= 100
