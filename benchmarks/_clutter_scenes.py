"""Seeded cluttered scenes for ``benchmarks/clutter.py``: five families, each with grasp poses
inside its clutter.

Every scene is a scene document (``docs/scene-format.md``: ``{"table": 0.0, "box": [...],
"cylinder": [...], "sphere": [...]}``) for a robot standing at the world origin on a table at
z = 0, built by a family function ``f(rng) -> (doc, grasps)`` where ``grasps(rng)`` draws one
grasp pose (a 4x4 world transform of the grasp frame: +z the approach, +y the closing
direction) inside the clutter:

- ``shelf``: shelves with 2-4 tiers, each board its own depth, side walls and a back, in front
  of the robot at a random distance and yaw; the grasp between two boards, hand horizontal;
- ``cage``: four posts, bottom and top frames and a few side / top bars around the grasp
  region; the grasp inside it, from the top or through a side opening;
- ``box``: an open bin (on the table or on a stand) at a random place and yaw; the grasp inside
  it, from above, below the rim;
- ``table``: a pick among 5-10 random boxes, cylinders and spheres around a removed target
  (the grasp at the target: from the top or the side);
- ``under``: a second, raised table top on four legs; the grasp under it, hand horizontal.
"""

from __future__ import annotations

import math

import numpy as np

FAMILIES = ("shelf", "cage", "box", "table", "under")

T = 0.02  # [m] board / bar thickness


def _rz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot(axis, angle: float) -> np.ndarray:
    """Rodrigues: the rotation by ``angle`` about the unit ``axis``."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def grasp_frame(approach, closing, p) -> np.ndarray:
    """The 4x4 grasp frame: +z along ``approach``, +y along ``closing`` (orthogonalised)."""
    z = np.asarray(approach, float)
    z = z / np.linalg.norm(z)
    y = np.asarray(closing, float)
    y = y - (y @ z) * z
    y = y / np.linalg.norm(y)
    M = np.eye(4)
    M[:3, :3] = np.column_stack([np.cross(y, z), y, z])
    M[:3, 3] = p
    return M


class _Frame:
    """A structure's frame on the table: origin ``p0`` (3,), yaw about world z."""

    def __init__(self, p0, yaw: float):
        self.p0, self.yaw, self.R = np.asarray(p0, float), float(yaw), _rz(yaw)

    def point(self, local) -> np.ndarray:
        return self.p0 + self.R @ np.asarray(local, float)

    def vec(self, local) -> np.ndarray:
        return self.R @ np.asarray(local, float)

    def pose(self, local, yaw: float = 0.0) -> list[float]:
        p = self.point(local)
        a = self.yaw + yaw
        return [*map(float, p), math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)]


def _box(name, size, pose) -> dict:
    return {"name": name, "size": [float(s) for s in size], "pose": pose}


def _doc(boxes=(), cylinders=(), spheres=()) -> dict:
    d: dict = {"table": 0.0}
    if boxes:
        d["box"] = list(boxes)
    if cylinders:
        d["cylinder"] = list(cylinders)
    if spheres:
        d["sphere"] = list(spheres)
    return d


def _jitter(rng, R, tilt: float, roll: float) -> np.ndarray:
    """``R`` (3x3 grasp axes) tilted by up to ``tilt`` about a random horizontal axis, then
    rolled by up to ``roll`` about its approach.
    """
    ax = _rz(rng.uniform(-math.pi, math.pi)) @ np.array([1.0, 0.0, 0.0])
    R = _rot(ax, rng.uniform(0.0, tilt)) @ R
    return R @ _rot([0, 0, 1], rng.uniform(-roll, roll))


def _horizontal_grasp(rng, F: _Frame, p_local, yaw_spread=0.35, pitch=0.2, roll=0.3):
    """A grasp at ``p_local`` approaching along the frame's +x, fingers closing horizontally."""
    yaw = F.yaw + rng.uniform(-yaw_spread, yaw_spread)
    a = _rz(yaw) @ _ry(rng.uniform(-pitch, pitch)) @ np.array([1.0, 0.0, 0.0])
    c = _rz(yaw) @ np.array([0.0, 1.0, 0.0])
    M = grasp_frame(a, c, F.point(p_local))
    M[:3, :3] = M[:3, :3] @ _rot([0, 0, 1], rng.uniform(-roll, roll))
    return M


def _top_grasp(rng, p, tilt=0.35):
    """A grasp at ``p`` (world) from above, any yaw, tilted by up to ``tilt``."""
    yaw = rng.uniform(-math.pi, math.pi)
    M = grasp_frame([0.0, 0.0, -1.0], _rz(yaw) @ np.array([0.0, 1.0, 0.0]), p)
    M[:3, :3] = _jitter(rng, M[:3, :3], tilt, 0.0)
    return M


def _place(rng, dist, spread):
    """A frame ``dist`` in front of the robot (bearing within ``spread``), facing it."""
    bearing = rng.uniform(-spread, spread)
    return _Frame([dist * math.cos(bearing), dist * math.sin(bearing), 0.0], bearing)


