"""The package's shared defaults and request bounds (numbers only; imports nothing).

They sit at the bottom of the layers so that the robot side (:mod:`graspplan.robot.ik`) and
the service layer (:mod:`graspplan.engine`, which re-exports them) read the same numbers.
"""

__all__ = ["PREGRASP_OFFSET", "MAX_PREGRASP_OFFSET", "MAX_SEED"]

#: [m] the default pre-grasp back-off: the grasp pose moved along its own −z, against the
#: approach (:func:`~graspplan.robot.ik.pregrasp_pose`). The selector, the reach, the
#: reachability study, the command line, the service and the client all default to it.
PREGRASP_OFFSET = 0.10
#: [m] the largest pre-grasp offset a request may ask for (``--pregrasp-offset``, the service).
MAX_PREGRASP_OFFSET = 1.0
#: The largest seed of a request (numpy's SeedSequence takes any non-negative integer;
#: 2**63 - 1 keeps it an int64 everywhere).
MAX_SEED = 2**63 - 1
