"""Fitting a :class:`rwoa.ds.diffeo.DiffeomorphicDS`: greedy diffeomorphic matching.

After Perrin & Schlehuber-Caissier (Systems & Control Letters 96, 2016), Algorithm 1:

1. Work in normalized coordinates ``z = (x - x*) / extent`` (``x*`` the mean end point,
   the extent the largest distance of a sample to it) on the mean demonstration (the
   demonstrations resampled to a common length and averaged sample by sample).
2. Targets: a sample with arc length ``L`` left of the total ``L_0`` should map to
   ``u l L / L_0``, on the segment from the target along ``u``, the direction of the
   start, of length ``l``: the start's distance (``"chord"``) or ``L_0`` (``"arc"``).
3. Greedy matching: at each step take the sample farthest from its (current) goal, ``p``,
   and its move ``e`` to the goal; add the layer ``z + exp(-rho^2 |z - p|^2) beta e``
   whose width (from a geometric grid) minimizes the summed squared distance of all
   samples to their goals, with ``beta = min(step_fraction, safety / (|e| rho sqrt(2/e)))``
   so that every layer is invertible with margin (``|v| rho sqrt(2/e) <= safety < 1``).
   The goals go from the samples to the targets in ``stages`` steps (a homotopy, which
   keeps each stage's deformation small; polar by default: the curve is unwound about
   the target, :func:`homotopy_goals`); a stage ends after its share of ``max_layers`` or
   when every sample is within ``tolerance`` of its goal.
4. Speed profile: the demonstrations' speed in ``phi`` coordinates, averaged over bins
   of the distance left to ``phi(x*)``, floored at ``speed_floor`` times its mean; beyond
   the data it is the mean speed.
5. Candidates (ours): every target kind, smallest width and cross gain ``lambda`` of the
   latent gain ``A = P + lambda (I - P)`` is tried and the one whose reproductions of the
   demonstrations are closest is kept; then Nelder-Mead polishes all d^2 entries of its
   ``A`` (``L L^T + (S - S^T)``: stable for every value). docs/ds-learning.md gives the
   measured reasons for each choice.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from rwoa._validate import positive_scalar
from rwoa.ds.demos import rollout
from rwoa.ds.diffeo import GRADIENT_BOUND, DiffeomorphicDS
from rwoa.ds.seds_fit import common_target, trajectory_list
from rwoa.errors import InvalidInput


def _positive_int(name: str, value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise InvalidInput(name, value, "an integer >= 1")
    return int(value)


def _fraction(name: str, value: float) -> float:
    number = positive_scalar(name, value)
    if number >= 1.0:
        raise InvalidInput(name, value, "a number in (0, 1)")
    return number


def arc_length_left(trajectory: np.ndarray) -> np.ndarray:
    """Arc length (T,) [m] from each sample of ``trajectory`` (T, d) to its last sample."""
    steps = np.linalg.norm(np.diff(trajectory, axis=0), axis=1)  # (T - 1,)
    return np.concatenate([np.cumsum(steps[::-1])[::-1], [0.0]])


def _even_in_arc_length(left: np.ndarray, count: int) -> np.ndarray:
    """Indices (<= count,) of samples spread evenly in arc length."""
    wanted = np.linspace(left[0], 0.0, count)
    indices = np.searchsorted(-left, -wanted, side="left").clip(0, left.size - 1)
    return np.unique(indices)


def _match(
    points: np.ndarray,
    targets: np.ndarray,
    max_layers: int,
    tolerance: float,
    step_fraction: float,
    safety: float,
    widths: np.ndarray,
) -> Layers:
    """Greedy matching (module doc, step 3) of ``points`` (N, d) to ``targets`` (N, d)."""
    current = points.copy()  # (N, d)
    rho2 = widths**2  # (R,)
    limit = safety / (widths * GRADIENT_BOUND)  # (R,): the largest |v| allowed per width
    centers, displacements, chosen = [], [], []
    for _ in range(max_layers):
        errors = targets - current
        norms = np.linalg.norm(errors, axis=1)
        worst = int(norms.argmax())
        if norms[worst] <= tolerance:
            break
        center = current[worst].copy()
        steps = np.minimum(step_fraction, limit / norms[worst])[:, None] * errors[worst]  # (R, d)
        kernels = np.exp(-rho2[:, None] * np.sum((current - center) ** 2, axis=1))  # (R, N)
        moved = current + kernels[..., None] * steps[:, None, :]  # (R, N, d)
        best = int(np.sum((targets - moved) ** 2, axis=(1, 2)).argmin())
        current = moved[best]
        centers.append(center)
        displacements.append(steps[best])
        chosen.append(widths[best])
    d = points.shape[1]
    return Layers(
        np.asarray(centers).reshape(-1, d),
        np.asarray(displacements).reshape(-1, d),
        np.asarray(chosen, dtype=float),
        current,
    )


class Layers(NamedTuple):
    """Local translations found by :func:`_match`, in normalized units."""

    centers: np.ndarray  # (K, d)
    displacements: np.ndarray  # (K, d)
    widths: np.ndarray  # (K,) rho
    matched: np.ndarray  # (N, d): the matched points after the K layers


def _speed_profile(
    images: list[np.ndarray], target_image: np.ndarray, dt: float, bins: int, floor: float
) -> tuple[np.ndarray, np.ndarray]:
    """Knots (M,) [m] and speeds (M,) [m/s] of ``s(r)`` (module doc, step 4)."""
    distances, speeds = [], []
    for image in images:  # each (T, d) [m]
        middle = 0.5 * (image[1:] + image[:-1])
        distances.append(np.linalg.norm(middle - target_image, axis=1))
        speeds.append(np.linalg.norm(np.diff(image, axis=0), axis=1) / dt)
    distance, speed = np.concatenate(distances), np.concatenate(speeds)
    mean_speed = float(speed.mean())
    largest = float(distance.max())
    knots = np.linspace(0.0, largest, bins)
    index = np.clip(np.rint(distance / largest * (bins - 1)).astype(int), 0, bins - 1)
    totals = np.bincount(index, weights=speed, minlength=bins)
    counts = np.bincount(index, minlength=bins)
    filled = counts > 0
    profile = np.interp(knots, knots[filled], totals[filled] / counts[filled])
    profile = np.maximum(profile, floor * mean_speed)
    return np.append(knots, 2.0 * largest), np.append(profile, mean_speed)


AVERAGES = ("index", "arc")


def mean_demonstration(trajectories: Sequence[np.ndarray], kind: str) -> np.ndarray:
    """The mean (T, d) of ``trajectories`` (each (T_i, d)), ``T`` the shortest length.

    ``"index"``: each resampled to ``T`` samples evenly in time (sample index);
    ``"arc"``: evenly in its arc length (a mean of shapes, whatever their timing).
    """
    length = min(len(a) for a in trajectories)
    if kind == "index":
        picked = [a[np.linspace(0, len(a) - 1, length).round().astype(int)] for a in trajectories]
        return np.mean(picked, axis=0)
    resampled = []
    for a in trajectories:
        left = arc_length_left(a)
        done = left[0] - left  # (T_i,): arc length from the start
        wanted = np.linspace(0.0, done[-1], length)
        resampled.append(np.stack([np.interp(wanted, done, a[:, j]) for j in range(a.shape[1])], 1))
    return np.mean(resampled, axis=0)


def _straight_targets(curve: np.ndarray, count: int, chord: bool) -> tuple[np.ndarray, np.ndarray]:
    """``count`` samples (N, d) of ``curve`` (T, d, ending near 0) spread in arc length, and
    their targets (N, d) on a straight segment to 0 (module doc, step 2)."""
    left = arc_length_left(curve)
    keep = _even_in_arc_length(left, count)
    length = np.linalg.norm(curve[0]) if chord else left[0]
    direction = curve[0] / np.linalg.norm(curve[0])
    return curve[keep], direction * (length * left[keep] / left[0])[:, None]


TARGETS = ("best", "chord", "arc")
HOMOTOPIES = ("polar", "linear")


def fit_diffeomorphic(
    trajectories: Sequence[np.ndarray],
    dt: float,
    *,
    targets: str = "best",
    max_layers: int = 800,
    stages: int = 5,
    samples_per_trajectory: int = 150,
    step_fraction: float = 0.5,
    safety: float = 0.5,
    tolerance: float = 0.001,
    smallest_widths: tuple[float, ...] = (0.1, 0.2, 0.3),
    largest_width: float = 1.0,
    n_widths: int = 16,
    profile_bins: int = 25,
    speed_floor: float = 0.2,
    smoothing: float = 0.02,
    speed_cap: float = 3.0,
    target_tolerance: float = 0.05,
    homotopy: str = "polar",
    average: str = "index",
    cross_gains: tuple[float, ...] = (1.0, 2.0, 3.0),
    polish: int = 30,
) -> DiffeomorphicDS:
    """Learn a globally stable DS from demonstrations by diffeomorphic matching.

    Args:
        trajectories: positions (T_i, d) [m] of each demonstration, ending at the target.
        dt: sampling period [s] (for the speed profile).
        targets: the straight segment the mean demonstration is matched to: ``"chord"``
            (as long as the distance from its start to the target), ``"arc"`` (as long as
            its path), or ``"best"``: both. With more than one candidate (targets times
            ``smallest_widths``), all are fitted and the one whose reproductions of the
            demonstrations are closest (:func:`rwoa.ds.demos.nearest_point_error`) is kept.
        max_layers: K, the most local translations in ``phi``.
        stages: the targets are approached in this many equal steps (a homotopy from the
            demonstration to the segment), each with ``max_layers / stages`` layers.
        samples_per_trajectory: samples of the mean demonstration matched (spread evenly
            in arc length).
        step_fraction: beta, the share of the worst sample's error one layer removes.
        safety: the bound on ``|v_i| rho_i sqrt(2/e)`` (< 1: each layer's Jacobian
            determinant is >= 1 - safety).
        tolerance: a stage ends when every sample is this close to its target
            (normalized units: a fraction of the extent).
        smallest_widths, largest_width, n_widths: the geometric grids of kernel widths
            ``1 / rho`` (fractions of the extent) tried at every step, one per smallest
            width (wider kernels generalize better from the mean demonstration to the
            others; narrower ones bend more sharply).
        profile_bins: knots of the speed profile over the data's distances.
        speed_floor: the profile's floor, as a fraction of the mean speed.
        smoothing: r0, as a fraction of the extent.
        speed_cap: ``max_speed``, as a multiple of the demonstrations' largest speed.
        target_tolerance: how far, relative to the extent, the end points may lie from
            their mean.
        homotopy: how the stages' goals go from the curve to the segment
            (:func:`homotopy_goals`): ``"polar"`` (unwinding about the target) or
            ``"linear"``.
        average: how the demonstrations are averaged into the curve matched
            (:func:`mean_demonstration`): ``"index"`` (by time) or ``"arc"``.
        cross_gains: lambda of the latent gain ``A = P + lambda (I - P)``, ``P`` the
            projection onto the ray that the mean demonstration's start maps to: paths in
            ``phi`` coordinates close in on that ray ``lambda`` times faster than on the
            target (1: straight lines). Each is a candidate (with every target and width).
        polish: evaluations of the selection error that Nelder-Mead may spend on the
            chosen candidate's latent gain, all d^2 entries (a positive definite
            symmetric part plus any skew part: stable for every value); 0: none.

    Returns:
        The fitted :class:`DiffeomorphicDS`; ``metadata`` holds the fit's figures.
    """
    if targets not in TARGETS:
        raise InvalidInput("targets", targets, f"one of {TARGETS}")
    if homotopy not in HOMOTOPIES:
        raise InvalidInput("homotopy", homotopy, f"one of {HOMOTOPIES}")
    if average not in AVERAGES:
        raise InvalidInput("average", average, f"one of {AVERAGES}")
    gains = [positive_scalar("cross_gains", gain) for gain in np.atleast_1d(cross_gains)]
    if not gains:
        raise InvalidInput("cross_gains", cross_gains, "one gain > 0 or more")
    if isinstance(polish, bool) or not isinstance(polish, int | np.integer) or polish < 0:
        raise InvalidInput("polish", polish, "an integer >= 0")
    dt = positive_scalar("dt", dt)
    arrays = trajectory_list("trajectories", trajectories)
    attractor, extent = common_target(arrays, target_tolerance)
    if extent == 0.0:
        raise InvalidInput("trajectories", "demonstrations that do not move", "motions")
    step_fraction = positive_scalar("step_fraction", step_fraction)
    if step_fraction > 1.0:
        raise InvalidInput("step_fraction", step_fraction, "a number in (0, 1]")
    largest = positive_scalar("largest_width", largest_width)
    smallest = [positive_scalar("smallest_widths", w) for w in np.atleast_1d(smallest_widths)]
    if not smallest or max(smallest) > largest:
        raise InvalidInput("smallest_widths", smallest_widths, f"widths <= {largest}, >= 1 of them")
    n_widths = _positive_int("n_widths", n_widths)
    bins = _positive_int("profile_bins", profile_bins)
    if bins < 2:
        raise InvalidInput("profile_bins", profile_bins, "an integer >= 2")
    settings = MatchSettings(
        max_layers=_positive_int("max_layers", max_layers),
        stages=_positive_int("stages", stages),
        samples=_positive_int("samples_per_trajectory", samples_per_trajectory),
        step_fraction=step_fraction,
        safety=_fraction("safety", safety),
        tolerance=positive_scalar("tolerance", tolerance),
        homotopy=homotopy,
    )
    normalized = [(a - attractor) / extent for a in arrays]
    mean = mean_demonstration(normalized, average)  # (T, d)
    if np.linalg.norm(mean[0]) == 0.0 or arc_length_left(mean)[0] == 0.0:
        raise InvalidInput("trajectories", "a mean demonstration starting at its end", "motions")
    speed_floor = _fraction("speed_floor", speed_floor)
    smoothing = positive_scalar("smoothing", smoothing)
    cap = positive_scalar("speed_cap", speed_cap)
    top_speed = max(float(np.linalg.norm(np.diff(a, axis=0), axis=1).max()) for a in arrays) / dt
    candidates = []
    for chord, width in itertools.product(
        (True, False) if targets == "best" else (targets == "chord",), smallest
    ):
        widths = 1.0 / np.geomspace(width, largest, n_widths)
        layers, points, goal = _match_in_stages(mean, chord, settings, widths)
        shape_only = DiffeomorphicDS(
            attractor=attractor,
            centers=attractor + extent * layers.centers,
            displacements=extent * layers.displacements,
            widths=layers.widths / extent,
            knots=np.zeros(1),
            speeds=np.ones(1),
            smoothing=extent,
        )
        images = [shape_only.transform(a) for a in arrays]
        knots, speeds = _speed_profile(
            images, shape_only.transform(attractor), dt, bins, speed_floor
        )
        metadata = {
            "learner": "diffeomorphic",
            "dt": dt,
            "n_trajectories": len(arrays),
            "n_samples": int(points.shape[0]),
            "extent": extent,
            "layers": int(layers.widths.size),
            "max_layers": settings.max_layers,
            "stages": settings.stages,
            "targets": "chord" if chord else "arc",
            "smallest_width": width,
            "initial_matching_error": float(np.mean(np.linalg.norm(goal - points, axis=1))),
            "final_matching_error": float(np.mean(np.linalg.norm(goal - layers.matched, axis=1))),
            "safety": settings.safety,
            "homotopy": homotopy,
        }
        start_image = shape_only.transform(attractor + extent * mean[0])
        ray = start_image - shape_only.transform(attractor)
        ray = np.outer(ray, ray) / (ray @ ray)  # (d, d): the projection onto the ray
        for cross in gains:
            model = DiffeomorphicDS(
                attractor=attractor,
                centers=shape_only.centers,
                displacements=shape_only.displacements,
                widths=shape_only.widths,
                knots=knots,
                speeds=speeds,
                smoothing=smoothing * extent,
                max_speed=cap * top_speed,
                latent_gain=ray + cross * (np.eye(ray.shape[0]) - ray),
                metadata={**metadata, "cross_gain": cross},
            )
            candidates.append(model)
    best = candidates[0]
    if len(candidates) > 1:
        errors = [_selection_error(m, arrays, 4.0 * dt) / extent for m in candidates]
        best = candidates[int(np.argmin(errors))]
        tried = [
            {key: m.metadata[key] for key in ("targets", "smallest_width", "cross_gain")}
            | {"error": error}
            for m, error in zip(candidates, errors, strict=True)
        ]
        best = dataclasses.replace(best, metadata={**best.metadata, "candidates": tried})
    return _polish_gain(best, arrays, 4.0 * dt, polish) if polish else best


def _gain_from_parameters(parameters: np.ndarray, d: int) -> np.ndarray:
    """``A = L L^T + (S - S^T)`` (d, d) from d^2 numbers: ``L`` lower triangular with a
    log diagonal, then the strictly upper ``S``; the symmetric part ``L L^T`` is positive
    definite for every value."""
    lower = np.zeros((d, d))
    lower[np.tril_indices(d)] = parameters[: d * (d + 1) // 2]
    lower[np.diag_indices(d)] = np.exp(np.diag(lower))
    upper = np.zeros((d, d))
    upper[np.triu_indices(d, 1)] = parameters[d * (d + 1) // 2 :]
    return lower @ lower.T + upper - upper.T


def _parameters_of_gain(gain: np.ndarray) -> np.ndarray:
    """The inverse of :func:`_gain_from_parameters`."""
    d = gain.shape[0]
    lower = np.linalg.cholesky(0.5 * (gain + gain.T))
    lower[np.diag_indices(d)] = np.log(np.diag(lower))
    skew = 0.5 * (gain - gain.T)
    return np.concatenate([lower[np.tril_indices(d)], skew[np.triu_indices(d, 1)]])


def _polish_gain(
    model: DiffeomorphicDS, arrays: list[np.ndarray], step: float, evaluations: int
) -> DiffeomorphicDS:
    """Nelder-Mead on all d^2 parameters of the latent gain (:func:`_gain_from_parameters`),
    ``phi`` fixed, from ``model``'s gain, on the selection error; the better of the two."""
    from scipy.optimize import minimize

    d = model.dimension
    extent = model.metadata["extent"]

    def error(parameters: np.ndarray) -> float:
        gain = _gain_from_parameters(parameters, d)
        return _selection_error(dataclasses.replace(model, latent_gain=gain), arrays, step)

    start = _parameters_of_gain(model.latent_gain)
    simplex = np.vstack([start, start + 0.2 * np.eye(start.size)])
    before = error(start)
    result = minimize(
        error,
        start,
        method="Nelder-Mead",
        options={"maxfev": evaluations, "initial_simplex": simplex},
    )
    after = min(float(result.fun), before)
    metadata = {
        **model.metadata,
        "gain_polish": {
            "evaluations": int(result.nfev),
            "error_before": before / extent,
            "error_after": after / extent,
        },
    }
    if after >= before:
        return dataclasses.replace(model, metadata=metadata)
    gain = _gain_from_parameters(result.x, d)
    return dataclasses.replace(model, latent_gain=gain, metadata=metadata)