# ------------------------------------------------------------------------------ the families
def shelf(rng):
    """Shelves with 2-4 tiers of varying depth, open towards the robot."""
    F = _place(rng, rng.uniform(0.42, 0.62), 0.7)
    n = int(rng.integers(2, 5))
    W = rng.uniform(0.5, 0.9)
    z = [rng.uniform(0.0, 0.25)]
    for _ in range(n):
        z.append(z[-1] + rng.uniform(0.2, 0.32))
    depth = rng.uniform(0.22, 0.42, size=n + 1)
    D = float(depth.max())
    H = z[-1] + T / 2
    boxes = [_box(f"board{k}", [depth[k], W, T], F.pose([depth[k] / 2, 0.0, z[k]]))
             for k in range(n + 1)]
    boxes += [_box("side-left", [D, T, H], F.pose([D / 2, W / 2 + T / 2, H / 2])),
              _box("side-right", [D, T, H], F.pose([D / 2, -W / 2 - T / 2, H / 2])),
              _box("back", [T, W + 2 * T, H], F.pose([D + T / 2, 0.0, H / 2]))]
    if z[0] - T / 2 > 0.05:  # a plinth under a raised bottom board
        boxes.append(_box("plinth", [D, W, z[0] - T / 2], F.pose([D / 2, 0.0, (z[0] - T / 2) / 2])))

    def grasps(rng):
        k = int(rng.integers(0, n))
        gap = z[k + 1] - z[k] - T
        p = [rng.uniform(0.04, max(0.05, min(0.16, depth[k] - 0.06))),
             rng.uniform(-W / 2 + 0.12, W / 2 - 0.12),
             z[k] + T / 2 + rng.uniform(0.35, 0.65) * gap]
        return _horizontal_grasp(rng, F, p)

    return _doc(boxes), grasps


def cage(rng):
    """A cage of posts, bottom and top frames and a few bars, with openings."""
    F = _place(rng, rng.uniform(0.45, 0.65), 0.8)
    F = _Frame(F.p0, F.yaw + rng.uniform(-0.5, 0.5))
    sx, sy = rng.uniform(0.3, 0.44, size=2)
    H = rng.uniform(0.3, 0.5)
    boxes, cyl = [], []
    for i, (x, y) in enumerate([(sx, sy), (sx, -sy), (-sx, sy), (-sx, -sy)]):
        cyl.append({"name": f"post{i}", "radius": 0.012, "length": float(H),
                    "pose": F.pose([x / 2, y / 2, H / 2])})
    for zz, what in ((T / 2, "bottom"), (H, "top")):
        boxes += [_box(f"{what}-front", [T, sy, T], F.pose([-sx / 2, 0.0, zz])),
                  _box(f"{what}-back", [T, sy, T], F.pose([sx / 2, 0.0, zz])),
                  _box(f"{what}-left", [sx, T, T], F.pose([0.0, sy / 2, zz])),
                  _box(f"{what}-right", [sx, T, T], F.pose([0.0, -sy / 2, zz]))]
    # side bars: front (towards the robot) seldom, the others often
    for side, prob in (("front", 0.25), ("back", 0.6), ("left", 0.6), ("right", 0.6)):
        for j in range(2):
            if rng.random() > prob / (j + 1):
                continue
            zz = rng.uniform(0.12, H - 0.08)
            if side in ("front", "back"):
                x = -sx / 2 if side == "front" else sx / 2
                boxes.append(_box(f"bar-{side}{j}", [T, sy, T], F.pose([x, 0.0, zz])))
            else:
                y = sy / 2 if side == "left" else -sy / 2
                boxes.append(_box(f"bar-{side}{j}", [sx, T, T], F.pose([0.0, y, zz])))
    if rng.random() < 0.4:  # a bar across the top
        off = rng.uniform(-0.3, 0.3)
        if rng.random() < 0.5:
            boxes.append(_box("bar-top", [sx, T, T], F.pose([0.0, off * sy, H])))
        else:
            boxes.append(_box("bar-top", [T, sy, T], F.pose([off * sx, 0.0, H])))

    def grasps(rng):
        p_local = [rng.uniform(-0.25, 0.25) * sx, rng.uniform(-0.25, 0.25) * sy,
                   rng.uniform(0.06, min(0.2, H - 0.1))]
        p = F.point(p_local)
        if rng.random() < 0.5:
            return _top_grasp(rng, p, tilt=0.3)
        G = _Frame(F.p0, math.atan2(p[1], p[0]))  # horizontal, from the robot's side
        return _horizontal_grasp(rng, G, G.R.T @ (p - G.p0), yaw_spread=0.3, pitch=0.25)

    return _doc(boxes, cyl), grasps


