"""The scripted two-arm teacher of the table assembly (thesis Ch. 5.4.1) and its two corrections.

A closed-loop demonstrator: :func:`table_assembly_motions` is a generator of
:class:`lfd_sim_bridge.teacher.ArmMotion`; each motion is planned from the simulator's state at the
moment the previous one has finished (as a person watches and feels what happened), so the
search stops when the screw slides in and the turning stops when the leg is tight. Run it with
:func:`run_in_sim` (in-process) or through ``/lfd/run_teacher`` (the bridge executes the motions
one by one and publishes each motion's arm on ``/lfd/active_arm``).

The demonstration (thesis: "pick up the leg, insert the screw-end into the hole in the tabletop,
switch arms to grasp the top of the leg, hold the tabletop in place, and screw in the leg until it
is tight"), arm A being the arm on the leg's side, B the other:

1. ``reach_leg`` / ``grasp_leg``: A above the leg's centre, top-down, the pads across the leg;
   descend, close; ``lift_leg``: lift it and turn it upright (screw down) over the hole;
2. ``insert``: lower the screw onto the board at the hole as the teacher sees it (a few mm off:
   a person's estimate), then slide it around the hole on an outward spiral (2.5 mm per
   revolution, up to 14 mm) until it slides in ("sliding the screw around the area of the hole
   until it slides in");
3. ``switch_arms``: B grasps the top of the leg from above; A lets go, backs off and
   ``hold_tabletop``: presses on the tabletop beside the hole;
4. ``screw``: B turns its hand clockwise about the hole's axis (mostly a wrist roll) in one
   continuous twist, from rest to rest, following the thread down, until the leg is tight (the
   rest of the thread and 10 deg more; if the tabletop turned with the leg and it is not tight
   yet, a short turn for what is left); while it turns the hand gives way to the leg's pull
   across its axis (corrected every 0.1 s within the motion, ``_TwistServo``); ``release``: B
   opens and both arms return home.

Person-like variation from ``rng``: speeds, approach heights, the grasp offset along the leg, the
first touch-down error at the hole, the spiral's phase, the turning speed, where A holds the top.

Grasp yaw: a person turns the wrist with the leg. ``variant="nominal_grasp"`` instead reaches and
grasps as the straight-leg demonstrations do, the wrist yaw following the leg's by at most
``NOMINAL_YAW_RANGE_DEG`` (30 deg), reaching only as far as the arm goes (fully extended short of
a far leg), then lifts and stops: the stand-in for a replayed grasp skill; it misses at difficult
angles (pads > 15 deg off the leg's faces) and for far legs, and it is what brings the robot into
the contingencies for the corrections.

Corrections (``from_current_state=True``, thesis Ch. 5.3.3), from whatever state the robot is in:
if the leg is not held, the gripper opens and backs off, and the leg is grasped again with the
wrist turned to it (``regrasp``); if its centre is out of reach, the leg is first grasped near
its closer end, pulled towards the robot and put down (``pull_closer``), then re-grasped at its
centre; then the task carries on as in the demonstration. If the leg is already in the hand the
demonstration carries on from the lift.
"""
from __future__ import annotations

from typing import Iterator

import numpy as np

from lfd_data.geometry import matrix_to_quat, pose_compose, pose_inverse, quat_angle, quat_to_matrix
from lfd_data.model import ARM_NAMES

from . import table_assembly as ta
from .kinematics import Pr2Kinematics
from .teacher import GRIPPER_OPEN, ArmMotion, TeacherError, _Move, _Planner, _default_kinematics, _rng, down_quat

VARIANTS = ("", "nominal_grasp")
NOMINAL_YAW_RANGE_DEG = 30.0
RATE = 50.0
SHOULDER_Y = 0.188          # shoulder pan axes at torso (0, +-0.188)
SEARCH_GROWTH = 0.0025      # m of spiral radius per revolution
SEARCH_MAX_RADIUS = 0.014
HALF_TURN = np.pi
TIGHT_OVERTURN = np.radians(10.0)   # rad: how far the twist goes past tight (the hand slips a little)
FINISH_TURNS = 2            # short turns at most after the twist if the leg is not tight yet
FINISH_OVERTURN = np.radians(4.0)   # rad: how far such a short turn goes past tight (nearly there, turned gently)


class _Ctx:
    def __init__(self, sim, rng, speed, kin):
        self.sim, self.rng, self.speed, self.kin = sim, rng, speed, kin
        self.t = 0.0            # demonstration time of the next motion

    def q(self, arm):
        return self.sim.arm_positions(arm)

    def tool(self, arm):
        return self.kin.fk(arm, self.q(arm))

    def poses(self):
        return self.sim.object_poses()

    def planner(self, arm) -> _Planner:
        return _Planner(self.tool(arm), self.sim.gripper_target(arm), self.rng, self.speed)

    def motion(self, arm: int, pl: _Planner, what: str) -> ArmMotion:
        """The planner's moves as a joint trajectory from the arm's current configuration."""
        q0 = self.q(arm)
        times, poses, grip, steps = pl.sample(RATE)
        tr = self.kin.ik_trajectory(arm, poses, q0)
        if not tr.all_ok:
            i = int(np.argmax(~tr.ok))
            raise TeacherError(f"table_assembly: {what} is out of the {ARM_NAMES[arm]} arm's reach at t={times[i]:.2f} s "
                               f"(tool at {np.round(poses[i, :3], 3).tolist()} in the torso frame, "
                               f"{tr.pos_err[i] * 1000:.0f} mm off)")
        q = tr.q.copy()
        q[0] = q0
        return self._timed(ArmMotion(arm=arm, times=times, q=q, gripper=grip, poses=poses, steps=steps))

    def transfer(self, arm, pose, step: str, **move) -> ArmMotion:
        """A move to ``pose`` along a Cartesian path if the arm can follow it, else in joint space
        to the IK solution nearest the present configuration (as a person swings the arm over)."""
        start = self.tool(arm)
        for via in (None, 0.08, 0.15):    # straight, else up over a via point, else in joint space
            pl = self.planner(arm)
            if via is not None:
                mid = 0.5 * (start + pose)
                mid[3:] = pose[3:]
                mid[2] = max(start[2], pose[2]) + via
                pl.move(mid, step, **move)
            pl.move(pose, step, **move)
            try:
                return self.motion(arm, pl, step)
            except TeacherError:
                pass
        res = self.kin.ik(arm, pose, self.q(arm), restarts=8)
        if not res.ok:
            raise TeacherError(f"table_assembly: {step}: the tool pose {np.round(pose[:3], 3).tolist()} (torso frame) "
                               f"is out of the {ARM_NAMES[arm]} arm's reach")
        dist = float(np.max(np.abs(res.q - self.q(arm))))
        return self.joint_motion(arm, res.q, max(1.2, dist / 1.0) * self.rng.uniform(0.9, 1.1) / self.speed,
                                 self.sim.gripper_target(arm), step)

    def joint_motion(self, arm, q1, duration, gripper, step) -> ArmMotion:
        q0 = self.q(arm)
        n = max(2, int(np.ceil(duration * RATE)) + 1)
        s = np.linspace(0, 1, n)
        s = s * s * s * (10 - 15 * s + 6 * s * s)
        times = np.linspace(0, duration, n)
        q = q0 + s[:, None] * (np.asarray(q1) - q0)
        g = np.full(n, float(gripper))
        return self._timed(ArmMotion(arm=arm, times=times, q=q, gripper=g, poses=self.kin.fk(arm, q),
                                     steps=[(step, 0.0, duration)]))

    def _timed(self, m: ArmMotion) -> ArmMotion:
        m.times = m.times + self.t
        m.steps = [(n, a + self.t, b + self.t) for n, a, b in m.steps]
        self.t = float(m.times[-1])
        return m

    def reachable(self, arm, pose, seed=None, restarts: int = 3) -> bool:
        return self.kin.ik(arm, pose, self.q(arm) if seed is None else seed, restarts=restarts).ok


