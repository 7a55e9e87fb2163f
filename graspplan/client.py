"""A Python client of ``graspplan serve``, on the standard library only (urllib + json).

>>> from graspplan.client import Client
>>> c = Client("http://127.0.0.1:8765")                      # doctest: +SKIP
>>> best = c.select([0.45, 0.05, 0.015, 1, 0, 0, 0], obj="hammer", robot="panda",
...                 table=0.0)["candidates"][0]              # doctest: +SKIP

The methods mirror :class:`~graspplan.menu.GraspMenu` (``objects``, ``clusters``, ``sample``,
``classify``), :class:`~graspplan.selector.GraspSelector` (``select``) and
:func:`~graspplan.robot.reach.reach` (``reach``); the answers are the service's JSON objects —
the command line's ``--json`` ones — except :meth:`Client.sample`, which returns arrays as
``GraspMenu.sample`` does. Poses are ``[x y z qw qx qy qz]`` (m, wxyz) or the CLI's string.

Errors are graspplan's: a 422 (bad input) raises :class:`ServiceInputError` (an
:class:`~graspplan.errors.InputError`) with the server's message and the field it names, any
other failure :class:`ServiceError` (a :class:`~graspplan.errors.GraspPlanError`) with the HTTP
status and the request id the server logged.
"""

from __future__ import annotations

import json
import os
import urllib.error
import urllib.request
from typing import Any

from graspplan.engine import PREGRASP_OFFSET
from graspplan.errors import GraspPlanError, InputError

__all__ = ["Client", "ServiceError", "ServiceInputError"]


class ServiceError(GraspPlanError):
    """The service answered with an error (or could not be reached: ``status`` None)."""

    def __init__(self, message: str, *, status: int | None = None,
                 request_id: str | None = None, field: str | None = None):
        super().__init__(message)
        self.status = status
        self.request_id = request_id
        self.field = field


class ServiceInputError(ServiceError, InputError):
    """The service rejected the request's input (HTTP 422 / 413); ``field`` names it."""


def _list(a) -> Any:
    """Arrays (numpy or nested sequences) as plain lists; strings and None unchanged."""
    if isinstance(a, (list, tuple)):
        return [_list(x) for x in a]
    return a.tolist() if hasattr(a, "tolist") else a