def box(rng):
    """An open box (a bin) to reach into, on the table or on a stand."""
    F = _place(rng, rng.uniform(0.4, 0.62), 0.9)
    F = _Frame(F.p0, rng.uniform(-math.pi, math.pi))
    L, W = rng.uniform(0.22, 0.42, size=2)
    h = rng.uniform(0.1, 0.28)
    t = 0.015
    zb = 0.0 if rng.random() < 0.5 else rng.uniform(0.05, 0.2)
    boxes = [_box("bin-floor", [L + 2 * t, W + 2 * t, t], F.pose([0.0, 0.0, zb + t / 2])),
             _box("bin-wall-x+", [t, W + 2 * t, h], F.pose([L / 2 + t / 2, 0.0, zb + h / 2])),
             _box("bin-wall-x-", [t, W + 2 * t, h], F.pose([-L / 2 - t / 2, 0.0, zb + h / 2])),
             _box("bin-wall-y+", [L, t, h], F.pose([0.0, W / 2 + t / 2, zb + h / 2])),
             _box("bin-wall-y-", [L, t, h], F.pose([0.0, -W / 2 - t / 2, zb + h / 2]))]
    if zb > 0:
        boxes.append(_box("stand", [L * 0.8, W * 0.8, zb], F.pose([0.0, 0.0, zb / 2])))

    def grasps(rng):
        p = F.point([rng.uniform(-1, 1) * max(0.0, L / 2 - 0.07),
                     rng.uniform(-1, 1) * max(0.0, W / 2 - 0.07),
                     zb + t + rng.uniform(0.03, 0.07)])
        return _top_grasp(rng, p, tilt=0.35)

    return _doc(boxes), grasps


def table(rng):
    """A pick among 5-10 random primitives around a (removed) target on the table."""
    rho, bearing = rng.uniform(0.35, 0.65), rng.uniform(-1.0, 1.0)
    c = np.array([rho * math.cos(bearing), rho * math.sin(bearing)])
    rt, ht = rng.uniform(0.02, 0.035), rng.uniform(0.08, 0.2)  # the target's radius, height
    n = int(rng.integers(5, 11))
    boxes, cyl, sph = [], [], []
    placed: list[tuple[np.ndarray, float]] = []
    for i in range(n):
        for _ in range(20):
            kind = ("box", "cylinder", "sphere")[int(rng.integers(0, 3))]
            if kind == "box":
                size = [rng.uniform(0.04, 0.12), rng.uniform(0.04, 0.12), rng.uniform(0.05, 0.25)]
                r = 0.5 * math.hypot(size[0], size[1])
            elif kind == "cylinder":
                rad, length = rng.uniform(0.02, 0.05), rng.uniform(0.08, 0.3)
                r = rad
            else:
                rad = rng.uniform(0.03, 0.07)
                r = rad
            d, ang = rng.uniform(rt + r + 0.03, rt + r + 0.25), rng.uniform(-math.pi, math.pi)
            xy = c + d * np.array([math.cos(ang), math.sin(ang)])
            if np.linalg.norm(xy) < 0.22 + r:  # not on the robot's base
                continue
            if any(np.linalg.norm(xy - q) < r + rq + 0.005 for q, rq in placed):
                continue
            placed.append((xy, r))
            yaw = rng.uniform(-math.pi, math.pi)
            q = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
            if kind == "box":
                boxes.append(_box(f"box{i}", size, [*map(float, xy), size[2] / 2, *q]))
            elif kind == "cylinder":
                cyl.append({"name": f"can{i}", "radius": float(rad), "length": float(length),
                            "pose": [*map(float, xy), length / 2, *q]})
            else:
                sph.append({"name": f"ball{i}", "radius": float(rad),
                            "pose": [*map(float, xy), float(rad), 1.0, 0.0, 0.0, 0.0]})
            break

    def grasps(rng):
        if rng.random() < 0.5:
            return _top_grasp(rng, [c[0], c[1], ht - rng.uniform(0.02, 0.04)], tilt=0.3)
        G = _Frame([c[0], c[1], 0.0], math.atan2(c[1], c[0]))
        return _horizontal_grasp(rng, G, [0.0, 0.0, ht * rng.uniform(0.4, 0.7)],
                                 yaw_spread=0.4, pitch=0.3)

    return _doc(boxes, cyl, sph), grasps


def under(rng):
    """A pick from under a second, raised table top on four legs."""
    d = rng.uniform(0.3, 0.45)
    F = _place(rng, d, 0.6)
    X, Y = rng.uniform(0.4, 0.7), rng.uniform(0.6, 1.0)
    h = rng.uniform(0.3, 0.5)  # the top surface
    th = 0.03
    boxes = [_box("top", [X, Y, th], F.pose([X / 2, 0.0, h - th / 2]))]
    leg = h - th
    for i, (x, y) in enumerate([(0.03, Y / 2 - 0.03), (0.03, -Y / 2 + 0.03),
                                (X - 0.03, Y / 2 - 0.03), (X - 0.03, -Y / 2 + 0.03)]):
        boxes.append(_box(f"leg{i}", [0.04, 0.04, leg], F.pose([x, y, leg / 2])))

    def grasps(rng):
        p = [rng.uniform(0.06, 0.22), rng.uniform(-1, 1) * (Y / 2 - 0.15),
             rng.uniform(0.06, max(0.07, h - th - 0.09))]
        return _horizontal_grasp(rng, F, p, yaw_spread=0.35, pitch=0.15)

    return _doc(boxes), grasps


GENERATORS = {"shelf": shelf, "cage": cage, "box": box, "table": table, "under": under}