def _with_z(p, dz):
    p = np.array(p, float)
    p[2] += dz
    return p


def _leg_axis(leg):
    return quat_to_matrix(leg[3:])[:, 2]


def _grasp_yaws(leg) -> list[float]:
    """Top-down grasp yaws (down_quat) that close the pads across a lying leg, across its faces."""
    a = _leg_axis(leg)
    base = float(np.arctan2(a[1], a[0]))          # closing axis (-sin y, cos y) perpendicular to a: y = axis angle
    return [base, base + np.pi, base - np.pi]


def _choose_yaw(ctx, arm, point, yaws, nominal=False):
    """The yaw (of candidates) reachable at ``point`` closest to the arm's straight-leg yaw."""
    straight = np.pi / 2 if arm == 0 else -np.pi / 2       # leg along y: closing along x
    best = None
    for y in yaws:
        y_wrapped = float((y - straight + np.pi / 2) % np.pi - np.pi / 2) + straight    # pads symmetric
        if nominal:
            lim = np.deg2rad(NOMINAL_YAW_RANGE_DEG)
            y_wrapped = straight + float(np.clip(y_wrapped - straight, -lim, lim))
        cost = abs(y_wrapped - straight)
        if best is None or cost < best[0]:
            best = (cost, y_wrapped)
    y = best[1]
    if nominal or ctx.reachable(arm, np.concatenate([point, down_quat(y)])):
        return y
    for alt in sorted(yaws, key=lambda v: abs(v - straight)):
        if ctx.reachable(arm, np.concatenate([point, down_quat(alt)])):
            return float(alt)
    return y


def _farthest_reach(ctx, arm, target, above: float) -> np.ndarray:
    """The point farthest along the line from the shoulder to ``target`` (same height and
    orientation) that the arm reaches: fully extended, short of a too-far grasp point."""
    sh = np.array([0.0, SHOULDER_Y if arm == 0 else -SHOULDER_Y, target[2]])
    lo, hi = 0.3, 1.0
    for _ in range(9):                   # to 1.4 mm of the line's length
        mid = 0.5 * (lo + hi)
        p = target.copy()
        p[:3] = sh + mid * (target[:3] - sh)
        if ctx.reachable(arm, p, restarts=1) and ctx.reachable(arm, _with_z(p, above), restarts=1):
            lo = mid
        else:
            hi = mid
    p = target.copy()
    p[:3] = sh + lo * (target[:3] - sh)
    return p


LEANS_DEG = (10.0, 20.0, 30.0)


def _leaning_grasp(ctx, arm, grasp, above: float) -> np.ndarray:
    """A top-down grasp just beyond reach, made with the hand leaning out: turned about its
    closing axis (so the pads still close across the leg) by the first of ``LEANS_DEG`` that the
    arm reaches, its fingertips ahead of the wrist, as a person reaching far tips the hand over
    (the wrist, 18 cm up the fingers, comes back by 18 cm x sin(lean)). Used by the teacher's
    grasps near a far leg's closer end (``pull_closer``); the nominal grasp never leans."""
    R = quat_to_matrix(grasp[3:])
    x0, y = R[:, 0], R[:, 1]
    sh = np.array([0.0, SHOULDER_Y if arm == 0 else -SHOULDER_Y, grasp[2]])
    h = np.cross(x0, y)
    h = h * (1.0 if h @ (grasp[:3] - sh) >= 0 else -1.0)     # along the leg, away from the shoulder
    for lean in np.deg2rad(LEANS_DEG):
        x = np.cos(lean) * x0 + np.sin(lean) * h
        cand = np.concatenate([grasp[:3], matrix_to_quat(np.column_stack([x, y, np.cross(x, y)]))])
        if ctx.reachable(arm, cand) and ctx.reachable(arm, _with_z(cand, above)):
            return cand
    raise TeacherError(f"table_assembly: the leg at {np.round(grasp[:3], 3).tolist()} (torso frame) is out of "
                       f"the {ARM_NAMES[arm]} arm's reach (the hand leaning out up to {LEANS_DEG[-1]:.0f} deg)")


