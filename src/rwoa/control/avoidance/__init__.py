"""Avoidance strategies, one module each (the protocol: :mod:`rwoa.control.strategy`).

* :mod:`~rwoa.control.avoidance.nullspace`: the paper's null-space term (Eq 15-24) and
  the plain task-only solve of the ``none`` and ``ds`` methods;
* :mod:`~rwoa.control.avoidance.potential_field`: Khatib's potential field (``apf``);
* :mod:`~rwoa.control.avoidance.velocity_damper`: NEO's velocity-damper QP (``neo``);
* :mod:`~rwoa.control.avoidance.predictive`: this project's predictive QP
  (``predictive``; ``docs/predictive.md``).
"""

from rwoa.control.avoidance.nullspace import NullSpaceAvoidance, TaskOnly
from rwoa.control.avoidance.potential_field import PotentialField, PotentialFieldParams
from rwoa.control.avoidance.predictive import Predictive, PredictiveParams
from rwoa.control.avoidance.velocity_damper import VelocityDamper, VelocityDamperParams

__all__ = [
    "NullSpaceAvoidance",
    "PotentialField",
    "PotentialFieldParams",
    "Predictive",
    "PredictiveParams",
    "TaskOnly",
    "VelocityDamper",
    "VelocityDamperParams",
]
