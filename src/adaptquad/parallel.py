"""One executor abstraction for independent, pure tasks: serial, process pool or Dask.

An executor runs ``fn(task)`` for each task and yields ``(index, result)`` pairs as each task
completes (not in submission order), so the caller can save every result at once::

    with make_executor(workers=4) as ex:
        for i, res in ex.map_unordered(fn, tasks):
            save(i, res)

``fn`` and the tasks must be picklable (top-level functions / classes) for the process and
Dask executors, and importable in the workers (Dask workers need adaptquad installed). Tasks
must be pure: the results never depend on the executor.

Start method and the main module: workers are started with "forkserver" (else "spawn"), not
"fork" (numba's OpenMP threads do not survive a fork). Such workers normally import the caller's
main module, which fails for a script without an ``if __name__ == "__main__":`` guard (the
workers would run it again) and for code read from standard input. When neither ``fn`` nor any
task refers to an object defined in ``__main__`` (adaptquad's own objective and tasks never do),
the workers are started without importing it, so scripts without the guard, standard input and
notebooks all work. When a task does refer to ``__main__`` (an objective class defined in the
script), the workers are forked where that is safe (Linux, this process has no other thread and
numba's threading layer has not started: nothing has been simulated in it yet), so they have
``__main__`` without importing it; otherwise they import it, which needs the guard, and if they
cannot start :class:`~adaptquad.errors.WorkerStartError` says what to do in one sentence.

Workers die with their parent: each watches the parent process (a pidfd on Linux, else polling)
and exits when it ends, even on SIGKILL, and a worker started directly by the parent also has
``PR_SET_PDEATHSIG``. With the workers gone the forkserver and the resource tracker exit too.
A pool never starts more workers than it has tasks.

Closing: executors are context managers. Leaving the ``with`` block (normally, on an error or
on ``KeyboardInterrupt``) cancels outstanding tasks and shuts the pool down; the process pool
terminates its worker processes so none is left orphaned (a Ctrl-C or SIGTERM while workers
are being started is held back until each started worker is in the pool's table). Abandoning a
``map_unordered`` iterator early (``break``, exception in the caller's loop, ``close()``) also
cancels the tasks not yet finished.
"""

from __future__ import annotations

import contextlib
import io
import multiprocessing
import os
import pickle
import signal
import sys
import threading
import traceback
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from functools import partial
from typing import Any

from .errors import ConfigError, WorkerStartError

__all__ = [
    "Executor",
    "SerialExecutor",
    "ProcessExecutor",
    "DaskExecutor",
    "make_executor",
    "numba_threads_per_worker",
]