def _grasp_leg(ctx, arm, along: float, nominal: bool, step_reach: str, step_grasp: str,
               above_range=(0.08, 0.12)) -> Iterator[ArmMotion]:
    """Reach above the lying leg at ``along`` m from its centre along its axis, descend, close."""
    rng = ctx.rng
    leg = ctx.poses()[ta.LEG_ID]
    a = _leg_axis(leg)
    point = leg[:3] + along * a + np.array([0, 0, rng.uniform(0.002, 0.006)])
    yaw = _choose_yaw(ctx, arm, point, _grasp_yaws(leg), nominal=nominal)
    grasp = np.concatenate([point, down_quat(yaw)])
    above = rng.uniform(*above_range)
    if not (ctx.reachable(arm, grasp) and ctx.reachable(arm, _with_z(grasp, above))):
        if not nominal:
            grasp = _leaning_grasp(ctx, arm, grasp, above)
        else:
            grasp = _farthest_reach(ctx, arm, grasp, above)
    pl = ctx.planner(arm)
    if ctx.sim.gripper_target(arm) < GRIPPER_OPEN - 0.01:
        pl.grip(GRIPPER_OPEN, step_reach)
    pl.move(_with_z(grasp, above), step_reach, mean_speed=0.28, min_time=1.2, blend=(0.02, 0.08),
            bow=0.06, bow_up=0.08)
    pl.move(grasp, step_grasp, mean_speed=0.10, min_time=0.9)
    pl.grip(0.0, step_grasp, lead=rng.uniform(0.05, 0.12))
    yield ctx.motion(arm, pl, step_grasp)


def _back_off(ctx, arm, step) -> Iterator[ArmMotion]:
    """Open the hand (if closed) and lift it away from whatever it touched."""
    pl = ctx.planner(arm)
    if ctx.sim.gripper_target(arm) < GRIPPER_OPEN - 0.01:
        pl.grip(GRIPPER_OPEN, step)
    tool = ctx.tool(arm)
    sh = np.array([0.0, SHOULDER_Y if arm == 0 else -SHOULDER_Y])
    towards = (sh - tool[:2]) / max(np.linalg.norm(sh - tool[:2]), 1e-9)
    p = _with_z(tool, 0.01)
    p[:2] += towards * 0.05             # first back a little towards the shoulder (it may be fully extended)
    if pl.items:
        yield ctx.motion(arm, pl, step)
    yield ctx.transfer(arm, p, step, mean_speed=0.08, min_time=0.6)
    yield ctx.transfer(arm, _with_z(p, ctx.rng.uniform(0.05, 0.08)), step, mean_speed=0.12, min_time=0.8)


def _centre_reachable(ctx, arm, leg=None) -> bool:
    """Whether a grasp at the leg's centre and the approach 12 cm above it are within reach."""
    leg = ctx.poses()[ta.LEG_ID] if leg is None else leg
    for y in _grasp_yaws(leg):
        g = np.concatenate([leg[:3] + [0, 0, 0.004], down_quat(y)])
        if ctx.reachable(arm, g) and ctx.reachable(arm, _with_z(g, 0.12)):
            return True
    return False


def _pull_closer(ctx, arm) -> Iterator[ArmMotion]:
    """Grasp the leg near its closer end, pull it towards the robot, put it down and let go."""
    rng = ctx.rng
    leg = ctx.poses()[ta.LEG_ID]
    a = _leg_axis(leg)
    sh = np.array([0.0, SHOULDER_Y if arm == 0 else -SHOULDER_Y, leg[2]])
    ends = [s * (ta.LEG_LENGTH / 2 - 0.013) for s in (1, -1)]
    along = min(ends, key=lambda s: np.linalg.norm(leg[:3] + s * a - sh))
    yield from _grasp_leg(ctx, arm, along, False, "pull_closer", "pull_closer", above_range=(0.03, 0.05))
    if ctx.sim.held_object(arm) != ta.LEG_ID:
        raise TeacherError("table_assembly: the grasp near the leg's end missed")
    # pull towards the shoulder until the centre is comfortably within reach (+3 cm)
    tool = ctx.tool(arm)
    d = sh[:2] - leg[:2]
    d /= np.linalg.norm(d)
    pull = 0.06
    while pull < 0.30:
        moved = leg.copy()
        moved[:2] += d * (pull + 0.03)
        if _centre_reachable(ctx, arm, moved):
            break
        pull += 0.03
    pl = ctx.planner(arm)
    up = _with_z(tool, 0.03)             # the whole leg just off the table
    pl.move(up, "pull_closer", mean_speed=0.08, min_time=0.6)
    dest = up.copy()
    dest[:2] += d * pull * rng.uniform(1.0, 1.15)
    pl.move(dest, "pull_closer", mean_speed=0.12, min_time=1.2)
    pl.move(_with_z(dest, -0.028), "pull_closer", mean_speed=0.05, min_time=0.6)
    pl.grip(GRIPPER_OPEN, "pull_closer")
    pl.move(_with_z(dest, rng.uniform(0.06, 0.09)), "pull_closer", mean_speed=0.12, min_time=0.8)
    yield ctx.motion(arm, pl, "pull_closer")


def _pick_up(ctx, arm, nominal: bool, correcting: bool) -> Iterator[ArmMotion]:
    """Get the leg into arm's hand (with the corrections if needed)."""
    sim = ctx.sim
    tries = 0
    while sim.held_object(arm) != ta.LEG_ID:
        if tries >= 3:
            raise TeacherError("table_assembly: the leg could not be grasped in 3 tries")
        if sim.gripper_target(arm) < GRIPPER_OPEN - 0.01:
            yield from _back_off(ctx, arm, "regrasp")
        pulls = 0
        while not nominal and not _centre_reachable(ctx, arm):
            if pulls >= 2:
                raise TeacherError("table_assembly: the leg's centre is still out of reach after pulling it closer twice")
            yield from _pull_closer(ctx, arm)
            pulls += 1
        step = "regrasp" if (tries or correcting) else "grasp_leg"
        along = ctx.rng.uniform(-0.012, 0.012)
        yield from _grasp_leg(ctx, arm, along, nominal, "reach_leg" if step == "grasp_leg" else step, step)
        tries += 1
        if nominal:
            return


def _upright_tool_pose(ctx, arm, leg_target_pos_tip, held_leg, tool) -> np.ndarray:
    """Tool pose that puts the held leg upright (screw down) with its tip at the given point;
    the leg's yaw about the vertical is chosen reachable and nearest to the present tool turn."""
    tool_T_leg = pose_compose(pose_inverse(tool), held_leg)
    best = None
    for psi in np.deg2rad(np.arange(-180, 180, 15)):
        Rz = np.array([[np.cos(psi), -np.sin(psi), 0], [np.sin(psi), np.cos(psi), 0], [0, 0, 1.0]])
        leg_pos = leg_target_pos_tip - Rz @ np.array([0, 0, -(ta.LEG_LENGTH / 2 + ta.SCREW_LENGTH)])
        target_leg = np.concatenate([leg_pos, matrix_to_quat(Rz)])
        t = pose_compose(target_leg, pose_inverse(tool_T_leg))
        cost = float(quat_angle(t[3:], tool[3:]))
        if best is None or cost < best[0]:
            if ctx.reachable(arm, t) and ctx.reachable(arm, _with_z(t, 0.12)):
                best = (cost, t)
    if best is None:
        raise TeacherError("table_assembly: no reachable way to hold the leg upright over the hole")
    return best[1]


