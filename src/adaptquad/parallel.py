"""One executor abstraction for independent, pure tasks: serial, process pool or Dask.

An executor runs ``fn(task)`` for each task and yields ``(index, result)`` pairs as each task
completes (not in submission order), so the caller can save every result at once::

    with make_executor(workers=4) as ex:
        for i, res in ex.map_unordered(fn, tasks):
            save(i, res)

``fn`` and the tasks must be picklable (top-level functions / classes) for the process and
Dask executors, and importable in the workers (Dask workers need adaptquad installed). Workers
are started with "forkserver" (else "spawn"), never "fork", so a script using
:class:`ProcessExecutor` needs the usual ``if __name__ == "__main__":`` guard. Tasks must be
pure: the results never depend on the executor.

Closing: executors are context managers. Leaving the ``with`` block (normally, on an error or
on ``KeyboardInterrupt``) cancels outstanding tasks and shuts the pool down; the process pool
terminates its worker processes so none is left orphaned. Abandoning a ``map_unordered``
iterator early (``break``, exception in the caller's loop, ``close()``) also cancels the tasks
not yet finished.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import traceback
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from functools import partial
from typing import Any

from .errors import ConfigError

__all__ = [
    "Executor",
    "SerialExecutor",
    "ProcessExecutor",
    "DaskExecutor",
    "make_executor",
    "numba_threads_per_worker",
]


def numba_threads_per_worker(workers: int) -> int:
    """Numba threads each of ``workers`` processes should use: ``max(1, cpu_count // workers)``."""
    return max(1, (os.cpu_count() or 1) // max(1, workers))


def _worker_init(n_threads: int) -> None:
    """Process-pool initializer: limit numba threads, leave Ctrl-C to the parent process."""
    os.environ["NUMBA_NUM_THREADS"] = str(n_threads)
    import sys

    numba = sys.modules.get("numba")
    if numba is not None:  # already imported (e.g. by a package __init__): lower it at run time
        numba.set_num_threads(min(n_threads, numba.config.NUMBA_NUM_THREADS))
    # The parent handles KeyboardInterrupt and terminates the workers.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@dataclass
class _TaskFailure:
    """An exception of a worker that cannot cross a process boundary (returned, not raised)."""

    kind: str
    message: str
    traceback: str
    config: tuple | None  # (field, value, allowed) of a ConfigError


def _run_task(fn: Callable[[Any], Any], task: Any) -> Any:
    """Run ``fn(task)`` in a worker; return unpicklable exceptions as a :class:`_TaskFailure`.

    (``ConfigError`` has a 3-argument constructor, so the default exception pickling fails.)
    """
    try:
        return fn(task)
    except Exception as exc:
        try:
            pickle.loads(pickle.dumps(exc))
        except Exception:
            config = None
            if isinstance(exc, ConfigError):
                try:
                    config = pickle.loads(pickle.dumps((exc.field, exc.value, exc.allowed)))
                except Exception:
                    config = (exc.field, repr(exc.value), exc.allowed)
            return _TaskFailure(type(exc).__name__, str(exc), traceback.format_exc(), config)
        raise


def _unwrap(result: Any) -> Any:
    if isinstance(result, _TaskFailure):
        if result.config is not None:
            raise ConfigError(*result.config)
        raise RuntimeError(
            f"task failed in a worker: {result.kind}: {result.message}\n{result.traceback}"
        )
    return result


class Executor:
    """Base class: a context manager with :meth:`map_unordered` and :meth:`close`."""

    def map_unordered(
        self, fn: Callable[[Any], Any], tasks: Iterable[Any]
    ) -> Iterator[tuple[int, Any]]:
        """Run ``fn(task)`` for every task; yield ``(index, result)`` as each completes.

        An exception raised by a task is re-raised in the caller (remaining tasks are cancelled).
        """
        raise NotImplementedError

    def close(self) -> None:
        """Release the executor's resources (idempotent)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SerialExecutor(Executor):
    """Run the tasks one after the other in this process, in order."""

    def map_unordered(
        self, fn: Callable[[Any], Any], tasks: Iterable[Any]
    ) -> Iterator[tuple[int, Any]]:
        for i, task in enumerate(tasks):
            yield i, fn(task)

    def __repr__(self) -> str:
        return "SerialExecutor()"


def _mp_context() -> multiprocessing.context.BaseContext:
    # Never "fork": numba's threading layer does not survive a fork.
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


class ProcessExecutor(Executor):
    """Run the tasks in a pool of ``workers`` processes (forkserver, else spawn).

    Each worker sets ``NUMBA_NUM_THREADS = max(1, cpu_count // workers)`` before numba is
    imported in it, and ignores SIGINT (the parent handles Ctrl-C and terminates the workers).
    The pool is created on first use and reused until :meth:`close`.
    """

    def __init__(self, workers: int):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ConfigError("workers", workers, "must be an integer >= 1")
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None

    def __repr__(self) -> str:
        return f"ProcessExecutor(workers={self.workers})"

    def _get_pool(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=_mp_context(),
                initializer=_worker_init,
                initargs=(numba_threads_per_worker(self.workers),),
            )
        return self._pool

    def map_unordered(
        self, fn: Callable[[Any], Any], tasks: Iterable[Any]
    ) -> Iterator[tuple[int, Any]]:
        pool = self._get_pool()
        run = partial(_run_task, fn)
        futures: dict[Future, int] = {pool.submit(run, t): i for i, t in enumerate(tasks)}
        pending = set(futures)
        finished = False
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in sorted(done, key=futures.__getitem__):
                    yield futures[fut], _unwrap(fut.result())
            finished = True
        finally:
            if not finished:  # error, interrupt or abandoned iterator: stop everything now
                for fut in pending:
                    fut.cancel()
                self._terminate()

    def _terminate(self) -> None:
        """Cancel queued tasks, kill the worker processes and forget the pool."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        procs = list(getattr(pool, "_processes", {}).values())  # no public API before 3.14
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=5)
            if p.is_alive():
                p.kill()
                p.join(timeout=5)

    def close(self) -> None:
        pool, self._pool = self._pool, None
        if pool is not None:
            try:
                pool.shutdown(wait=True, cancel_futures=True)
            except BaseException:
                self._pool = pool
                self._terminate()
                raise

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is not None:
            self._terminate()
        else:
            self.close()


class DaskExecutor(Executor):
    """Run the tasks on a Dask cluster with ``client.submit`` + ``distributed.as_completed``.

    Parameters
    ----------
    address : str, optional
        Scheduler address (``"tcp://host:8786"``); a client is connected and closed on exit.
    client : distributed.Client, optional
        An existing client, used as is and not closed. With neither, a local cluster is
        started (``distributed.Client()``) and closed on exit.
    """

    def __init__(self, address: str | None = None, client: Any = None):
        if address is not None and client is not None:
            raise ConfigError("dask", address, "give a scheduler address or a client, not both")
        distributed = _import_distributed()
        if client is None:
            self._client = distributed.Client(address) if address else distributed.Client()
            self._owns_client = True
        else:
            self._client = client
            self._owns_client = False
        self.address = address

    @property
    def client(self) -> Any:
        return self._client

    def __repr__(self) -> str:
        return f"DaskExecutor(address={self.address!r})"

    def map_unordered(
        self, fn: Callable[[Any], Any], tasks: Iterable[Any]
    ) -> Iterator[tuple[int, Any]]:
        distributed = _import_distributed()
        client = self._client
        run = partial(_run_task, fn)
        futures = [client.submit(run, t, pure=False) for t in tasks]
        index = {f.key: i for i, f in enumerate(futures)}
        finished = False
        try:
            for fut in distributed.as_completed(futures):
                yield index[fut.key], _unwrap(fut.result())
            finished = True
        finally:
            if not finished:
                client.cancel(futures)

    def close(self) -> None:
        client, self._client = self._client, None
        if client is not None and self._owns_client:
            cluster = getattr(client, "cluster", None)
            client.close()
            if cluster is not None and self.address is None:
                cluster.close()


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise ConfigError(
            "dask", "distributed", "not installed: pip install 'adaptquad[dask]'"
        ) from None
    return distributed


def make_executor(workers: int | None = None, dask: str | None = None) -> Executor:
    """Pick an executor.

    ``workers`` in (None, 0, 1) and no ``dask`` -> :class:`SerialExecutor`; ``workers > 1`` ->
    :class:`ProcessExecutor`; a Dask scheduler address -> :class:`DaskExecutor` (``workers``
    must then be None, 0 or 1: the cluster decides its own parallelism).
    """
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 0
    ):
        raise ConfigError("workers", workers, "must be an integer >= 0")
    if dask is not None:
        if not isinstance(dask, str) or not dask:
            raise ConfigError("dask", dask, "must be a scheduler address such as tcp://host:8786")
        if workers not in (None, 0, 1):
            raise ConfigError("workers", workers, "cannot be combined with a Dask scheduler")
        return DaskExecutor(address=dask)
    if workers in (None, 0, 1):
        return SerialExecutor()
    return ProcessExecutor(workers)
