# /// script
# dependencies = ["graspplan[acronym]"]
# ///
"""A grasp menu from real grasp data: ACRONYM's simulated Panda grasps of a mug.

    python examples/05_acronym_menu.py [FILE.h5] [--quick]

FILE.h5 defaults to the Mug sample in ../shared/data/acronym/ (CC BY-NC 4.0, not shipped).
"""

import sys
from pathlib import Path

import numpy as np

from graspplan.learn.acronym import read_acronym
from graspplan.learn.selection import select_model

DEFAULT = Path(__file__).resolve().parents[2] / "shared" / "data" / "acronym"


def main(path: str | None = None, quick: bool = False) -> None:
    path = path or next(DEFAULT.glob("*.h5"))
    data = read_acronym(path)
    good = data.poses[data.success]  # grasp-frame poses of the grasps that held the mug
    rng = np.random.default_rng(0)
    good = good[rng.permutation(len(good))]
    n = len(good)
    train, val1, val2 = good[: n * 2 // 3], good[n * 2 // 3: n * 5 // 6], good[n * 5 // 6:]
    res = select_model(train, val1, val2, max_clusters=3 if quick else 10,
                       restarts=4 if quick else 80)
    print(f"{n} successful grasps of {Path(path).name[:30]}…: selected {res.structure}")
    bad = data.poses[~data.success]
    print(f"mean log-density: held-out successful {res.model.score(val2):.1f}, "
          f"failed {res.model.score(bad):.1f}")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(args[0] if args else None, quick="--quick" in sys.argv)
