# /// script
# dependencies = ["graspplan"]
# ///
"""Learn a grasp menu from demonstrations (the seed's model selection).

A synthetic teacher demonstrates a hammer for ~5 minutes at 15 Hz; the learner fits every
mixture structure up to M clusters, Ω restarts each, and keeps the best by ICL.

    python examples/01_learn_menu.py [OUT.json]          # the seed's protocol (M = 10, Ω = 80)
    python examples/01_learn_menu.py [OUT.json] --quick  # M = 4, Ω = 8

The model goes to OUT.json, by default into a new temporary folder (printed).
"""

import sys
import tempfile
from pathlib import Path

from graspplan import from_mixture, select_model, split_demonstrations
from graspplan.synthetic import simulate


def main(out: str | None = None, quick: bool = False) -> None:
    demos = simulate("hammer", seed=0)  # object-frame hand poses, split 1000/250/250
    train, val1, val2 = split_demonstrations(demos)
    res = select_model(train, val1, val2,
                       max_clusters=4 if quick else 10,  # M [clusters]
                       restarts=8 if quick else 80,  # Ω [EM initialisations per structure]
                       weight_ratio=5.0)  # λ: drop structures with max(w)/min(w) >= λ
    print(f"selected {res.structure} ({res.fits} EM fits in {res.elapsed:.1f} s)")
    model = from_mixture(res.model, obj="hammer")
    for c in model.clusters:
        print(f"  {c.name}: {c.orientation.type:6s} weight {c.weight:.2f} "
              f"mean {c.mean.round(3)} [m], kappa {c.orientation.concentration:.0f}")
    path = Path(out) if out else Path(tempfile.mkdtemp(prefix="graspplan-")) / "hammer.json"
    model.save(path)
    print(f"wrote {path}")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(args[0] if args else None, quick="--quick" in sys.argv)
