"""The table-assembly task's physics (thesis Ch. 5.4.1): an upside-down tabletop with a threaded
hole, a table leg with a screw protruding from one end, the screw joint, the leg's grasp check,
and the judge of a trial.

The thesis' table is an IKEA LACK side table (footnote 2 of Ch. 5.4.1): a 55 x 55 cm top, 5 cm
thick, four 5 x 5 x 40 cm legs, each with a double-ended screw (the product's listed sizes; the
whole table weighs about 3-4 kg, the top is a honeycomb board). The PR2 assembled it on a table in
front of it with both arms. Our simulated PR2 works on a 0.7 m deep table whose near half its
arms reach comfortably with top-down grasps (about 0.45-0.75 m in front of the base), so the
piece is scaled to fit that area beside a lying leg: a 0.30 x 0.30 x 0.03 m top (0.55 of the plan
size, 0.6 of the thickness) of 0.6 kg (the LACK top's ~2.5 kg times the volume ratio 0.18, rounded
up: board, not honeycomb at this size), and a 0.04 x 0.04 x 0.24 m leg of 0.20 kg (0.8 of the
cross-section, so it fits the PR2's 9 cm gripper with margin as the real one did; 0.6 of the
length; pine at ~500 kg/m^3 gives 0.19 kg). The screw is a wood-thread hanger-bolt end of 8 mm
diameter protruding 14 mm (a 2 mm unthreaded lead-in, then
the thread) with a 3 mm pitch (a 5/16" lag thread has 9 threads per inch = 2.8 mm).

Frames: the tabletop's origin is its centre, z up (its upward face is the top's underside, where
the hole is); the hole's mouth is at ``HOLE_IN_TOP`` in the tabletop frame, its axis the
tabletop's +z. The leg's origin is the centre of its wooden part, z along the leg towards its top
end; the screw sticks out of the -z end, its tip at ``(0, 0, -(length/2 + screw length))``.

Screw joint (:class:`ScrewJoint`, run after every physics step by the simulator):

* **Engagement** (the screw "slides in"): only while not engaged, when the screw tip is within
  ``HOLE_TOLERANCE`` (3 mm) of the hole's axis, between 3 mm below and 2 mm above the hole's mouth
  (resting on the surface) and the leg is within ``UPRIGHT_TOLERANCE_DEG`` (10 deg) of the hole's
  axis. The tip then drops into the pilot hole's lead-in (``PILOT_DEPTH``, 2 mm): the leg stops
  colliding with the tabletop (the hole takes the screw) and a point-to-point constraint keeps the
  tip on the hole's axis at the current depth. Anywhere else the screw's cylinder rests on or
  slides over the board's surface like any other contact.
* **Threading**: the leg's rotation about the hole axis relative to the tabletop is tracked every
  step (unwrapped); a clockwise turn seen from above (right-hand thread) of 2 pi advances the tip
  by ``PITCH`` (3 mm), counter-clockwise backs it out (out of the hole at depth 0: disengaged). The
  constraint's pivot in the tabletop frame follows the depth, so the leg can only move along the
  axis as it turns (a screw pair).
* **Holding**: below ``STAND_DEPTH`` (2.5 turns, 9.5 mm) the few engaged threads hold the tip in
  the hole but not the leg's moment: the joint is a ball joint and a released leg falls over; if it
  leans more than ``STRIP_TILT_DEG`` (25 deg) the shallow thread tears out and the leg is free
  (falls). From ``STAND_DEPTH`` on a second point-to-point constraint on the axis (0.1 m above the
  tip) keeps the leg coaxial with the hole: it stands by itself.
* **Tight**: at ``SCREW_LENGTH`` (14 mm, after ``TURNS_TO_TIGHT`` = 4 turns) the leg's end face is
  seated on the board: the joint becomes a fixed constraint (no further turning; a person feels
  the leg go tight), and a hand still turning it slips on it (its grasp constraint's force drops
  to ``TIGHT_SLIP_FORCE``) instead of dragging the tabletop round.

The joint transmits no thread friction torque to the tabletop before it is tight; holding the
tabletop (the other arm pressing on it) is part of the demonstrated task, as in the thesis.

Grasp check (:func:`leg_grasp_check`, the simulator's grasp assist asks it when both pads touch the
leg): the pads close flat on two opposite faces only if the closing axis is within
``GRASP_MAX_MISALIGN_DEG`` (15 deg) of a face normal (further off, the pads meet the leg on its
edges and it twists out between them), the point between the pads lies on the leg at least 1 cm
from its ends (a pad half off the end tips the leg out), and at least 60 % of the leg's width is
inside the pads' length (not gripped with the pad tips only). Otherwise the grasp is a miss: the
leg slips out and the gripper closes on nothing (:meth:`Pr2Sim._refuse_grasp`).

Judge (:func:`judge`): from ground truth, after the robot let go: success iff the leg stands in the
hole screwed in at least ``STAND_DEPTH`` (the thesis' criterion: "screwing the leg in far enough
so that it was freestanding when the robot released it"). Failures name their reason: missed
grasp, out of reach, screw not engaged, leg dropped, leg fell, leg loose, off the table, leg
still held.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pybullet as pb

from lfd_data.geometry import matrix_to_quat, pose_compose, pose_inverse, quat_to_matrix

TABLETOP_ID = "tabletop"
LEG_ID = "leg"
TABLETOP_SIZE = (0.30, 0.30, 0.03)
TABLETOP_MASS = 0.6
LEG_WIDTH = 0.04
LEG_LENGTH = 0.24
LEG_MASS = 0.20
SCREW_DIAMETER = 0.008
SCREW_LENGTH = 0.014
PITCH = 0.003
HOLE_IN_TOP = np.array([-0.09, 0.09, TABLETOP_SIZE[2] / 2])   # near the front corner on the leg's (left) side
HOLE_TOLERANCE = 0.003
HOLE_ABOVE = 0.002
HOLE_BELOW = 0.003                               # the pressed tip sinks into the contact/the lead-in
UPRIGHT_TOLERANCE_DEG = 10.0
PILOT_DEPTH = 0.002
TURNS_TO_TIGHT = round((SCREW_LENGTH - PILOT_DEPTH) / PITCH, 6)    # 4
STAND_DEPTH = PILOT_DEPTH + 2.5 * PITCH         # 9.5 mm
STRIP_TILT_DEG = 25.0
SCREW_MAX_FORCE = 500.0                         # N, per point constraint
UPPER_PIVOT = 0.10                              # m above the tip, the second axis constraint
TIGHT_SLIP_FORCE = 3.0                          # N: a hand turning a tight leg slips on it
GRASP_MAX_MISALIGN_DEG = 15.0
PAD_SPAN = (-0.05, 0.02)                        # pad extent along the tool x axis (pr2.urdf)
FAILURE_REASONS = ("out of reach", "missed grasp", "leg dropped", "screw not engaged", "leg fell",
                   "leg loose", "off the table", "leg still held")


def _pose(pos, orn) -> np.ndarray:
    return np.array([*pos, *orn], dtype=float)


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


def lying_leg_quat(yaw_deg: float) -> np.ndarray:
    """World orientation of a leg lying on its +y face's opposite (marker face up), its axis
    (leg z) along world -y turned by ``yaw_deg`` about world z: yaw 0 = "straight", parallel to the
    table's front edge, screw end (-z) pointing to the robot's left."""
    c, s = np.cos(np.deg2rad(yaw_deg)), np.sin(np.deg2rad(yaw_deg))
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    Rx = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]])     # +90 deg about x: z -> -y, y -> z
    return matrix_to_quat(Rz @ Rx)


def leg_pose_spec(x: float, y: float, yaw_deg: float, table_height: float = 0.75) -> dict:
    """A configurations-file pose of the leg lying on the table at (x, y), turned by yaw_deg."""
    q = lying_leg_quat(yaw_deg)
    return {"position": [round(float(x), 4), round(float(y), 4), round(table_height + LEG_WIDTH / 2 + 1e-4, 5)],
            "quaternion": [round(float(v), 8) for v in q]}


def leg_yaw_deg(leg_pose: np.ndarray) -> float:
    """The lying leg's yaw (inverse of :func:`lying_leg_quat`): angle of its -z axis from -y... i.e.
    of the axis direction (leg z) measured from world -y, in (-90, 90] modulo the leg's symmetry."""
    a = quat_to_matrix(leg_pose[3:])[:, 2]
    return float(np.degrees(np.arctan2(a[0], -a[1])))


