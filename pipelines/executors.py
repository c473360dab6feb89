"""Where the per-recording tasks of the simulate and features stages run.

Three executors, chosen with ``--executor``:

- ``local`` (default): a process pool on this machine, ``--jobs`` workers (1: in-process).
- ``dask``: an existing Dask distributed scheduler, ``--address tcp://HOST:PORT``. The
  workers must see the output directory at the same path (a shared file system), because
  each task writes its own file atomically.
- ``dask-local``: a Dask LocalCluster of ``--jobs`` single-threaded worker processes,
  started for the run and closed after it.

Every task is a pure function of its arguments and the stages sort what the tasks return,
so the files a stage writes are byte-identical whichever executor ran it.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, Literal

from gearcm.pipelines.errors import ConfigError, DataError

__all__ = ["EXECUTORS", "WORKER_ENVIRON", "ExecutorSpec", "TaskPool", "open_pool"]

EXECUTORS = ("local", "dask", "dask-local")

#: Dask config for the workers gearcm starts. Dask's nanny spawns workers with
#: MALLOC_TRIM_THRESHOLD_=65536, which also pins glibc's mmap threshold at 128 KiB: every
#: array of the features' FFTs is then mapped, zeroed and unmapped anew, and the features
#: stage ran 1.7x slower per worker than in the local pool (bench/fleet.py). A 64 MiB
#: threshold keeps those arrays on the heap. Workers of a cluster started elsewhere need
#: the same variable in their environment (docs/scaling.md).
WORKER_ENVIRON = {"distributed.nanny.pre-spawn-environ.MALLOC_MMAP_THRESHOLD_": 1 << 26}


@dataclass(frozen=True)
class ExecutorSpec:
    """kind: one of :data:`EXECUTORS`; workers: processes for ``local`` and ``dask-local``
    (None: every core); address: the scheduler of ``dask``."""

    kind: Literal["local", "dask", "dask-local"] = "local"
    workers: int | None = None
    address: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in EXECUTORS:
            raise ConfigError(f"--executor: expected one of {', '.join(EXECUTORS)}, got {self.kind!r}")
        if self.kind == "dask" and not self.address:
            raise ConfigError("--executor dask needs --address tcp://HOST:PORT (or use --executor dask-local)")
        if self.kind != "dask" and self.address:
            raise ConfigError(f"--address is only used with --executor dask, not {self.kind!r}")
        if self.workers is not None and self.workers < 1:
            raise ConfigError(f"--jobs: expected at least 1 worker, got {self.workers}")


class TaskPool:
    """Runs a batch of independent tasks and reports each as it completes."""

    def __init__(self, spec: ExecutorSpec, executor: Executor | None = None):
        self.spec = spec
        self._executor = executor  # a shared Dask executor; None: a process pool per batch

    def run(
        self,
        function: Callable[..., Any],
        tasks: Sequence[tuple],
        *,
        names: Sequence[str],
        progress: Callable[[int, int, str], None] | None = None,
    ) -> list[Any]:
        """``function(*task)`` for every task; the results in completion order."""
        if self._executor is not None:
            return self._gather(self._executor, function, tasks, names, progress)
        workers = max(1, min(self.spec.workers or os.cpu_count() or 1, len(tasks)))
        if workers == 1:
            results = []
            for i, (task, name) in enumerate(zip(tasks, names, strict=True), 1):
                results.append(function(*task))
                if progress:
                    progress(i, len(tasks), name)
            return results
        with ProcessPoolExecutor(max_workers=workers) as pool:
            return self._gather(pool, function, tasks, names, progress)

    @staticmethod
    def _gather(executor, function, tasks, names, progress) -> list[Any]:
        futures = {executor.submit(function, *task): name for task, name in zip(tasks, names, strict=True)}
        results = []
        try:
            for i, future in enumerate(as_completed(futures), 1):
                results.append(future.result())
                if progress:
                    progress(i, len(tasks), futures[future])
        except BaseException:
            for future in futures:
                future.cancel()
            raise
        return results


@contextlib.contextmanager
def open_pool(spec: ExecutorSpec) -> Iterator[TaskPool]:
    """A :class:`TaskPool` for ``spec``; a Dask client (and a LocalCluster for
    ``dask-local``) lives as long as the context."""
    if spec.kind == "local":
        yield TaskPool(spec)
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - distributed is a declared dependency
        raise ConfigError("--executor dask needs the 'distributed' package (pip install distributed)") from None
    with contextlib.ExitStack() as stack:
        if spec.kind == "dask-local":
            import dask

            with dask.config.set(WORKER_ENVIRON):
                cluster = stack.enter_context(
                    LocalCluster(
                        n_workers=spec.workers or os.cpu_count() or 1,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=None,
                    )
                )
            client = stack.enter_context(Client(cluster))
        else:
            try:
                client = stack.enter_context(Client(spec.address, timeout="5s"))
            except (OSError, TimeoutError) as error:
                raise DataError(f"--address {spec.address}: cannot reach a Dask scheduler ({error})") from None
        yield TaskPool(spec, client.get_executor())
