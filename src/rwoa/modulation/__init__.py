"""Modulation of a dynamical system around N moving convex obstacles (paper Eq 3, 7-11).

The end effector's velocity is (Eq 3)

    x_dot = M(x) (f(x) - s(x)) + s(x) [+ e(x) inside a margin, see below]

with ``M`` the ordered product of one modulation matrix per obstacle (Eq 10) and ``s`` the
net velocity shift of the moving obstacles (Eq 11). How we read the paper (design.md §3):

* **Closed-form matrix (Eq 7-8).** One obstacle's matrix is
  ``M_k = lambda_t I + (lambda_r - lambda_t) n n^T`` with ``n`` the unit normal of Eq 6.
  It equals the printed ``E D E^-1`` wherever the printed basis is invertible and is
  defined where it is not (``n_1 = 0``, e.g. straight above an obstacle).
* **Eigenvalues (Eq 8), as in [14]:** ``lambda_r = 1 - a``, ``lambda_t = 1 + a`` with
  ``a = omega / Gamma^(1/sigma)``: the weight ``omega`` of Eq 9 scales *all* eigenvalues.
* **Tail effect (Eq 8).** ``lambda_r = 1`` when the velocity that is being modulated,
  ``u = f - s`` (the DS velocity relative to the net shift of Eq 11), does not approach
  the obstacle: ``n^T u >= 0``. On a margin surface ``s`` is that obstacle's surface
  point velocity, so this is the relative-velocity test of design.md.
* **Weights (Eq 9)** are the printed product; ``omega = 1`` for a single obstacle.
* **Velocity shift (Eq 11)** sums over the N obstacles the velocity of each obstacle's
  material point at ``x``, ``v_k + w_k x (x - c_k)``, weighted by
  ``exp(-(Gamma_k - 1) / rho_k) omega_k``.
* **Margin (Eq 8).** Every ``Gamma`` and normal is evaluated on ``x~ / eta``
  (:meth:`rwoa.Obstacle.gamma` with ``with_margin=True``).

On or inside a margin-scaled surface (``Gamma_k <= 1``, which Eq 8-9 do not cover):

* the obstacle with the smallest ``Gamma`` (the first on ties) gets weight 1, all others
  0 (the limit of Eq 9 on a surface);
* ``Gamma`` is clamped to 1 in the eigenvalues and in the smoothing term of Eq 11, so the
  matrix keeps its surface value (normal component removed when approaching, tangential
  component doubled) and the shift is that obstacle's surface point velocity;
* an outward *escape velocity* ``e = delta * max(|u|, escape_speed) n`` is added, with
  ``delta = 1 - Gamma^(1/sigma)``: 0 on the surface (so the output is continuous there),
  1 at the center. The output's normal velocity relative to the obstacle's material point
  is then ``max(n^T u, 0) + delta * max(|u|, escape_speed) > 0``, and
  ``|x_dot - v_point| <= 3 |u| + escape_speed``;
* at the exact center, where the normal is undefined, ``n`` is the obstacle's shortest
  (margin-scaled) axis, the shortest way out.

Far away ``Gamma`` is clamped to 1e250, and normals whose gradient under- or overflows
are recomputed in log scale, so that every output is finite for finite inputs.

Layout:

* :mod:`rwoa.modulation._kernels`: the math above, written once and compiled (numba);
  ``modulate_point`` is also called from the compiled control step. It compiles on
  first use (seconds; then cached on disk, so later processes load it in a fraction of
  a second).
* :mod:`rwoa.modulation.functions`: the public functions, thin layers over the kernels.
* :mod:`rwoa.modulation.rows`: the boundary, obstacle snapshots as the kernels' rows
  (:func:`obstacle_rows`, :func:`pack_obstacles`).

The tests check the kernels against Eq 3-11 written out literally, per obstacle
(``tests/test_modulation.py``).
"""

from __future__ import annotations

from rwoa.modulation._kernels import modulate_point
from rwoa.modulation.functions import (
    DEFAULT_ESCAPE_SPEED,
    ModulationTerms,
    combined_modulation_matrix,
    modulated_velocity,
    modulated_velocity_batch,
    modulation_matrix,
    modulation_terms,
    obstacle_weights,
    velocity_shift,
)
from rwoa.modulation.rows import PackedObstacles, obstacle_rows, pack_obstacles

__all__ = [
    "DEFAULT_ESCAPE_SPEED",
    "ModulationTerms",
    "PackedObstacles",
    "combined_modulation_matrix",
    "modulate_point",
    "modulated_velocity",
    "modulated_velocity_batch",
    "modulation_matrix",
    "modulation_terms",
    "obstacle_rows",
    "obstacle_weights",
    "pack_obstacles",
    "velocity_shift",
]
