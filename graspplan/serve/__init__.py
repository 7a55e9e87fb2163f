"""``graspplan serve``: the grasp menu, the selector and the reach as a local HTTP + JSON service.

:func:`create_app` builds the FastAPI app (``pip install 'graspplan[serve]'``); the work behind
the endpoints is in :mod:`graspplan.serve.engine` (no web framework), the concurrency in
:mod:`graspplan.serve.workers`, the bodies in :mod:`graspplan.serve.schemas`. The client,
:class:`graspplan.client.Client`, needs only the standard library.
"""

from __future__ import annotations

__all__ = ["create_app"]


def __getattr__(name):  # FastAPI is imported only when the app is built
    if name == "create_app":
        from graspplan.serve.app import create_app

        return create_app
    raise AttributeError(f"module 'graspplan.serve' has no attribute {name!r}")
