"""The grasp-frame figure of the documentation (docs/grasp-frame.md), drawn with matplotlib.

Run by Sphinx's ``plot`` directive at build time; ``python docs/grasp_frame_figure.py OUT.png``
writes it alone. The convention drawn is DESIGN.md's: origin between the fingertips, +z the
approach direction (out of the palm), +y the closing direction, x = y × z.
"""

from __future__ import annotations

import sys

import matplotlib

if __name__ == "__main__":
    matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

#: [m] the hand's dimensions (a parallel-jaw hand, roughly the Panda's).
FINGER_GAP = 0.08  # between the finger pads, along y
FINGER = (0.02, 0.012, 0.065)  # finger box size x, y, z
PALM = (0.05, 0.16, 0.03)  # palm box size x, y, z
PREGRASP_OFFSET = 0.10  # graspplan's default, along -z
HANDLE_RADIUS = 0.016


def box_faces(center, size):
    """The six faces of an axis-aligned box, each an array of shape (4, 3)."""
    c, h = np.asarray(center, float), np.asarray(size, float) / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    v = c + corners * h  # (8, 3)
    quads = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    return [v[list(q)] for q in quads]


def draw(ax) -> None:
    """Draw the hand, a handle between its fingers and the grasp frame on a 3-D axes."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    hand = dict(facecolor="#b9c2cc", edgecolor="#4b5563", linewidth=0.6, alpha=0.55)
    tip_z = 0.01  # the fingertips are just past the grasp point along +z
    finger_z = tip_z - FINGER[2] / 2
    for side in (-1, 1):
        y = side * (FINGER_GAP / 2 + FINGER[1] / 2)
        ax.add_collection3d(Poly3DCollection(box_faces((0, y, finger_z), FINGER), **hand))
    palm_z = tip_z - FINGER[2] - PALM[2] / 2
    ax.add_collection3d(Poly3DCollection(box_faces((0, 0, palm_z), PALM), **hand))

    # the object: a handle along x, held between the finger pads
    t = np.linspace(0, 2 * np.pi, 40)
    x = np.linspace(-0.06, 0.06, 2)
    tt, xx = np.meshgrid(t, x)
    ax.plot_surface(xx, HANDLE_RADIUS * np.cos(tt), HANDLE_RADIUS * np.sin(tt),
                    color="#d97706", alpha=0.35, linewidth=0)

    # the grasp frame: x red, y green, z blue (the usual RGB order)
    length = 0.07
    labels = ((0, "#dc2626", "x = y × z", (0.085, -0.01, -0.012)),
              (1, "#16a34a", "+y  closing\n(finger → finger)", (0.0, 0.095, 0.0)),
              (2, "#2563eb", "+z  approach\n(out of the palm)", (0.0, 0.0, 0.085)))
    for axis, color, label, where in labels:
        d = np.zeros(3)
        d[axis] = length
        ax.quiver(0, 0, 0, *d, color=color, linewidth=2.2, arrow_length_ratio=0.18)
        ax.text(*where, label, color=color, fontsize=9, ha="center")
    ax.scatter([0], [0], [0], color="k", s=12)
    ax.text(0.0, -0.035, 0.012, "grasp point", fontsize=8, ha="center")

    # the pre-grasp point and the straight approach from it
    ax.plot([0, 0], [0, 0], [-PREGRASP_OFFSET, palm_z - PALM[2] / 2], color="#2563eb",
            linestyle=":", linewidth=1.2)
    ax.scatter([0], [0], [-PREGRASP_OFFSET], color="#2563eb", s=12)
    ax.text(0.0, 0.012, -PREGRASP_OFFSET - 0.004, "pre-grasp point\n(0.10 m back along −z)",
            fontsize=8)

    ax.set_xlim(-0.1, 0.1)
    ax.set_ylim(-0.12, 0.12)
    ax.set_zlim(-0.12, 0.1)
    ax.set_box_aspect((0.2, 0.24, 0.22))
    ax.set_xlabel("x [m]", fontsize=8)
    ax.set_ylabel("y [m]", fontsize=8)
    ax.set_zlabel("z [m]", fontsize=8)
    ax.tick_params(labelsize=6)
    ax.view_init(elev=16, azim=-28)


def figure():
    """The figure: one 3-D view of the hand and its grasp frame."""
    fig = plt.figure(figsize=(6.0, 5.0))
    ax = fig.add_subplot(projection="3d")
    draw(ax)
    ax.set_title("The grasp frame of a two-finger hand", fontsize=10)
    fig.tight_layout()
    return fig


if __name__ == "__main__" and len(sys.argv) > 1:
    figure().savefig(sys.argv[1], dpi=110)
else:
    figure()
