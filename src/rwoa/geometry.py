"""Triangle meshes of superquadric obstacles (paper Eq 5) and their error bound.

The surface ``sum_i |x_i / a_i| ** (2 p_i) = 1`` (Eq 5 without margin, obstacle frame)
is sampled by mapping a cube-sphere grid ``s`` (unit vectors) through

    x_i = a_i * sign(s_i) * |s_i| ** (1 / p_i),

which lands exactly on the surface (``sum_i s_i**2 = 1``) for any per-axis powers and
puts more samples where the surface bends most (near the rounded edges and corners of a
``p > 1`` superquadric). The returned mesh is the convex hull of these samples:

* every vertex lies on the true surface, so the mesh is **inscribed**: it is contained in
  the obstacle (the obstacle is convex), never larger;
* its error is the Hausdorff distance ``max_u (h_S(u) - h_P(u))`` between the surface
  ``S`` and the polytope ``P`` (``h`` are support functions), estimated by
  :func:`superquadric_mesh_error`. A distance measured to the mesh is therefore at least
  the true distance and at most ``error`` more.

Measured with :func:`superquadric_mesh_error` (axes 0.2 m on all three axes):

=========  ================  ============
 powers     resolution         error [mm]
=========  ================  ============
 1          8 (386 vertices)   1.9
 1          16 (1538)          0.48
 2          8 (386)            1.8
 2          16 (1538)          0.45
 2          24 (3458)          0.20
 4          16 (1538)          0.31
=========  ================  ============

The error scales linearly with the size of the obstacle and roughly as
``1 / resolution**2``. Pure numpy/scipy: no robotics backend is imported here.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import ConvexHull

from rwoa._validate import finite_array
from rwoa.errors import InvalidInput

DEFAULT_RESOLUTION = 16


def _axes_powers(axes: ArrayLike, powers: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    axes = finite_array("axes", axes, (3,))
    if np.any(axes <= 0):
        raise InvalidInput("axes", axes, "three lengths > 0 [m]")
    powers_array = finite_array("powers", powers)
    if powers_array.ndim == 0:
        powers_array = np.full(3, float(powers_array))
    if powers_array.shape != (3,) or np.any(powers_array < 1):
        raise InvalidInput("powers", powers, "a scalar or three values >= 1 (1 = ellipsoid)")
    return axes, powers_array


def _cube_sphere(resolution: int) -> np.ndarray:
    """Unit vectors (V, 3) through a ``resolution x resolution`` grid on each cube face.

    The grid is equi-angular (``tan`` spacing), which spreads points evenly on the sphere.
    Shared edge and corner points are removed.
    """
    t = np.tan(np.linspace(-np.pi / 4, np.pi / 4, resolution + 1))
    grid_u, grid_v = np.meshgrid(t, t, indexing="ij")
    u, v = grid_u.ravel(), grid_v.ravel()
    one = np.ones_like(u)
    faces = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            point = np.empty((u.size, 3))
            point[:, axis] = sign * one
            point[:, (axis + 1) % 3] = u
            point[:, (axis + 2) % 3] = v
            faces.append(point)
    points = np.concatenate(faces)
    points /= np.linalg.norm(points, axis=1, keepdims=True)
    return np.unique(np.round(points, 12), axis=0)


def superquadric_points(axes: ArrayLike, powers: ArrayLike, directions: np.ndarray) -> np.ndarray:
    """Map unit vectors ``s`` (..., 3) onto the surface: ``a sign(s) |s|**(1/p)`` (..., 3)."""
    axes, powers = _axes_powers(axes, powers)
    s = np.asarray(directions, dtype=float)
    return axes * np.sign(s) * np.abs(s) ** (1.0 / powers)


def superquadric_mesh(
    axes: ArrayLike, powers: ArrayLike = (1, 1, 1), resolution: int = DEFAULT_RESOLUTION
) -> tuple[np.ndarray, np.ndarray]:
    """Closed convex triangle mesh inscribed in a superquadric, in its own frame.

    Args:
        axes: Semi-axes ``a_i`` [m], (3,), all > 0 (Eq 5).
        powers: Exponents ``p_i >= 1`` (Eq 5), a scalar or (3,); 1 is an ellipsoid.
        resolution: Grid cells along each edge of the cube-sphere (>= 2); the mesh has
            about ``6 * resolution**2`` vertices. See the module table for the error.

    Returns:
        ``(vertices, faces)``: vertices (V, 3) [m], all on the surface; faces (F, 3) int,
        vertex indices of triangles wound counter-clockwise seen from outside (outward
        normals). Every edge is shared by exactly two faces.
    """
    axes, powers = _axes_powers(axes, powers)
    if int(resolution) != resolution or resolution < 2:
        raise InvalidInput("resolution", resolution, "an integer >= 2")
    points = superquadric_points(axes, powers, _cube_sphere(int(resolution)))
    hull = ConvexHull(points)
    used = np.unique(hull.simplices)
    remap = np.full(points.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    vertices = points[used]
    faces = remap[hull.simplices]
    # Orient every triangle outward: the centre (origin) is inside the hull.
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    outward = np.einsum("ij,ij->i", np.cross(b - a, c - a), a) > 0
    faces[~outward] = faces[~outward][:, ::-1]
    return vertices, faces


def superquadric_support(axes: ArrayLike, powers: ArrayLike, directions: np.ndarray) -> np.ndarray:
    """Support function ``h(u) = max_{x on surface} u . x`` (...,) for directions (..., 3).

    With equal powers ``p`` it is the dual norm ``(sum |a_i u_i|**q)**(1/q)``,
    ``q = 2p / (2p - 1)``. Otherwise the Lagrange conditions give
    ``x_i = sign(u_i) a_i (|u_i| a_i / (2 p_i lam))**(1/(2 p_i - 1))`` with ``lam`` fixed
    by the surface equation, found by bisection on its log (the constraint is monotone
    in ``lam``) to rounding precision.
    """
    axes, powers = _axes_powers(axes, powers)
    u = np.asarray(directions, dtype=float)
    w = np.abs(u) * axes  # (..., 3)
    exponent = 1.0 / (2.0 * powers - 1.0)

    def constraint(log_lam: np.ndarray) -> np.ndarray:
        ratio = w / (2.0 * powers * np.exp(log_lam)[..., None])
        return np.sum(ratio ** (2.0 * powers * exponent), axis=-1) - 1.0

    if np.all(powers == powers[0]):  # equal powers: the dual norm, in closed form
        q = 2.0 * powers[0] / (2.0 * powers[0] - 1.0)
        return np.sum(w**q, axis=-1) ** (1.0 / q)
    scale = np.maximum(w.max(axis=-1), 1e-300)
    low = np.log(scale) - 40.0
    high = np.log(scale) + 40.0
    for _ in range(64):  # 80 / 2**64: exact to rounding
        mid = 0.5 * (low + high)
        positive = constraint(mid) > 0  # lam too small
        low = np.where(positive, mid, low)
        high = np.where(positive, high, mid)
    lam = np.exp(0.5 * (low + high))[..., None]
    x = axes * (w / (2.0 * powers * lam)) ** exponent
    return np.sum(np.abs(u) * x, axis=-1)


def _fibonacci_sphere(count: int) -> np.ndarray:
    k = np.arange(count) + 0.5
    z = 1.0 - 2.0 * k / count
    phi = np.pi * (1.0 + 5.0**0.5) * k
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


def superquadric_mesh_error(
    axes: ArrayLike,
    powers: ArrayLike,
    vertices: np.ndarray,
    faces: np.ndarray | None = None,
    samples: int = 20000,
) -> float:
    """Hausdorff distance [m] between the superquadric and an inscribed convex mesh.

    Evaluates ``max_u (h_S(u) - h_P(u))`` over ``samples`` evenly spread directions plus,
    when ``faces`` is given, every face normal (where the gap between a face and the
    surface above it is largest). For a mesh from :func:`superquadric_mesh` this is the
    largest distance from a point of the true surface to the mesh.
    """
    directions = _fibonacci_sphere(samples)
    vertices = np.asarray(vertices, dtype=float)
    if faces is not None:
        a, b, c = (vertices[faces[:, k]] for k in range(3))
        normals = np.cross(b - a, c - a)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        directions = np.concatenate([directions, normals])
    mesh_support = np.max(directions @ vertices.T, axis=1)
    return float(np.max(superquadric_support(axes, powers, directions) - mesh_support))


__all__ = [
    "DEFAULT_RESOLUTION",
    "superquadric_mesh",
    "superquadric_mesh_error",
    "superquadric_points",
    "superquadric_support",
]
