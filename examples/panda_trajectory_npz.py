"""Read a run's ``trajectory.npz`` and recompute its clearances with Pinocchio and coal alone.

``trajectory.npz`` (docs/contracts.md) holds the joint positions ``q (T, n)``, the
obstacles' poses ``obstacle_center (T, N, 3)``, ``obstacle_quat_wxyz (T, N, 4)`` and shapes
``obstacle_axes``, ``obstacle_powers (N, 3)``, and ``meta``: the URDF, the locked joints and
the names of the measured collision geometries. That is everything it takes to check a
run without rwoa: this script rebuilds the robot from ``meta``, measures every geometry
against every obstacle at every sample and compares the minimum with ``metrics.json``.

    python examples/panda_trajectory_npz.py --headless   # a short run of its own first
    rwoa run paper --method rwoa --out RUN
    python examples/panda_trajectory_npz.py --run RUN    # any run directory
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

import coal
import numpy as np
import pinocchio as pin


def short_run(out: Path) -> None:
    """One second of the Panda passing a moving obstacle (kinematic simulator), logged
    to ``out/metrics.json`` and ``out/trajectory.npz``."""
    from rwoa import ConstantVelocity, LinearDS, MovingObstacle, Obstacle
    from rwoa.control import make_controller
    from rwoa.robot import load_robot
    from rwoa.sim import EpisodeSetup, compute_metrics, run_episode, save_trajectory, write_metrics

    robot = load_robot("panda")
    q0 = np.array([0.0, -0.47, 0.0, -2.5, 0.0, 2.03, 0.785])
    target = np.array([0.399, 0.6, 0.295])
    obstacle = MovingObstacle(
        Obstacle(center=np.zeros(3), axes=[0.08, 0.08, 0.096], margin=3.6),
        ConstantVelocity(start=[0.9, 0.28, 0.303], velocity=[-1.0, 0.0, 0.0]),
    )
    setup = EpisodeSetup(q0, (obstacle,), duration_s=1.0, target_position=target)
    controller = make_controller("rwoa", robot, LinearDS(attractor=target, gain=1.5))
    episode = run_episode(robot, controller, setup, "kinematic", method="rwoa", progress=False)
    write_metrics(out / "metrics.json", compute_metrics(episode))
    save_trajectory(out / "trajectory.npz", episode)


def reduced_robot(meta: dict[str, Any]) -> tuple[pin.Model, pin.GeometryModel]:
    """The robot of ``meta``: its URDF with the locked joints fixed at their values."""
    model = pin.buildModelFromUrdf(meta["urdf_path"])
    geometry = pin.buildGeomFromUrdf(
        model, meta["urdf_path"], pin.COLLISION, package_dirs=meta["package_dirs"]
    )
    q_locked = pin.neutral(model)
    for name, value in meta["locked"].items():
        joint = model.joints[model.getJointId(name)]
        values = np.atleast_1d(np.asarray(value, dtype=float))
        if joint.nq == 2 and values.size == 1:  # a continuous joint stores (cos, sin)
            values = np.array([np.cos(values[0]), np.sin(values[0])])
        q_locked[joint.idx_q : joint.idx_q + joint.nq] = values
    lock_ids = [model.getJointId(name) for name in meta["locked"]]
    reduced, (reduced_geometry,) = pin.buildReducedModel(model, [geometry], lock_ids, q_locked)
    return reduced, reduced_geometry


def robot_shapes(geometry: pin.GeometryModel, names: list[str]) -> list[tuple[int, Any]]:
    """(geometry index, coal shape) per name; meshes as their convex hulls, as measured."""
    shapes = []
    for name in names:
        index = geometry.getGeometryId(name)
        shape = geometry.geometryObjects[index].geometry
        if isinstance(shape, coal.BVHModelBase):
            shape.buildConvexHull(True, "Qt")
            shape = shape.convex
        shapes.append((index, shape))
    return shapes


def recompute(npz: dict[str, np.ndarray], meta: dict[str, Any]) -> dict[str, np.ndarray]:
    """(T,) EE and body clearances [m], signed, min over geometries and obstacles."""
    if np.any(npz["obstacle_powers"] != 1):
        raise SystemExit("superquadric obstacles: see rwoa.sim.recompute_clearances")
    model, geometry = reduced_robot(meta)
    data, geometry_data = model.createData(), pin.GeometryData(geometry)
    q_index = [model.joints[model.getJointId(name)].idx_q for name in meta["joint_names"]]
    obstacles = [coal.Ellipsoid(*axes) for axes in npz["obstacle_axes"]]
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    clearances = {}
    for part in ("ee", "body"):
        shapes = robot_shapes(geometry, meta[f"{part}_geometry_names"])
        values = np.full(len(npz["t"]), np.inf)  # (T,)
        for k, q_k in enumerate(npz["q"]):
            q = pin.neutral(model)
            q[q_index] = q_k
            pin.updateGeometryPlacements(model, data, geometry, geometry_data, q)
            for j, obstacle in enumerate(obstacles):
                w, x, y, z = npz["obstacle_quat_wxyz"][k, j]
                rotation = pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
                pose = coal.Transform3s(rotation, npz["obstacle_center"][k, j])
                for index, shape in shapes:
                    placement = geometry_data.oMg[index]
                    frame = coal.Transform3s(placement.rotation, placement.translation)
                    result.clear()
                    distance = coal.distance(shape, frame, obstacle, pose, request, result)
                    values[k] = min(values[k], distance)
        clearances[part] = values
    return clearances


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--headless", action="store_true", help="no windows (always true)")
    parser.add_argument("--run", help="a run directory (metrics.json, trajectory.npz)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as scratch:
        run = Path(args.run) if args.run else Path(scratch)
        if not args.run:
            short_run(run)
        with np.load(run / "trajectory.npz", allow_pickle=False) as stored:
            npz = {key: stored[key] for key in stored.files}
        metrics = json.loads((run / "metrics.json").read_text())
    meta = json.loads(str(npz["meta"]))
    print(
        f"{meta['robot']}: {npz['q'].shape[0]} samples, {npz['obstacle_axes'].shape[0]} obstacle(s)"
    )

    clearance = recompute(npz, meta)
    overall = np.minimum(clearance["ee"], clearance["body"])  # (T,)
    for k in np.linspace(0, len(overall) - 1, 5).astype(int):
        print(f"  t = {npz['t'][k]:.3f} s: clearance {overall[k]:+.4f} m")
    worst = 0.0
    for key, values in (
        ("min_clearance_m", overall),
        ("min_ee_clearance_m", clearance["ee"]),
        ("min_body_clearance_m", clearance["body"]),
    ):
        recorded, recomputed = metrics[key], float(values.min(initial=np.inf))
        if recorded is None:  # no obstacle, or no geometry in that portion
            print(f"{key}: metrics.json null, recomputed {recomputed}")
            continue
        worst = max(worst, abs(recorded - recomputed))
        print(f"{key}: metrics.json {recorded:+.5f} m, recomputed {recomputed:+.5f} m")
    print(f"largest difference {worst:.1e} m: {'agree' if worst < 1e-4 else 'DISAGREE'}")
    return 0 if worst < 1e-4 else 1


if __name__ == "__main__":
    raise SystemExit(main())
