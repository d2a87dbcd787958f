"""Exact signed distances between a robot's collision shapes and obstacles, by brute
force: every (shape, obstacle) pair is one coal query, and every minimum is taken over
all of them. This is the reference the compiled path (:mod:`rwoa.robot._compiled`) is
tested against, and the evaluation of robots it does not handle.

Conventions (every result here, :class:`rwoa.robot.results.PairDistance`):

* ``distance`` [m] is signed: the gap between the two shapes, negative when they
  overlap (then minus the penetration depth, from coal's EPA).
* ``normal`` is a unit vector that points **from the obstacle to the robot**; moving the
  robot shape by ``-distance * normal`` makes the two shapes touch.
* Points are in the world frame, (3,).
* Pairs are ordered by obstacle, then shape; a minimum is the first pair of that order
  that reaches it (ties go to the lower obstacle index, then the lower shape index).

The shapes (robot: URDF geometries, hulls, merged capsules; obstacles: the true surfaces,
meshed within ``mesh_tolerance`` where p > 1) are :mod:`rwoa.robot.shapes`'.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import coal
import numpy as np
import pinocchio as pin

from rwoa.robot.results import PairDistance
from rwoa.robot.shapes import (
    BODY,
    EE,
    CollisionShape,
    configure_request,
    obstacle_shape,
    signed_distance,
)

if TYPE_CHECKING:
    from rwoa.obstacles import Obstacle


class ExactDistances:
    """Every (collision shape, obstacle) pair of one robot, with coal.

    Args:
        shapes: The robot's collision shapes (:func:`rwoa.robot.shapes.build_collision_shapes`).
        mesh_tolerance: Largest Hausdorff error [m] of the mesh of a p > 1 obstacle.
    """

    def __init__(self, shapes: Sequence[CollisionShape], mesh_tolerance: float):
        self.shapes = tuple(shapes)
        self.mesh_tolerance = float(mesh_tolerance)
        self._request = coal.DistanceRequest()
        configure_request(self._request)

    def _placements(self, data: pin.Data) -> list[coal.Transform3s]:
        """World placements of the shapes (``data`` holds the forward kinematics)."""
        placements = []
        for shape in self.shapes:
            world = data.oMi[shape.joint] * shape.placement if shape.joint > 0 else shape.placement
            placements.append(coal.Transform3s(world.rotation, world.translation))
        return placements

    def pairs(
        self, data: pin.Data, obstacles: Sequence[Obstacle], influence_distance: float = math.inf
    ) -> list[PairDistance]:
        """Every pair with signed distance <= ``influence_distance`` [m], by obstacle,
        then shape (``data`` holds the forward kinematics of the configuration)."""
        placements = self._placements(data) if obstacles else []
        found = []
        for k, obstacle in enumerate(obstacles):
            geometry = obstacle_shape(obstacle.axes, obstacle.powers, self.mesh_tolerance).geometry
            where = coal.Transform3s(obstacle.rotation, obstacle.center)
            for shape, placement in zip(self.shapes, placements, strict=True):
                result = signed_distance(shape.geometry, placement, geometry, where, self._request)
                if result.min_distance <= influence_distance:
                    found.append(
                        PairDistance(
                            result.min_distance,
                            result.getNearestPoint1(),
                            result.getNearestPoint2(),
                            -result.normal,
                            shape.link,
                            shape.name,
                            k,
                        )
                    )
        return found

    def minima(self, data: pin.Data, obstacles: Sequence[Obstacle]) -> dict[str, np.ndarray]:
        """Per portion, the minimum signed distance [m] to each obstacle, (N,) (inf where
        the portion has no shapes)."""
        found = {BODY: np.full(len(obstacles), math.inf), EE: np.full(len(obstacles), math.inf)}
        portion_of = {shape.name: shape.portion for shape in self.shapes}
        for pair in self.pairs(data, obstacles):
            values = found[portion_of[pair.geometry]]
            values[pair.obstacle_index] = min(values[pair.obstacle_index], pair.distance)
        return found

    def mesh_error(self, obstacle: Obstacle) -> float:
        """Hausdorff error [m] of the coal shape used for ``obstacle`` (0 for ellipsoids)."""
        return obstacle_shape(obstacle.axes, obstacle.powers, self.mesh_tolerance).error


__all__ = ["ExactDistances", "PairDistance"]
