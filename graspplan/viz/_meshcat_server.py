"""A meshcat server that listens on 127.0.0.1 only (run as ``python -m`` by :mod:`.meshcat`).

meshcat 0.3.2's server binds its web server to every interface (tornado's ``listen`` without
an address) even though it prints a 127.0.0.1 URL. This entry point is meshcat's own server
with the web application's ``listen`` bound to the loopback address; its ZeroMQ socket already
binds to 127.0.0.1.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

LOOPBACK = "127.0.0.1"
#: How often the watchdog looks for the parent [s].
WATCH_INTERVAL = 0.2


def _parent_alive(parent: int) -> bool:
    """Whether ``parent`` still is this process's parent (an orphan is adopted by init or a
    subreaper, so its parent PID changes).
    """
    return os.getppid() == parent


def watch_parent(parent: int, interval: float = WATCH_INTERVAL) -> threading.Thread:
    """A daemon thread that ends this process as soon as ``parent`` is gone.

    A watchdog rather than ``PR_SET_PDEATHSIG``: the death signal follows the *thread* that
    started the server, which may end long before the process that owns the scene.
    """
    from graspplan.parallel import watchdog

    return watchdog(lambda: _parent_alive(parent), exit_code=0, interval=interval,
                    name="graspplan-parent-watchdog")


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    parent = int(argv[argv.index("--parent") + 1]) if "--parent" in argv else None
    if parent is not None:
        if not _parent_alive(parent):
            return
        watch_parent(parent)
    for name in ("SIGTERM", "SIGHUP"):  # end quietly (no traceback from tornado's loop)
        sig = getattr(signal, name, None)
        if sig is not None:
            signal.signal(sig, lambda *_: os._exit(0))

    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class LoopbackBridge(ZMQWebSocketBridge):
        def make_app(self):
            app = super().make_app()
            listen = app.listen

            def listen_loopback(port, **kwargs):
                kwargs["address"] = LOOPBACK
                return listen(port, **kwargs)

            app.listen = listen_loopback
            return app

    bridge = LoopbackBridge(host=LOOPBACK)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:  # pragma: no cover
        pass


if __name__ == "__main__":
    main()
    sys.exit(0)
