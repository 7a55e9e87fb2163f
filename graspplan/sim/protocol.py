"""The verification protocol: close, lift, shake, swing, hold (after ACRONYM's, in MuJoCo).

One trial of a grasp (:func:`run_trial`), the hand (:mod:`graspplan.sim.hand`) floating at the
grasp pose and the object floating at its pose, in these phases (:class:`Protocol` holds the
durations and amplitudes):

1. **close** (gravity off, 0.2 s): the jaws' position targets ramp from open to past closed in
   the first 60 % of the phase; each jaw presses with the robot's ``[gripper] force``. The
   object floats, so a grasp is not judged by how the object sat before it was touched
   (ACRONYM's protocol does the same).
2. **settle** (gravity on, 0.1 s): the hand keeps still.
3. **lift** (0.3 s): the hand rises 10 cm along world +z (a minimum-jerk profile).
4. **shake** (0.5 s): two periods of ±15 mm along the hand's approach axis (peak acceleration
   about 9.5 m/s²).
5. **swing** (0.6 s): one period of ±22° about the closing axis through the grasp point.
6. **hold** (0.2 s): the hand keeps still.

The trial stops early once the object is lost. At the end of each phase the object must touch
both jaws (it is *in hand*); the first phase that ends without is ``lost_phase``, with a
``reason``. Before the first step, a hand part sinking more than
:attr:`Protocol.max_penetration` into the object fails the grasp at ``start`` (the grasp pose
is in collision).

Per trial (:class:`TrialResult`):

- ``slip`` [m] and ``rotation`` [rad]: how far the object (its centre of mass, its orientation)
  moved in the hand between the end of the close and the end of the swing (the end of the
  shaking);
- ``firm``: it *holds*, and ``slip <= firm_slip`` (10 mm) and ``rotation <= firm_rotation``
  (15°);
- ``closed_width`` [m]: at the end of the close, the distance along the closing axis between
  the two jaws' centres of pressure (the object's width between the fingers), or between the
  two pads when a jaw touches nothing;
- per jaw, the contact's centre of pressure at the end of the close: its offset from the pad's
  centre (grasp x and z) and how far inside the pad rectangle it lies (``inside``, negative
  outside; :mod:`graspplan.sim.hand` defines the pads);
- ``holds``: in hand after the hold, **and** the centre of pressure at least ``pad_margin``
  inside each pad. Rigid contact holds grasps that a softer simulation (ACRONYM's FleX) and a
  real gripper drop: a contact on a pad's edge. ``pad_margin`` is the one calibrated rule
  (``benchmarks/physics.py`` tunes it on one split of ACRONYM's labels and reports it on a
  disjoint one).

A trial is deterministic: the same world and inputs give the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspplan.quaternion import from_axis_angle, multiply, to_matrix
from graspplan.sim.world import World

__all__ = ["Protocol", "TrialResult", "run_trial", "pad_positions", "PHASES"]

PHASES = ("start", "close", "settle", "lift", "shake", "swing", "hold")


@dataclass(frozen=True)
class Protocol:
    """Durations [s], amplitudes [m, rad] and the verdict's thresholds of a trial."""

    close: float = 0.2
    settle: float = 0.1
    lift: float = 0.3
    lift_height: float = 0.10  # [m]
    shake: float = 0.5
    shake_amplitude: float = 0.015  # [m]
    shake_periods: int = 2
    swing: float = 0.6
    swing_angle: float = math.radians(22.0)  # [rad]
    hold: float = 0.2
    firm_slip: float = 0.010  # [m]
    firm_rotation: float = math.radians(15.0)  # [rad]
    pad_margin: float = 0.00125  # [m] the calibrated rule (benchmarks/physics.py)
    max_penetration: float = 0.002  # [m] at the start, else "in collision"
    check_every: int = 25  # [steps] how often a trial looks for an early end