def _hole(ctx) -> np.ndarray:
    top = ctx.poses()[ta.TABLETOP_ID]
    return pose_compose(top, np.concatenate([ta.HOLE_IN_TOP, [0, 0, 0, 1.0]]))[:3]


def _carry_in_steps(ctx, arm, tool, above, lift: float, failed: TeacherError) -> Iterator[ArmMotion]:
    """The carry over the hole when its one blended sweep passes out of reach (5-7 mm, for a
    leg picked up with the wrist turned far or the arm extended): lift straight up (lower, and
    back towards the shoulder, if that is out of reach), swing over the hole as :meth:`_Ctx.transfer`
    does (straight, over a via point, else in joint space), then down to the pose above the hole.
    Only planned when the sweep fails, so the other demonstrations draw the same random numbers."""
    sh = np.array([0.0, SHOULDER_Y if arm == 0 else -SHOULDER_Y])
    towards_shoulder = (sh - tool[:2]) / np.linalg.norm(sh - tool[:2])
    for dz, back in ((lift, 0.0), (lift, 0.05), (0.10, 0.05), (0.06, 0.08)):
        up = _with_z(tool, dz)
        up[:2] += back * towards_shoulder
        pl = ctx.planner(arm)
        pl.move(up, "lift_leg", mean_speed=0.15, min_time=1.0, blend=(0.1, 0.25))
        try:
            first = ctx.motion(arm, pl, "lifting the leg")
            break
        except TeacherError:
            continue
    else:
        raise failed
    yield first
    yield ctx.transfer(arm, _with_z(above, 0.10), "lift_leg", mean_speed=0.22, min_time=1.6)
    pl = ctx.planner(arm)
    pl.move(above, "insert", mean_speed=0.10, min_time=1.0)
    yield ctx.motion(arm, pl, "lowering the leg over the hole")


def _insert(ctx, arm) -> Iterator[ArmMotion]:
    rng, sim = ctx.rng, ctx.sim
    screw = sim.table_assembly.screw
    leg = ctx.poses()[ta.LEG_ID]
    tool = ctx.tool(arm)
    hole = _hole(ctx)
    est = hole + np.concatenate([rng.normal(0, 0.003, 2), [0]])     # where the teacher sees the hole
    above = _upright_tool_pose(ctx, arm, est + [0, 0, rng.uniform(0.03, 0.05)], leg, tool)
    pl = ctx.planner(arm)
    lift = rng.uniform(0.15, 0.19)
    pl.move(_with_z(tool, lift), "lift_leg", mean_speed=0.15, min_time=1.0, blend=(0.1, 0.25))
    pl.move(_with_z(above, 0.10), "lift_leg", mean_speed=0.22, min_time=1.6, blend=(0.05, 0.15), bow=0.05)
    pl.move(above, "insert", mean_speed=0.10, min_time=1.0)
    try:
        carry = ctx.motion(arm, pl, "carrying the leg over the hole")
    except TeacherError as exc:     # the one sweep passes a few mm out of reach: in three moves
        yield from _carry_in_steps(ctx, arm, tool, above, lift, exc)
    else:
        yield carry
    # touch down at the estimate, pressing lightly (tip 1 mm into the board's surface)
    tool = ctx.tool(arm)
    leg = ctx.poses()[ta.LEG_ID]
    tip = leg[:3] + quat_to_matrix(leg[3:]) @ screw.tip_in_leg
    press = _with_z(tool, -(tip[2] - hole[2]) - 0.001)
    pl = ctx.planner(arm)
    pl.move(press, "insert", mean_speed=0.04, min_time=0.8)
    yield ctx.motion(arm, pl, "lowering the screw onto the board")
    centre = press[:3].copy()
    centre[:2] += est[:2] - tip[:2]          # the tool where the tip is over the estimated hole
    phase = rng.uniform(0, 2 * np.pi)
    rev_time = rng.uniform(1.6, 2.2)        # a slow, feeling search whatever the demonstration's speed
    k, rounds = 0, 1
    while not screw.state.engaged:
        r0 = SEARCH_GROWTH * k / 4
        if r0 > SEARCH_MAX_RADIUS:
            if rounds >= 2:
                raise TeacherError("table_assembly: the screw did not slide into the hole in the search area")
            # look again: a new estimate of the hole, the search restarted around it
            rounds, k = rounds + 1, 0
            est = hole + np.concatenate([rng.normal(0, 0.002, 2), [0]])
            tool_now, leg_now = ctx.tool(arm), ctx.poses()[ta.LEG_ID]
            tip_now = leg_now[:3] + quat_to_matrix(leg_now[3:]) @ screw.tip_in_leg
            centre = press[:3].copy()
            centre[:2] = tool_now[:2] + est[:2] - tip_now[:2]
            continue
        pl = ctx.planner(arm)
        for j in range(1, 5):            # a quarter revolution in 4 via points
            u = k / 4 + j / 16
            r = SEARCH_GROWTH * u
            ang = phase + 2 * np.pi * u
            p = press.copy()
            p[:2] = centre[:2] + r * np.array([np.cos(ang), np.sin(ang)])
            pl.items.append(_Move(p, rev_time / 16, "insert", 0.0))
            pl._last_pose = p
        yield ctx.motion(arm, pl, "the sliding search")
        k += 1
    # it slid in: straighten the leg over the hole (the hand right above the tip)
    leg = ctx.poses()[ta.LEG_ID]
    tool = ctx.tool(arm)
    tip = leg[:3] + quat_to_matrix(leg[3:]) @ screw.tip_in_leg
    straight = _upright_tool_pose(ctx, arm, tip, leg, tool)
    pl = ctx.planner(arm)
    pl.move(straight, "insert", mean_speed=0.03, min_time=0.6)
    yield ctx.motion(arm, pl, "straightening the leg")


