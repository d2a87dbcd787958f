"""rwoa: real-time whole-body obstacle avoidance for redundant robot arms."""

from rwoa.ds import CallableDS, DynamicalSystem, LinearDS
from rwoa.errors import InvalidInput, RwoaError
from rwoa.obstacles import (
    ConstantAngularVelocity,
    ConstantVelocity,
    MovingObstacle,
    Obstacle,
    Sinusoid,
    Static,
    Waypoints,
)

__version__ = "0.1.0"

__all__ = [
    "CallableDS",
    "ConstantAngularVelocity",
    "ConstantVelocity",
    "DynamicalSystem",
    "InvalidInput",
    "LinearDS",
    "MovingObstacle",
    "Obstacle",
    "RwoaError",
    "Sinusoid",
    "Static",
    "Waypoints",
]
