"""Link-obstacle distances by brute force (rwoa.robot.distance): exactness against dense
surface sampling, penetration, normals, critical points (Section IV.B), ties, the EE /
body split, and results that do not depend on what was queried before."""

from __future__ import annotations

import math

import coal
import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial import ConvexHull, cKDTree

from rwoa.geometry import superquadric_points
from rwoa.obstacles import Obstacle
from rwoa.robot import load_robot, shapes
from rwoa.robot.shapes import obstacle_shape

SAMPLING = 3e-3  # [m] how far a dense-sampling minimum may sit above the exact one


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos_left_arm")


# --- dense surface samples (numpy only) --------------------------------------------------
def sphere_directions(count):
    k = np.arange(count) + 0.5
    z = 1.0 - 2.0 * k / count
    phi = np.pi * (1.0 + 5.0**0.5) * k
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


def primitive_surface(geometry, spacing=1.5e-3):
    """Points (K, 3) on the surface of a coal Sphere / Cylinder / Capsule, own frame."""
    r = geometry.radius
    if isinstance(geometry, coal.Sphere):
        return r * sphere_directions(int(4 * np.pi * r * r / spacing**2) + 50)
    h = geometry.halfLength
    angles = np.linspace(0, 2 * np.pi, int(2 * np.pi * r / spacing) + 8, endpoint=False)
    heights = np.linspace(-h, h, int(2 * h / spacing) + 2)
    a, z = np.meshgrid(angles, heights)
    side = np.stack([r * np.cos(a), r * np.sin(a), z], axis=-1).reshape(-1, 3)
    if isinstance(geometry, coal.Capsule):
        cap = r * sphere_directions(int(4 * np.pi * r * r / spacing**2) + 50)
        ends = [cap[cap[:, 2] >= 0] + [0, 0, h], cap[cap[:, 2] <= 0] - [0, 0, h]]
        return np.concatenate([side, *ends])
    radii = np.linspace(0, r, int(r / spacing) + 2)
    rho, b = np.meshgrid(radii, angles)
    disc = np.stack([rho * np.cos(b), rho * np.sin(b), np.zeros_like(rho)], -1).reshape(-1, 3)
    return np.concatenate([side, disc + [0, 0, h], disc - [0, 0, h]])


def triangle_surface(vertices, faces, count=60000, seed=0):
    """Area-uniform random points (count, 3) on a triangle mesh."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    rng = np.random.default_rng(seed)
    face = rng.choice(len(faces), size=count, p=area / area.sum())
    u, v = rng.random(count), rng.random(count)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    return np.concatenate(
        [vertices, a[face] + u[:, None] * (b - a)[face] + v[:, None] * (c - a)[face]]
    )


def obstacle_surface(obstacle, count=60000):
    """World points on the obstacle's true surface (Eq 5 = 1, no margin)."""
    local = superquadric_points(obstacle.axes, obstacle.powers, sphere_directions(count))
    return local @ obstacle.rotation.T + obstacle.center


def world_samples(robot, q, geometry_names):
    """Dense world samples of the named Pinocchio collision geometries at q."""
    model = robot.pinocchio_model
    data = model.createData()
    geometry_data = pin.GeometryData(robot.collision_model)
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, robot.collision_model, geometry_data)
    clouds = []
    for name in geometry_names:
        index = robot.collision_model.getGeometryId(name)
        geometry = robot.collision_model.geometryObjects[index].geometry
        if isinstance(geometry, coal.BVHModelBase):  # a mesh: sample its convex hull
            hull = ConvexHull(np.asarray(geometry.vertices()))
            local = triangle_surface(hull.points, hull.simplices)
        else:
            local = primitive_surface(geometry)
        placement = geometry_data.oMg[index]
        clouds.append(local @ placement.rotation.T + placement.translation)
    return np.concatenate(clouds)


def sampled_distance(robot_points, obstacle_points, below):
    """Minimum distance between two sample clouds, or inf if it is not below ``below``
    [m] (the bound keeps the k-d tree search short)."""
    tree = cKDTree(obstacle_points)
    return float(tree.query(robot_points, distance_upper_bound=below)[0].min())


def random_obstacle(rng, near, powers=1, spread=0.15):
    return Obstacle(
        center=near + rng.normal(scale=spread, size=3),
        axes=rng.uniform(0.04, 0.12, 3),
        powers=powers,
        orientation=rng.normal(size=4),
    )


def pairs_by_key(pairs):
    return {(p.geometry, p.obstacle_index): p for p in pairs}


