"""How ``graspplan serve`` runs the heavy requests (/select, /reach) concurrently.

Two models, chosen by ``--workers N``:

- ``N >= 1`` (the default: one per core): a pool of ``N`` worker processes (``spawn``), each
  loading the menu and the robots once (its initializer) and answering one request at a time
  with its own :class:`~graspplan.serve.engine.Engine`, with one BLAS thread. Nothing mutable
  is shared; the scene travels with each request.
- ``N = 0``: threads of the server process, each with its own engine (its own ``Robot`` copies
  and selectors; the read-only menu is shared). Python's GIL serialises most of the work.

``benchmarks/serve.py`` measures both on the same machine. Each job returns a tagged tuple —
``("ok", result)``, ``("input", field, message)``, ``("failed", None, message)`` or
``("error", traceback)`` — so that no exception has to survive a trip between processes.
"""

from __future__ import annotations

import asyncio
import concurrent.futures as cf
import multiprocessing
import os
import signal
import threading
import time
import traceback
from collections.abc import Sequence

from graspplan.errors import GraspPlanError, InputError

__all__ = ["call", "ProcessDispatcher", "ThreadDispatcher", "make_dispatcher"]

_ENGINE = None  # the worker process's engine (set by its initializer)


def call(engine, method: str, payload: dict, scene: dict | None):
    """Run ``engine.method(payload, scene)``; a tagged tuple (see the module docstring)."""
    try:
        return ("ok", getattr(engine, method)(payload, scene))
    except InputError as e:
        return ("input", getattr(e, "field", None), str(e))
    except GraspPlanError as e:
        return ("failed", None, str(e))
    except Exception:  # noqa: BLE001 - reported as a 500 with a request id, never fatal
        return ("error", traceback.format_exc())


# ------------------------------------------------------------------------------ processes
def _init_worker(models: str, robots: Sequence[str], parent: int) -> None:
    global _ENGINE
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the server's to handle
    from graspplan.serve.engine import Engine

    _ENGINE = Engine.load(models, robots)

    def orphan_watch():  # a server killed with SIGKILL must not leave its workers behind
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(0)

    threading.Thread(target=orphan_watch, daemon=True).start()


def _run(method: str, payload: dict, scene: dict | None):
    return call(_ENGINE, method, payload, scene)


def _ping(delay: float) -> int:
    time.sleep(delay)
    return os.getpid()


#: The environment variables that set the BLAS / OpenMP thread count of a worker process.
_BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


class ProcessDispatcher:
    """``n`` worker processes, each with its own engine."""

    kind = "processes"

    def __init__(self, n: int, models: str, robots: Sequence[str]):
        self.n = int(n)
        self._args = (str(models), list(robots), os.getpid())
        # one BLAS thread per worker (the workers are the parallelism; measured: ~20 % lower
        # latency of a /select, the same throughput); an explicit setting is kept
        for var in _BLAS_THREADS:
            os.environ.setdefault(var, "1")
        self._pool = self._new_pool()
        self._lock = threading.Lock()

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(self.n, mp_context=multiprocessing.get_context("spawn"),
                                      initializer=_init_worker, initargs=self._args)

    def warm(self, timeout: float = 120.0) -> None:
        """Start every worker and wait until each has loaded the models and robots."""
        seen: set[int] = set()
        t_end = time.monotonic() + timeout
        while len(seen) < self.n:
            left = t_end - time.monotonic()
            if left <= 0:
                raise GraspPlanError(f"the worker processes did not start within {timeout:g} s")
            futs = [self._pool.submit(_ping, 0.2) for _ in range(self.n)]
            for f in cf.as_completed(futs, timeout=left):
                seen.add(f.result())

    async def run(self, method: str, payload: dict, scene: dict | None):
        """Answer one request in a worker process: the tagged tuple of
        ``engine.method(payload, scene)``; a worker that died restarts the pool (an ``"error"``).
        """
        pool = self._pool
        try:
            return await asyncio.wrap_future(pool.submit(_run, method, payload, scene))
        except cf.process.BrokenProcessPool:
            with self._lock:  # a worker died (a crash in native code): start a fresh pool
                if self._pool is pool:
                    self._pool = self._new_pool()
            pool.shutdown(wait=False, cancel_futures=True)
            return ("error", "a worker process died while answering; the pool was restarted")

    def pids(self) -> list[int]:
        """The process ids of the pool's live workers, ascending."""
        return sorted(p.pid for p in list(getattr(self._pool, "_processes", {}).values()))

    def close(self) -> None:
        """Stop the workers: queued requests are cancelled, running ones finish first."""
        self._pool.shutdown(wait=True, cancel_futures=True)


# ------------------------------------------------------------------------------ threads
class ThreadDispatcher:
    """``n`` threads of the server process, each with its own engine (shared read-only menu)."""

    kind = "threads"

    def __init__(self, n: int, menu, robots: Sequence[str]):
        self.n = int(n)
        self._menu = menu
        self._robots = list(robots)
        self._local = threading.local()
        self._pool = cf.ThreadPoolExecutor(self.n, thread_name_prefix="graspplan-serve")

    def _engine(self):
        eng = getattr(self._local, "engine", None)
        if eng is None:
            from graspplan.serve.engine import Engine

            eng = self._local.engine = Engine(self._menu, self._robots)
        return eng

    def _run(self, method, payload, scene):
        return call(self._engine(), method, payload, scene)

    def warm(self, timeout: float = 120.0) -> None:
        """Start the threads and build their engines, waiting at most ``timeout`` [s]."""
        def build() -> None:  # the pause lets every thread of the pool take one
            self._engine()
            time.sleep(0.05)

        futs = [self._pool.submit(build) for _ in range(self.n)]
        cf.wait(futs, timeout=timeout)

    async def run(self, method: str, payload: dict, scene: dict | None):
        """Answer one request on a pool thread: the tagged tuple of
        ``engine.method(payload, scene)``.
        """
        return await asyncio.wrap_future(self._pool.submit(self._run, method, payload, scene))

    def pids(self) -> list[int]:
        """No worker processes: an empty list."""
        return []

    def close(self) -> None:
        """Stop the threads: queued requests are cancelled, running ones finish first."""
        self._pool.shutdown(wait=True, cancel_futures=True)


#: The most worker processes ``graspplan serve`` starts (each loads the models and the
#: robots once: ~25 MB and ~1 s of start-up apiece); the default, one per core, is capped here.
MAX_SERVE_WORKERS = 64


def make_dispatcher(workers: int, models, menu, robots: Sequence[str]):
    """Worker processes for ``workers >= 1``, threads (one per core) for ``workers == 0``.

    At most ``MAX_SERVE_WORKERS`` (64) processes (each holds the models and robots, ~25 MB).
    """
    if not 0 <= workers <= MAX_SERVE_WORKERS:
        raise InputError(f"--workers must be between 0 and {MAX_SERVE_WORKERS}, got {workers}")
    if workers == 0:
        return ThreadDispatcher(os.cpu_count() or 1, menu, robots)
    return ProcessDispatcher(workers, models, robots)
