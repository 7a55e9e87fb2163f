"""Compute a robot's disabled self-collision pairs the MoveIt Setup Assistant way; write an SRDF.

For a robot whose package ships no SRDF (the xArm7 of example-robot-data)::

    python -m graspplan.tools.disabled_pairs xarm7 -o robots/xarm7.srdf

A pair of links (both with collision geometry) is disabled when it is

- **Adjacent**: connected by a joint, or through links that have no collision geometry;
- **Never** in collision over ``samples`` random configurations (uniform in the joint limits,
  seeded: ``numpy.random.default_rng(seed)``);
- **Always** in collision over those configurations.

MoveIt's fourth rule ("Default": in contact at the default state) is not used. On the Panda
this reproduces MoveIt's own SRDF (example-robot-data's ``panda.srdf``) pair for pair and reason
for reason, but for its three "Default" pairs (``tests/test_collision.py``).

The robot's locked joints (and the gripper, at ``fingers``) are held fixed, as in
:class:`graspplan.robot.collision.CollisionChecker`. The samples are drawn as one
``(samples, nq)`` array, so the first ``k`` rows for a seed are the configurations a run with
``samples=k`` sees (``tests/test_collision.py`` relies on it).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from graspplan.errors import GraspPlanError
from graspplan.robot.geometry import adjacent_links, robot_collision_model
from graspplan.robot.robot import Robot, load_robot

__all__ = ["adjacent_links", "sample_configurations", "link_collisions",
           "compute_disabled_pairs", "srdf_text", "main"]

DEFAULT_SAMPLES = 10_000
DEFAULT_SEED = 0


def sample_configurations(robot: Robot, samples: int, seed: int) -> np.ndarray:
    """``samples`` configurations (samples, nq), uniform in the joint limits (a continuous
    joint in (−π, π]), seeded.
    """
    return robot.random_configuration(np.random.default_rng(seed), samples)


def link_collisions(robot: Robot, qs: np.ndarray, *, fingers="open",
                    skip: set[frozenset[str]] | None = None
                    ) -> tuple[list[frozenset[str]], np.ndarray]:
    """Which link pairs collide at each configuration (coal through Pinocchio).

    Pairs in ``skip`` (e.g. the adjacent ones, whose meshes touch and are slow to test) are
    listed but never tested (their column stays False).

    Returns
    -------
    pairs : list of frozenset, length n_pairs
        Every pair of distinct links with collision geometry.
    hits : ndarray of shape (n_configurations, n_pairs), bool
    """
    model, rgeom = robot_collision_model(robot, fingers)
    gm = rgeom.copy()
    links = [model.frames[go.parentFrame].name for go in gm.geometryObjects]
    names = sorted(set(links))
    pairs = [frozenset((a, b)) for i, a in enumerate(names) for b in names[i + 1:]]
    index = {p: k for k, p in enumerate(pairs)}
    geo_pair = []
    for i in range(len(links)):
        for j in range(i + 1, len(links)):
            p = frozenset((links[i], links[j]))
            if links[i] != links[j] and not (skip and p in skip):
                gm.addCollisionPair(pin.CollisionPair(i, j))
                geo_pair.append(index[frozenset((links[i], links[j]))])
    data, gd = model.createData(), pin.GeometryData(gm)
    hits = np.zeros((len(qs), len(pairs)), dtype=bool)
    results = gd.collisionResults
    for n, q in enumerate(np.asarray(qs, dtype=float)):
        pin.computeCollisions(model, data, gm, gd, q, False)
        for k, col in enumerate(geo_pair):
            if results[k].isCollision():
                hits[n, col] = True
    return pairs, hits


def compute_disabled_pairs(robot: Robot, *, samples: int = DEFAULT_SAMPLES,
                           seed: int = DEFAULT_SEED, fingers="open") -> dict[frozenset[str], str]:
    """The disabled link pairs and why: ``{frozenset({a, b}): "Adjacent" | "Never" | "Always"}``."""
    qs = sample_configurations(robot, samples, seed)
    adjacent = set(adjacent_links(robot))
    pairs, hits = link_collisions(robot, qs, fingers=fingers, skip=adjacent)
    out: dict[frozenset[str], str] = {}
    for k, p in enumerate(pairs):
        if p in adjacent:
            out[p] = "Adjacent"
        elif not hits[:, k].any():
            out[p] = "Never"
        elif hits[:, k].all():
            out[p] = "Always"
    return out


def srdf_text(robot: Robot, disabled: dict[frozenset[str], str], *, samples: int,
              seed: int) -> str:
    """An SRDF holding only the disabled pairs (sorted), with a header saying how it was made."""
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        # (an XML comment may not hold a double hyphen: no command-line options in it)
        f"<!-- Disabled self-collision pairs of {robot.name} ({robot.urdf_path.name}), computed by",
        f"     python -m graspplan.tools.disabled_pairs {robot.name} with samples={samples},",
        f"     seed={seed} (MoveIt Setup Assistant's rule: adjacent links, and pairs never or",
        "     always in collision over the random configurations). Do not edit by hand. -->",
        f'<robot name="{robot.name}">',
    ]
    for p in sorted(disabled, key=lambda s: tuple(sorted(s))):
        a, b = sorted(p)
        lines.append(f'    <disable_collisions link1="{a}" link2="{b}" reason="{disabled[p]}"/>')
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Write a robot's disabled collision pairs; returns the exit code."""
    ap = argparse.ArgumentParser(prog="python -m graspplan.tools.disabled_pairs",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("robot", help="a robot name or a robots/*.toml file")
    ap.add_argument("-o", "--output", help="the SRDF to write (default: stdout)")
    ap.add_argument("--samples", type=int, default=DEFAULT_SAMPLES)
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED)
    args = ap.parse_args(argv)
    if args.samples < 1:
        ap.error("--samples must be >= 1")
    try:
        robot = load_robot(args.robot)
    except GraspPlanError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    disabled = compute_disabled_pairs(robot, samples=args.samples, seed=args.seed)
    text = srdf_text(robot, disabled, samples=args.samples, seed=args.seed)
    if args.output:
        Path(args.output).write_text(text)
        print(f"{args.output}: {len(disabled)} disabled pairs", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