# --- exactness ---------------------------------------------------------------------------
@pytest.mark.parametrize("powers", [1, 2])
def test_distance_matches_dense_sampling(panda, powers):
    rng = np.random.default_rng(10 + powers)
    checked = 0
    for q in rng.uniform(panda.q_lower, panda.q_upper, size=(4, 7)):
        shapes = [s for s in panda._distances.shapes]
        shape = shapes[rng.integers(len(shapes))]
        point = panda.frame_pose(q, shape.link).position
        obstacle = random_obstacle(rng, point, powers=powers, spread=0.25)
        pair = pairs_by_key(panda.pair_distances(q, [obstacle]))[(shape.name, 0)]
        if pair.distance < 0.01:
            continue
        sampled = sampled_distance(
            world_samples(panda, q, shape.geometry_names),
            obstacle_surface(obstacle),
            pair.distance + 0.02,
        )
        # Samples never get closer than the truth; a p > 1 obstacle is an inscribed mesh,
        # farther than the truth by at most its error.
        assert pair.distance <= sampled + panda.mesh_error(obstacle) + 1e-6
        assert sampled - pair.distance <= SAMPLING
        # The witness points lie on the two surfaces, pair.distance apart.
        np.testing.assert_allclose(
            np.linalg.norm(pair.point_on_robot - pair.point_on_obstacle), pair.distance, atol=1e-7
        )
        gamma = obstacle.gamma(pair.point_on_obstacle, with_margin=False)
        assert abs(gamma - 1.0) < (1e-6 if powers == 1 else 0.05)
        checked += 1
    assert checked >= 2


def test_mesh_collision_shapes_are_convex_hulls(talos):
    rng = np.random.default_rng(12)
    q = talos.q_default
    for link in ("arm_left_4_link", "gripper_left_fingertip_1_link"):
        name = next(s for s in talos.collision_shapes if s.startswith(link))
        point = talos.frame_pose(q, link).position
        obstacle = random_obstacle(rng, point + [0.0, 0.25, 0.0], spread=0.02)
        pair = pairs_by_key(talos.pair_distances(q, [obstacle]))[(name, 0)]
        sampled = sampled_distance(
            world_samples(talos, q, [name]), obstacle_surface(obstacle), pair.distance + 0.02
        )
        assert pair.distance > 0
        assert -1e-6 <= sampled - pair.distance <= SAMPLING


def test_penetration_gives_a_negative_distance_of_the_right_depth(panda):
    rng = np.random.default_rng(13)
    q = panda.q_default
    for shape in panda._distances.shapes[:9:2]:
        samples = world_samples(panda, q, shape.geometry_names)
        # An obstacle centred just inside the shape's surface, away from its axis.
        surface_point = samples[rng.integers(len(samples))]
        obstacle = Obstacle(center=surface_point, axes=[0.05, 0.07, 0.06], orientation=[1, 1, 0, 0])
        pair = pairs_by_key(panda.pair_distances(q, [obstacle]))[(shape.name, 0)]
        depth = -pair.distance
        assert depth > 0.02  # clearly penetrating
        assert depth < 0.07 + 0.09  # at most the sum of the sizes
        np.testing.assert_allclose(np.linalg.norm(pair.normal), 1.0, atol=1e-9)

        def inside(points, obstacle=obstacle):
            return obstacle.gamma(points, with_margin=False) < 1.0

        assert inside(samples).any()
        # Moving the robot shape by |d| along the normal leaves it just touching ...
        moved = samples + (depth + 1e-3) * pair.normal
        assert not inside(moved).any()
        assert sampled_distance(moved, obstacle_surface(obstacle), 0.02) < 1e-3 + SAMPLING
        # ... and a shorter move does not separate it (|d| is not overestimated).
        assert inside(samples + 0.9 * depth * pair.normal).any()


# --- broad phase, normals, critical points -----------------------------------------------
SUPERQUADRICS = ((0.08, 0.06, 0.1), (0.05, 0.09, 0.07))  # few shapes: meshes are cached


