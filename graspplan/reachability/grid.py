"""Object placements for reachability studies: a grid over a table region times K yaws."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from graspplan import quaternion as quat
from graspplan.errors import InputError

__all__ = ["DEFAULT_REGION", "DEFAULT_GRID", "DEFAULT_YAWS", "PlacementGrid"]

#: ``(xmin, xmax, ymin, ymax, z)`` [m]: a table in front of a robot at the world origin.
DEFAULT_REGION = (0.2, 0.8, -0.5, 0.5, 0.05)
#: Grid points along x and y.
DEFAULT_GRID = (8, 8)
#: Headings over a full turn about the world z axis.
DEFAULT_YAWS = 4

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class PlacementGrid:
    """Object placements: an ``nx × ny`` grid over a table region times ``yaws`` headings.

    Parameters
    ----------
    region : tuple of 5 floats
        ``(xmin, xmax, ymin, ymax, z)`` [m] in the world: the grid's extent and the height of
        the object frame's origin (the table surface plus the object's half thickness).
    nx, ny : int
        Grid points along x and y (ends included; a single point sits at ``xmin`` / ``ymin``).
    yaws : int
        Headings evenly spaced over a full turn about the world z axis, starting at 0.
    """

    region: tuple[float, float, float, float, float] = DEFAULT_REGION
    nx: int = DEFAULT_GRID[0]
    ny: int = DEFAULT_GRID[1]
    yaws: int = DEFAULT_YAWS

    def __post_init__(self):
        r = tuple(float(v) for v in self.region)
        if len(r) != 5 or not all(math.isfinite(v) for v in r):
            raise InputError(f"region: expected 5 finite numbers 'xmin xmax ymin ymax z' [m], "
                             f"got {self.region!r}")
        object.__setattr__(self, "region", r)
        for name in ("nx", "ny", "yaws"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise InputError(f"{name} must be an integer >= 1, got {v!r}")
            object.__setattr__(self, name, int(v))
        xmin, xmax, ymin, ymax, _ = r
        for lo, hi, n, ax in ((xmin, xmax, self.nx, "x"), (ymin, ymax, self.ny, "y")):
            if lo > hi or (lo == hi and n > 1):
                raise InputError(f"region: {ax}min must be < {ax}max (or equal with a single "
                                 f"grid point), got {lo} and {hi}")

    @property
    def xs(self) -> NDArray:
        """Grid x coordinates [m], shape (nx,)."""
        return np.linspace(self.region[0], self.region[1], self.nx) if self.nx > 1 \
            else np.array([self.region[0]])

    @property
    def ys(self) -> NDArray:
        """Grid y coordinates [m], shape (ny,)."""
        return np.linspace(self.region[2], self.region[3], self.ny) if self.ny > 1 \
            else np.array([self.region[2]])

    @property
    def yaw_angles(self) -> NDArray:
        """Headings [rad], shape (yaws,)."""
        return np.arange(self.yaws) * (_TWO_PI / self.yaws)

    @property
    def n_placements(self) -> int:
        return self.nx * self.ny * self.yaws

    def index(self, k: int, iy: int, ix: int) -> int:
        """The placement index of yaw ``k``, row ``iy``, column ``ix`` (the seed's spawn key)."""
        return (k * self.ny + iy) * self.nx + ix

    def object_poses(self, k: int, iy: int) -> NDArray:
        """The object poses ``[x y z qw qx qy qz]`` of row ``(k, iy)``, shape (nx, 7)."""
        q = quat.from_axis_angle([0.0, 0.0, 1.0], self.yaw_angles[k])
        out = np.empty((self.nx, 7))
        out[:, 0] = self.xs
        out[:, 1] = self.ys[iy]
        out[:, 2] = self.region[4]
        out[:, 3:] = q
        return out

    def to_dict(self) -> dict:
        return {"region": {"xmin": self.region[0], "xmax": self.region[1],
                           "ymin": self.region[2], "ymax": self.region[3], "z": self.region[4]},
                "grid": [self.nx, self.ny], "x": self.xs.tolist(), "y": self.ys.tolist(),
                "yaw_deg": np.rad2deg(self.yaw_angles).tolist()}