@dataclass(frozen=True)
class TrialResult:
    """The outcome of one trial (see the module docstring); lengths [m], angles [rad]."""

    holds: bool
    firm: bool
    in_hand: bool
    slip: float
    rotation: float
    closed_width: float
    pad_offsets: tuple[tuple[float, float], tuple[float, float]]
    pad_inside: tuple[float, float]
    pad_forces: tuple[float, float]
    lost_phase: str | None
    reason: str | None
    steps: int

    def to_json(self) -> dict:
        """The JSON entry (mm, degrees, N), as ``graspplan verify`` prints it."""
        def mm(x: float) -> float | None:
            return None if not np.isfinite(x) else round(1000 * float(x), 3)

        return {"holds": self.holds, "firm": self.firm, "in_hand": self.in_hand,
                "slip_mm": mm(self.slip),
                "rotation_deg": None if not np.isfinite(self.rotation)
                else round(math.degrees(self.rotation), 3),
                "closed_width_mm": mm(self.closed_width),
                "pads": [{"offset_mm": [mm(o[0]), mm(o[1])], "inside_mm": mm(i),
                          "force_n": round(float(f), 3)}
                         for o, i, f in zip(self.pad_offsets, self.pad_inside, self.pad_forces)],
                "lost_phase": self.lost_phase, "reason": self.reason}

    def as_dict(self) -> dict:
        """All fields (SI units)."""
        return asdict(self)


def _min_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s ** 3 * (10 - 15 * s + 6 * s ** 2)


def _contacts(w: World) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """The hand–object contacts: owner (n,) (0, 1 jaw; 2 palm), position (n, 3) world,
    normal force (n,) [N], distance (n,) [m].
    """
    import mujoco

    m, d = w.model, w.data
    n = d.ncon
    if n == 0:
        z = np.zeros(0)
        return z.astype(int), np.zeros((0, 3)), z, z
    geom = np.asarray(d.contact.geom[:n])  # (n, 2)
    own = w.owner[geom]  # (n, 2)
    is_obj = own == 3
    keep = is_obj.any(axis=1) & ~is_obj.all(axis=1)
    idx = np.flatnonzero(keep)
    owner = np.where(is_obj[idx, 0], own[idx, 1], own[idx, 0])
    pos = np.asarray(d.contact.pos[:n])[idx]
    dist = np.asarray(d.contact.dist[:n])[idx]
    f = np.empty(idx.size)
    buf = np.zeros(6)
    for k, i in enumerate(idx):
        mujoco.mj_contactForce(m, d, int(i), buf)
        f[k] = buf[0]
    return owner, pos, f, dist


def _hand_frame(w: World) -> tuple[NDArray, NDArray]:
    d = w.data
    return np.array(d.xpos[w.hand_body]), np.array(d.xmat[w.hand_body]).reshape(3, 3)


def _object_in_hand(w: World) -> tuple[NDArray, NDArray]:
    """The object's centre of mass (3,) and rotation (3, 3) in the hand frame."""
    p, R = _hand_frame(w)
    d = w.data
    c = np.array(d.xipos[w.object_body])
    Ro = np.array(d.xmat[w.object_body]).reshape(3, 3)
    return R.T @ (c - p), R.T @ Ro


def pad_positions(w: World) -> NDArray:
    """Each jaw's pad centre (2, 3) in the hand (grasp) frame, in the world's current state."""
    return _pads_in_hand(w)


def _pads_in_hand(w: World) -> NDArray:
    """Each jaw's pad centre (2, 3) in the hand frame, now."""
    p, R = _hand_frame(w)
    d = w.data
    out = np.empty((2, 3))
    for k, j in enumerate(w.hand.jaws):
        b = w.jaw_bodies[k]
        pw = np.array(d.xpos[b]) + np.array(d.xmat[b]).reshape(3, 3) @ j.pad_centre
        out[k] = R.T @ (pw - p)
    return out


def _angle(Ra: NDArray, Rb: NDArray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1) / 2
    return float(math.acos(min(1.0, max(-1.0, c))))