# -- grasp check ------------------------------------------------------------------------------------

def leg_grasp_check(sim, arm: int, body: int) -> str:
    """"" if the pads close flat on the leg (module doc), else the reason of the miss."""
    tool = sim._link_world(sim._tool[arm])
    Rt = quat_to_matrix(tool[3:])
    leg = _pose(*pb.getBasePositionAndOrientation(body, physicsClientId=sim._cid))
    Rl = quat_to_matrix(leg[3:])
    closing = Rt[:, 1]
    cos_a = max(abs(float(closing @ Rl[:, 0])), abs(float(closing @ Rl[:, 1])))
    misalign = float(np.degrees(np.arccos(np.clip(cos_a, -1.0, 1.0))))
    if misalign > GRASP_MAX_MISALIGN_DEG:
        return f"the pads met the leg on its edges ({misalign:.0f} deg off its faces)"
    r = tool[:3] - leg[:3]
    s = float(r @ Rl[:, 2])
    if abs(s) > LEG_LENGTH / 2 - 0.01:
        return f"the pads are at the leg's end ({abs(s) * 100:.1f} cm from its centre)"
    e = float((leg[:3] + s * Rl[:, 2] - tool[:3]) @ Rt[:, 0])      # leg axis along the approach
    lo, hi = max(e - LEG_WIDTH / 2, PAD_SPAN[0]), min(e + LEG_WIDTH / 2, PAD_SPAN[1])
    if hi - lo < 0.6 * LEG_WIDTH:
        return f"only the pad tips reach the leg ({max(hi - lo, 0) * 1000:.0f} mm of its width)"
    return ""


