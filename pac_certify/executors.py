"""Execution backends: run independent work units serially, on local processes or on Dask.

Every backend offers the same one operation, ``executor.map(fn, items)``, which yields
``(index, fn(items[index]))`` pairs *as the units finish* (in any order), so the caller can store
each result the moment it exists. Units carry everything they need (their inputs, their
``SeedSequence`` and a picklable task factory), so a unit's result does not depend on which
worker ran it, in which order, or on how many workers there are: results are bitwise identical
on every backend and worker count.

- ``serial``: in this process (the reference; also what a unit test wants);
- ``process``: a local ``concurrent.futures`` process pool (default: all cores), started with the
  ``forkserver`` context on POSIX (``spawn`` elsewhere) — never a bare ``fork`` of a process that
  may hold threads;
- ``dask``: ``distributed.Client(scheduler)``, or a ``LocalCluster`` on 127.0.0.1 (one thread per
  worker process) when no address is given; needs ``pac-certify[dask]``;

Ray is not offered: Dask already covers clusters and is tested for bitwise equality in CI; Ray
(an 80 MB wheel that starts its own daemons) would be a second, untested path to the same place.

Tasks are built *inside* the workers from a picklable factory (``pac_certify.tasks.TaskRef``, or
``simulators.RegisteredTask`` from the CLI), cached per worker process so expensive simulators
(a PyBullet client) are created once per worker.
"""

from __future__ import annotations

import abc
import contextlib
import functools
import importlib.util
import multiprocessing
import os
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing.connection import Connection
from typing import Any

from .errors import InvalidInputError

__all__ = [
    "BACKENDS",
    "BackendUnavailableError",
    "DaskExecutor",
    "Executor",
    "ProcessExecutor",
    "SerialExecutor",
    "cached_task",
    "check_backend",
    "make_executor",
]

BACKENDS = ("serial", "process", "dask")
RAY_UNSUPPORTED = (
    "ray is not supported; use dask (--backend dask, with --scheduler tcp://HOST:8786 for a "
    "cluster), or process on one machine"
)
DASK_MISSING = "backend 'dask' needs the distributed package: pip install 'pac-certify[dask]'"


class BackendUnavailableError(ImportError):
    """The requested backend needs a package that is not installed (names what to install)."""


def default_workers() -> int:
    """Cores this process may use (CPU affinity when the OS exposes it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - macOS / Windows
        return max(1, os.cpu_count() or 1)


# --------------------------------------------------------------------------- task factories


@functools.lru_cache(maxsize=8)
def _cached(factory: Callable[[], Any]) -> Any:
    return factory()


def cached_task(factory: Callable[[], Any]) -> Any:
    """The task built by ``factory``, built once per process when the factory is hashable."""
    try:
        hash(factory)
    except TypeError:
        return factory()
    return _cached(factory)


# --------------------------------------------------------------------------- executors


class Executor(abc.ABC):
    """Runs ``fn`` over work units; yields ``(index, result)`` as units complete."""

    name: str = ""

    def __init__(self, workers: int = 0) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
            raise InvalidInputError(f"workers must be an integer >= 0, got {workers!r}")
        self.workers = workers or default_workers()

    @abc.abstractmethod
    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """Yield ``(i, fn(items[i]))`` for every i, in completion order."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release workers. Safe to call twice."""

    def abort(self) -> None:
        """Stop at once (after an error or an interrupt): running units are abandoned, no
        worker is left behind. Default: ``close``."""
        self.close()

    def describe(self) -> dict[str, Any]:
        return {"backend": self.name, "workers": self.workers}

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


class SerialExecutor(Executor):
    """Runs every unit in this process, in order."""

    name = "serial"

    def __init__(self, workers: int = 1) -> None:
        super().__init__(1)

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        for i, item in enumerate(items):
            yield i, fn(item)


def _mp_context() -> multiprocessing.context.BaseContext:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


# a worker whose main process is gone exits with this status (EX_SOFTWARE)
ORPHANED_EXIT = 70


def _watch_lifeline(lifeline: Connection) -> None:
    """Block until the main process is gone (EOF on the lifeline), then end this worker."""
    with contextlib.suppress(EOFError, OSError):
        lifeline.recv_bytes()  # nothing is ever sent: this returns only at EOF
    os._exit(ORPHANED_EXIT)


