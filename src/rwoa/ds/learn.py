"""One entry for every DS learner: :func:`fit_ds` and :func:`load_ds`.

Learners (``docs/ds-learning.md`` compares them on LASA):

- ``"diffeomorphic"`` (the default): a straight-line flow seen through a learned
  diffeomorphism (:mod:`rwoa.ds.diffeo`, :func:`rwoa.ds.diffeo_fit.fit_diffeomorphic`);
- ``"seds"``: SEDS (:mod:`rwoa.ds.seds`, :func:`rwoa.ds.seds_fit.fit_seds`).

Both are globally asymptotically stable by construction. A model file (``.npz``) names
its learner in its ``learner`` entry; files written before that entry existed are SEDS.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rwoa.ds.diffeo import LEARNER as DIFFEOMORPHIC
from rwoa.ds.diffeo import DiffeomorphicDS
from rwoa.ds.diffeo_fit import fit_diffeomorphic
from rwoa.ds.seds import SEDS
from rwoa.ds.seds_fit import fit_seds
from rwoa.errors import InvalidInput

LearnedDS = DiffeomorphicDS | SEDS
METHODS = (DIFFEOMORPHIC, "seds")
DEFAULT_METHOD = DIFFEOMORPHIC
SEDS_DEFAULT_COMPONENTS = 6

_FITS: dict[str, Callable[..., LearnedDS]] = {DIFFEOMORPHIC: fit_diffeomorphic, "seds": fit_seds}
_MODELS: dict[str, type[DiffeomorphicDS] | type[SEDS]] = {
    DIFFEOMORPHIC: DiffeomorphicDS,
    "seds": SEDS,
}


def fit_ds(
    trajectories: Sequence[np.ndarray],
    dt: float,
    method: str = DEFAULT_METHOD,
    **options: Any,
) -> LearnedDS:
    """Learn a globally stable DS from demonstrations (T_i, d) [m] sampled every ``dt`` [s].

    ``options`` go to the learner's fit: :func:`rwoa.ds.diffeo_fit.fit_diffeomorphic`
    or :func:`rwoa.ds.seds_fit.fit_seds` (whose ``n_components`` defaults to 6 here).
    """
    if method not in _FITS:
        raise InvalidInput("method", method, f"one of {METHODS}")
    fit = _FITS[method]
    accepted = set(inspect.signature(fit).parameters) - {"trajectories", "dt"}
    unknown = sorted(set(options) - accepted)
    if unknown:
        raise InvalidInput("options", unknown, f"options of {method}: {sorted(accepted)}")
    if method == "seds":
        options.setdefault("n_components", SEDS_DEFAULT_COMPONENTS)
    return fit(trajectories, dt, **options)


def learner_of(path: str | Path) -> str:
    """The learner that wrote the model file ``path`` (``"seds"`` for files without one)."""
    try:
        archive = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise InvalidInput("path", str(path), "a readable .npz model file") from exc
    with archive:
        learner = str(archive["learner"]) if "learner" in archive.files else "seds"
    if learner not in _MODELS:
        raise InvalidInput("learner", learner, f"one of {METHODS}")
    return learner


def load_ds(path: str | Path) -> LearnedDS:
    """Read a model file written by any learner's ``save`` (the file names its learner)."""
    return _MODELS[learner_of(path)].load(path)


__all__ = ["DEFAULT_METHOD", "METHODS", "LearnedDS", "fit_ds", "learner_of", "load_ds"]
