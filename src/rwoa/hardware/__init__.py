"""Robots and obstacle feeds outside the simulators: a Franka arm over libfranka.

Importing this package imports no vendor client: pylibfranka is imported by
:mod:`rwoa.hardware.franka` when a motion is run.

* :mod:`rwoa.hardware.drive`: :func:`~rwoa.hardware.drive.drive`, ``rwoa drive``'s function.
* :mod:`rwoa.hardware.loop`: the cycle between ``readOnce`` and ``writeOnce``.
* :mod:`rwoa.hardware.shaping`: the jerk-limited command between controller steps.
* :mod:`rwoa.hardware.feeds`: obstacle sources (a ZeroMQ feed, a scripted one).
* :mod:`rwoa.hardware.franka`: pylibfranka: connect, check, run, errors in one line.
* :mod:`rwoa.hardware.simulator`: franky-sim, the libfranka-protocol simulator, on loopback.
"""
