"""coacd in a child process: ``python -m graspplan.sim._coacd IN.npz OUT.npz PARAMS_JSON``.

coacd's shared library clashes with the URDF parser Pinocchio loads (a URDF read after
``import coacd`` in the same process fails on its numbers), so :func:`graspplan.sim.mesh.
convex_parts` never imports coacd itself: it runs this module in a child process.
"""

from __future__ import annotations

import json
import sys

import numpy as np


def main(argv: list[str]) -> int:
    """Decompose the mesh in ``argv[0]`` (``vertices``, ``triangles``) into ``argv[1]``."""
    import coacd

    src, dst, params = argv[0], argv[1], json.loads(argv[2])
    with np.load(src) as z:
        v, t = z["vertices"], z["triangles"]
    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(v, t), **params)
    pieces = [np.asarray(pv, dtype=float).reshape(-1, 3) for pv, _ in parts if len(pv) >= 4]
    counts = np.array([len(p) for p in pieces], dtype=np.int64)
    flat = np.vstack(pieces) if pieces else np.zeros((0, 3))
    with open(dst, "wb") as f:
        np.savez(f, counts=counts, vertices=flat)
    return 0


if __name__ == "__main__":  # pragma: no cover - run as a child process
    sys.exit(main(sys.argv[1:]))
