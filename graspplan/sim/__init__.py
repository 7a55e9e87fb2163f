"""Physics verification of grasps in MuJoCo (the ``[sim]`` extra: ``mujoco``, ``coacd``).

- :mod:`graspplan.sim.hand`: the robot's hand from its URDF and robot file (palm, two jaws,
  pads, finger force);
- :mod:`graspplan.sim.objects`: the object (primitives or a mesh's convex decomposition) and
  its physical properties;
- :mod:`graspplan.sim.mesh`: reading meshes, coacd's decomposition cached by content hash;
- :mod:`graspplan.sim.world`: the MuJoCo model of the floating hand and object;
- :mod:`graspplan.sim.protocol`: the trial (close, lift, shake, swing, hold) and its verdict;
- :mod:`graspplan.sim.verify`: many grasps on an executor, in input order;
- :mod:`graspplan.sim.trials`: ``refine``'s trials and the experience section (the stroke
  rule);
- :mod:`graspplan.sim.success`: the success model p(firm) of a cluster's grasps;
- :mod:`graspplan.sim.ranking`: which clusters ``select`` offers with experience, and in which
  order.

Everything else in graspplan works without this extra; importing this package does not import
MuJoCo (the functions do).
"""

from graspplan.sim.hand import HandModel, Jaw, Part, hand_model
from graspplan.sim.objects import (
    DEFAULT_DENSITY,
    DEFAULT_FRICTION,
    ObjectBody,
    Physical,
    object_from_geometry,
    object_from_mesh,
)
from graspplan.sim.protocol import PHASES, Protocol, TrialResult, pad_positions, run_trial
from graspplan.sim.world import World, build_world

__all__ = ["HandModel", "Jaw", "Part", "hand_model", "ObjectBody", "Physical",
           "object_from_geometry", "object_from_mesh", "DEFAULT_DENSITY", "DEFAULT_FRICTION",
           "Protocol", "TrialResult", "run_trial", "pad_positions", "PHASES", "World",
           "build_world"]
