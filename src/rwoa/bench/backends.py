"""Where the suite's work runs: local processes (default) or a Ray cluster.

A :class:`Backend` maps ``work(context, task)`` over tasks, where ``context = setup()``
is built once per worker (the suite loads the robot there) and both are picklable,
importable functions. Results come back in task order whatever order the workers finish
in, so the output never depends on the backend or on scheduling.

- :class:`LocalBackend`: a ``concurrent.futures.ProcessPoolExecutor`` with the
  ``spawn`` start method (``forkserver`` also accepted; ``fork`` is refused: MuJoCo and
  Pinocchio state must not be inherited from a parent). ``workers=1`` runs in this
  process, without a pool.
- :class:`RayBackend`: one Ray actor per worker (``ray.util.ActorPool``). It connects to
  ``address`` or ``$RAY_ADDRESS`` when given, else starts a local instance with
  ``num_cpus=workers`` and no dashboard, and shuts down only an instance it started.
  Ray is an optional dependency (``pip install rwoa[ray]``), imported only here and
  only when this backend runs. Every node needs rwoa installed.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, TypeVar, runtime_checkable

from tqdm import tqdm

from rwoa.errors import InvalidInput, RwoaError

Task = TypeVar("Task")
Result = TypeVar("Result")

BACKENDS = ("local", "ray")


def default_workers() -> int:
    """The CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _check_workers(workers: int | None) -> int | None:
    if workers is None:
        return None
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise InvalidInput("workers", workers, "an integer >= 1 (or None: all CPUs)")
    return int(workers)


@runtime_checkable
class Backend(Protocol):
    """Runs ``work(setup(), task)`` for every task; results in task order."""

    @property
    def name(self) -> str:
        """Backend name for reports ("local", "ray")."""
        ...

    def map(
        self,
        setup: Callable[[], Any],
        work: Callable[[Any, Task], Result],
        tasks: Sequence[Task],
        *,
        progress: bool = False,
        description: str = "",
    ) -> list[Result]: ...


# --- local processes -----------------------------------------------------------------
# The worker's context lives in this module of the *worker* process: set once by the
# pool's initializer, read by each task. The parent process never sets it.
_worker_context: Any = None


def _initialize_worker(setup: Callable[[], Any]) -> None:
    global _worker_context
    _worker_context = setup()


def _run_in_worker(work: Callable[[Any, Any], Any], index: int, task: Any) -> tuple[int, Any]:
    return index, work(_worker_context, task)


@dataclass(frozen=True)
class LocalBackend:
    """Local worker processes (see the module notes).

    Attributes:
        workers: Number of processes (None: every CPU this process may use).
        start_method: ``"spawn"`` (default) or ``"forkserver"``.
    """

    workers: int | None = None
    start_method: str = "spawn"
    name: ClassVar[str] = "local"

    def __post_init__(self) -> None:
        object.__setattr__(self, "workers", _check_workers(self.workers))
        if self.start_method not in ("spawn", "forkserver"):
            raise InvalidInput("start_method", self.start_method, "'spawn' or 'forkserver'")

    def map(
        self,
        setup: Callable[[], Any],
        work: Callable[[Any, Task], Result],
        tasks: Sequence[Task],
        *,
        progress: bool = False,
        description: str = "",
    ) -> list[Result]:
        tasks = list(tasks)
        results: list[Any] = [None] * len(tasks)
        workers = min(self.workers or default_workers(), max(1, len(tasks)))
        bar = tqdm(total=len(tasks), desc=description or None, disable=not progress, unit="run")
        try:
            if workers == 1:
                context = setup()
                for index, task in enumerate(tasks):
                    results[index] = work(context, task)
                    bar.update()
                return results
            context = multiprocessing.get_context(self.start_method)
            with ProcessPoolExecutor(
                max_workers=workers,
                mp_context=context,
                initializer=_initialize_worker,
                initargs=(setup,),
            ) as pool:
                futures = [pool.submit(_run_in_worker, work, i, t) for i, t in enumerate(tasks)]
                try:
                    for future in as_completed(futures):
                        index, result = future.result()  # re-raises a worker's exception
                        results[index] = result
                        bar.update()
                except BaseException:
                    pool.shutdown(wait=True, cancel_futures=True)
                    raise
            return results
        finally:
            bar.close()


# --- Ray ---------------------------------------------------------------------------------
def import_ray() -> Any:
    """The ``ray`` module, or :class:`RwoaError` saying how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise RwoaError(
            "the 'ray' backend needs Ray: pip install 'rwoa[ray]' (or pip install 'ray>=2.9')"
        ) from exc
    return ray


class _RayWorker:
    """Body of the Ray actor: the context is built once, in the actor's process."""

    def __init__(self, setup: Callable[[], Any]):
        self.context = setup()

    def run(self, work: Callable[[Any, Any], Any], index: int, task: Any) -> tuple[int, Any]:
        return index, work(self.context, task)


@dataclass(frozen=True)
class RayBackend:
    """A Ray cluster (see the module notes).

    Attributes:
        workers: Number of actors, one CPU each (None: the cluster's CPUs); also the
            ``num_cpus`` of a local instance it starts.
        address: Cluster address (None: ``$RAY_ADDRESS`` if set, else a local instance).
    """

    workers: int | None = None
    address: str | None = None
    name: ClassVar[str] = "ray"

    def __post_init__(self) -> None:
        object.__setattr__(self, "workers", _check_workers(self.workers))

    def map(
        self,
        setup: Callable[[], Any],
        work: Callable[[Any, Task], Result],
        tasks: Sequence[Task],
        *,
        progress: bool = False,
        description: str = "",
    ) -> list[Result]:
        ray = import_ray()
        from ray.util import ActorPool

        tasks = list(tasks)
        results: list[Any] = [None] * len(tasks)
        if not tasks:
            return results
        started = False
        if not ray.is_initialized():
            address = self.address or os.environ.get("RAY_ADDRESS")
            if address:
                ray.init(address=address, logging_level=logging.WARNING)
            else:
                ray.init(
                    num_cpus=self.workers or default_workers(),
                    include_dashboard=False,
                    logging_level=logging.WARNING,
                )
            started = True
        actors = []
        bar = tqdm(total=len(tasks), desc=description or None, disable=not progress, unit="run")
        try:
            count = self.workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
            actor = ray.remote(num_cpus=1)(_RayWorker)
            actors = [actor.remote(setup) for _ in range(min(count, len(tasks)))]
            pool = ActorPool(actors)

            def submit(worker: Any, item: tuple[int, Any]) -> Any:
                return worker.run.remote(work, *item)

            for index, result in pool.map_unordered(submit, list(enumerate(tasks))):
                results[index] = result
                bar.update()
            return results
        finally:
            bar.close()
            for a in actors:
                ray.kill(a)
            if started:
                ray.shutdown()


def make_backend(name: str, workers: int | None = None, **options: Any) -> Backend:
    """``"local"`` -> :class:`LocalBackend`, ``"ray"`` -> :class:`RayBackend`."""
    if name == "local":
        return LocalBackend(workers, **options)
    if name == "ray":
        return RayBackend(workers, **options)
    raise InvalidInput("backend", name, f"one of {list(BACKENDS)}")


__all__ = [
    "BACKENDS",
    "Backend",
    "LocalBackend",
    "RayBackend",
    "default_workers",
    "import_ray",
    "make_backend",
]