def _switch_arms(ctx, a, b) -> Iterator[ArmMotion]:
    rng, sim = ctx.rng, ctx.sim
    leg = ctx.poses()[ta.LEG_ID]
    Rl = quat_to_matrix(leg[3:])
    top_end = leg[:3] + Rl[:, 2] * (ta.LEG_LENGTH / 2)
    face_yaw = float(np.arctan2(Rl[1, 0], Rl[0, 0]))       # closing along the leg's x or y face normal
    straight = 0.0
    yaws = [face_yaw + k * np.pi / 2 for k in range(-4, 5)]
    grasp_pos = top_end - np.array([0, 0, rng.uniform(0.022, 0.03)])
    yaws.sort(key=lambda y: abs(y - straight))
    grasp = None
    for y in yaws:
        cand = np.concatenate([grasp_pos, down_quat(y)])
        if ctx.reachable(b, cand) and ctx.reachable(b, _with_z(cand, 0.1)):
            grasp = cand
            break
    if grasp is None:
        raise TeacherError(f"table_assembly: the top of the leg is out of the {ARM_NAMES[b]} arm's reach")
    pl = ctx.planner(b)
    pl.move(_with_z(grasp, rng.uniform(0.08, 0.11)), "switch_arms", mean_speed=0.28, min_time=1.4, blend=(0.02, 0.08),
            bow=0.05, bow_up=0.1)
    pl.move(grasp, "switch_arms", mean_speed=0.08, min_time=0.9)
    pl.grip(0.0, "switch_arms", lead=rng.uniform(0.05, 0.1))
    yield ctx.motion(b, pl, "grasping the top of the leg")
    if sim.held_object(b) != ta.LEG_ID:
        raise TeacherError(f"table_assembly: the {ARM_NAMES[b]} arm missed the top of the leg ({sim.last_grasp_miss[b]})")
    # A lets go and backs off along its approach, then holds the tabletop down beside the hole
    tool = ctx.tool(a)
    x_tool = quat_to_matrix(tool[3:])[:, 0]
    d = rng.uniform(0.07, 0.09)
    back = None
    for off in (-x_tool * d, -x_tool * d / 2 + [0, 0, 0.05], np.array([0, 0, 0.08])):   # back out, else up
        back = tool.copy()
        back[:3] += off
        if ctx.reachable(a, back):
            break
    pl = ctx.planner(a)
    pl.grip(GRIPPER_OPEN, "switch_arms")
    top = ctx.poses()[ta.TABLETOP_ID]
    Rt = quat_to_matrix(top[3:])
    side = 1.0 if a == 0 else -1.0
    # the closed hand presses down on the board, the pad tips (2 cm ahead of the tool frame) 3 mm in
    hold = None
    for _ in range(12):
        # on the board's front corner on the arm's side, 5-7 cm from the leg, the closed hand's
        # pads across the line to the leg: the arm comes in from its side in front of the leg and
        # never reaches over it (from anywhere else the forearm passes over the leg)
        spot = top[:3] + Rt @ np.array([rng.uniform(-0.14, -0.12), side * rng.uniform(0.135, 0.143), ta.TABLETOP_SIZE[2] / 2])
        # the hand leans 35-40 deg towards the leg, so that the palm and wrist (18 cm up the tool's
        # axis) stay 10 cm or more away from it
        hole_w = top[:3] + Rt @ ta.HOLE_IN_TOP
        d = np.r_[(hole_w - spot)[:2], 0.0]
        d /= np.linalg.norm(d)
        lean = np.deg2rad(rng.uniform(35, 40))
        x = np.sin(lean) * d + np.cos(lean) * np.array([0, 0, -1.0])
        y = np.cross([0, 0, 1.0], d)
        tip = spot + [0, 0, -0.003] - 0.02 * x          # the pad tips 3 mm into the board
        cand = np.concatenate([tip, matrix_to_quat(np.column_stack([x, y, np.cross(x, y)]))])
        if ctx.reachable(a, cand) and ctx.reachable(a, _with_z(cand, 0.08)):
            hold = cand
            break
    if hold is None:
        raise TeacherError(f"table_assembly: the tabletop is out of the {ARM_NAMES[a]} arm's reach to hold it")
    yield ctx.motion(a, pl, "letting go of the leg")
    yield ctx.transfer(a, back, "switch_arms", mean_speed=0.10, min_time=0.8)
    # then up, as far (10-13 cm, else 7, else 4) as the arm goes with the hand turned as it held
    # the upright leg (fixed 10-13 cm, this was out of reach after some far legs' pull-closer)
    lift = rng.uniform(0.10, 0.13)
    for dz in (lift, 0.07, 0.04):
        try:
            up = ctx.transfer(a, _with_z(back, dz), "switch_arms", mean_speed=0.12, min_time=0.8)
        except TeacherError:
            continue
        yield up
        break
    # the hand closes well away from the leg (closing beside it would grasp it)
    pl = ctx.planner(a)
    pl.grip(0.0, "hold_tabletop")
    yield ctx.motion(a, pl, "closing the hand")
    yield ctx.transfer(a, _with_z(hold, 0.08), "hold_tabletop", mean_speed=0.20, min_time=1.4)
    pl = ctx.planner(a)
    pl.move(hold, "hold_tabletop", mean_speed=0.06, min_time=0.8)
    yield ctx.motion(a, pl, "holding the tabletop")