def tabletop_grasp_check(sim, arm: int, body: int) -> str | None:
    """The board is only gripped across its thickness (the closing axis within 20 deg of its
    normal, at an edge); pads touching its face otherwise just press on it (None)."""
    tool = sim._link_world(sim._tool[arm])
    top = _pose(*pb.getBasePositionAndOrientation(body, physicsClientId=sim._cid))
    n = quat_to_matrix(top[3:])[:, 2]
    if abs(float(quat_to_matrix(tool[3:])[:, 1] @ n)) < np.cos(np.deg2rad(20.0)):
        return None
    return ""


# -- screw joint ------------------------------------------------------------------------------------

@dataclass
class ScrewState:
    engaged: bool = False
    depth: float = 0.0            # tip below the hole's mouth, m (the joint's coordinate)
    turns: float = 0.0            # clockwise turns since engagement
    tight: bool = False
    standing: bool = False        # deep enough for the second (coaxial) constraint
    leg_ever_held: bool = False
    leg_dropped: bool = False     # let go of while not engaged, off the table's plane
    events: list = field(default_factory=list)    # (sim time, text)


def screw_tip_offset(leg, top, tip_in_leg) -> dict:
    """The screw tip relative to the hole, from the leg's and tabletop's poses (7-vectors, one
    frame): lateral offset from the hole's axis (m), depth below its mouth (m, negative above),
    the leg's tilt from the axis (deg), the relative yaw about it (rad)."""
    leg, top = np.asarray(leg, float), np.asarray(top, float)
    Rl, Rt = quat_to_matrix(leg[3:]), quat_to_matrix(top[3:])
    n = Rt[:, 2]
    d = leg[:3] + Rl @ np.asarray(tip_in_leg, float) - (top[:3] + Rt @ HOLE_IN_TOP)
    along = float(d @ n)
    lateral = float(np.linalg.norm(d - along * n))
    tilt = float(np.degrees(np.arccos(np.clip(Rl[:, 2] @ n, -1, 1))))
    Rrel = Rt.T @ Rl
    psi = float(np.arctan2(Rrel[1, 0] - Rrel[0, 1], Rrel[0, 0] + Rrel[1, 1]))
    return {"lateral": lateral, "depth": -along, "tilt_deg": tilt, "psi": psi}


