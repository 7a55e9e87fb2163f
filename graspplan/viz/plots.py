"""Static figures of an affordance model, like the seed's Fig. 3/7/8/10 (matplotlib, Agg).

Left panel: the grasp positions in the object frame (demonstrations coloured by their most
likely cluster) with each cluster's 1-σ ellipsoid and the object's geometry. Right panel: the
grasp orientations as the palm (approach, grasp-frame +z) direction on the unit sphere; a
girdle cluster is the circle its palm direction sweeps about the free axis, a Watson cluster
its mean direction (a star). One colour per cluster.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from graspplan import quaternion as quat
from graspplan.errors import InputError

__all__ = [
    "plot_model",
    "palm_directions",
    "girdle_palm_circle",
    "ellipsoid_mesh",
    "reachability_heatmap_paths",
    "plot_reachability_heatmaps",
    "write_reachability_heatmaps",
]

_Z = np.array([0.0, 0.0, 1.0])


def _pyplot():
    """matplotlib.pyplot on the Agg backend, or an ImportError saying what to install."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("plotting needs matplotlib; try 'pip install graspplan[plot]'") from e
    return plt


def palm_directions(quats) -> NDArray:
    """The grasp frame's +z (palm → object) in the object frame, (n, 4) → (n, 3)."""
    q = np.asarray(quats, float)
    return quat.rotate(q, np.broadcast_to(_Z, q.shape[:-1] + (3,)))


def girdle_palm_circle(axes, n: int = 181) -> NDArray:
    """Palm directions along a girdle's great circle ``cos θ u₁ + sin θ u₂``, shape (n, 3)."""
    u = np.asarray(axes, float)
    th = np.linspace(0, np.pi, n)  # θ ∈ [0, π] covers every rotation once
    q = np.cos(th)[:, None] * u[0] + np.sin(th)[:, None] * u[1]
    return palm_directions(q)


def ellipsoid_mesh(mean, cov, n: int = 20):
    """x, y, z arrays (n, n) of the 1-σ ellipsoid surface of a 3-D Gaussian."""
    w, v = np.linalg.eigh(np.asarray(cov, float))
    r = np.sqrt(np.clip(w, 0, None))
    uu, vv = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n))
    sph = np.stack([np.cos(uu) * np.sin(vv), np.sin(uu) * np.sin(vv), np.cos(vv)], axis=-1)
    pts = (sph * r) @ v.T + np.asarray(mean, float)
    return pts[..., 0], pts[..., 1], pts[..., 2]


def _draw_geometry(ax, geometry):
    for g in geometry or []:
        pose = np.asarray(g.get("pose", [0, 0, 0, 1, 0, 0, 0]), float)
        rot = quat.to_matrix(pose[3:])
        color = g.get("color", "#888888")
        shape = g.get("shape")
        if shape == "box":
            sx, sy, sz = np.asarray(g["size"], float) / 2
            c = np.array([[i, j, k] for i in (-sx, sx) for j in (-sy, sy) for k in (-sz, sz)])
            c = c @ rot.T + pose[:3]
            for a in range(8):
                for b in range(a + 1, 8):
                    if bin(a ^ b).count("1") == 1:
                        ax.plot(*c[[a, b]].T, color=color, lw=0.8, alpha=0.6)
        elif shape == "cylinder":
            r, h = float(g["radius"]), float(g["length"])
            t = np.linspace(0, 2 * np.pi, 40)
            for zz in (-h / 2, h / 2):
                ring = np.stack([r * np.cos(t), r * np.sin(t), np.full_like(t, zz)], -1)
                ax.plot(*(ring @ rot.T + pose[:3]).T, color=color, lw=0.8, alpha=0.6)
            for a in np.linspace(0, 2 * np.pi, 8, endpoint=False):
                seg = np.array([[r * np.cos(a), r * np.sin(a), -h / 2],
                                [r * np.cos(a), r * np.sin(a), h / 2]])
                ax.plot(*(seg @ rot.T + pose[:3]).T, color=color, lw=0.6, alpha=0.5)
        elif shape == "sphere":
            x, y, z = ellipsoid_mesh(pose[:3], float(g["radius"]) ** 2 * np.eye(3), 12)
            ax.plot_wireframe(x, y, z, color=color, lw=0.4, alpha=0.4)


