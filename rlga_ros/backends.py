"""Where independent learning runs execute: a local process pool or Ray, behind one ``submit(fn, job)``.

Why one module: ``rlga seeds``, ``rlga experiment``, ``rlga compare``, ``rlga baseline-dqn`` and ``rlga
search`` all fan out the same kind of job (one seed of one variant: seconds to minutes of CPU, a small
JSON row back). Each used to own a ``ProcessPoolExecutor``; with a backend object they also run on Ray —
``--backend ray --address ADDR`` for an existing cluster (its workers must have rlga_ros installed, the
same version), or a private local Ray instance with ``--jobs`` CPUs when no address is given.

Both backends return ``concurrent.futures.Future`` objects, so callers use ``as_completed``/``wait`` and
keep their own order and caching; a run's result does not depend on where it ran (every run seeds its
own generators from its job).
"""

from __future__ import annotations

from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any, Callable

from .core.errors import UsageError

BACKENDS = ("local", "ray")

__all__ = ["BACKENDS", "LocalBackend", "RayBackend", "add_arguments", "from_args", "make_backend"]


class LocalBackend:
    """``jobs`` worker processes on this machine."""

    name = "local"

    def __init__(self, jobs: int):
        if jobs < 1:
            raise UsageError(f"--jobs: must be at least 1, got {jobs}")
        self.workers = jobs
        self._ex = ProcessPoolExecutor(jobs)

    def submit(self, fn: Callable[[Any], Any], job: Any) -> Future:
        return self._ex.submit(fn, job)

    def close(self) -> None:
        self._ex.shutdown(cancel_futures=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class RayBackend:
    """Ray tasks of one CPU each; ``ObjectRef.future()`` gives the same Future interface as the pool."""

    name = "ray"

    def __init__(self, jobs: int, address: str | None = None):
        try:
            import ray
        except ImportError as e:
            raise UsageError(
                "--backend ray needs Ray: bash scripts/setup_venv.sh experiments (or pip install -e '.[experiments]')"
            ) from e
        if jobs < 1:
            raise UsageError(f"--jobs: must be at least 1, got {jobs}")
        self._ray = ray
        self._own = not ray.is_initialized()
        if self._own:
            try:
                if address:
                    ray.init(address=address, log_to_driver=False)
                else:
                    ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False)
            except ConnectionError as e:
                raise UsageError(f"--address {address}: no Ray cluster reachable ({e})") from e
        self.address = address
        self.workers = max(1, int(ray.cluster_resources().get("CPU", jobs)))
        self._remote: dict[Callable, Any] = {}

    def submit(self, fn: Callable[[Any], Any], job: Any) -> Future:
        r = self._remote.get(fn)
        if r is None:
            r = self._remote[fn] = self._ray.remote(num_cpus=1)(fn)
        return r.remote(job).future()

    def close(self) -> None:
        if self._own:
            self._ray.shutdown()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def make_backend(name: str, jobs: int, address: str | None = None):
    """The backend named on the command line (``--backend``, ``--jobs``, ``--address``)."""
    if name == "local":
        if address:
            raise UsageError("--address: only with --backend ray")
        return LocalBackend(jobs)
    if name == "ray":
        return RayBackend(jobs, address)
    raise UsageError(f"--backend: must be one of {', '.join(BACKENDS)}, got {name!r}")


def from_args(args) -> tuple[str, str | None]:
    """(``--backend``, ``--address``) of a command's arguments; a script's Namespace may lack them (local)."""
    return getattr(args, "backend", "local"), getattr(args, "address", None)


def add_arguments(sp) -> None:
    """``--backend`` and ``--address`` (``--jobs`` stays with each command: its default differs)."""
    sp.add_argument(
        "--backend",
        default="local",
        choices=BACKENDS,
        help="local: a process pool of --jobs processes; ray: Ray tasks (default: %(default)s)",
    )
    sp.add_argument(
        "--address",
        default=None,
        help="--backend ray: address of an existing Ray cluster "
        "(ray.init(address=...)); default: a private local instance with --jobs CPUs",
    )