class ScrewJoint:
    """The tabletop's threaded hole and the leg's screw (module doc). Attached to a Pr2Sim."""

    def __init__(self, sim):
        self.sim = sim
        self.c = sim._cid
        self.leg = sim._bodies[LEG_ID]
        self.top = sim._bodies[TABLETOP_ID]
        o = sim.scene.object(LEG_ID)
        self.leg_length, self.screw_length = float(o.size[1]), float(o.size[3])
        self.tip_in_leg = np.array([0.0, 0.0, -(self.leg_length / 2 + self.screw_length)])
        self._cons: list[int] = []
        self._collide_off = False
        self.state = ScrewState()
        self._psi = 0.0
        self._was_held = False

    # geometry
    def poses(self):
        leg = _pose(*pb.getBasePositionAndOrientation(self.leg, physicsClientId=self.c))
        top = _pose(*pb.getBasePositionAndOrientation(self.top, physicsClientId=self.c))
        return leg, top

    def measure(self, leg=None, top=None) -> dict:
        """Ground truth: the tip's lateral offset from the hole axis (m), its depth below the
        hole's mouth (m, negative above), the leg's tilt from the axis (deg), relative yaw (rad)."""
        if leg is None:
            leg, top = self.poses()
        return screw_tip_offset(leg, top, self.tip_in_leg)

    def _event(self, text: str) -> None:
        self.state.events.append((round(self.sim.time, 3), text))

    def _collide(self, on: bool) -> None:
        pb.setCollisionFilterPair(self.leg, self.top, -1, -1, 1 if on else 0, physicsClientId=self.c)
        self._collide_off = not on

    def _remove_constraints(self) -> None:
        for k in self._cons:
            pb.removeConstraint(k, physicsClientId=self.c)
        self._cons = []

    def reset(self, sim=None) -> None:
        self._remove_constraints()
        self._collide(True)
        self.state = ScrewState()
        self._was_held = False

    def _p2p(self, leg_point, top_point) -> int:
        k = pb.createConstraint(self.leg, -1, self.top, -1, pb.JOINT_POINT2POINT, [0, 0, 0],
                                list(leg_point), list(top_point), physicsClientId=self.c)
        pb.changeConstraint(k, maxForce=SCREW_MAX_FORCE, physicsClientId=self.c)
        return k

    def _hole_point(self, depth: float) -> list:
        return list(HOLE_IN_TOP - np.array([0, 0, depth]))

    def step(self, sim=None) -> None:
        st = self.state
        held = any(self.sim.held_object(a) == LEG_ID for a in (0, 1))
        st.leg_ever_held |= held
        if self._was_held and not held and not st.engaged:
            self._event("leg released while not in the hole")
        self._was_held = held
        if st.tight:
            return
        m = self.measure()
        if not st.engaged:
            if self._collide_off and (m["depth"] < -0.001 or m["lateral"] > 2 * HOLE_TOLERANCE):
                self._collide(True)        # the screw is out of the hole again
            if (m["lateral"] <= HOLE_TOLERANCE and -HOLE_ABOVE <= m["depth"] <= HOLE_BELOW
                    and m["tilt_deg"] <= UPRIGHT_TOLERANCE_DEG):
                self._collide(False)
                st.engaged, st.depth, st.turns = True, PILOT_DEPTH, 0.0
                self._psi = m["psi"]
                self._cons = [self._p2p(self.tip_in_leg, self._hole_point(st.depth))]
                self._event(f"screw engaged (tip {m['lateral'] * 1000:.1f} mm off the axis, "
                            f"{m['tilt_deg']:.1f} deg tilt)")
            return
        dpsi = _wrap(m["psi"] - self._psi)
        self._psi = m["psi"]
        st.turns += -dpsi / (2 * np.pi)
        st.depth = PILOT_DEPTH + st.turns * PITCH
        if st.depth < 0:
            self._remove_constraints()
            st.engaged, st.standing, st.depth = False, False, 0.0
            self._event("screw backed out of the hole")
            return
        if not st.standing and m["tilt_deg"] > STRIP_TILT_DEG:
            self._remove_constraints()
            st.engaged = False
            self._event(f"shallow thread tore out ({st.depth * 1000:.1f} mm deep, leg at {m['tilt_deg']:.0f} deg)")
            return
        if st.depth >= self.screw_length - 1e-5:
            st.depth = self.screw_length
            self._remove_constraints()
            leg, top = self.poses()
            rel = pose_compose(pose_inverse(top), leg)      # fixed where it is now (no snapping)
            k = pb.createConstraint(self.top, -1, self.leg, -1, pb.JOINT_FIXED, [0, 0, 0], list(rel[:3]), [0, 0, 0],
                                    list(rel[3:]), [0, 0, 0, 1], physicsClientId=self.c)
            pb.changeConstraint(k, maxForce=4 * SCREW_MAX_FORCE, physicsClientId=self.c)
            self._cons = [k]
            st.tight = st.standing = True
            self._event(f"leg tight after {st.turns:.2f} turns")
            # turning on, the pads slip around the tight leg instead of dragging the tabletop
            for a in (0, 1):
                g = self.sim._grasp[a]
                if g is not None and g[1] == LEG_ID:
                    pb.changeConstraint(g[0], maxForce=TIGHT_SLIP_FORCE, physicsClientId=self.c)
            return
        if not st.standing and st.depth >= STAND_DEPTH:
            st.standing = True
            up = self.tip_in_leg + np.array([0, 0, UPPER_PIVOT])
            self._cons.append(self._p2p(up, self._hole_point(st.depth - UPPER_PIVOT)))
            self._event(f"screw deep enough to hold the leg ({st.depth * 1000:.1f} mm)")
        elif st.standing and st.depth < STAND_DEPTH - 0.0005 and len(self._cons) == 2:   # backed out
            pb.removeConstraint(self._cons.pop(), physicsClientId=self.c)
            st.standing = False
        pb.changeConstraint(self._cons[0], jointChildPivot=self._hole_point(st.depth), maxForce=SCREW_MAX_FORCE,
                            physicsClientId=self.c)
        if len(self._cons) == 2:
            pb.changeConstraint(self._cons[1], jointChildPivot=self._hole_point(st.depth - UPPER_PIVOT),
                                maxForce=SCREW_MAX_FORCE, physicsClientId=self.c)