class Client:
    """The service at ``url`` (``http://127.0.0.1:8765`` by default).

    Parameters
    ----------
    url : str
    token : str, optional
        The bearer token (default: ``$GRASPPLAN_TOKEN`` when set).
    timeout : float
        [s] per request.
    """

    def __init__(self, url: str = "http://127.0.0.1:8765", token: str | None = None, *,
                 timeout: float = 120.0):
        self.url = url.rstrip("/")
        self.token = token if token is not None else os.environ.get("GRASPPLAN_TOKEN")
        self.timeout = float(timeout)

    # ------------------------------------------------------------------ transport
    def request(self, method: str, path: str, body: dict | None = None) -> dict:
        """One call: the JSON answer, or :class:`ServiceError` / :class:`ServiceInputError`."""
        data = None if body is None else json.dumps(body, allow_nan=False).encode("utf-8")
        req = urllib.request.Request(self.url + path, data=data, method=method)
        req.add_header("Accept", "application/json")
        if data is not None:
            req.add_header("Content-Type", "application/json")
        if self.token:
            req.add_header("Authorization", f"Bearer {self.token}")
        try:
            with urllib.request.urlopen(req, timeout=self.timeout) as resp:
                return json.loads(resp.read().decode("utf-8"))
        except urllib.error.HTTPError as e:
            raise self._error(e) from None
        except (urllib.error.URLError, OSError) as e:
            reason = getattr(e, "reason", e)
            if data is not None and isinstance(reason, (BrokenPipeError, ConnectionResetError)):
                raise ServiceInputError(f"the server closed the connection while the request "
                                        f"body of {len(data)} bytes was sent (over its size "
                                        f"limit?): {reason}", field=None) from None
            raise ServiceError(f"cannot reach graspplan serve at {self.url}: {reason}") from None

    @staticmethod
    def _error(e: urllib.error.HTTPError) -> ServiceError:
        try:
            doc = json.loads(e.read().decode("utf-8"))
        except (ValueError, OSError):
            doc = {}
        msg = doc.get("error") or doc.get("detail") or e.reason
        kw = {"status": e.code, "request_id": doc.get("request_id") or e.headers.get(
            "X-Request-ID"), "field": doc.get("field")}
        if e.code in (413, 422):
            return ServiceInputError(str(msg), **kw)
        return ServiceError(f"HTTP {e.code}: {msg}", **kw)

    # ------------------------------------------------------------------ the menu
    def health(self) -> dict:
        """``GET /health``: status, version, workers, objects, robots."""
        return self.request("GET", "/health")

    def objects(self) -> list[str]:
        """The objects on the menu, sorted (as ``GraspMenu.objects``)."""
        return [o["object"] for o in self.request("GET", "/objects")["objects"]]

    def clusters(self, obj: str) -> list[dict]:
        """One row per cluster (as ``GraspMenu.clusters``)."""
        from urllib.parse import quote

        return self.request("GET", f"/objects/{quote(obj, safe='')}/clusters")["clusters"]

    def sample(self, n: int, *, clusters=None, obj: str | None = None, seed: int = 0,
               object_pose=None):
        """``n`` grasp poses (object frame; the world with ``object_pose``) from the named
        clusters, by weight, as ``GraspMenu.sample``: (poses (n, 7), names (n,)) arrays.
        """
        import numpy as np

        doc = self.request("POST", "/sample", {"object": obj, "n": int(n), "seed": int(seed),
                                               "clusters": _list(clusters),
                                               "object_pose": _list(object_pose)})
        return np.array(doc["poses"], dtype=float), np.array(doc["clusters"])

    def classify(self, poses, obj: str | None = None, *, object_pose=None) -> dict:
        """Which grasp each hand pose (n, 7) is: names, labels ("none" outside every cluster),
        posterior (n, m), log_density (n,), inside (n, m).
        """
        import numpy as np

        rows = np.atleast_2d(np.asarray(poses, dtype=float)).tolist()
        return self.request("POST", "/classify", {"object": obj, "poses": rows,
                                                  "object_pose": _list(object_pose)})

    # ------------------------------------------------------------------ the robot
    def select(self, object_pose, *, obj: str | None = None, robot: str | None = None,
               base=None, table: float | None = None, scene: bool = True, clusters=None,
               candidates: int = 32, n: int = 5, pregrasp_offset: float = PREGRASP_OFFSET,
               seed: int = 0, q0=None, clearance: bool = True) -> dict:
        """Ranked reachable grasps (``graspplan select --json``): ``candidates`` (best first),
        ``sampled``, ``reachable``, ``unreachable``, ``rejected``, ``elapsed_s``, ``scene``;
        ``clearance=False`` skips the candidates' clearance (distances: the costly part).
        """
        return self.request("POST", "/select", {
            "object": obj, "robot": robot, "object_pose": _list(object_pose),
            "base": _list(base), "table": table, "scene": bool(scene),
            "clusters": _list(clusters), "candidates": int(candidates), "n": int(n),
            "pregrasp_offset": float(pregrasp_offset), "seed": int(seed),
            "q0": _list(q0), "clearance": bool(clearance)})

    def reach(self, target=None, *, robot: str | None = None, obj: str | None = None,
              object_pose=None, clusters=None, candidates: int = 32, base=None,
              table: float | None = None, scene: bool = True, q0=None, rate: float = 500.0,
              pregrasp_offset: float = PREGRASP_OFFSET, seed: int = 0,
              trajectory: bool = False) -> dict:
        """A simulated reach (``graspplan reach --json``) to ``target``, or to the best grasp of
        ``obj`` at ``object_pose``; with ``trajectory`` the joint path (``ts``, ``qs``).
        """
        return self.request("POST", "/reach", {
            "robot": robot, "target": _list(target), "object": obj,
            "object_pose": _list(object_pose), "clusters": _list(clusters),
            "candidates": int(candidates), "base": _list(base), "table": table,
            "scene": bool(scene), "q0": _list(q0), "rate": float(rate),
            "pregrasp_offset": float(pregrasp_offset), "seed": int(seed),
            "trajectory": bool(trajectory)})

    # ------------------------------------------------------------------ the scene
    def scene(self) -> dict:
        """The server's scene: table, obstacles (meshes by file name), version."""
        return self.request("GET", "/scene")

    def set_scene(self, obstacles=(), *, table: float | None = None) -> dict:
        """Replace the scene's obstacles (dicts: ``kind`` box / cylinder / sphere / capsule /
        mesh, ``pose``, ``size`` / ``radius`` / ``length`` / ``file`` (a name in the server's
        --mesh-dir) / ``scale``, ``name``) and its table height.
        """
        obs = [{k: _list(v) for k, v in o.items()} for o in obstacles]
        return self.request("POST", "/scene", {"table": table, "obstacles": obs})