def numba_threads_per_worker(workers: int) -> int:
    """Numba threads each of ``workers`` processes should use: ``max(1, cpu_count // workers)``.

    The share of the machine's cores that keeps ``workers`` processes from oversubscribing it
    (each runs the flight kernel on its numba threads).

    Parameters
    ----------
    workers : int
        Worker processes (values below 1 count as 1).

    Returns
    -------
    int
        Threads per worker, >= 1.

    Examples
    --------
    >>> import os
    >>> from adaptquad.parallel import numba_threads_per_worker
    >>> numba_threads_per_worker(1) == (os.cpu_count() or 1)
    True
    >>> numba_threads_per_worker(1000 * (os.cpu_count() or 1))
    1
    """
    return max(1, (os.cpu_count() or 1) // max(1, workers))


def _worker_init(n_threads: int, parent_pid: int | None = None) -> None:
    """Process-pool initializer: die with the parent, limit numba threads, leave Ctrl-C to the
    parent process, keep warnings off the terminal (statuses carry what happened)."""
    if parent_pid is not None:
        watch_parent(parent_pid)
    os.environ["NUMBA_NUM_THREADS"] = str(n_threads)
    import warnings

    warnings.simplefilter("ignore")
    numba = sys.modules.get("numba")
    if numba is not None:  # already imported (e.g. by a package __init__): lower it at run time
        numba.set_num_threads(min(n_threads, numba.config.NUMBA_NUM_THREADS))
    # The parent handles KeyboardInterrupt and terminates the workers.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _set_pdeathsig() -> None:
    """Linux: SIGKILL this process when the thread that started it exits."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # pragma: no cover - no prctl
        pass


def watch_parent(parent_pid: int) -> None:
    """Exit this process as soon as process ``parent_pid`` ends (a daemon thread watches it).

    On Linux a pidfd becomes readable when the process ends (no polling, no pid reuse); else
    the pid is polled every 0.5 s. A direct child also gets ``PR_SET_PDEATHSIG``.
    """
    if os.getppid() == parent_pid:
        _set_pdeathsig()
    fd = None
    try:
        fd = os.pidfd_open(parent_pid)
    except ProcessLookupError:
        os._exit(1)  # the parent is gone already
    except (AttributeError, OSError):  # no pidfd: poll
        fd = None

    def alive() -> bool:
        try:
            os.kill(parent_pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:  # pragma: no cover - exists, not ours
            return True
        return True

    def watch() -> None:
        import select
        import time

        if fd is not None:
            select.select([fd], [], [])
        else:
            while alive():
                time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="adaptquad-watch-parent", daemon=True).start()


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
    """Base class of the executors: a context manager with :meth:`map_unordered` and :meth:`close`.

    An executor runs independent, pure tasks (module docstring); leaving its ``with`` block
    closes it (and cancels what is still running). Subclasses implement
    :meth:`map_unordered`; :func:`make_executor` picks one.

    Methods
    -------
    map_unordered(fn, tasks)
        Run ``fn(task)`` for every task; yield ``(index, result)`` as each completes.
    close()
        Release the executor's resources.

    See Also
    --------
    SerialExecutor, ProcessExecutor, DaskExecutor

    Examples
    --------
    >>> from adaptquad.parallel import Executor, SerialExecutor
    >>> issubclass(SerialExecutor, Executor)
    True
    >>> with SerialExecutor() as ex:
    ...     list(ex.map_unordered(str, [1, 2]))
    [(0, '1'), (1, '2')]
    """

    def map_unordered(
        self, fn: Callable[[Any], Any], tasks: Iterable[Any]
    ) -> Iterator[tuple[int, Any]]:
        """Run ``fn(task)`` for every task; yield ``(index, result)`` as each completes.

        An exception raised by a task is re-raised in the caller (remaining tasks are cancelled).

        Parameters
        ----------
        fn : callable
            ``fn(task) -> result``; picklable (a top-level function) for the process and Dask
            executors.
        tasks : iterable
            The tasks (picklable for the process and Dask executors).

        Yields
        ------
        index : int
            The task's position in ``tasks``.
        result : object
            ``fn(tasks[index])``.

        Examples
        --------
        >>> from adaptquad.parallel import SerialExecutor
        >>> with SerialExecutor() as ex:
        ...     sorted(ex.map_unordered(abs, [-3, 1, -2]))
        [(0, 3), (1, 1), (2, 2)]
        """
        raise NotImplementedError

    def close(self) -> None:
        """Release the executor's resources (idempotent)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SerialExecutor(Executor):
    """Run the tasks one after the other in this process, in order.

    The default executor (``workers`` None, 0 or 1): nothing is pickled, so objectives may be
    lambdas or defined anywhere; the flight kernel still runs on every numba thread.

    Methods
    -------
    map_unordered(fn, tasks)
        Yield ``(i, fn(tasks[i]))`` for i = 0, 1, ..., in order.
    close()
        Nothing to release.

    Examples
    --------
    >>> from adaptquad.parallel import SerialExecutor
    >>> with SerialExecutor() as ex:
    ...     list(ex.map_unordered(lambda x: x * x, [1, 2, 3]))
    [(0, 1), (1, 4), (2, 9)]
    """

    def map_unordered(
        self, fn: Callable[[Any], Any], tasks: Iterable[Any]
    ) -> Iterator[tuple[int, Any]]:
        """Run ``fn(task)`` for every task, in order; yield ``(index, result)``."""
        for i, task in enumerate(tasks):
            yield i, fn(task)

    def __repr__(self) -> str:
        return "SerialExecutor()"


def _mp_context() -> multiprocessing.context.BaseContext:
    # Not "fork" by default: numba's OpenMP threading layer does not survive a fork.
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def _fork_is_safe() -> bool:
    """Linux, no other thread in this process, and numba's threading layer not started (or a
    fork-safe one): a forked child then starts its own threads and is sound."""
    if not sys.platform.startswith("linux"):
        return False
    if "fork" not in multiprocessing.get_all_start_methods():  # pragma: no cover
        return False
    if threading.active_count() > 1:
        return False
    par = sys.modules.get("numba.np.ufunc.parallel")
    if par is not None and getattr(par, "_is_initialized", False):
        return getattr(par, "_threading_layer", None) in ("workqueue", "tbb")
    return True


class _MainFinder(pickle.Pickler):
    """A pickler that notes whether the object refers to anything defined in ``__main__``."""

    def __init__(self) -> None:
        super().__init__(io.BytesIO(), protocol=pickle.HIGHEST_PROTOCOL)
        self.found = False

    def reducer_override(self, obj: Any) -> Any:
        mod = getattr(obj, "__module__", None) if isinstance(obj, type) or callable(obj) \
            else type(obj).__module__
        if mod in ("__main__", "__mp_main__"):
            self.found = True
        return NotImplemented


def _refers_to_main(obj: Any) -> bool:
    finder = _MainFinder()
    try:
        finder.dump(obj)
    except Exception:  # unpicklable: the pool reports it in its own words
        return True
    return finder.found


def _main_importable() -> bool:
    """True when workers could import the caller's main module (a file that exists, or -m)."""
    main = sys.modules.get("__main__")
    if getattr(getattr(main, "__spec__", None), "name", None):
        return True
    path = getattr(main, "__file__", None)
    return bool(path) and os.path.isfile(path)


@contextlib.contextmanager
def _without_main(enabled: bool) -> Iterator[None]:
    """While processes are started: do not make them import the caller's ``__main__``."""
    if not enabled:
        yield
        return
    from multiprocessing import spawn

    original = spawn.get_preparation_data

    def prep(name: str) -> dict:
        d = original(name)
        for key in ("init_main_from_name", "init_main_from_path", "main_path"):
            d.pop(key, None)
        return d

    spawn.get_preparation_data = prep
    try:
        yield
    finally:
        spawn.get_preparation_data = original


_DEFERRED_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
                          if hasattr(signal, n))


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """While workers are started: hold back signals whose Python handler raises, then deliver.

    A ``KeyboardInterrupt`` (or the CLI's SIGTERM as one) raised inside ``Process.start()``,
    after the forkserver has forked the worker but before its pid is read, leaves a worker the
    pool does not know: it is never terminated and, once the pool's semaphores are gone, prints
    a traceback. Only Python-level handlers of the main thread are held back (``SIG_DFL`` and
    ``SIG_IGN`` keep their effect); the first signal held is raised again on leaving.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []
    saved = {}
    for sig in _DEFERRED_SIGNALS:
        handler = signal.getsignal(sig)
        if callable(handler):
            saved[sig] = handler
            signal.signal(sig, lambda signum, frame: held.append(signum))
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
        if held:
            signal.raise_signal(held[0])


def _start_resource_tracker_quietly() -> None:
    """Start multiprocessing's resource tracker with /dev/null as its stderr and SIGHUP blocked.

    If this process is killed (SIGKILL) the tracker cleans up the pool's semaphores, and would
    print "leaked semaphore" warnings on the terminal after the shell prompt; a hang-up of the
    terminal's process group would kill it (it ignores only SIGINT and SIGTERM), and the
    tracker relaunched by the cleanup would print tracebacks about semaphores it never saw.
    Only the start of the tracker sees the redirection and the mask (a few milliseconds).
    """
    from multiprocessing import resource_tracker

    if getattr(resource_tracker._resource_tracker, "_fd", None) is not None:
        return  # already running
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        saved = os.dup(2)
    except OSError:  # pragma: no cover - the pool starts the tracker itself then
        return
    hup = getattr(signal, "SIGHUP", None)
    mask = None
    try:
        if hup is not None and hasattr(signal, "pthread_sigmask"):
            mask = signal.pthread_sigmask(signal.SIG_BLOCK, {hup})  # inherited across exec
        sys.stderr.flush()
        os.dup2(devnull, 2)
        resource_tracker.ensure_running()
    except Exception:  # pragma: no cover - the pool starts it itself then
        pass
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
        if mask is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)


_START_HINT = ("the worker processes could not start: run a script that uses workers under "
               "'if __name__ == \"__main__\":', and define objectives in an importable module "
               "(not in standard input or an unguarded script)")


class ProcessExecutor(Executor):
    """Run the tasks in a pool of ``workers`` processes (forkserver, else spawn).

    Each worker sets ``NUMBA_NUM_THREADS = max(1, cpu_count // workers)`` before numba is
    imported in it, and ignores SIGINT (the parent handles Ctrl-C and terminates the workers).
    The pool is created on first use and reused until :meth:`close`; it never starts more
    processes than a call has tasks. Workers die with this process (module docstring).

    Parameters
    ----------
    workers : int
        Worker processes (>= 1).

    Attributes
    ----------
    workers : int
        As given.

    Raises
    ------
    ConfigError
        Naming ``workers`` unless it is an integer >= 1.
    WorkerStartError
        From :meth:`map_unordered`: the workers could not start (a script without a
        ``__main__`` guard whose tasks refer to it), or a worker died.

    Examples
    --------
    >>> from adaptquad.parallel import ProcessExecutor
    >>> with ProcessExecutor(2) as ex:  # results come as tasks finish: sort them
    ...     sorted(ex.map_unordered(abs, [-1, -2, 3]))
    [(0, 1), (1, 2), (2, 3)]
    """

    def __init__(self, workers: int):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ConfigError("workers", workers, "must be an integer >= 1")
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None
        self._pool_size = 0

    def __repr__(self) -> str:
        return f"ProcessExecutor(workers={self.workers})"

    def _get_pool(self, n_tasks: int | None = None, needs_main: bool = False
                  ) -> ProcessPoolExecutor:
        """The pool, with at most ``min(workers, n_tasks)`` processes (started on demand).

        ``needs_main``: the tasks refer to objects of ``__main__``; the workers are then forked
        where that is safe (they have ``__main__`` without importing it), else they import it.
        """
        size = self.workers if n_tasks is None else max(1, min(self.workers, n_tasks))
        if self._pool is not None and self._pool_size < size:
            self.close()  # a larger batch than the pool was made for: grow it
        if self._pool is None:
            ctx = multiprocessing.get_context("fork") if needs_main and _fork_is_safe() \
                else _mp_context()
            if ctx.get_start_method() != "fork":
                _start_resource_tracker_quietly()
            self._pool = ProcessPoolExecutor(
                max_workers=size,
                mp_context=ctx,
                initializer=_worker_init,
                initargs=(numba_threads_per_worker(size), os.getpid()),
            )
            self._pool_size = size
        return self._pool

    def map_unordered(
        self, fn: Callable[[Any], Any], tasks: Iterable[Any]
    ) -> Iterator[tuple[int, Any]]:
        """Run ``fn(task)`` for every task in the pool; yield ``(index, result)``
        as each completes."""
        tasks = list(tasks)
        if not tasks:
            return
        needs_main = _refers_to_main((fn, tasks))
        run = partial(_run_task, fn)
        hide = not needs_main or not _main_importable()
        futures: dict[Future, int] = {}
        pending: set[Future] = set()
        finished = False
        n_done = 0
        try:
            with _signals_deferred():  # every started worker is in the pool's table
                pool = self._get_pool(len(tasks), needs_main)
                with _without_main(hide):  # submit() starts the workers (forkserver, spawn)
                    futures = {pool.submit(run, t): i for i, t in enumerate(tasks)}
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in sorted(done, key=futures.__getitem__):
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        if n_done == 0:
                            raise WorkerStartError(_START_HINT) from None
                        raise WorkerStartError(
                            "a worker process died (killed, or out of memory); finished "
                            "results are kept, run again to resume") from None
                    n_done += 1
                    yield futures[fut], _unwrap(result)
            finished = True
        finally:
            if not finished:  # error, interrupt or abandoned iterator: stop everything now
                for fut in pending:
                    fut.cancel()
                self._terminate()

    def _terminate(self) -> None:
        """Cancel queued tasks, kill the worker processes and forget the pool."""
        pool, self._pool = self._pool, None
        self._pool_size = 0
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
        """Shut the pool down, waiting for its workers (idempotent)."""
        pool, self._pool = self._pool, None
        self._pool_size = 0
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

    Attributes
    ----------
    address : str or None
        As given.
    client : distributed.Client
        The client the tasks are submitted to (property).

    Raises
    ------
    ConfigError
        Naming ``dask`` when both an address and a client are given, or when ``distributed``
        is not installed (``pip install 'adaptquad[dask]'``).

    Examples
    --------
    >>> from distributed import Client
    >>> from adaptquad.parallel import DaskExecutor
    >>> client = Client(processes=False, n_workers=1, dashboard_address=None)
    >>> with DaskExecutor(client=client) as ex:
    ...     sorted(ex.map_unordered(abs, [-1, -2, 3]))
    [(0, 1), (1, 2), (2, 3)]
    >>> client.close()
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
        """The ``distributed.Client`` the tasks are submitted to (None once closed)."""
        return self._client

    def __repr__(self) -> str:
        return f"DaskExecutor(address={self.address!r})"

    def map_unordered(
        self, fn: Callable[[Any], Any], tasks: Iterable[Any]
    ) -> Iterator[tuple[int, Any]]:
        """Run ``fn(task)`` for every task on the cluster; yield ``(index, result)``
        as each completes."""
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
        """Close the client and the local cluster if this executor started them."""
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
    """Pick an executor, as the ``--workers`` and ``--dask`` options of the CLI do.

    ``workers`` in (None, 0, 1) and no ``dask`` -> :class:`SerialExecutor`; ``workers > 1`` ->
    :class:`ProcessExecutor`; a Dask scheduler address -> :class:`DaskExecutor` (``workers``
    must then be None, 0 or 1: the cluster decides its own parallelism).

    Parameters
    ----------
    workers : int, optional
        Worker processes (>= 0).
    dask : str, optional
        A Dask scheduler address such as ``"tcp://host:8786"`` (connected at once).

    Returns
    -------
    Executor
        A new executor; use it as a context manager.

    Raises
    ------
    ConfigError
        Naming ``workers`` for a negative or non-integer count or one combined with ``dask``,
        ``dask`` for an empty address or when ``distributed`` is not installed.

    Examples
    --------
    >>> from adaptquad.parallel import make_executor
    >>> make_executor(), make_executor(workers=1), make_executor(workers=4)
    (SerialExecutor(), SerialExecutor(), ProcessExecutor(workers=4))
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