class TableAssembly:
    """The task's models attached to a Pr2Sim (created by the simulator for a scene with a leg)."""

    def __init__(self, sim):
        ids = sim.scene.object_ids
        if LEG_ID not in ids or TABLETOP_ID not in ids:
            raise ValueError(f"the table assembly needs objects {LEG_ID!r} and {TABLETOP_ID!r}; scene has {ids}")
        self.screw = ScrewJoint(sim)
        sim._step_hooks.append(self.screw.step)
        sim._reset_hooks.append(self.screw.reset)
        sim._grasp_checks[LEG_ID] = leg_grasp_check
        sim._grasp_checks[TABLETOP_ID] = tabletop_grasp_check


# -- judge ------------------------------------------------------------------------------------------

@dataclass
class Verdict:
    success: bool
    reason: str                   # "" on success, else one of FAILURE_REASONS (+ detail)
    depth: float                  # ground-truth tip depth below the hole's mouth, m
    lateral: float                # tip's offset from the hole axis, m
    tilt_deg: float
    turns: float

    def __str__(self) -> str:
        head = "success" if self.success else f"failure: {self.reason}"
        return (f"{head} (screw {self.depth * 1000:.1f} mm deep, {self.turns:.2f} turns, "
                f"{self.lateral * 1000:.1f} mm off the hole axis, leg tilted {self.tilt_deg:.1f} deg)")


def judge(sim, teacher_error: str = "") -> Verdict:
    """Judge a trial from the simulator's ground truth (module doc); call after the robot let go."""
    ta = sim.table_assembly
    if ta is None:
        raise ValueError("judge: the simulator's scene has no table assembly")
    sc = ta.screw
    st = sc.state
    m = sc.measure()
    v = lambda ok, why: Verdict(ok, why, m["depth"], m["lateral"], m["tilt_deg"], st.turns)  # noqa: E731
    if teacher_error:
        return v(False, "out of reach: " + teacher_error)
    t = sim.scene.table
    for oid in (LEG_ID, TABLETOP_ID):
        p = sim.world_object_poses()[oid]
        if (p[2] < t.height - 0.01 or abs(p[0] - t.position[0]) > t.size[0] / 2
                or abs(p[1] - t.position[1]) > t.size[1] / 2):
            return v(False, f"off the table: the {oid} is at {np.round(p[:3], 3).tolist()}")
    if any(sim.held_object(a) == LEG_ID for a in (0, 1)):
        return v(False, "leg still held")
    if not st.leg_ever_held:
        why = next((sim.last_grasp_miss[a] for a in (0, 1) if sim.last_grasp_miss[a]), "the leg was never grasped")
        return v(False, f"missed grasp: {why}")
    if not st.engaged:
        if any("tore out" in e for _, e in st.events):
            return v(False, "leg fell: the shallow thread tore out")
        if m["tilt_deg"] < 45 and m["depth"] > -0.02 and m["lateral"] < 0.02:
            return v(False, "screw not engaged: the leg stands on its screw beside the hole")
        if any("released while not in the hole" in e for _, e in st.events):
            return v(False, "leg dropped: released before the screw was in the hole")
        return v(False, "screw not engaged")
    if m["tilt_deg"] > 5.0:
        return v(False, f"leg fell: it leans {m['tilt_deg']:.0f} deg")
    if m["depth"] < STAND_DEPTH - 0.0005:
        return v(False, f"leg loose: screwed in only {m['depth'] * 1000:.1f} mm (needs {STAND_DEPTH * 1000:.1f})")
    return v(True, "")