def _equal_box(ax, pts):
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c, r = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-3) * 1.1
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.set_box_aspect((1, 1, 1))


def plot_model(model, path=None, *, demos=None, title: str | None = None, max_points=1500):
    """Draw ``model`` (and optionally its demonstrations) and save it to ``path`` (PNG).

    Parameters
    ----------
    model : graspplan.model.AffordanceModel
    path : str or Path or file-like, optional
    demos : ndarray of shape (n_samples, 7), optional
        Object-frame grasp poses, coloured by their most likely cluster.
    title : str, optional
    max_points : int
        At most this many demonstrations are drawn (evenly spaced).

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = _pyplot()
    colors = plt.get_cmap("tab10").colors
    clusters = list(model.clusters)
    fig = plt.figure(figsize=(12, 5.6))
    # draw in call order: demonstrations first, the clusters on top
    ax1 = fig.add_subplot(1, 2, 1, projection="3d", computed_zorder=False)
    ax2 = fig.add_subplot(1, 2, 2, projection="3d", computed_zorder=False)
    pts = [c.mean for c in clusters]
    if demos is not None and len(demos):
        X = np.asarray(demos, float)
        if len(X) > max_points:
            X = X[np.linspace(0, len(X) - 1, max_points).astype(int)]
        lab = model.to_mixture().predict(X)
        col = [colors[k % 10] for k in lab]
        ax1.scatter(*X[:, :3].T, c=col, s=2, alpha=0.2, depthshade=False)
        ax2.scatter(*palm_directions(X[:, 3:]).T, c=col, s=2, alpha=0.25, depthshade=False)
        pts.extend(X[:, :3])
    geo = model.extra.get("geometry") if hasattr(model, "extra") else None
    _draw_geometry(ax1, geo)
    for g in geo or []:
        pts.append(np.asarray(g.get("pose", [0, 0, 0])[:3], float))
    # sphere wireframe
    x, y, z = ellipsoid_mesh(np.zeros(3), np.eye(3), 24)
    ax2.plot_wireframe(x, y, z, color="#cccccc", lw=0.3, alpha=0.5)
    for k, c in enumerate(clusters):
        col = colors[k % 10]
        ex, ey, ez = ellipsoid_mesh(c.mean, c.covariance, 16)
        ax1.plot_surface(ex, ey, ez, color=col, alpha=0.3, linewidth=0, shade=True)
        ax1.plot_wireframe(ex, ey, ez, color="k", alpha=0.35, linewidth=0.3)
        ax1.scatter(*c.mean, color=col, s=25, marker="o", edgecolors="k", linewidths=0.5)
        lbl = f"{c.name} ({c.orientation.type}, w={c.weight:.2f})"
        if c.orientation.type == "girdle":
            circ = girdle_palm_circle(c.orientation.axes)
            ax2.plot(*circ.T, color=col, lw=2.5, label=lbl)
        else:
            d = palm_directions(c.orientation.mode)
            ax2.scatter(*d, color=col, s=160, marker="*", edgecolors="k", linewidths=0.6,
                        label=lbl, depthshade=False)
    _equal_box(ax1, np.asarray(pts))
    for ax in (ax1, ax2):
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z")
    ax1.set_title("grasp positions [m] and 1-σ ellipsoids", fontsize=10)
    ax2.set_title("palm directions (grasp +z): girdle circles, Watson means", fontsize=10)
    ax2.set_xlim(-1, 1)
    ax2.set_ylim(-1, 1)
    ax2.set_zlim(-1, 1)
    ax2.set_box_aspect((1, 1, 1))
    ax2.legend(loc="upper left", bbox_to_anchor=(0.95, 1.0), fontsize=8)
    fig.suptitle(title or f"{model.object}: {len(clusters)} clusters")
    fig.tight_layout()
    if path is not None:
        if hasattr(path, "write"):
            fig.savefig(path, dpi=110, format="png")
        else:
            import io

            from graspplan._io import atomic_write_bytes

            buf = io.BytesIO()
            fig.savefig(buf, dpi=110, format="png")
            atomic_write_bytes(path, buf.getvalue())
        plt.close(fig)
    return fig


# --------------------------------------------------------------------------------------------
# Reachability heatmaps (graspplan.reachability.ReachabilityReport)
# --------------------------------------------------------------------------------------------
def _safe(name: str) -> str:
    """A file-name-safe version of a cluster name."""
    import re

    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name) or "cluster"


def reachability_heatmap_paths(report, path: str | Path) -> dict[str, Path]:
    """The PNG of each cluster (and ``overall``) for a ``--plot`` path ``DIR/STEM.png``.

    Returns
    -------
    dict
        ``{cluster name or "overall": DIR/STEM-NAME.png}``.
    """
    path = Path(path)
    suffix = path.suffix or ".png"
    names = [*report.clusters, "overall"]
    return {n: path.with_name(f"{path.stem}-{_safe(n)}{suffix}") for n in names}


def plot_reachability_heatmaps(report) -> dict[str, bytes]:
    """PNG heatmaps of the reachable fraction over the table, one per cluster and overall.

    Each figure has one panel per yaw and one for the mean over the yaws; x and y are the world
    coordinates of the object frame's origin, the robot base is marked.

    Returns
    -------
    dict
        ``{cluster name or "overall": PNG bytes}`` (nothing written: see
        :func:`write_reachability_heatmaps`).

    Raises
    ------
    ImportError
        Without matplotlib (``pip install graspplan[plot]``).
    """
    import io

    plt = _pyplot()

    g = report.placements
    xs, ys = g.xs, g.ys
    dx = (xs[1] - xs[0]) if len(xs) > 1 else 0.05
    dy = (ys[1] - ys[0]) if len(ys) > 1 else 0.05
    extent = (xs[0] - dx / 2, xs[-1] + dx / 2, ys[0] - dy / 2, ys[-1] + dy / 2)
    maps = {n: report.fraction[c] for c, n in enumerate(report.clusters)}
    maps["overall"] = report.overall
    out = {}
    for name, m in maps.items():
        panels = [(f"yaw {math.degrees(a):.0f}°", m[k]) for k, a in enumerate(g.yaw_angles)]
        if g.yaws > 1:
            panels.append(("mean over yaws", m.mean(axis=0)))
        fig, axs = plt.subplots(1, len(panels), figsize=(3.2 * len(panels) + 1.0, 3.6),
                                squeeze=False, constrained_layout=True)
        im = None
        for ax, (title, a) in zip(axs[0], panels):
            im = ax.imshow(a, origin="lower", extent=extent, vmin=0.0, vmax=1.0,
                           cmap="viridis", interpolation="nearest", aspect="equal")
            ax.plot(report.base[0], report.base[1], marker="^", color="red", ms=8,
                    linestyle="none")
            ax.set_title(title, fontsize=9)
            ax.set_xlabel("x [m]")
            ax.set_xlim(min(extent[0], report.base[0] - 0.05), extent[1])
            ax.set_ylim(min(extent[2], report.base[1] - 0.05),
                        max(extent[3], report.base[1] + 0.05))
        axs[0][0].set_ylabel("y [m]")
        fig.colorbar(im, ax=axs[0].tolist(), shrink=0.8, label="reachable fraction")
        what = "menu-weighted, all clusters" if name == "overall" else name
        fig.suptitle(f"{report.object} on {report.robot}: {what} "
                     f"({report.samples} grasps per placement, z {g.region[4]:.3g} m)",
                     fontsize=10)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=100)
        plt.close(fig)
        out[name] = buf.getvalue()
    return out


def write_reachability_heatmaps(report, path: str | Path) -> dict[str, Path]:
    """Render every heatmap, then write each atomically next to ``path``.

    The file names are :func:`reachability_heatmap_paths`'s.

    Returns
    -------
    dict
        ``{cluster name or "overall": path written}``.
    """
    from graspplan._io import atomic_write_bytes

    paths = reachability_heatmap_paths(report, path)
    folder = Path(path).parent if str(Path(path).parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"--plot: folder {folder} does not exist")
    pngs = plot_reachability_heatmaps(report)
    for name, data in pngs.items():
        atomic_write_bytes(paths[name], data)
    return paths
