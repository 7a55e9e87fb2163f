"""Executors for long jobs: serial, local processes (default), or Ray for a cluster.

Every long job in graspplan (model selection, reachability studies) is split into independent,
deterministic work units and mapped through a :class:`concurrent.futures.Executor`, so results
never depend on which executor or how many workers ran them.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import sys
from collections.abc import Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor

from graspplan.errors import InputError

__all__ = ["EXECUTORS", "SerialExecutor", "make_executor", "default_workers"]

EXECUTORS = ("process", "serial", "ray")
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class SerialExecutor(Executor):
    """Runs each submitted call at once in this process (for ``workers=1`` and debugging)."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        """Call ``fn(*args, **kwargs)`` now; the future holds its result or exception."""
        fut: Future = Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as e:  # noqa: BLE001 - handed to the caller through the future
            fut.set_exception(e)
        return fut


def default_workers() -> int:
    """The CPUs this process may use."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - not Linux
        return max(os.cpu_count() or 1, 1)


@contextlib.contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Children start with one BLAS thread each: N workers on N cores, no oversubscription."""
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    for k in _THREAD_VARS:
        os.environ[k] = "1"
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class _RayExecutor(Executor):
    """A concurrent.futures facade over Ray tasks.

    Connects to ``RAY_ADDRESS`` when set (a cluster), otherwise starts a local Ray with
    ``workers`` CPUs.
    """

    def __init__(self, workers: int):
        try:
            import ray
        except ImportError as e:
            raise InputError(
                "the Ray executor needs Ray: try 'pip install graspplan[ray]'") from e
        self._ray = ray
        self._owns = not ray.is_initialized()
        if self._owns:
            address = os.environ.get("RAY_ADDRESS")
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                         runtime_env={"env_vars": {k: "1" for k in _THREAD_VARS}})
        self._remote = ray.remote(_call)

    def submit(self, fn, /, *args, **kwargs) -> Future:
        ref = self._remote.remote(fn, args, kwargs)
        return ref.future()

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()


def _call(fn, args, kwargs):
    return fn(*args, **kwargs)


@contextlib.contextmanager
def make_executor(kind: str = "process", workers: int | None = None) -> Iterator[Executor]:
    """An executor of ``kind`` with ``workers`` workers, shut down on exit.

    Parameters
    ----------
    kind : {"process", "serial", "ray"}
        ``process`` (also with one worker) and ``ray`` run each unit in a worker with one BLAS
        thread, so their results are bit-identical whatever the number of workers;
        ``serial`` runs in this process with its BLAS threading (results may then differ in
        the last bits).
    workers : int, optional
        Defaults to the CPUs available.
    """
    if kind not in EXECUTORS:
        raise InputError(f"unknown executor {kind!r}; choose one of {', '.join(EXECUTORS)}")
    n = default_workers() if workers is None else int(workers)
    if n < 1:
        raise InputError(f"workers must be >= 1, got {workers}")
    if kind == "serial":
        yield SerialExecutor()
        return
    if kind == "ray":
        ex = _RayExecutor(n)
        try:
            yield ex
        finally:
            ex.shutdown()
        return
    method = "forkserver" if sys.platform.startswith("linux") else None
    ctx = multiprocessing.get_context(method)
    with _single_threaded_children():
        pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx)
        try:
            yield pool
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