# -- trial groups (thesis Ch. 5.4.1, Fig. 5.1) -------------------------------------------------------
# World frame, the leg lying on the table (leg_pose_spec), the tabletop's default pose jittered.
# The ranges come from the nominal grasp's measured failures (benchmarks/table_assembly.py; the
# note of issue 12): the nominal grasp turns the wrist with the leg by at most 30 deg and the pads
# hold up to 15 deg off the leg's faces, so it holds up to |yaw| = 45 deg and misses from 50 deg;
# fully extended, the left arm's pads still close on a straight leg centred at x = 0.80 m (y 0.33)
# and on nothing from 0.83 m, while the closer end of a leg angled towards the robot (50-65 deg,
# so that its end is 8-9 cm nearer) is in reach. Far legs are thus angled too: the nominal grasp
# ends short of them before their angle matters.
TRIAL_GROUPS = {
    "straight": {"x": (0.50, 0.62), "y": (0.36, 0.42), "yaw_deg": (-20.0, 20.0)},
    "far_away": {"x": (0.83, 0.86), "y": (0.26, 0.32), "yaw_deg": (50.0, 65.0)},
    "difficult_angle": {"x": (0.50, 0.62), "y": (0.32, 0.40), "yaw_deg": (55.0, 80.0)},
}
TABLETOP_RANGE = {"x": (0.60, 0.65), "y": (-0.04, 0.03), "yaw_deg": (-10.0, 10.0)}


def _overlap(leg_xy, leg_yaw_deg, top_xy, top_yaw_deg, margin=0.03) -> bool:
    """Whether the lying leg (with its screw) comes within ``margin`` of the tabletop's footprint."""
    th = np.deg2rad(leg_yaw_deg)
    axis = np.array([np.sin(th), -np.cos(th)])                   # leg z in the world (lying_leg_quat)
    c, s = np.cos(np.deg2rad(top_yaw_deg)), np.sin(np.deg2rad(top_yaw_deg))
    R = np.array([[c, -s], [s, c]])
    half = np.array(TABLETOP_SIZE[:2]) / 2 + margin + LEG_WIDTH / 2
    for u in np.linspace(-LEG_LENGTH / 2 - SCREW_LENGTH, LEG_LENGTH / 2, 30):
        p = R.T @ (np.asarray(leg_xy) + u * axis - np.asarray(top_xy))
        if np.all(np.abs(p) < half):
            return True
    return False


def random_configuration(group: str, rng) -> dict:
    """One configuration of a trial group: {tabletop: pose spec, leg: pose spec} (world frame)."""
    if group not in TRIAL_GROUPS:
        raise ValueError(f"unknown trial group {group!r}; groups: {', '.join(TRIAL_GROUPS)}")
    g = TRIAL_GROUPS[group]
    for _ in range(200):
        tx, ty, tyaw = (float(rng.uniform(*TABLETOP_RANGE[k])) for k in ("x", "y", "yaw_deg"))
        lx, ly = float(rng.uniform(*g["x"])), float(rng.uniform(*g["y"]))
        lyaw = float(rng.uniform(*g["yaw_deg"])) * (1 if group == "far_away" else float(rng.choice([-1, 1])))
        if not _overlap((lx, ly), lyaw, (tx, ty), tyaw):
            return {TABLETOP_ID: {"position": [round(tx, 4), round(ty, 4)], "yaw_deg": round(tyaw, 2)},
                    LEG_ID: leg_pose_spec(lx, ly, lyaw)}
    raise ValueError(f"no configuration of group {group!r} without the leg touching the tabletop")