def _selection_error(
    model: DiffeomorphicDS, arrays: list[np.ndarray], step: float, every: int = 5
) -> float:
    """A cheaper mean nearest-point error [m] (:func:`rwoa.ds.demos.nearest_point_error`)
    for choosing among candidates: the reproductions of ``arrays`` (each (T_i, d)) all
    integrated at once with RK4 at ``step`` [s] for 1.5 times the longest duration at the
    data's step (``step`` four times it: 0.375 times its samples), and the distances
    taken from every ``every``-th demonstration sample (the fit's time went to 90 % into
    this selection before: 18 candidates at twice the step, all samples)."""
    starts = np.stack([a[0] for a in arrays])  # (n, d)
    paths = rollout(model, starts, step, int(np.ceil(0.375 * max(len(a) for a in arrays))))
    errors = [
        np.linalg.norm(a[::every, None, :] - path[None, :, :], axis=-1).min(axis=1).mean()
        for a, path in zip(arrays, paths, strict=True)
    ]
    return float(np.mean(errors))


class MatchSettings(NamedTuple):
    """The greedy matching's settings (see :func:`fit_diffeomorphic`)."""

    max_layers: int
    stages: int
    samples: int
    step_fraction: float
    safety: float
    tolerance: float  # normalized units
    homotopy: str