def _axis_rotation(axis, angle) -> np.ndarray:
    """Rotation matrix of ``angle`` rad about the unit vector ``axis`` (Rodrigues)."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)


def _twist_profile(rng, turn: float, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """The screwing's angle profile: ``(times, fraction)`` at ``RATE``, the fraction of ``turn``
    done rising from 0 to 1 with no stop on the way. The turning speed rises smoothly from rest
    (a C2 ramp, 0.4-0.7 s), stays near a person's steady cruise and falls to rest at the end over
    a longer ramp (the last 0.9-1.2 s: a person slows down as the leg goes tight); the cruise is a
    half turn every 1.0-1.4 s (the speed of the old half turns), drawn once per demonstration, and
    modulated by up to +-15 % over a period of 1.5-3 s (a person's hand does not turn at a constant
    rate), so it never comes near a stop between the ramps."""
    cruise = np.pi / rng.uniform(1.0, 1.4) * speed          # rad/s
    up, down = rng.uniform(0.4, 0.7) / speed, rng.uniform(0.9, 1.2) / speed
    amp, period, phase = rng.uniform(0.05, 0.15), rng.uniform(1.5, 3.0) / speed, rng.uniform(0, 2 * np.pi)
    duration = max(turn / cruise + 0.5 * (up + down), 1.1 * (up + down))   # each C2 ramp loses half its cruise
    scale = min(1.0, duration / (up + down))                   # a short turn: both ramps shortened alike
    up, down = up * scale, down * scale
    n = max(3, int(np.ceil(duration * RATE)) + 1)
    t = np.linspace(0.0, duration, n)
    u = np.clip(np.minimum(t / up, (duration - t) / down), 0.0, 1.0)
    v = u * u * u * (10 - 15 * u + 6 * u * u) * (1 + amp * np.sin(2 * np.pi * t / period + phase))
    frac = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    return t, frac / frac[-1]


def _turn_about_hole(ctx, b, turn: float, times: np.ndarray, frac: np.ndarray) -> tuple[ArmMotion, "_TwistServo"]:
    """The screwing hand turning by ``turn`` rad clockwise (seen from above) about the hole's axis,
    ``frac`` of it at ``times``, following the thread down by ``PITCH * turn / 2 pi``, and
    straightening the leg onto that axis on the way if it leans: the hand, and the leg fixed in
    it, turn about the axis the screw turns about, as a person's hand follows the leg and keeps it
    upright. (Rolling the wrist about its own axis instead turned the leg about a line a few mm
    beside the hole's when the hand took the leg off its centre: the hand pulled the pinned leg
    sideways every turn, the leg pushed the pads open (measured 0.038 -> 0.063 m in configuration
    8) and the hand drifted off the leg's axis by up to 10 mm, more each turn; a leg leaning 1-2
    deg was snapped upright when the thread started to hold it (``table_assembly.STAND_DEPTH``)
    and jerked the hand 16 mm.)"""
    screw = ctx.sim.table_assembly.screw
    poses_now = ctx.poses()
    top, leg0 = poses_now[ta.TABLETOP_ID], poses_now[ta.LEG_ID]
    n = quat_to_matrix(top[3:])[:, 2]              # the hole's axis (up)
    hole = _hole(ctx)
    tool0 = ctx.tool(b)
    leg_in_tool = pose_compose(pose_inverse(tool0), leg0)
    tool_in_leg = pose_inverse(leg_in_tool)
    Rl0 = quat_to_matrix(leg0[3:])
    tip0 = leg0[:3] + Rl0 @ screw.tip_in_leg
    tip_on_axis = hole + n * float((tip0 - hole) @ n)
    z = Rl0[:, 2]
    c_axis = np.cross(z, n)                         # the rotation that puts the leg's axis on the hole's
    c_angle = float(np.arctan2(np.linalg.norm(c_axis), z @ n))
    if np.linalg.norm(c_axis) < 1e-9:
        c_axis, c_angle = np.array([1.0, 0, 0]), 0.0
    steps = len(times)
    straighten = np.clip(frac / min(1.0, HALF_TURN / turn), 0.0, 1.0)   # upright within the first half turn
    poses = np.empty((steps, 7))
    for i, (si, ci) in enumerate(zip(frac, straighten)):
        R = _axis_rotation(n, -si * turn)            # clockwise seen from above: about -n
        Rl = R @ _axis_rotation(c_axis, ci * c_angle) @ Rl0
        tip = hole + R @ (tip0 + ci * (tip_on_axis - tip0) - hole) - n * ta.PITCH * si * turn / (2 * np.pi)
        leg = np.concatenate([tip - Rl @ screw.tip_in_leg, matrix_to_quat(Rl)])
        poses[i] = pose_compose(leg, tool_in_leg)
    q0 = ctx.q(b)
    tr = ctx.kin.ik_trajectory(b, poses, q0, pos_tol=0.001, rot_tol_deg=0.5)
    if not tr.all_ok:
        i = int(np.argmax(~tr.ok))
        raise TeacherError(f"table_assembly: the screwing hand cannot follow the thread down "
                           f"({tr.pos_err[i] * 1000:.1f} mm, {tr.rot_err[i]:.1f} deg off at {i}/{steps}, turn {turn:.2f})")
    q = tr.q.copy()
    q[0] = q0
    m = ArmMotion(arm=b, times=np.asarray(times, float), q=q, gripper=np.zeros(steps), poses=poses,
                  steps=[("screw", 0.0, float(times[-1]))])
    servo = _TwistServo(ctx, m, tool_in_leg)
    ctx._timed(m)
    return m, servo


SERVO_PERIOD = 0.1      # s between the screwing hand's corrections (sim time)
SERVO_GAIN = 0.5        # of the strain taken up at each correction
SERVO_HORIZON = 0.6     # s of the twist re-solved at each correction (the rest is shifted with it)
SERVO_BLEND = 0.1       # s over which a correction is blended in (the command stays continuous)


class _TwistServo:
    """The screwing hand's feedback while it turns, without stopping: a person turning a leg feels
    it pull in the hand and gives way, so that the hand stays where the leg is, and only turns it.
    While the motion runs (a hook after every physics step of ``ctx.sim``), every
    ``SERVO_PERIOD`` s the hand's strain on the leg is measured: the hand's pose against where the
    grasp (``tool_in_leg`` when the twist was planned) puts it on the leg as the leg is now, across
    the leg's axis and less the turn about it (that is what drives the screw and the thread).
    ``SERVO_GAIN`` of it, and of the leg's lean off the hole's present axis (:meth:`lean`), is added to
    a correction of the planned hand path (a shift and a tilt), the next ``SERVO_HORIZON`` s of the
    corrected path are solved by IK from the present command and blended in over ``SERVO_BLEND``
    s, and the rest of the trajectory is shifted by the same joint offset, so the motion's timing,
    and its one speed profile, do not change. (One twist planned once at the start kept to the
    hole's axis as it was then while the tabletop tipped and sank under the pressing and turning
    hands (6-9 deg, ~12 mm in ta_01's configuration): in configuration 8 at 1.6x the leg pushed
    the pads 3.7 mm open while turning and 7.4 mm as it went tight, and the hand went 7.4 mm off
    the leg's axis (with this feedback: 0.2 mm while turning, 2.3 mm at tight, where the hand slips
    on the tight leg, and 1.8 mm off the axis); the half-turn teacher before
    2026-12-24 re-planned every half turn, from rest, about the present hole. Following the
    tabletop's measured motion instead is unstable: the hand's pull tips the tabletop up, the hand
    follows it, and pulls on: it lifted the tabletop 4-10 cm and moved it 13-17 cm in configuration 8.)

    It acts only on the trajectory made from its motion (recognised when it starts: the same
    points) and detaches itself once that trajectory ends or is replaced (``hold``, a stop, the
    next motion); the teacher detaches it when it plans the next motion."""

    def __init__(self, ctx, motion: ArmMotion, tool_in_leg):
        self.ctx, self.arm = ctx, int(motion.arm)
        self.times = np.asarray(motion.times, float).copy()       # relative to the motion's start
        self.q_end = motion.q[-1].copy()
        self.poses = motion.poses
        self.tool_in_leg = np.asarray(tool_in_leg, float)
        self.shift, self.tilt = np.zeros(3), np.eye(3)           # the correction of the planned path
        self.t0 = None          # sim time the motion started
        self.traj = None        # the simulator's trajectory this servo follows
        self.next_at = None

    def attach(self) -> None:
        self.ctx.sim._step_hooks.append(self)

    def detach(self) -> None:
        hooks = self.ctx.sim._step_hooks
        if self in hooks:
            hooks.remove(self)

    def strain(self) -> tuple[np.ndarray, np.ndarray]:
        """(shift, rotation vector) from the hand as it is to the hand where the grasp puts it on
        the leg as it is, without the part of the rotation about the leg's axis."""
        tool, leg = self.ctx.tool(self.arm), self.ctx.poses()[ta.LEG_ID]
        ideal = pose_compose(leg, self.tool_in_leg)
        R = quat_to_matrix(ideal[3:]) @ quat_to_matrix(tool[3:]).T
        angle = float(np.arccos(np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)))
        w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
        w = w * (angle / (2 * np.sin(angle))) if angle > 1e-9 else 0.5 * w
        a = _leg_axis(leg)
        d = ideal[:3] - tool[:3]
        return d - (d @ a) * a, w - (w @ a) * a

    def lean(self) -> tuple[np.ndarray, np.ndarray]:
        """(shift, rotation) of the hand that turns the leg about its screw's tip by ``SERVO_GAIN``
        of the way from its axis onto the hole's axis as it is now (the tabletop tips under the
        hands: until the thread holds the leg upright, at ``table_assembly.STAND_DEPTH``, the leg
        kept the hole's old axis, and the thread snapped it onto the new one at 2.5 turns: the pads
        were pushed 2.3-2.5 mm open and the hand went 3.1-4.4 mm off the leg's axis, measured at 1x
        in configurations 2 and 4, and 4 mm open in a ta_04 recorded so; with it, 0.1-0.2 mm until
        the leg is tight)."""
        poses = self.ctx.poses()
        leg, top = poses[ta.LEG_ID], poses[ta.TABLETOP_ID]
        a, n = _leg_axis(leg), quat_to_matrix(top[3:])[:, 2]
        v = np.cross(a, n)
        s = float(np.linalg.norm(v))
        if s < 1e-9:
            return np.zeros(3), np.eye(3)
        R = _axis_rotation(v, SERVO_GAIN * float(np.arctan2(s, a @ n)))
        tip = leg[:3] + quat_to_matrix(leg[3:]) @ self.ctx.sim.table_assembly.screw.tip_in_leg
        tool = self.ctx.tool(self.arm)[:3]
        return (R - np.eye(3)) @ (tool - tip), R

    def __call__(self, sim) -> None:
        tr = sim._traj[self.arm]
        if self.t0 is None:
            if tr is None or len(tr.times) != len(self.times) or not np.allclose(tr.q[-1], self.q_end) \
                    or not np.allclose(tr.times, self.times):
                return
            self.t0, self.traj, self.next_at = tr.t0, tr, tr.t0 + SERVO_PERIOD
            return
        if tr is not self.traj:
            self.detach()
            return
        now = sim.time
        if now < self.next_at - 1e-9:
            return
        self.next_at += SERVO_PERIOD
        tau = now - self.t0
        ahead = np.flatnonzero(self.times > tau + 1e-6)
        h = ahead[self.times[ahead] <= tau + SERVO_HORIZON]
        if len(h) < 2:
            return
        d, w = self.strain()
        lean_shift, lean_turn = self.lean()
        shift = self.shift + SERVO_GAIN * d + lean_shift
        angle = float(np.linalg.norm(w))
        tilt = lean_turn @ (_axis_rotation(w, SERVO_GAIN * angle) if angle > 1e-9 else np.eye(3)) @ self.tilt
        targets = np.array([np.concatenate([pose[:3] + shift, matrix_to_quat(tilt @ quat_to_matrix(pose[3:]))])
                            for pose in self.poses[h]])
        q_now = tr.sample(now)[0]
        ik = self.ctx.kin.ik_trajectory(self.arm, targets, q_now, pos_tol=0.001, rot_tol_deg=0.5)
        if not ik.all_ok:          # out of reach: this correction is left out, the motion goes on
            return
        self.shift, self.tilt = shift, tilt
        q_old = np.array([tr.sample(self.t0 + t)[0] for t in self.times[ahead]])
        r = np.clip((self.times[h] - tau) / SERVO_BLEND, 0.0, 1.0)
        r = r * r * (3 - 2 * r)
        q_new = q_old.copy()
        k = len(h)
        q_new[:k] = q_old[:k] + r[:, None] * (ik.q - q_old[:k])
        q_new[k:] = q_old[k:] + (q_new[k - 1] - q_old[k - 1])
        times = np.concatenate([[0.0], self.times[ahead] - tau])
        sim.set_trajectory(self.arm, times, np.vstack([q_now, q_new]), np.zeros(len(times)))
        self.traj = sim._traj[self.arm]