def scene(robot, rng, count=10):
    """A random configuration and obstacles around random links; every 4th has p = 2."""
    q = rng.uniform(robot.q_lower, robot.q_upper)
    links = robot.body_links + robot.ee_links
    obstacles = []
    for k in range(count):
        point = robot.frame_pose(q, links[rng.integers(len(links))]).position
        obstacle = random_obstacle(rng, point, spread=0.3)
        if k % 4 == 3:
            obstacle = Obstacle(
                obstacle.center, SUPERQUADRICS[(k // 4) % 2], 2, obstacle.orientation
            )
        obstacles.append(obstacle)
    return q, obstacles


def test_pair_distances_are_every_pair_within_the_influence_distance(panda, talos):
    """Every pair is queried: the pairs within a distance are those of all pairs that are
    within it, and ``broad_phase`` (kept for callers) changes nothing."""
    rng = np.random.default_rng(14)
    for robot in (panda, talos):
        for _ in range(5):
            q, obstacles = scene(robot, rng)
            every = robot.pair_distances(q, obstacles)
            assert len(every) == len(obstacles) * len(robot.collision_shapes)
            for influence in (0.05, 0.3):
                near = pairs_by_key(robot.pair_distances(q, obstacles, influence))
                without = pairs_by_key(
                    robot.pair_distances(q, obstacles, influence, broad_phase=False)
                )
                assert near.keys() == without.keys()
                assert near.keys() == {
                    k for k, p in pairs_by_key(every).items() if p.distance <= influence
                }
                for key, pair in near.items():
                    assert pair.distance == without[key].distance
                    np.testing.assert_array_equal(pair.normal, without[key].normal)


def test_normal_is_unit_and_points_from_the_obstacle_to_the_robot(panda):
    rng = np.random.default_rng(15)
    for _ in range(5):
        q, obstacles = scene(panda, rng)
        for pair in panda.pair_distances(q, obstacles, 0.3):
            assert abs(np.linalg.norm(pair.normal) - 1.0) < 1e-9
            obstacle = obstacles[pair.obstacle_index]
            outward = obstacle.normal(pair.point_on_obstacle, with_margin=False)
            outward /= np.linalg.norm(outward)
            if pair.distance > 1e-3:
                gap = pair.point_on_robot - pair.point_on_obstacle
                np.testing.assert_allclose(pair.normal, gap / np.linalg.norm(gap), atol=1e-5)
                if np.all(obstacle.powers == 1):  # the outward surface normal (Eq 6)
                    np.testing.assert_allclose(pair.normal, outward, atol=1e-3)
            else:  # touching or penetrating (EPA): still outward at the obstacle point
                assert pair.normal @ outward > 0.9


def test_critical_points_are_the_minimum_over_pairs(panda, talos):
    rng = np.random.default_rng(16)
    found = 0
    for robot in (panda, talos):
        for _ in range(8):
            q, obstacles = scene(robot, rng)
            state = robot.evaluate_exact(q, obstacles, 0.3)  # minima over every pair
            with_pairs = robot.evaluate_exact(q, obstacles, 0.3, pairs=True)  # minima of pairs
            pairs = robot.pair_distances(q, obstacles, 0.3)
            assert state.pairs is None and len(with_pairs.pairs) == len(pairs)
            for mine, other in ((state.body, with_pairs.body), (state.ee, with_pairs.ee)):
                assert (mine is None) == (other is None)
                if mine is not None:
                    assert mine.distance == other.distance
            for portion, point in (("body", state.body), ("ee", state.ee)):
                mine = [p for p in pairs if robot.portion_of(p.geometry) == portion]
                if not mine:
                    assert point is None
                    continue
                best = min(mine, key=lambda p: p.distance)
                found += 1
                assert point.distance == best.distance
                assert (point.link, point.geometry, point.obstacle_index) == (
                    best.link,
                    best.geometry,
                    best.obstacle_index,
                )
                np.testing.assert_array_equal(point.point_on_robot, best.point_on_robot)
                np.testing.assert_allclose(
                    point.jacobian,
                    robot.point_jacobian(q, point.link, point.point_on_robot),
                    atol=1e-12,
                )
                links = robot.ee_links if portion == "ee" else robot.body_links
                assert point.link in links
            np.testing.assert_allclose(state.ee_position, robot.ee_position(q))
            np.testing.assert_allclose(state.ee_jacobian, robot.ee_jacobian(q))
    assert found >= 10


def test_ee_and_body_split_for_the_panda(panda):
    q = panda.q_default
    fingertips = panda.ee_position(q)
    obstacle = Obstacle(center=fingertips + [0.12, 0.0, -0.02], axes=[0.05, 0.05, 0.05])
    state = panda.evaluate(q, [obstacle], 0.5)
    assert state.ee.link in {"panda_hand", "panda_leftfinger", "panda_rightfinger"}
    assert state.body.link.startswith("panda_link") and state.body.link != "panda_link0"
    assert state.ee.distance < state.body.distance
    clearance = panda.clearance(q, [obstacle])
    assert clearance.ee == pytest.approx(state.ee.distance, abs=1e-12)
    assert clearance.body == pytest.approx(state.body.distance, abs=1e-12)


def test_far_obstacles_give_no_critical_point(panda):
    q = panda.q_default
    far = [Obstacle(center=[2.0, 0.0, 0.5], axes=[0.1, 0.1, 0.1])]
    state = panda.evaluate(q, far, 0.3)
    assert state.body is None and state.ee is None and state.pairs is None
    assert panda.evaluate(q, [], 0.3).body is None
    clearance = panda.clearance(q, far)
    assert 1.0 < clearance.minimum < 2.0
    empty = panda.clearance(q, [])
    assert empty.ee == math.inf and empty.body == math.inf and empty.ee_per_obstacle.shape == (0,)


def test_clearance_per_obstacle_and_order_independence(panda):
    rng = np.random.default_rng(17)
    q, obstacles = scene(panda, rng)
    clearance = panda.clearance(q, obstacles)
    pairs = panda.pair_distances(q, obstacles)
    for k in range(len(obstacles)):
        for portion, values in (
            ("ee", clearance.ee_per_obstacle),
            ("body", clearance.body_per_obstacle),
        ):
            mine = [
                p.distance
                for p in pairs
                if p.obstacle_index == k and panda.portion_of(p.geometry) == portion
            ]
            assert values[k] == min(mine)
    reverse = panda.clearance(q, obstacles[::-1])
    np.testing.assert_array_equal(reverse.body_per_obstacle, clearance.body_per_obstacle[::-1])
    assert clearance.minimum == min(clearance.ee, clearance.body)


def test_identical_obstacle_shapes_share_a_coal_shape_but_not_a_pose(panda):
    q = panda.q_default
    one = Obstacle(center=[0.45, 0.0, 0.45], axes=[0.08, 0.08, 0.08])
    two = Obstacle(center=[0.2, 0.3, 0.6], axes=[0.08, 0.08, 0.08])
    tolerance = panda._distances.mesh_tolerance
    assert obstacle_shape(one.axes, one.powers, tolerance) is obstacle_shape(
        two.axes, two.powers, tolerance
    )
    both = panda.clearance(q, [one, two])
    assert both.body_per_obstacle[0] == panda.clearance(q, [one]).body
    assert both.body_per_obstacle[1] == panda.clearance(q, [two]).body
    state = panda.evaluate_exact(q, [one, two], 0.5)
    assert state.body.distance == min(both.body_per_obstacle)
    compiled = panda.evaluate(q, [one, two], 0.5)  # GJK of its own: equal to tolerance
    assert abs(compiled.body.distance - min(both.body_per_obstacle)) < 1e-7


def test_closest_pairs(panda):
    rng = np.random.default_rng(18)
    q, obstacles = scene(panda, rng)
    best = panda.closest_pairs(q, obstacles, 4)
    assert len(best) == 4
    assert [p.distance for p in best] == sorted(p.distance for p in best)
    assert len({(p.link, p.obstacle_index) for p in best}) == 4
    everything = panda.pair_distances(q, obstacles)
    assert best[0].distance == min(p.distance for p in everything)
    for pair in best:
        np.testing.assert_allclose(
            pair.jacobian, panda.point_jacobian(q, pair.link, pair.point_on_robot), atol=1e-12
        )
    body_only = panda.closest_pairs(q, obstacles, 2, portion="body")
    assert all(p.link in panda.body_links for p in body_only)


def test_many_distinct_shapes_keep_results_exact():
    """More obstacle shapes than are kept built: results stay those of a fresh model,
    whatever was queried before."""
    robot = load_robot("panda")
    q = robot.q_default
    point = robot.frame_pose(q, "panda_link4").position
    many = [
        Obstacle(center=point + [0.2, 0.0, 0.0], axes=[0.05 + 0.0001 * i, 0.06, 0.07])
        for i in range(shapes._OBSTACLE_SHAPES + 6)
    ]
    for obstacle in many:
        robot.evaluate_exact(q, [obstacle], 0.5)
    # All at once, in one step (more than are kept built).
    state = robot.evaluate_exact(q, many, 0.5)
    clearance = robot.clearance(q, many[:3]).body
    shapes._built_shape.cache_clear()  # start afresh: a fresh model and fresh shapes
    fresh = load_robot("panda")
    expected = min(p.distance for p in fresh.pair_distances(q, many) if p.link in robot.body_links)
    assert state.body.distance == expected
    assert clearance == fresh.clearance(q, many[:3]).body
