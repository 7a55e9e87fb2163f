"""The MuJoCo world of one verification: the floating hand and the floating object.

:func:`build_world` writes an MJCF document and compiles it:

- a **mocap** body (the commanded hand pose) and the **hand**, a free body welded to it (so the
  hand has real velocities and the contacts see them; it is gravity-compensated), with the
  palm's parts and one child body per jaw (a slide or hinge joint, range 0 … ``travel``, and a
  position actuator whose force is limited to the robot file's ``[gripper] force``);
- the **object**, a free body of convex parts (primitives or the convex decomposition of a
  mesh) with its mass, centre of mass and inertia (:class:`graspplan.sim.objects.ObjectBody`);
- hand parts collide with the object only; the contact has ``condim = 4`` (a torsional
  friction of :data:`TORSION` × the sliding friction [m]) on an elliptic cone.

The hand's frame *is* the grasp frame; every hand part is placed in it, fingers open.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from graspplan.sim.hand import HandModel, Part
from graspplan.sim.objects import ObjectBody

__all__ = ["World", "build_world", "TIMESTEP", "TORSION", "HAND_MASS", "JAW_MASS"]

#: [s] the simulation step.
TIMESTEP = 0.002
#: [m] torsional friction per unit sliding friction (a pad's effective contact radius).
TORSION = 0.005
#: [kg] the hand's mass and each jaw's (the hand is welded to the commanded pose anyway).
HAND_MASS = 1.0
JAW_MASS = 0.05
#: [m] beyond this position error a jaw actuator presses with the full ``force``.
SATURATION = 0.004


def _fmt(a) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.ravel(a))


def _geom_xml(p: Part, name: str, meshes: list[str], cls: str) -> str:
    if p.kind == "mesh":
        assert p.vertices is not None
        mname = f"m{len(meshes)}"
        meshes.append(f'<mesh name="{mname}" vertex="{_fmt(p.vertices)}"/>')
        return f'<geom name="{name}" class="{cls}" type="mesh" mesh="{mname}"/>'
    size = p.size if p.kind != "sphere" else p.size[:1]
    return (f'<geom name="{name}" class="{cls}" type="{p.kind}" size="{_fmt(size)}" '
            f'pos="{_fmt(p.pose[:3])}" quat="{_fmt(p.pose[3:])}"/>')


@dataclass
class World:
    """A compiled world: the MuJoCo model and data, and the indices the protocol reads.

    ``jaw_geoms[i]`` and ``object_geoms`` are geom ids; ``jaw_bodies`` body ids (the fixed jaw's
    is the hand's); ``jaw_actuators`` the actuator of each moving jaw (-1 when fixed);
    ``jaw_targets`` the actuator's closing target [m or rad].
    """

    model: Any  # mujoco.MjModel
    data: Any  # mujoco.MjData
    hand: HandModel
    obj: ObjectBody
    hand_body: int
    object_body: int
    mocap: int
    palm_geoms: NDArray[np.int64]
    jaw_geoms: tuple[NDArray[np.int64], NDArray[np.int64]]
    jaw_bodies: tuple[int, int]
    jaw_joints: tuple[int, int]
    jaw_actuators: tuple[int, int]
    jaw_targets: tuple[float, float]
    object_geoms: NDArray[np.int64]
    #: per geom: 0 / 1 jaw, 2 palm, 3 object
    owner: NDArray[np.int64]


def build_world(hand: HandModel, obj: ObjectBody) -> World:
    """Compile the MuJoCo world of ``hand`` and ``obj`` (both at the origin; the protocol
    places them).
    """
    try:
        import mujoco
    except ImportError as e:  # pragma: no cover - the [sim] extra
        raise ImportError("physics verification needs MuJoCo; try 'pip install "
                          "graspplan[sim]'") from e
    meshes: list[str] = []
    mu = obj.friction
    palm = "\n".join(_geom_xml(p, f"palm{i}", meshes, "hand") for i, p in enumerate(hand.palm))
    jaws, acts = [], []
    for k, j in enumerate(hand.jaws):
        geoms = "\n".join(_geom_xml(p, f"jaw{k}_{i}", meshes, "hand")
                          for i, p in enumerate(j.parts))
        if j.motion == "fixed":
            jaws.append(f'<body name="jaw{k}">'
                        f'<inertial pos="0 0 0" mass="1e-3" diaginertia="1e-8 1e-8 1e-8"/>'
                        f'{geoms}</body>')
            continue
        lever = j.lever if j.motion == "hinge" else 1.0
        sat = SATURATION / lever  # [m] or [rad]
        kp = hand.force * lever / sat
        m_eff = JAW_MASS * lever ** 2 + (JAW_MASS if j.motion == "slide" else 0.0)
        arm = 0.5 * lever ** 2 if j.motion == "hinge" else 0.5  # armature [kg] or [kg m²]
        damp = 2 * 0.8 * np.sqrt(kp * (m_eff + arm))
        jt = "slide" if j.motion == "slide" else "hinge"
        jaws.append(
            f'<body name="jaw{k}"><inertial pos="{_fmt(j.pad_centre)}" mass="{JAW_MASS}" '
            f'diaginertia="1e-5 1e-5 1e-5"/>'
            f'<joint name="jaw{k}" type="{jt}" axis="{_fmt(j.axis)}" pos="{_fmt(j.anchor)}" '
            f'range="0 {j.travel:.9g}" damping="{damp:.6g}" armature="{arm:.6g}" '
            f'limited="true"/>{geoms}</body>')
        acts.append(f'<position name="jaw{k}" joint="jaw{k}" kp="{kp:.6g}" '
                    f'ctrlrange="0 {j.travel + 2 * sat:.9g}" '
                    f'forcerange="{-hand.force * lever:.6g} {hand.force * lever:.6g}"/>')
    # Two moving jaws are coupled (the Panda's mimic joint, one motor for both fingers): they
    # close symmetrically, so the object's weight cannot push the pair sideways.
    coupling = ('<joint joint1="jaw1" joint2="jaw0" polycoef="0 1 0 0 0" solref="0.004 1"/>'
                if all(j.motion != "fixed" for j in hand.jaws) else "")
    obj_geoms = "\n".join(_geom_xml(p, f"obj{i}", meshes, "object")
                          for i, p in enumerate(obj.parts))
    inertia = obj.inertia
    full = _fmt([inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2],
                 inertia[1, 2]])
    xml = f"""<mujoco model="graspplan-verify">
<compiler angle="radian" autolimits="true" boundmass="1e-6" boundinertia="1e-10"/>
<option timestep="{TIMESTEP}" integrator="implicitfast" cone="elliptic" impratio="5">
  <flag gravity="disable" multiccd="enable"/>
</option>
<default>
  <default class="hand"><geom contype="1" conaffinity="0" condim="4"
    friction="0 {TORSION * mu:.6g} 0" solref="0.004 1" solimp="0.95 0.99 0.001"/></default>
  <default class="object"><geom contype="0" conaffinity="1" condim="4"
    friction="{mu:.6g} {TORSION * mu:.6g} 0" solref="0.004 1" solimp="0.95 0.99 0.001"/></default>
</default>
<asset>{"".join(meshes)}</asset>
<worldbody>
  <body name="mocap" mocap="true"/>
  <body name="hand" gravcomp="1"><freejoint name="hand"/>
    <inertial pos="0 0 -0.05" mass="{HAND_MASS}" diaginertia="0.004 0.004 0.002"/>
    {palm}
    {"".join(jaws)}
  </body>
  <body name="object"><freejoint name="object"/>
    <inertial pos="{_fmt(obj.com)}" mass="{obj.mass:.9g}" fullinertia="{full}"/>
    {obj_geoms}
  </body>
</worldbody>
<equality><weld body1="mocap" body2="hand" solref="0.004 1"/>{coupling}</equality>
<actuator>{"".join(acts)}</actuator>
</mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    for i in range(model.nbody):  # the hand's jaws are gravity-compensated like the hand
        if model.body(i).name.startswith("jaw"):
            model.body_gravcomp[i] = 1.0
    data = mujoco.MjData(model)

    def ids(prefix: str) -> NDArray[np.int64]:
        return np.array([i for i in range(model.ngeom) if model.geom(i).name.startswith(prefix)],
                        dtype=np.int64)

    jb, jj, ja, jt_ = [], [], [], []
    for k, j in enumerate(hand.jaws):
        jb.append(model.body(f"jaw{k}").id)
        if j.motion == "fixed":
            jj.append(-1)
            ja.append(-1)
            jt_.append(0.0)
        else:
            jj.append(model.joint(f"jaw{k}").id)
            ja.append(model.actuator(f"jaw{k}").id)
            jt_.append(float(model.actuator_ctrlrange[ja[-1], 1]))
    owner = np.full(model.ngeom, -1, dtype=np.int64)
    owner[ids("palm")] = 2
    owner[ids("jaw0_")] = 0
    owner[ids("jaw1_")] = 1
    owner[ids("obj")] = 3
    return World(model, data, hand, obj, model.body("hand").id, model.body("object").id,
                 int(model.body("mocap").mocapid[0]), ids("palm"),
                 (ids("jaw0_"), ids("jaw1_")), (jb[0], jb[1]), (jj[0], jj[1]),
                 (ja[0], ja[1]), (jt_[0], jt_[1]), ids("obj"), owner)
