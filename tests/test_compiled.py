"""The compiled evaluation (rwoa.robot._compiled, called by rwoa.robot._evaluator)
against the brute-force Pinocchio + coal path: kinematics, critical points, every near
pair (the broad phase keeps them all), ties, the coal answer in deep contact, and bad
input. GJK alone is tested in tests/test_gjk.py."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rwoa.errors import InvalidInput
from rwoa.obstacles import Obstacle
from rwoa.robot import KinematicState, load_robot
from rwoa.robot._evaluator import CompiledEvaluator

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
            # the compiled evaluator returns the state itself, in the contract's layouts
            assert type(mine) is KinematicState and mine.pairs is None
            assert mine.ee_rotation.shape == (3, 3) and mine.ee_rotation.flags.c_contiguous
            assert mine.ee_jacobian.shape == (6, robot.dof)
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
    assert CompiledEvaluator.build(model, 0, shapes=(), mesh_tolerance=1e-3) is None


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


@pytest.mark.parametrize("name", ["panda", "talos"])
def test_broad_phase_keeps_every_pair_within_the_influence_distance(name, panda, talos):
    """The compiled broad phase (bounding spheres of groups, then of shapes) culls no pair
    that the brute-force path, which queries every pair, finds within reach."""
    robot = {"panda": panda, "talos": talos}[name]
    rng = np.random.default_rng(14)
    kept = 0
    for _ in range(5):
        q, obstacles = scene(robot, rng)
        for influence in (0.05, 0.3):
            mine = robot.evaluate(q, obstacles, influence, pairs=True).pairs
            every = robot.pair_distances(q, obstacles, influence)
            assert [(p.geometry, p.obstacle_index) for p in mine] == [
                (p.geometry, p.obstacle_index) for p in every
            ]
            for pair, other in zip(mine, every, strict=True):
                assert abs(pair.distance - other.distance) < DISTANCE_TOLERANCE
            kept += len(mine)
    assert kept >= 20


def test_ties_go_to_the_lower_obstacle_index_on_both_paths(panda):
    q = panda.q_default
    elbow = panda.frame_pose(q, "panda_link4").position
    hand = panda.ee_position(q)
    one = Obstacle(center=elbow + [0.12, 0.0, 0.05], axes=[0.05, 0.06, 0.07])
    two = Obstacle(center=hand + [0.1, 0.05, 0.0], axes=[0.05, 0.05, 0.05])
    # each obstacle twice: the distances to the two copies tie exactly
    for obstacles in ([one, one, two, two], [two, one, two, one]):
        first = [next(i for i, o in enumerate(obstacles) if o is k) for k in obstacles]
        for state in (
            panda.evaluate(q, obstacles, 0.5),
            panda.evaluate(q, obstacles, 0.5, pairs=True),
            panda.evaluate_exact(q, obstacles, 0.5),
            panda.evaluate_exact(q, obstacles, 0.5, pairs=True),
        ):
            for point in (state.body, state.ee):
                assert point.obstacle_index == first[point.obstacle_index]
