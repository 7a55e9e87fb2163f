"""``graspplan serve``: the grasp menu, selector and reach as a local HTTP + JSON service.

Binds 127.0.0.1 unless ``--host`` says otherwise; any other address prints a warning and needs a
bearer token (``--token`` or ``GRASPPLAN_TOKEN``). FastAPI and uvicorn come with the optional
extra: ``pip install 'graspplan[serve]'``. Ready when it prints
``graspplan serve: listening on http://HOST:PORT`` (with ``--json``: one JSON line, see
:func:`ready_record`); SIGTERM or Ctrl-C stops it and its workers.
"""

from __future__ import annotations

import ipaddress
import json
import logging
import os
import signal
import socket
import sys

from graspplan.errors import InputError
from graspplan.serve.workers import MAX_SERVE_WORKERS  # the standard library only

__all__ = ["register", "run", "TOKEN_ENV", "is_loopback", "ready_record", "MAX_SERVE_WORKERS"]

#: The environment variable holding the bearer token.
TOKEN_ENV = "GRASPPLAN_TOKEN"
_EXTRA_HINT = "try pip install 'graspplan[serve]'"


def is_loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address (127.0.0.0/8, ::1) or ``localhost``.

    Every IPv4 form the socket layer binds counts (``inet_aton``'s: ``127.1``, ``0x7f.1``,
    ``2130706433``), as does an IPv4-mapped ``::ffff:127.0.0.1``.
    """
    if host.rstrip(".").lower() == "localhost":
        return True
    try:
        addr = ipaddress.ip_address(host.strip("[]"))
    except ValueError:
        try:  # the shorthand IPv4 forms bind() accepts
            addr = ipaddress.IPv4Address(socket.inet_aton(host))
        except (OSError, ValueError):
            return False
    if isinstance(addr, ipaddress.IPv6Address) and addr.ipv4_mapped is not None:
        addr = addr.ipv4_mapped
    return addr.is_loopback


def register(sub) -> None:
    """Add the ``serve`` command to the ``graspplan`` subparsers."""
    p = sub.add_parser(
        "serve", help="serve the grasp menu, selector and reach over HTTP + JSON",
        description="A local HTTP + JSON service (OpenAPI schema at /openapi.json, docs at "
                    "/docs): GET /health, /objects, /objects/NAME/clusters; POST /sample, "
                    "/classify, /select, /reach, /scene. Bodies are the CLI's --json objects.")
    p.add_argument("--models", default=None, metavar="DIR",
                   help="a model file or folder of them (default: the shipped models/)")
    p.add_argument("--robot", action="append", default=None, metavar="NAME",
                   help="a robot to serve (repeatable; default: every robot in robots/)")
    p.add_argument("--scene", default=None, metavar="FILE.toml",
                   help="scene TOML: table height and obstacles (meshes relative to it)")
    p.add_argument("--mesh-dir", default=None, metavar="DIR",
                   help="the only folder POST /scene may take meshes from (by file name)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1; others need a token)")
    p.add_argument("--port", type=int, default=8765, help="port (default 8765; 0: any free)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes for /select and /reach (default: one per core; "
                        f"0: threads of the server process; at most {MAX_SERVE_WORKERS})")
    p.add_argument("--token", default=None,
                   help=f"bearer token every endpoint but /health requires (or ${TOKEN_ENV})")
    p.add_argument("--max-body", type=int, default=1 << 20, metavar="BYTES",
                   help="request body limit (default 1 MiB; larger: 413)")
    p.add_argument("--log-level", default="warning",
                   choices=["critical", "error", "warning", "info", "debug"])
    p.add_argument("--access-log", action="store_true", help="log every request")
    p.add_argument("--json", action="store_true",
                   help="once listening, print one JSON line (url, host, port, pid, workers, "
                        "docs) on stdout instead of the 'listening on' line")
    p.set_defaults(func=run)


def ready_record(url: str, host: str, port: int, workers: int, pid: int) -> dict:
    """The ``--json`` line a listening server prints (one object, for scripts).

    Parameters
    ----------
    url : str
        The base URL, ``http://HOST:PORT`` (an IPv6 host in brackets).
    host : str
        The bound address.
    port : int
        The bound port (the one the OS chose for ``--port 0``).
    workers : int
        Worker processes (0: threads of the server process).
    pid : int
        The server's process id (SIGTERM stops it).

    Returns
    -------
    dict
        ``{"status": "listening", "url", "host", "port", "pid", "workers", "concurrency",
        "docs", "openapi"}``.
    """
    return {"status": "listening", "url": url, "host": host, "port": int(port), "pid": int(pid),
            "workers": int(workers), "concurrency": "processes" if workers else "threads",
            "docs": f"{url}/docs", "openapi": f"{url}/openapi.json"}


def _check(args) -> tuple[str | None, int]:
    """The token and the worker count, after the command line's checks."""
    if not 0 <= args.port <= 65535:
        raise InputError(f"--port must be in 0..65535, got {args.port}")
    if args.max_body < 1024:
        raise InputError(f"--max-body must be >= 1024 bytes, got {args.max_body}")
    workers = (min(os.cpu_count() or 1, MAX_SERVE_WORKERS) if args.workers is None
               else args.workers)
    if not 0 <= workers <= MAX_SERVE_WORKERS:
        raise InputError(f"--workers must be between 0 and {MAX_SERVE_WORKERS}, got {workers}")
    token = args.token if args.token is not None else os.environ.get(TOKEN_ENV) or None
    if token is not None and (not token.strip() or not token.isascii() or " " in token):
        raise InputError("--token must be a non-empty ASCII string without spaces")
    if not is_loopback(args.host):
        print(f"graspplan serve: WARNING: binding {args.host}, which is not a loopback address: "
              f"anyone who can reach this machine can reach the service", file=sys.stderr)
        if token is None:
            raise InputError(f"--host {args.host} is not a loopback address: a bearer token is "
                             f"required (--token TOKEN or ${TOKEN_ENV})")
    return token, workers


