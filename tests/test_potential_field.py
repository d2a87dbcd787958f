"""Khatib's potential field strategy (rwoa.control.avoidance.potential_field) by hand."""

import numpy as np
import pytest

from rwoa import InvalidInput, Obstacle
from rwoa.control import ControllerParams, DistanceNeeds
from rwoa.control.avoidance import PotentialField, PotentialFieldParams
from rwoa.modulation import obstacle_rows
from rwoa.robot import load_robot

Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])


def test_command_is_the_task_solution_plus_firas_repulsion_at_every_near_pair():
    robot = load_robot("panda")
    field = PotentialFieldParams()
    strategy = PotentialField(field)
    params = ControllerParams(joint_position_limits=False, joint_velocity_limits=False)
    assert strategy.distances(params) == DistanceNeeds(field.influence_distance, True)
    elbow = robot.frame_pose(Q0, "panda_link4").position
    obstacles = [Obstacle(center=elbow + [0.0, 0.0, 0.12], axes=[0.05] * 3)]
    state = robot.evaluate(Q0, obstacles, field.influence_distance, pairs=True)
    x_dot = np.array([0.1, 0.0, -0.05, 0.0, 0.2, 0.0])
    rows = obstacle_rows(obstacles)
    command = strategy.command(robot, params, state, Q0, 0.01, obstacles, rows, x_dot)
    near = [pair for pair in state.pairs if pair.distance < field.influence_distance]
    assert near  # the obstacle is within d_0 of some link
    expected = np.linalg.pinv(state.ee_jacobian) @ x_dot  # no damping away from singularity
    for pair in near:  # |F| = eta (1/d - 1/d_0) / d^2 along n, capped
        d = max(pair.distance, field.min_distance)
        magnitude = field.gain * (1 / d - 1 / field.influence_distance) / d**2
        expected += pair.jacobian.T @ (min(magnitude, field.max_repulsion) * pair.normal)
    np.testing.assert_allclose(command.joint_velocity, expected, atol=1e-9)
    assert command.body.distance == min(pair.distance for pair in near)
    assert command.task_scale == 1.0 and not command.saturated.any()


def test_parameters_are_checked():
    with pytest.raises(InvalidInput, match="field"):
        PotentialField(field={"gain": 1.0})
