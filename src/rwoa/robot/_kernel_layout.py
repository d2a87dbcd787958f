"""Array layouts at the boundary to the compiled robot evaluation, each defined once, here.

Written by :mod:`rwoa.robot._evaluator` (the tables, once per robot; the ``exact`` rows),
read and written by the kernels (:mod:`rwoa.robot._compiled`, :mod:`rwoa.robot._gjk`,
:mod:`rwoa.robot._kinematics`) and read back into a ``KinematicState`` by the evaluator.
The obstacle rows are :mod:`rwoa._layout`'s. numba compiles these constants into the
kernels: every compiled module lists this one among the dependencies of its disk cache
(:func:`rwoa._numba.drop_stale_cache`), so a change here recompiles them.

**Joints** ``joints (J, 5, 3)`` float: rows 0:3 the rotation of the joint's placement in
its parent joint, row 3 its translation, row 4 the joint axis (local); ``joint_info
(J, ANCESTORS + J)`` int (columns below). Joint 0 is the universe.

**Shapes** ``(S, SHAPE_COLUMNS)`` float, one row per robot collision shape (and one
scratch row for the obstacle a kernel is working on):

    column  0      KIND            one of the shape kinds below
            1      INFLATION       radius the core is grown by [m] (sphere, capsule)
            2      HALF_LENGTH     half length along local z [m] (capsule, cylinder)
            3:6    SIZE            cylinder radius (3); box half sizes; ellipsoid semi-axes
            6      FIRST_VERTEX    first vertex of a CONVEX in its vertex buffer
            7      SHAPE_JOINT     parent joint index
            8:20   SHAPE_PLACEMENT placement in the joint frame, (4, 3): rotation rows, origin
            20:23  SPHERE_CENTER   bounding-sphere centre in the shape frame [m]
            23     SPHERE_RADIUS   bounding-sphere radius [m]

**Groups** ``(G, GROUP_COLUMNS)`` float: the shapes on one joint and one portion, with one
bounding sphere; ``members (G, 1 + M)`` int: count, then shape indices.

**Output** of ``evaluate``: one ``(OUT_ROWS, n)`` float array (n >= 3, so that every
block below is a slice without reshape):

    rows  0:6    OUT_EE_JACOBIAN     the EE Jacobian (6, n), linear rows first
          6:9    OUT_POINT_JACOBIAN  body critical point's Jacobian (3, n); 9:12 the EE one's
          12:15  OUT_EE_ROTATION     columns 0:3, world <- EE frame
          15     OUT_EE_POSITION     columns 0:3 [m]
          16:24  OUT_RECORDS         two records of RECORD_ROWS rows (body, then EE)
          24     OUT_STATUS          column 0 the status; for NEEDS_EXACT columns 1, 2 the
                                     shape and obstacle of the pair to answer
          25:29  OUT_POSE            for NEEDS_EXACT, that shape's world pose (4, 3)

A **record** (rows of 3 columns): ROBOT_POINT, OBSTACLE_POINT, NORMAL (obstacle ->
robot), then SCALARS: DISTANCE, SHAPE (-1: none within reach), OBSTACLE. A **pair** row of
``evaluate_pairs`` is its record flattened (PAIR_COLUMNS), then the point Jacobian (3, n)
row-major. An **exact** row (EXACT_COLUMNS) is a pair answered by coal: shape, obstacle,
distance, robot point (3), obstacle point (3), normal (3).
"""

from __future__ import annotations

# shape kinds (column KIND)
SPHERE = 0  # core: the centre point
CAPSULE = 1  # core: segment along local z, +-half length
CYLINDER = 2  # along local z: radius (column SIZE), half length
BOX = 3  # half sizes in columns SIZE:SIZE + 3
ELLIPSOID = 4  # semi-axes in columns SIZE:SIZE + 3
CONVEX = 5  # vertices [first, first + count) of a vertex buffer with adjacency

# columns of a shape row
KIND, INFLATION, HALF_LENGTH, SIZE, FIRST_VERTEX = 0, 1, 2, 3, 6
SHAPE_JOINT, SHAPE_PLACEMENT, SPHERE_CENTER, SPHERE_RADIUS = 7, 8, 20, 23
SHAPE_COLUMNS = 24

PARENT, PRISMATIC, ANCESTORS = 0, 1, 2  # columns of joint_info
GROUP_JOINT, GROUP_CENTER, GROUP_RADIUS, GROUP_PORTION = 0, 1, 4, 5  # columns of groups
GROUP_COLUMNS = 6
BODY_PORTION, EE_PORTION = 0, 1  # values of GROUP_PORTION; the order of the two records

# status of a critical-point search (OUT_STATUS, column 0)
FOUND = 0  # the result holds
NEEDS_EXACT = 1  # a core overlaps an obstacle or GJK did not converge: ask coal for
# that pair (OUT_STATUS, OUT_POSE) and call again with its answer in ``exact``
NOT_FINITE = 2  # q or an obstacle row has a NaN or infinity

# rows of the output
OUT_EE_JACOBIAN = 0
OUT_POINT_JACOBIAN = 6
OUT_EE_ROTATION = 12
OUT_EE_POSITION = 15
OUT_RECORDS = 16
OUT_STATUS = 24
OUT_POSE = 25
OUT_ROWS = 29
# a record: row offsets, and the columns of its SCALARS row
ROBOT_POINT, OBSTACLE_POINT, NORMAL, SCALARS = 0, 1, 2, 3
DISTANCE, SHAPE, OBSTACLE = 0, 1, 2
RECORD_ROWS = 4
PAIR_COLUMNS = 3 * RECORD_ROWS  # a pair row: its record rows, flattened, then (3, n)

# columns of an ``exact`` row
EXACT_SHAPE, EXACT_OBSTACLE, EXACT_DISTANCE, EXACT_ROBOT_POINT = 0, 1, 2, 3
EXACT_OBSTACLE_POINT, EXACT_NORMAL, EXACT_COLUMNS = 6, 9, 12