def run(args) -> int:
    """Run ``graspplan serve`` on parsed arguments until stopped; returns the exit code."""
    token, workers = _check(args)
    try:
        import fastapi  # noqa: F401
        import pydantic  # noqa: F401
        import uvicorn
    except ImportError as e:
        raise InputError(f"graspplan serve needs FastAPI and uvicorn ({e.name} is missing): "
                         f"{_EXTRA_HINT}") from None
    from graspplan.resources import data_dir
    from graspplan.robot.description import available_robots
    from graspplan.serve.app import create_app

    _log_to_stderr(args.log_level)
    models = args.models or str(data_dir("models"))
    robots = args.robot or available_robots()
    family = socket.AF_INET6 if ":" in args.host else socket.AF_INET
    # proto IPPROTO_TCP: asyncio sets TCP_NODELAY only on sockets that say so, and without it
    # every keep-alive answer waits ~40 ms for the client's delayed ACK (Nagle)
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.bind((args.host, args.port))
    except OSError as e:
        sock.close()
        raise InputError(f"cannot bind {args.host}:{args.port}: {e.strerror}") from None
    sock.listen(512)
    host, port = sock.getsockname()[:2]
    app = create_app(models, robots, scene_file=args.scene, mesh_dir=args.mesh_dir,
                     workers=workers, token=token, max_body=args.max_body)
    url = f"http://[{host}]:{port}" if family == socket.AF_INET6 else f"http://{host}:{port}"

    class Server(uvicorn.Server):
        async def startup(self, sockets=None):
            await super().startup(sockets=sockets)
            if self.should_exit:
                return
            if args.json:
                print(json.dumps(ready_record(url, host, port, workers, os.getpid())),
                      flush=True)
            else:
                print(f"graspplan serve: listening on {url} ({workers} worker "
                      f"{'processes' if workers else 'threads: 0 processes'}; "
                      f"docs at {url}/docs)", flush=True)

    config = uvicorn.Config(app, log_level=args.log_level, access_log=args.access_log,
                            timeout_graceful_shutdown=10, lifespan="on")
    # uvicorn stops gracefully on SIGTERM, restores the handler it found and raises the signal
    # again: with this one the command then ends with exit code 0 (stopped as asked)
    signal.signal(signal.SIGTERM, _stopped)
    Server(config).run(sockets=[sock])
    return 0


def _log_to_stderr(level: str) -> None:
    """The service's own log (a failed request's traceback with its id) on stderr."""
    log = logging.getLogger("graspplan.serve")
    if not log.handlers:
        h = logging.StreamHandler(sys.stderr)
        h.setFormatter(logging.Formatter("%(asctime)s graspplan serve %(levelname)s: "
                                         "%(message)s"))
        log.addHandler(h)
        log.propagate = False
    log.setLevel(level.upper())


def _stopped(signum, frame):
    raise SystemExit(0)
