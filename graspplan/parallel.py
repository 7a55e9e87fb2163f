"""Executors for long jobs: serial, local processes (default), or Ray for a cluster.

Every long job in graspplan (model selection, reachability studies) is split into independent,
deterministic work units and mapped through a :class:`concurrent.futures.Executor`, so results
never depend on which executor or how many workers ran them.

Children end with the parent: when the block using a process executor is left by an exception
(a Ctrl-C, or the ``SIGTERM`` / ``SIGHUP`` the command line turns into :class:`Terminated`),
the workers are terminated at once instead of finishing their work units; each worker also
asks Linux for a parent-death signal, so even a ``SIGKILL`` of the parent (which ends the
forkserver) ends them.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor

from graspplan.errors import InputError

__all__ = ["EXECUTORS", "SerialExecutor", "make_executor", "default_workers", "Terminated",
           "terminate_on_signals", "restore_signals", "set_parent_death_signal", "process_alive"]

EXECUTORS = ("process", "serial", "ray")
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class Terminated(KeyboardInterrupt):
    """A ``SIGTERM`` or ``SIGHUP`` turned into an exception, so that every ``finally`` (workers,
    servers, temporary files) runs; ``signum`` is the signal. A :class:`KeyboardInterrupt`, so
    code that cleans up after Ctrl-C cleans up after it too.
    """

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum

    @property
    def name(self) -> str:
        """The signal's name ("SIGTERM", "SIGHUP")."""
        return signal.Signals(self.signum).name


def _raise_terminated(signum, frame):
    raise Terminated(signum)


def terminate_on_signals(signums=("SIGTERM", "SIGHUP")) -> dict:
    """Raise :class:`Terminated` in the main thread on each of ``signums`` (by name).

    Call it from the main thread (the command line does, first thing). Signals the platform
    lacks are skipped. Returns the previous handlers (``{signal: handler}``) for
    :func:`restore_signals`.
    """
    old = {}
    for name in signums:
        sig = getattr(signal, name, None)
        if sig is not None:
            old[sig] = signal.signal(sig, _raise_terminated)
    return old


def restore_signals(old: dict) -> None:
    """Put back the handlers :func:`terminate_on_signals` replaced."""
    for sig, handler in old.items():
        signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


def set_parent_death_signal(sig: int = signal.SIGKILL) -> bool:
    """Ask Linux to send ``sig`` to this process when its parent ends (``PR_SET_PDEATHSIG``).

    Returns False where it is not available (not Linux, no libc). The signal is tied to the
    *thread* that created the process, so use it only in processes whose parent is
    single-threaded (a forkserver, a worker pool's manager) — see the meshcat server for a
    watchdog instead.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        if libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):  # pragma: no cover - no libc / prctl
        return False
    return True


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie, dead but not yet reaped, does not)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except FileNotFoundError:
        return False
    except OSError:  # pragma: no cover - no /proc: ask the kernel
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True
    state = stat[stat.rfind(b")") + 2:][:1]  # the field after "(comm)"
    return state not in (b"Z", b"X")


#: How often a worker checks that the process that owns its pool still runs [s].
WATCH_INTERVAL = 0.25


def watchdog(alive: Callable[[], bool], *, exit_code: int, interval: float, name: str):
    """A daemon thread (``name``) that ends this process (``os._exit(exit_code)``) as soon as
    ``alive()`` is false, asking every ``interval`` seconds.
    """
    import threading

    def run():
        while alive():
            time.sleep(interval)
        os._exit(exit_code)

    t = threading.Thread(target=run, name=name, daemon=True)
    t.start()
    return t


def watch_process(pid: int, interval: float = WATCH_INTERVAL):
    """A daemon thread that ends this process (exit 1) as soon as process ``pid`` is gone."""
    return watchdog(lambda: process_alive(pid), exit_code=1, interval=interval,
                    name="graspplan-owner-watchdog")


def _worker_init(owner: int) -> None:
    """Runs first in every process-pool worker: end with the process that owns the pool.

    A worker is a child of the forkserver, which lives as long as any worker holds its pipe;
    so each worker watches the owner itself (a ``SIGKILL`` of the owner included) and asks for
    a parent-death signal should the forkserver go first.
    """
    set_parent_death_signal(signal.SIGKILL)
    if not process_alive(owner):  # pragma: no cover - the owner is already gone
        os._exit(1)
    watch_process(owner)


def _terminate_workers(ex: ProcessPoolExecutor, timeout: float = 2.0) -> None:
    """End a process pool's workers now (SIGTERM, then SIGKILL after ``timeout`` s)."""
    # Python 3.10: the call queue's feeder thread may be blocked writing to the pipe of the
    # workers ended here, and the pool's manager thread (joined at interpreter exit) joins
    # it: a deadlock (fixed in 3.11). Not joining that daemon thread avoids it.
    queue = getattr(ex, "_call_queue", None)
    if queue is not None:
        with contextlib.suppress(Exception):
            queue.cancel_join_thread()
    procs = list((getattr(ex, "_processes", None) or {}).values())
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(timeout)
            if p.is_alive():
                p.kill()
                p.join(timeout)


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


#: [s] How long a Ray cluster's address may take to accept a TCP connection.
RAY_CONNECT_TIMEOUT = 5.0


def _probe_ray_address(address: str) -> None:
    """Refuse a ``host:port`` (or ``ray://host:port``) where nothing listens, at once.

    ``ray.init(address=...)`` waits minutes for a cluster that is not there; ``auto`` and other
    forms are left to Ray (it fails fast for them).

    Raises
    ------
    InputError
        Naming the address.
    """
    import socket

    hostport = address[len("ray://"):] if address.startswith("ray://") else address
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit():
        return
    host = host.strip("[]") or "127.0.0.1"
    if not 0 < int(port) < 65536:
        raise InputError(f"RAY_ADDRESS={address}: port {port} is not in 1..65535")
    try:
        socket.create_connection((host, int(port)), timeout=RAY_CONNECT_TIMEOUT).close()
    except OSError as e:
        raise InputError(f"RAY_ADDRESS={address}: no Ray cluster answers at {host}:{port} "
                         f"({e.strerror or e}); start one (ray start --head) or unset "
                         "RAY_ADDRESS for a local Ray") from None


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
                _probe_ray_address(address)
                try:
                    ray.init(address=address, log_to_driver=False)
                except (ConnectionError, TimeoutError, RuntimeError, ValueError, OSError) as e:
                    raise InputError(f"RAY_ADDRESS={address}: cannot connect to a Ray cluster "
                                     f"there ({type(e).__name__}: {e}); start one (ray start "
                                     "--head) or unset RAY_ADDRESS for a local Ray") from None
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
        ray_ex = _RayExecutor(n)
        try:
            yield ray_ex
        finally:
            ray_ex.shutdown()
        return
    method = "forkserver" if sys.platform.startswith("linux") else None
    ctx = multiprocessing.get_context(method)
    with _single_threaded_children():  # workers start at the first submits: keep it on
        ex = ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_worker_init,
                                 initargs=(os.getpid(),))
        try:
            yield ex
        except BaseException:
            # an error, Ctrl-C or a termination signal: do not wait for the running work units
            _terminate_workers(ex)
            ex.shutdown(wait=False, cancel_futures=True)
            raise
        ex.shutdown(wait=True, cancel_futures=True)
