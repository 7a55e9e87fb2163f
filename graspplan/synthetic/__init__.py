"""Synthetic demonstrations and the seed's experiments on them.

- :mod:`~graspplan.synthetic.objects`: the seed's four objects (cylinder, hammer, heat gun,
  spray bottle), their reference grasps and geometry (the registry :data:`OBJECTS`);
- :mod:`~graspplan.synthetic.teacher`: a simulated teacher exploring them, as raw tracker
  streams;
- :mod:`~graspplan.synthetic.experiment`: the seed's Fig. 4 and Fig. 11 reproduced on them.
"""

from graspplan.synthetic.objects import (
    OBJECTS,
    SENSOR_NOISE,
    ReferenceGrasp,
    TeacherObject,
    get_object,
    grasp_orientation,
    reference_model,
)
from graspplan.synthetic.teacher import simulate, simulate_stream

__all__ = [
    "OBJECTS",
    "SENSOR_NOISE",
    "ReferenceGrasp",
    "TeacherObject",
    "get_object",
    "grasp_orientation",
    "reference_model",
    "simulate",
    "simulate_stream",
]