def _screw_in(ctx, b) -> Iterator[ArmMotion]:
    """One continuous twist of the hand clockwise seen from above about the hole's axis (the
    wrist roll doing most of it), as a person turns the PR2's wrist ("the continuous twisting
    required to screw a piece in", thesis Sec. 5.2; Fig. 5.3 has the screwing as one segment):
    from the present state, the rest of the thread plus ``TIGHT_OVERTURN`` in one motion, the hand
    following the thread down by the pitch per turn (:func:`_turn_about_hole`), the speed rising
    from rest, cruising with a person's variation and falling to rest once (:func:`_twist_profile`).
    It stops just past tight, as a person stops turning when it is tight: turning a tight leg on
    by up to a half turn swung the tabletop with it (the pads drag it by friction; measured: 24
    cm, off the table; a twist planned 25 deg further moved it 8 cm in configuration 8).
    Closed-loop where it matters: while it turns, the hand gives way to the leg's pull across its
    axis (:class:`_TwistServo`, corrections every 0.1 s blended into the running motion, so it
    stays one motion), so the pads stay on the leg as the tabletop tips and sinks; the twist is
    planned from the screw's depth when it starts; if the tabletop turned with the leg on the way (the thread then lags the hand: measured 0.00-0.07
    turns in the 8 demonstration configurations), the leg is not tight at the end and the hand
    turns on by what is left (``FINISH_TURNS`` at most, each again from rest to rest), as a person
    gives the last bit of a turn when it is not tight yet; a screw that came out of the hole or a
    leg not tight then is a failed demonstration (``TeacherError``). (Until 2026-12-24 the teacher
    turned in half turns, each from rest to rest, and the segmentation learned a half-turn / pause
    loop whose goals, 180 deg away, were ambiguous: notes/issue-13-s6.)"""
    screw = ctx.sim.table_assembly.screw
    for k in range(1 + FINISH_TURNS):
        if screw.state.tight:
            return
        if not screw.state.engaged:
            raise TeacherError("table_assembly: the screw came out of the hole while turning" if k
                               else "table_assembly: the screw is not in the hole when the screwing starts")
        turn = 2 * np.pi * max(screw.screw_length - screw.state.depth, 0.0) / ta.PITCH + (FINISH_OVERTURN if k else TIGHT_OVERTURN)
        if k and turn > HALF_TURN:
            raise TeacherError(f"table_assembly: the thread lags the twist by {turn / (2 * np.pi):.2f} turns")
        times, frac = _twist_profile(ctx.rng, turn, ctx.speed)
        motion, servo = _turn_about_hole(ctx, b, turn, times, frac)
        servo.attach()
        try:
            yield motion
        finally:
            servo.detach()
    if not screw.state.engaged:
        raise TeacherError("table_assembly: the screw came out of the hole while turning")
    if not screw.state.tight:
        raise TeacherError(f"table_assembly: the leg is not tight after {screw.state.turns:.2f} turns")