def _rotation_plane(points: np.ndarray) -> np.ndarray:
    """An orthonormal basis (2, d) of the plane of ``points`` (N, d) through 0: their two
    principal directions (d >= 2)."""
    _, _, directions = np.linalg.svd(points, full_matrices=False)  # (min(N, d), d)
    return directions[:2]


def homotopy_goals(
    points: np.ndarray, targets: np.ndarray, fraction: float, kind: str
) -> np.ndarray:
    """Goals (N, d) a ``fraction`` in [0, 1] of the way from ``points`` (N, d, a curve
    ending near 0, in order) to their ``targets`` (N, d, on the ray of ``points[0]``).

    ``"linear"``: ``points + fraction (targets - points)``. ``"polar"``: in the curve's
    plane (its two principal directions) the angle about 0, unwrapped along the curve, and
    the distance to 0 are interpolated (the part out of the plane linearly), so a curve
    that winds about the target is unwound like a spring instead of folded across it.
    """
    if kind == "linear" or points.shape[1] < 2:
        return points + fraction * (targets - points)
    basis = _rotation_plane(points)  # (2, d)
    planar, planar_targets = points @ basis.T, targets @ basis.T  # (N, 2)
    rest = points - planar @ basis  # (N, d): out of the plane
    rest_targets = targets - planar_targets @ basis
    angles = np.unwrap(np.arctan2(planar[:, 1], planar[:, 0]))  # (N,)
    # the targets lie on the start's ray: their angle is the start's, unwrapped
    angle = angles + fraction * (angles[0] - angles)
    radii = np.linalg.norm(planar, axis=1)
    radius = radii + fraction * (np.linalg.norm(planar_targets, axis=1) - radii)
    in_plane = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1) @ basis
    return in_plane + rest + fraction * (rest_targets - rest)


def _match_in_stages(
    mean: np.ndarray, chord: bool, settings: MatchSettings, widths: np.ndarray
) -> tuple[Layers, np.ndarray, np.ndarray]:
    """Match ``mean`` (T, d) to its straight segment through ``settings.stages`` goals:
    returns the layers, the matched samples (N, d) and their targets (N, d)."""
    points, targets = _straight_targets(mean, settings.samples, chord)
    parts, current = [], points
    for stage in range(1, settings.stages + 1):
        goal = homotopy_goals(points, targets, stage / settings.stages, settings.homotopy)
        part = _match(
            current,
            goal,
            settings.max_layers // settings.stages,
            settings.tolerance,
            settings.step_fraction,
            settings.safety,
            widths,
        )
        parts.append(part)
        current = part.matched
    layers = Layers(
        np.concatenate([part.centers for part in parts]),
        np.concatenate([part.displacements for part in parts]),
        np.concatenate([part.widths for part in parts]),
        current,
    )
    return layers, points, targets


__all__ = [
    "AVERAGES",
    "HOMOTOPIES",
    "TARGETS",
    "arc_length_left",
    "fit_diffeomorphic",
    "homotopy_goals",
    "mean_demonstration",
]
