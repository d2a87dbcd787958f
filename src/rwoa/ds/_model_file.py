"""The ``.npz`` file of a learned DS: arrays, a ``learner`` name, a ``format_version``
and JSON ``metadata`` (no pickles). Shared by every learner's ``save`` / ``load``."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rwoa.errors import InvalidInput


def write_model(
    path: str | Path,
    learner: str,
    version: int,
    arrays: Mapping[str, Any],
    metadata: Mapping[str, Any],
) -> Path:
    """Write ``arrays`` to ``path`` (``.npz`` appended if missing); returns the path."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    entries: dict[str, Any] = {name: np.asarray(value) for name, value in arrays.items()}
    entries.update(
        learner=np.array(learner),
        format_version=np.array(version),
        metadata=np.array(json.dumps(dict(metadata))),
    )
    np.savez(path, **entries)
    return path


def read_model(
    path: str | Path,
    learner: str,
    version: int | tuple[int, ...],
    required: tuple[str, ...],
    legacy: bool = False,
    optional: tuple[str, ...] = (),
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The ``required`` arrays, those of ``optional`` the file has, and the metadata of a
    file written by :func:`write_model`.

    ``version``: the format version accepted, or a tuple of them. ``legacy``: accept a file
    without a ``learner`` entry (written before it existed).
    """
    versions = (version,) if isinstance(version, int) else tuple(version)
    try:
        archive = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise InvalidInput("path", str(path), f"a readable .npz ({learner} model)") from exc
    with archive:
        if "learner" in archive.files and str(archive["learner"]) != learner:
            raise InvalidInput("learner", str(archive["learner"]), learner)
        names = ("format_version", "metadata", *required) + (() if legacy else ("learner",))
        missing = [name for name in names if name not in archive.files]
        if missing:
            raise InvalidInput("path", str(path), f"a {learner} model file; missing {missing}")
        found = int(archive["format_version"])
        if found not in versions:
            raise InvalidInput("format_version", found, " or ".join(map(str, versions)))
        present = (*required, *(name for name in optional if name in archive.files))
        arrays: dict[str, Any] = {name: archive[name] for name in present}
        return arrays, json.loads(str(archive["metadata"]))