def _release(ctx, a, b) -> Iterator[ArmMotion]:
    from .sim import HOME_LEFT, MIRROR
    pl = ctx.planner(b)
    pl.grip(GRIPPER_OPEN, "release")
    pl.move(_with_z(ctx.tool(b), ctx.rng.uniform(0.08, 0.12)), "release", mean_speed=0.12, min_time=0.9)
    yield ctx.motion(b, pl, "letting go of the leg")
    pl = ctx.planner(a)
    pl.grip(GRIPPER_OPEN, "release")
    pl.move(_with_z(ctx.tool(a), ctx.rng.uniform(0.08, 0.12)), "release", mean_speed=0.12, min_time=0.9)
    yield ctx.motion(a, pl, "letting go of the tabletop")
    for arm in (b, a):
        home = (HOME_LEFT if arm == 0 else HOME_LEFT * MIRROR).copy()
        q = ctx.q(arm)
        for j in (4, 6):          # continuous rolls: home is any multiple of 2 pi away (no unwinding)
            home[j] += 2 * np.pi * np.round((q[j] - home[j]) / (2 * np.pi))
        dist = float(np.max(np.abs(home - ctx.q(arm))))
        yield ctx.joint_motion(arm, home, max(1.5, dist / 1.2) * ctx.rng.uniform(0.9, 1.1) / ctx.speed,
                               GRIPPER_OPEN, "return_home")


def table_assembly_motions(sim, rng, variant: str = "", speed: float = 1.0, from_current_state: bool = False,
                           kinematics: Pr2Kinematics | None = None) -> Iterator[ArmMotion]:
    """The demonstration (module doc) as motions planned one at a time from ``sim``'s state."""
    if variant not in VARIANTS:
        raise TeacherError(f"task 'table_assembly' has no variant {variant!r}; variants: {VARIANTS}")
    if not (np.isfinite(speed) and speed > 0):
        raise TeacherError(f"speed must be positive, got {speed}")
    if getattr(sim, "table_assembly", None) is None:
        raise TeacherError("table_assembly needs the table_assembly scene (a tabletop and a leg)")
    ctx = _Ctx(sim, _rng(rng), float(speed), kinematics if kinematics is not None else _default_kinematics())
    screw = sim.table_assembly.screw
    held = {a: sim.held_object(a) for a in (0, 1)}
    leg = ctx.poses()[ta.LEG_ID]
    arm_a = next((a for a in (0, 1) if held[a] == ta.LEG_ID), 0 if leg[1] >= -0.05 else 1)
    arm_b = 1 - arm_a
    if screw.state.engaged and from_current_state:
        raise TeacherError("table_assembly: carrying on once the screw is in the hole is not scripted")
    yield from _pick_up(ctx, arm_a, variant == "nominal_grasp", from_current_state)
    if variant == "nominal_grasp":
        tool = ctx.tool(arm_a)
        lift = _with_z(tool, ctx.rng.uniform(0.08, 0.12))
        if not ctx.reachable(arm_a, lift):      # fully extended: up and back towards the shoulder
            sh = np.array([0.0, SHOULDER_Y if arm_a == 0 else -SHOULDER_Y])
            lift[:2] += 0.06 * (sh - tool[:2]) / np.linalg.norm(sh - tool[:2])
        yield ctx.transfer(arm_a, lift, "lift_leg", mean_speed=0.12, min_time=0.9)
        return
    yield from _insert(ctx, arm_a)
    yield from _switch_arms(ctx, arm_a, arm_b)
    yield from _screw_in(ctx, arm_b)
    yield from _release(ctx, arm_a, arm_b)


def run_in_sim(sim, motions: Iterator[ArmMotion], settle: float = 1.0) -> list[ArmMotion]:
    """Execute a closed-loop teacher's motions in-process (each planned after the previous ended);
    then let the scene settle for ``settle`` s. Returns the motions executed."""
    done = []
    for m in motions:
        sim.execute(m.arm, m.times - m.times[0], m.q, m.gripper)
        done.append(m)
    sim.step(int(round(settle / sim.dt)))
    return done
