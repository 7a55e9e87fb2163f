"""A meshcat server that listens on 127.0.0.1 only (run as ``python -m`` by :mod:`.meshcat`).

meshcat 0.3.2's server binds its web server to every interface (tornado's ``listen`` without
an address) even though it prints a 127.0.0.1 URL. This entry point is meshcat's own server
with the web application's ``listen`` bound to the loopback address; its ZeroMQ socket already
binds to 127.0.0.1.
"""

from __future__ import annotations

import sys

LOOPBACK = "127.0.0.1"


def main() -> None:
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