def _init_worker(lifeline: Connection) -> None:
    """Pool-worker initialiser: die with the main process, leave Ctrl-C to it.

    The main process holds the only write end of ``lifeline``; when it ends in any way (even
    SIGKILL) the kernel closes it and the read end here sees EOF. This is the parent-death
    check: a pipe works on every platform, needs no polling, and follows the *main* process,
    while ``PR_SET_PDEATHSIG`` or ``os.getppid()`` would follow the forkserver, which itself
    lives as long as the workers do.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(
        target=_watch_lifeline, args=(lifeline,), name="pac-certify-lifeline", daemon=True
    ).start()


class ProcessExecutor(Executor):
    """A local process pool (``forkserver`` or ``spawn`` context), started on first use.

    Its workers end with the main process (``_init_worker``): killed, interrupted or
    terminated, a run leaves no worker, forkserver or resource tracker behind.
    """

    name = "process"

    def __init__(self, workers: int = 0) -> None:
        super().__init__(workers)
        self._pool: ProcessPoolExecutor | None = None
        self._lifeline: tuple[Connection, Connection] | None = None

    def _ensure(self) -> ProcessPoolExecutor:
        if self._pool is None:
            context = _mp_context()
            reader, writer = context.Pipe(duplex=False)
            self._lifeline = (reader, writer)  # the reader is sent to every worker started
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=context,
                initializer=_init_worker,
                initargs=(reader,),
            )
        return self._pool

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        if not items:
            return
        pending: dict[Any, int] = {}
        try:
            # starting the pool (resource tracker, forkserver, manager thread, workers) happens
            # inside `submit`; an interrupt in the middle of it leaves a pool that cannot be
            # shut down (its manager thread not started: RuntimeError) or a worker forked but
            # not recorded (never joined: it starts after this process is gone and fails with
            # a traceback). SIGINT and SIGTERM are held until the units are submitted.
            with _signals_deferred():
                pool = self._ensure()
                for i, item in enumerate(items):
                    pending[pool.submit(fn, item)] = i
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    yield pending.pop(future), future.result()
        finally:
            for future in pending:
                future.cancel()

    def _cut_lifeline(self) -> None:
        lifeline, self._lifeline = self._lifeline, None
        for end in lifeline or ():
            end.close()

    def close(self) -> None:
        pool, self._pool = self._pool, None
        try:
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)
        finally:  # even if the shutdown is interrupted: the workers then end on their own
            self._cut_lifeline()

    def abort(self) -> None:
        """Workers exit at once (their lifeline is cut); running units are not waited for."""
        self._cut_lifeline()
        self.close()


_DEFERRED_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back until the block is done, then deliver them.

    Their handlers are swapped for one that only notes the signal; when the block ends (however
    it ends) the previous handlers come back and every noted signal is raised again, so it
    reaches them (a ``KeyboardInterrupt``, the CLI's ``Terminated``): deferred, never dropped.
    A signal this process ignores (``SIG_IGN``, e.g. inherited by a background job) stays
    ignored. Python handlers, not a thread signal mask: with the main thread's mask blocking
    them the kernel hands a process-directed signal to another thread (numpy's BLAS threads,
    the pool's manager thread), whose C handler marks it for the main thread, which then
    raises it inside the block all the same. Signals are handled in the main thread only;
    elsewhere the block runs as is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    noted: list[int] = []

    def note(signum: int, frame: object) -> None:
        noted.append(signum)

    previous: dict[int, Any] = {}
    try:
        for sig in _DEFERRED_SIGNALS:
            handler = signal.getsignal(sig)
            if handler is signal.SIG_IGN or handler is None:  # ignored, or not set by Python
                continue
            previous[sig] = signal.signal(sig, note)
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for sig in dict.fromkeys(noted):  # in arrival order, each once
            signal.raise_signal(sig)


class DaskExecutor(Executor):
    """Dask distributed: a running scheduler (``tcp://HOST:8786``) or a loopback LocalCluster."""

    name = "dask"

    def __init__(self, workers: int = 0, scheduler: str = "") -> None:
        super().__init__(workers)
        try:
            import distributed
        except ImportError as exc:
            raise BackendUnavailableError(DASK_MISSING) from exc
        self.scheduler = scheduler
        self._cluster = None
        self._client = None
        self._round = 0
        try:
            if scheduler:
                self._client = distributed.Client(scheduler)
                n = len(self._client.scheduler_info().get("workers", {}))
                self.workers = max(1, n)
            else:
                # an interrupt in the middle of starting a local cluster leaves it half-built
                # (distributed's exit hook then fails on it): it is delivered, a few seconds
                # later, once the cluster is ours to close
                with _signals_deferred():
                    self._start_local(distributed)
        except BaseException:
            self.close()
            raise

    def _start_local(self, distributed: Any) -> None:
        import logging

        # no memory limit, as the process backend: a unit's memory is the simulator's own, which
        # Dask can neither spill nor wait out, so its default (pause a worker at 80 % of
        # RAM / workers until memory is freed) turned a growing worker into a silent stall
        self._cluster = distributed.LocalCluster(
            n_workers=self.workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.ERROR,
            memory_limit=0,
        )
        self._client = distributed.Client(self._cluster)

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        import distributed

        if not items:
            return
        self._round += 1
        futures = [
            self._client.submit(fn, item, key=f"pac-certify-{id(self)}-{self._round}-{i}")
            for i, item in enumerate(items)
        ]
        index = {future.key: i for i, future in enumerate(futures)}
        try:
            for future in distributed.as_completed(futures):
                yield index[future.key], future.result()
        finally:
            self._client.cancel(futures)

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "scheduler": self.scheduler or "LocalCluster(127.0.0.1)"}

    def close(self) -> None:
        client, cluster = getattr(self, "_client", None), self._cluster
        self._client, self._cluster = None, None
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def __getattr__(name: str) -> Any:
    if name == "RegisteredTask":  # moved out of the core, which no longer imports simulators
        raise ImportError(
            "pac_certify.executors.RegisteredTask moved to simulators.RegisteredTask (the core "
            "does not import the simulator registry); or use pac_certify.TaskRef.of("
            "'package.module:Class', params)"
        )
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def check_backend(backend: str) -> None:
    """Refuse a backend that cannot run here (unknown, unsupported, or its package missing),
    cheaply and before anything is started or written."""
    if backend == "ray":
        raise InvalidInputError(RAY_UNSUPPORTED)
    if backend not in BACKENDS:
        raise InvalidInputError(f"backend must be one of {', '.join(BACKENDS)}; got {backend!r}")
    if backend == "dask" and importlib.util.find_spec("distributed") is None:
        raise BackendUnavailableError(DASK_MISSING)


def make_executor(backend: str = "process", *, workers: int = 0, scheduler: str = "") -> Executor:
    """The executor for ``backend`` ∈ {serial, process, dask}; ``workers = 0`` = all cores."""
    check_backend(backend)
    if backend == "serial":
        return SerialExecutor()
    if backend == "process":
        return ProcessExecutor(workers)
    return DaskExecutor(workers, scheduler)