def run_trial(w: World, grasp_pose: ArrayLike, object_pose: ArrayLike = (0, 0, 0, 1, 0, 0, 0),
              protocol: Protocol = Protocol(), *, record: list | None = None,
              record_every: int = 10) -> TrialResult:
    """One trial of the hand at ``grasp_pose`` (7,) on the object at ``object_pose`` (7,), both
    in the world ``[x y z qw qx qy qz]``; gravity is world −z.

    ``record``, a list, receives every ``record_every`` steps a tuple ``(t [s], phase, hand
    (7,), jaw 0 (7,), jaw 1 (7,), object (7,))`` of world poses (for an animation).
    """
    import mujoco

    m, d = w.model, w.data
    P = protocol
    g = np.asarray(grasp_pose, dtype=float)
    o = np.asarray(object_pose, dtype=float)
    mujoco.mj_resetData(m, d)
    grav = int(mujoco.mjtDisableBit.mjDSBL_GRAVITY)
    m.opt.disableflags |= grav
    hq = m.jnt_qposadr[m.joint("hand").id]
    oq = m.jnt_qposadr[m.joint("object").id]
    d.qpos[hq:hq + 7] = g
    d.qpos[oq:oq + 7] = o
    d.mocap_pos[w.mocap] = g[:3]
    d.mocap_quat[w.mocap] = g[3:]
    mujoco.mj_forward(m, d)

    nan2 = ((math.nan, math.nan), (math.nan, math.nan))

    def fail(phase: str, reason: str, steps: int, *, width=math.nan, offs=nan2,
             inside=(math.nan, math.nan), forces=(0.0, 0.0), slip=math.nan,
             rot=math.nan) -> TrialResult:
        return TrialResult(False, False, False, slip, rot, width, offs, inside, forces, phase,
                           reason, steps)

    own, _, _, dist = _contacts(w)
    if dist.size and dist.min() < -P.max_penetration:
        k = int(np.argmin(dist))
        who = "the palm" if own[k] == 2 else f"jaw {own[k]} ({w.hand.jaws[own[k]].name})"
        return fail("start", f"the grasp pose is in collision: {who} sinks "
                             f"{-1000 * dist[k]:.1f} mm into the object", 0)

    dt = m.opt.timestep
    R0 = to_matrix(g[3:])
    approach, closing = R0[:, 2], R0[:, 1]
    targets = np.array(w.jaw_targets)
    acts = [a for a in w.jaw_actuators]
    phases = [("close", P.close), ("settle", P.settle), ("lift", P.lift),
              ("shake", P.shake), ("swing", P.swing), ("hold", P.hold)]
    steps = 0
    ref: tuple[NDArray, NDArray] | None = None
    width = math.nan
    offs, inside, forces = nan2, (math.nan, math.nan), (0.0, 0.0)
    slip = rot = math.nan
    c0 = np.array(d.xipos[w.object_body])
    for name, T in phases:
        n = max(1, int(round(T / dt)))
        if name == "settle":
            m.opt.disableflags &= ~grav
        for i in range(n):
            s = (i + 1) / n
            pos, quat = g[:3], g[3:]
            if name == "close":
                ramp = min(1.0, s / 0.6)
                for a, tgt in zip(acts, targets):
                    if a >= 0:
                        d.ctrl[a] = ramp * tgt
            elif name == "lift":
                pos = g[:3] + np.array([0, 0, P.lift_height * _min_jerk(s)])
            elif name in ("shake", "swing", "hold"):
                pos = g[:3] + np.array([0, 0, P.lift_height])
                if name == "shake":
                    pos = pos + approach * P.shake_amplitude * math.sin(
                        2 * math.pi * P.shake_periods * s)
                elif name == "swing":
                    th = P.swing_angle * math.sin(2 * math.pi * s)
                    quat = multiply(from_axis_angle(closing, th), g[3:])
            d.mocap_pos[w.mocap] = pos
            d.mocap_quat[w.mocap] = quat
            mujoco.mj_step(m, d)
            steps += 1
            if record is not None and steps % record_every == 0:
                record.append((steps * dt, name) + tuple(
                    np.concatenate([d.xpos[b], d.xquat[b]]) for b in
                    (w.hand_body, w.jaw_bodies[0], w.jaw_bodies[1], w.object_body)))
            if (i + 1) % P.check_every == 0 and name != "close":
                c = np.array(d.xipos[w.object_body])
                hp, _ = _hand_frame(w)
                if np.linalg.norm(c - hp) > np.linalg.norm(c0 - g[:3]) + 0.05:
                    break  # far from the hand: lost (the phase's end check says why)
        own, pos_c, fn, _ = _contacts(w)
        touch = [bool(np.any((own == k) & (fn > 1e-6))) for k in (0, 1)]
        if name == "close":
            pads = _pads_in_hand(w)
            width = float(pads[1, 1] - pads[0, 1])
            ref = _object_in_hand(w)
            hp, hR = _hand_frame(w)
            o_l, in_l, f_l = [], [], []
            cop_y = [math.nan, math.nan]
            for k, j in enumerate(w.hand.jaws):
                sel = (own == k) & (fn > 0)
                if not sel.any():
                    o_l.append((math.nan, math.nan))
                    in_l.append(math.nan)
                    f_l.append(0.0)
                    continue
                cop = (fn[sel] @ pos_c[sel]) / fn[sel].sum()  # world
                cop_h = hR.T @ (cop - hp)
                cop_y[k] = float(cop_h[1])
                off = np.array([cop_h[0] - pads[k, 0], cop_h[2] - pads[k, 2]])
                o_l.append((float(off[0]), float(off[1])))
                in_l.append(float(np.min(j.pad_half - np.abs(off))))
                f_l.append(float(fn[sel].sum()))
            if all(np.isfinite(cop_y)):  # the object's width between the contacts
                width = cop_y[1] - cop_y[0]
            offs = (o_l[0], o_l[1])
            inside = (in_l[0], in_l[1])
            forces = (f_l[0], f_l[1])
            if not all(touch):
                missing = [k for k in (0, 1) if not touch[k]]
                why = ("neither jaw touches the object after the close" if len(missing) == 2
                       else f"jaw {missing[0]} ({w.hand.jaws[missing[0]].name}) closed on "
                            "nothing")
                return fail("close", why, steps, width=width, offs=offs, inside=inside,
                            forces=forces)
            continue
        if name == "swing" and ref is not None:
            c, Ro = _object_in_hand(w)
            slip = float(np.linalg.norm(c - ref[0]))
            rot = _angle(ref[1], Ro)
        if not all(touch):
            if ref is not None and name != "swing":
                c, Ro = _object_in_hand(w)
                slip, rot = float(np.linalg.norm(c - ref[0])), _angle(ref[1], Ro)
            lost = [k for k in (0, 1) if not touch[k]]
            why = ("the object fell out of the hand" if len(lost) == 2
                   else f"the object lost jaw {lost[0]} ({w.hand.jaws[lost[0]].name})")
            return fail(name, f"{why} during the {name}", steps, width=width, offs=offs,
                        inside=inside, forces=forces, slip=slip, rot=rot)
    edge = [k for k in (0, 1) if not inside[k] >= P.pad_margin]
    holds = not edge
    reason = None if holds else (
        f"the contact lands on the edge of jaw {edge[0]}'s pad (centre of pressure "
        f"{1000 * inside[edge[0]]:.2f} mm inside it, fewer than "
        f"{1000 * P.pad_margin:.2f} mm)")
    firm = holds and slip <= P.firm_slip and rot <= P.firm_rotation
    return TrialResult(holds, firm, True, slip, rot, width, offs, inside, forces,
                       None if holds else "close", reason, steps)
