"""Array layouts at the boundary between :mod:`rwoa.tracking.tracker` and its compiled
kernels (:mod:`rwoa.tracking._kernels`), each defined once, here. The snapshots the
kernels write are obstacle rows in the layout of :mod:`rwoa._layout`.

**Observation row.** One :class:`rwoa.tracking.Observation` as a flat float64 row
(``Observation.row``, ``(OBSERVATION_SIZE,)``, built when the observation is validated);
M observations travel as an ``(M, OBSERVATION_SIZE)`` array:

    columns  0      T                 when the pose was measured [s]
             1:4    CENTER            measured center [m], world frame
             4:13   ROTATION          measured R (world <- obstacle), row-major
            13:16   LINEAR_VELOCITY   measured v [m/s]
            16:19   ANGULAR_VELOCITY  measured w [rad/s]
            19:28   COVARIANCE        position covariance [m^2], row-major
            28      HAS_ROTATION      1.0 where the observation has the field, else 0.0
            29      HAS_LINEAR_VELOCITY                  (the field's columns are 0)
            30      HAS_ANGULAR_VELOCITY
            31      HAS_COVARIANCE

**Parameters.** A :class:`rwoa.tracking.TrackerParams` as a float64 vector
``(PARAMS_SIZE,)``, one entry per field at the offsets below (``PARAMS_FIELDS`` in order).

The kernels compile these constants in: they list this module among the dependencies of
their disk cache (:func:`rwoa._numba.drop_stale_cache`).
"""

from __future__ import annotations

T = 0
CENTER = 1
ROTATION = 4
LINEAR_VELOCITY = 13
ANGULAR_VELOCITY = 16
COVARIANCE = 19
HAS_ROTATION = 28
HAS_LINEAR_VELOCITY = 29
HAS_ANGULAR_VELOCITY = 30
HAS_COVARIANCE = 31
OBSERVATION_SIZE = 32

PARAMS_FIELDS = (
    "position_sigma_m",
    "velocity_sigma_mps",
    "orientation_sigma_rad",
    "angular_velocity_sigma_radps",
    "acceleration_noise",
    "angular_acceleration_noise",
    "initial_velocity_sigma_mps",
    "initial_angular_velocity_sigma_radps",
    "margin_sigmas",
    "max_growth_m",
    "growth_step_m",
    "stale_after_s",
)
"""The TrackerParams fields the kernels read, in the order of their offsets."""
POSITION_SIGMA = 0
VELOCITY_SIGMA = 1
ORIENTATION_SIGMA = 2
ANGULAR_VELOCITY_SIGMA = 3
ACCELERATION_NOISE = 4
ANGULAR_ACCELERATION_NOISE = 5
INITIAL_VELOCITY_SIGMA = 6
INITIAL_ANGULAR_VELOCITY_SIGMA = 7
MARGIN_SIGMAS = 8
MAX_GROWTH = 9
GROWTH_STEP = 10
STALE_AFTER = 11
PARAMS_SIZE = 12
