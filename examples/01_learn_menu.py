# /// script
# dependencies = ["graspplan"]
# ///
"""Learn a grasp menu from demonstrations (the seed's model selection).

A synthetic teacher demonstrates a hammer for ~5 minutes at 15 Hz; the learner fits every
mixture structure up to M clusters, Ω restarts each, and keeps the best by ICL.

    python examples/01_learn_menu.py            # the seed's full protocol (M = 10, Ω = 80)
    python examples/01_learn_menu.py --quick    # M = 4, Ω = 8
"""

import sys

from graspplan.learn import from_mixture
from graspplan.learn.demos import split_demonstrations
from graspplan.learn.selection import select_model
from graspplan.synthetic import simulate


def main(quick: bool = False) -> None:
    demos = simulate("hammer", seed=0)  # object-frame hand poses, split 1000/250/250
    train, val1, val2 = split_demonstrations(demos)
    res = select_model(train, val1, val2,
                       max_clusters=4 if quick else 10,  # M [clusters]
                       restarts=8 if quick else 80,  # Ω [EM initialisations per structure]
                       weight_ratio=5.0)  # λ: drop structures with max(w)/min(w) >= λ
    print(f"selected {res.structure} ({res.fits} EM fits in {res.elapsed:.1f} s)")
    model = from_mixture(res.model, object="hammer")
    for c in model.clusters:
        print(f"  {c.name}: {c.orientation.type:6s} weight {c.weight:.2f} "
              f"mean {c.mean.round(3)} [m], kappa {c.orientation.concentration:.0f}")
    model.save("hammer_learned.json")
    print("wrote hammer_learned.json")


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
