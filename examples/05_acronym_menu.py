# /// script
# dependencies = ["graspplan[acronym]"]
# ///
"""A grasp menu from real grasp data: ACRONYM's simulated Panda grasps of a mug.

    python examples/05_acronym_menu.py [FILE.h5] [--quick]

FILE.h5 defaults to the sample that ``graspplan.learn.acronym.find_sample()`` finds: the file
or folder named by the environment variable GRASPPLAN_ACRONYM. The data set is CC BY-NC 4.0
and not shipped with graspplan: without it this script says where to get it and exits with
status 2.
"""

import sys
from pathlib import Path

import numpy as np

from graspplan import GraspPlanError, select_model
from graspplan.learn.acronym import SAMPLE_HINT, find_sample, read_acronym


def main(path: str | None = None, quick: bool = False) -> int:
    try:
        path = path or find_sample()
        if path is None:
            print(f"05_acronym_menu.py: no ACRONYM sample: {SAMPLE_HINT}", file=sys.stderr)
            return 2
        data = read_acronym(path)
    except GraspPlanError as e:  # a missing or broken file: say so, exit 2
        print(f"05_acronym_menu.py: {e} ({SAMPLE_HINT})", file=sys.stderr)
        return 2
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
    return 0


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    sys.exit(main(args[0] if args else None, quick="--quick" in sys.argv))
