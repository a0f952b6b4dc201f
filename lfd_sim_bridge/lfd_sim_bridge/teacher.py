"""Scripted demonstrators standing in for the kinesthetic teacher (thesis Ch. 4.5.1: "we used
hand-coded controllers to provide task demonstrations to the simulated robot").

API::

    motions = scripted_demonstration(task, scene_state_or_sim, rng, variant="", speed=1.0,
                                     kinematics=None, from_current_state=False, arm="left", rate=50.0)
    # -> list[ArmMotion], in time order; each ArmMotion(arm, times (N,), q (N, 7), gripper (N,))
    #    is a joint-space trajectory (times in seconds from the start of the demonstration, first
    #    sample at the arm's current configuration), plus the Cartesian plan (poses (N, 7), torso
    #    frame) and the ground-truth step boundaries steps [(name, t_start, t_end)].
    for m in motions: sim.execute(m.arm, m.times - m.times[0], m.q, m.gripper)

Tasks and variants:

* ``"pick_and_place"`` (thesis Ch. 4.5.1): reach above the red block, descend, close, lift; return
  home; reach above the green block, descend, open, lift; return home. Variant ``"fast"``: the same
  at about 1.7x the speed (thesis: configuration 5 repeated configuration 1 at a higher speed).
* ``"whiteboard"`` (thesis Ch. 4.5.3): reach the marker pen in its holder; grasp it, lift it out and
  carry it toward the "robot" checkbox (thesis Fig. 4.9 (c)); draw an X in that checkbox (two
  slow strokes, pen down and up between them), ignoring "male" and "female". Variant
  ``"over_head"``: reach, grasp and lift as before, then lift the marker over the robot's head (the
  thesis' one demonstration of a different task sharing the first skills).

``scene_state_or_sim`` is a ``Pr2Sim`` (current joint angles, grippers, held object and ground-truth
object poses), a ``Scene`` (robot at home, objects at the scene's poses) or a ``TeacherState``.

Human-like variation, all drawn from ``rng`` (a ``numpy.random.Generator`` or an int seed): each
segment's duration (distance over a randomised mean speed, times ``1/speed``), approach heights,
grasp offsets, a sideways/upward bow of every transfer path, and how much consecutive motions
overlap (via-point blending, so there is no stop-and-go between steps); no pauses are inserted
between steps, the arm is only still while the gripper closes or opens. Every segment follows a
minimum-jerk profile (Flash and Hogan 1985) in position and orientation (slerp).

Reach: blocks are grasped from above; farther ones with the gripper leaning forward (up to 40 deg
about the fingers' closing axis); the red block is placed keeping the grasp, turned onto the green
block's yaw. The arm returns home in joint space too (7-DOF null-space drift is taken out).
``TeacherError`` names the step and pose that is out of reach.

Limits: the pen is assumed to stand upright (in its holder or held); a dropped, lying pen is not
handled.

``from_current_state=True`` (for interactive corrections, thesis Ch. 5.3.3): the task is carried on
from where the robot and objects are: in pick-and-place, if the red block is in the gripper the
demonstration continues with the place; if it already sits on the green block the arm just
returns home; otherwise the whole task is demonstrated from the current arm pose. In the
whiteboard survey, if the pen is in the gripper the demonstration continues with the drawing
(or the over-head lift).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lfd_data.geometry import (matrix_to_quat, pose_compose, pose_inverse, quat_canonical, quat_conjugate,
                               quat_exp, quat_log, quat_multiply, quat_normalize, quat_to_matrix)
from lfd_data.model import ARM_NAMES, DataError, arm_index

from .kinematics import Pr2Kinematics
from .scene import Scene, quat_yaw, yaw_quat

TASKS = {"pick_and_place": ("", "fast"), "whiteboard": ("", "over_head")}
GRIPPER_OPEN = 0.09
GRIPPER_CLOSED = 0.0
GRIPPER_TIME = 0.45          # s to close/open (finger speed 0.12 m/s per pad in the simulator)


class TeacherError(DataError):
    """The scripted teacher cannot demonstrate the task in this configuration."""


@dataclass
class ArmMotion:
    arm: int
    times: np.ndarray            # (N,) s from the start of the demonstration
    q: np.ndarray                # (N, 7) joint angles
    gripper: np.ndarray          # (N,) commanded opening, m
    poses: np.ndarray | None = None      # (N, 7) planned tool poses in the torso frame
    steps: list = field(default_factory=list)   # [(step name, t_start, t_end)] ground truth

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])


@dataclass
class TeacherState:
    """What the teacher needs to know: all poses in the torso frame."""
    object_poses: dict[str, np.ndarray]
    arm_q: dict[int, np.ndarray]
    gripper: dict[int, float]
    held: dict[int, str | None]
    object_sizes: dict[str, tuple] = field(default_factory=dict)


def state_from(source, kinematics: Pr2Kinematics | None = None) -> TeacherState:
    """A TeacherState from a Pr2Sim, a Scene or a TeacherState."""
    if isinstance(source, TeacherState):
        return source
    from .sim import HOME_LEFT, MIRROR, GRIPPER_MAX
    if isinstance(source, Scene):
        kin = kinematics if kinematics is not None else _default_kinematics()
        inv = pose_inverse(pose_compose(source.robot.base, kin.torso_pose_in_base(source.robot.torso_lift)))
        return TeacherState(
            object_poses={o.id: pose_compose(inv, o.pose) for o in source.objects},
            arm_q={0: HOME_LEFT.copy(), 1: HOME_LEFT * MIRROR}, gripper={0: GRIPPER_MAX, 1: GRIPPER_MAX},
            held={0: None, 1: None}, object_sizes={o.id: tuple(o.size) for o in source.objects})
    if hasattr(source, "object_poses") and hasattr(source, "arm_positions"):
        return TeacherState(
            object_poses=source.object_poses(), arm_q={a: source.arm_positions(a) for a in (0, 1)},
            gripper={a: source.gripper_opening(a) for a in (0, 1)},
            held={a: source.held_object(a) for a in (0, 1)},
            object_sizes={o.id: tuple(o.size) for o in source.scene.objects})
    raise TypeError(f"scripted_demonstration needs a Pr2Sim, a Scene or a TeacherState, got {type(source)}")


def down_quat(yaw: float) -> np.ndarray:
    """Tool frame pointing down (x = -z of the torso), fingers closing along (-sin yaw, cos yaw, 0)."""
    x = np.array([0.0, 0.0, -1.0])
    y = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    return matrix_to_quat(np.column_stack([x, y, np.cross(x, y)]))


def _grasp_yaw(obj_yaw: float, symmetric_deg: float = 90.0) -> float:
    """The object's yaw plus a multiple of its symmetry angle, closest to 0 (fingers along +-y)."""
    step = np.deg2rad(symmetric_deg)
    return float((obj_yaw + step / 2) % step - step / 2)


def _min_jerk(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)


@dataclass
class _Move:
    pose: np.ndarray
    duration: float
    step: str
    blend: float = 0.0          # fraction of this move overlapped by the next move
    bow: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass
class _Grip:
    opening: float
    duration: float
    step: str
    lead: float = 0.0           # s the gripper starts moving before the arm arrives


class _Planner:
    """Chains minimum-jerk moves (with via-point blending) and gripper actions in the torso frame."""

    def __init__(self, start_pose: np.ndarray, start_gripper: float, rng: np.random.Generator, speed: float):
        self.start_pose = np.asarray(start_pose, float)
        self.start_gripper = float(start_gripper)
        self.rng = rng
        self.speed = float(speed)
        self.items: list[Any] = []
        self._last_pose = self.start_pose.copy()

    def move(self, pose, step: str, mean_speed: float = 0.22, min_time: float = 0.9, blend=(0.0, 0.0),
             bow: float = 0.0, bow_up: float = 0.0):
        pose = np.asarray(pose, float)
        dist = float(np.linalg.norm(pose[:3] - self._last_pose[:3]))
        ang = float(2 * np.arccos(np.clip(abs(np.dot(quat_normalize(pose[3:]), quat_normalize(self._last_pose[3:]))), 0, 1)))
        v = mean_speed * self.rng.uniform(0.8, 1.25)
        dur = max(min_time, dist / v, ang / 1.2) * self.rng.uniform(0.9, 1.1) / self.speed
        d = pose[:3] - self._last_pose[:3]
        side = np.cross(d, [0, 0, 1.0])
        side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-9 else np.zeros(3)
        bow_vec = side * self.rng.uniform(-bow, bow) * dist + np.array([0, 0, bow_up * dist * self.rng.uniform(0.5, 1.0)])
        self.items.append(_Move(pose, dur, step, float(self.rng.uniform(*blend)), bow_vec))
        self._last_pose = pose

    def grip(self, opening: float, step: str, lead: float = 0.0):
        """Close/open the gripper; with ``lead`` > 0 it starts that many seconds (at most a third of
        the previous move) before the arm arrives, as a teacher closes the hand while arriving."""
        prev = self.items[-1] if self.items else None
        lead = min(lead, prev.duration / 3) if isinstance(prev, _Move) else 0.0
        self.items.append(_Grip(opening, GRIPPER_TIME * self.rng.uniform(0.85, 1.1), step, lead))

    @property
    def last_pose(self) -> np.ndarray:
        return self._last_pose

    def sample(self, rate: float):
        """(times, poses (N, 7), gripper (N,), steps)."""
        # schedule
        sched = []          # (kind, t0, T, item)
        t = 0.0
        for i, it in enumerate(self.items):
            if isinstance(it, _Grip):
                t -= it.lead
            sched.append((t, it))
            nxt = self.items[i + 1] if i + 1 < len(self.items) else None
            if isinstance(it, _Move) and isinstance(nxt, _Move):
                t += it.duration * (1.0 - it.blend)
            else:
                t += it.duration
        t_end = max(t0 + it.duration for t0, it in sched)
        n = int(np.ceil(t_end * rate)) + 1
        times = np.arange(n) / rate
        times[-1] = max(times[-1], t_end)
        pos = np.repeat(self.start_pose[None, :3], n, axis=0)
        rots = []
        grip = np.full(n, self.start_gripper)
        prev_pose, prev_g = self.start_pose, self.start_gripper
        for t0, it in sched:
            s = _min_jerk((times - t0) / it.duration)
            if isinstance(it, _Move):
                pos += np.outer(s, it.pose[:3] - prev_pose[:3]) + np.outer(np.sin(np.pi * s), it.bow)
                rel = quat_canonical(quat_multiply(quat_conjugate(prev_pose[3:]), it.pose[3:]))
                rots.append((s, quat_log(rel)))
                prev_pose = it.pose
            else:
                grip += s * (it.opening - prev_g)
                prev_g = it.opening
        q = np.repeat(self.start_pose[None, 3:], n, axis=0)
        for s, r in rots:
            q = quat_multiply(q, quat_exp(s[:, None] * r[None, :]))
        poses = np.concatenate([pos, quat_normalize(q)], axis=1)
        steps = []
        for t0, it in sched:
            if steps and steps[-1][0] == it.step:
                steps[-1] = (it.step, steps[-1][1], max(steps[-1][2], t0 + it.duration))
            else:
                steps.append((it.step, t0, t0 + it.duration))
        return times, poses, grip, steps


_KIN: Pr2Kinematics | None = None


def _default_kinematics() -> Pr2Kinematics:
    global _KIN
    if _KIN is None:
        _KIN = Pr2Kinematics()
    return _KIN


def _rng(rng) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    return np.random.default_rng(rng)


def tilted_down_quat(yaw: float, pitch: float) -> np.ndarray:
    """``down_quat(yaw)`` tilted by ``pitch`` (rad) about the fingers' closing axis, the tool's x axis
    leaning forward (for reaching farther: the pads stay parallel to the grasped faces)."""
    c, s_ = np.cos(pitch), np.sin(pitch)
    Ry = np.array([[c, 0, s_], [0, 1, 0], [-s_, 0, c]])       # rotation about the tool y axis by -pitch
    return matrix_to_quat(quat_to_matrix(down_quat(yaw)) @ Ry.T)


PITCHES_DEG = (0.0, 10.0, 20.0, 30.0, 40.0)


def _reachable(kin: Pr2Kinematics, arm: int, poses, q_seed) -> bool:
    return all(kin.ik(arm, p, q_seed, restarts=2).ok for p in poses)


def _with_z(pose: np.ndarray, dz: float) -> np.ndarray:
    out = np.array(pose, float)
    out[2] += dz
    return out


def _pick_and_place(st: TeacherState, arm: int, pl: _Planner, rng, home_pose, from_current: bool,
                    kin: Pr2Kinematics, q0: np.ndarray):
    for need in ("red_block", "green_block"):
        if need not in st.object_poses:
            raise TeacherError(f"pick_and_place needs an object {need!r}; the scene has {sorted(st.object_poses)}")
    red, green = st.object_poses["red_block"], st.object_poses["green_block"]
    red_h = st.object_sizes.get("red_block", (0.045, 0.045, 0.045))[2]
    green_h = st.object_sizes.get("green_block", (0.09, 0.09, 0.06))[2]
    held = st.held.get(arm)
    on_green = (np.linalg.norm(red[:2] - green[:2]) < 0.03 and abs(red[2] - (green[2] + green_h / 2 + red_h / 2)) < 0.02)
    transfer = dict(mean_speed=0.30, min_time=1.2, bow=0.08, bow_up=0.10)
    into_descent = (0.02, 0.08)       # little overlap before a descent onto an object
    turn_around = (0.15, 0.30)        # more where the hand reverses (at home)
    if from_current and on_green and held is None:
        if st.gripper.get(arm, GRIPPER_OPEN) < GRIPPER_OPEN - 0.01:
            pl.grip(GRIPPER_OPEN, "release")
        pl.move(home_pose, "return_home", blend=turn_around, **transfer)
        return

    def place_poses(red_now: np.ndarray, tool_T_block: np.ndarray):
        """Tool poses (above, place, up) putting the red block upright on the green one, its yaw
        turned by the least multiple-of-90-degrees-equivalent angle onto green's."""
        d_yaw = _grasp_yaw(quat_yaw(green[3:]) - quat_yaw(red_now[3:]))
        target = np.concatenate([green[:2] + rng.uniform(-0.004, 0.004, 2),
                                 [green[2] + green_h / 2 + red_h / 2 + 0.004],
                                 quat_multiply(yaw_quat(quat_yaw(red_now[3:]) + d_yaw), upright_part(red_now))])
        place = pose_compose(target, pose_inverse(tool_T_block))
        return _with_z(place, rng.uniform(0.08, 0.13)), place, _with_z(place, rng.uniform(0.08, 0.13))

    if not (from_current and held == "red_block"):
        if from_current and st.gripper.get(arm, GRIPPER_OPEN) < GRIPPER_OPEN - 0.01:
            pl.grip(GRIPPER_OPEN, "reach_red")
        yaw = _grasp_yaw(quat_yaw(red[3:]))
        offset = np.array([rng.uniform(-0.003, 0.003), rng.uniform(-0.003, 0.003), rng.uniform(0.0, 0.008)])
        above_dz, lift_dz = rng.uniform(0.09, 0.14), rng.uniform(0.09, 0.14)
        chosen = None
        for pitch_deg in PITCHES_DEG:       # top-down if possible, leaning forward for far blocks
            q_grasp = tilted_down_quat(yaw, np.deg2rad(pitch_deg + (rng.uniform(0, 3) if pitch_deg else 0)))
            grasp = np.concatenate([red[:3] + offset, q_grasp])
            tool_T_block = pose_compose(pose_inverse(grasp), red)
            above_g, place, up = place_poses(red, tool_T_block)
            cand = (_with_z(grasp, above_dz), grasp, _with_z(grasp, lift_dz), above_g, place, up)
            if _reachable(kin, arm, cand, q0):
                chosen = cand
                break
        if chosen is None:
            raise TeacherError("pick_and_place: the red block at "
                               f"{np.round(red[:3], 3).tolist()} or the green block at {np.round(green[:3], 3).tolist()} "
                               f"(torso frame) is out of the {ARM_NAMES[arm]} arm's reach for a grasp tilted up to "
                               f"{PITCHES_DEG[-1]:.0f} deg; move them closer")
        above_r, grasp, lift, above_g, place, up = chosen
        # 1. reach above the red block; 2. descend, grasp, lift (one skill in the thesis'
        # segmentation); 3. home
        pl.move(above_r, "reach_red", blend=into_descent, **transfer)
        pl.move(grasp, "grasp_lift", mean_speed=0.12, min_time=0.8)
        pl.grip(GRIPPER_CLOSED, "grasp_lift", lead=rng.uniform(0.10, 0.18))
        pl.move(lift, "grasp_lift", mean_speed=0.14, min_time=0.8, blend=(0.05, 0.2))
        pl.move(home_pose, "return_home_1", blend=turn_around, **transfer)
    else:
        # carry on with the block in the hand: keep the grasp as it is
        tool_T_block = pose_compose(pose_inverse(pl.last_pose), red)
        above_g, place, up = place_poses(red, tool_T_block)
        if not _reachable(kin, arm, (above_g, place, up), q0):
            raise TeacherError(f"pick_and_place: the green block at {np.round(green[:3], 3).tolist()} (torso "
                               "frame) is out of reach with the red block held as it is")
    # 4. place on the green block, open, lift; 5. home
    pl.move(above_g, "place", blend=into_descent, **transfer)
    pl.move(place, "place", mean_speed=0.12, min_time=0.8)
    pl.grip(GRIPPER_OPEN, "place")
    pl.move(up, "place", mean_speed=0.14, min_time=0.8, blend=(0.05, 0.2))
    pl.move(home_pose, "return_home_2", blend=turn_around, **transfer)


def upright_part(pose: np.ndarray) -> np.ndarray:
    """The rotation of a pose without its yaw (Rz(yaw)^-1 * q), for keeping a block's tilt."""
    return quat_multiply(quat_conjugate(yaw_quat(quat_yaw(pose[3:]))), pose[3:])


def _whiteboard(st: TeacherState, arm: int, pl: _Planner, rng, variant: str, from_current: bool):
    for need in ("marker", "checkbox_robot"):
        if need not in st.object_poses:
            raise TeacherError(f"whiteboard needs an object {need!r}; the scene has {sorted(st.object_poses)}")
    pen = st.object_poses["marker"]
    box = st.object_poses["checkbox_robot"]
    pen_h = st.object_sizes.get("marker", (0.012, 0.15))[1]          # cylinder: (radius, height)
    transfer = dict(mean_speed=0.28, min_time=1.2, bow=0.08, bow_up=0.10)
    into_descent = (0.02, 0.08)
    held = st.held.get(arm)
    if not (from_current and held == "marker"):
        if from_current and st.gripper.get(arm, GRIPPER_OPEN) < GRIPPER_OPEN - 0.01:
            pl.grip(GRIPPER_OPEN, "reach_marker")
        pen_top = pen[2] + pen_h / 2       # the pen stands upright in its holder
        q_down = down_quat(rng.uniform(-0.2, 0.2))
        above = np.concatenate([pen[:2] + rng.uniform(-0.005, 0.005, 2), [pen_top + rng.uniform(0.08, 0.12)], q_down])
        pl.move(above, "reach_marker", blend=into_descent, **transfer)
        grasp = np.concatenate([pen[:2] + rng.uniform(-0.002, 0.002, 2), [pen_top - rng.uniform(0.025, 0.035)], q_down])
        pl.move(grasp, "grasp_lift", mean_speed=0.10, min_time=0.8)
        pl.grip(GRIPPER_CLOSED, "grasp_lift", lead=rng.uniform(0.10, 0.25))
        lift = grasp.copy()
        lift[2] += rng.uniform(0.15, 0.19)                  # the pen's foot clears the holder's rim
        pl.move(lift, "grasp_lift", mean_speed=0.12, min_time=1.0, blend=(0.05, 0.2))
        tip_below_tool = (grasp[2] - (pen[2] - pen_h / 2))  # pen tip (bottom) below the tool frame
        q_draw = q_down
    else:
        tool = pl.last_pose
        tip_below_tool = tool[2] - (pen[2] - pen_h / 2)
        q_draw = tool[3:]
    if variant == "over_head":
        # raise the pen above the head (head top ~0.5 m above the torso frame): the wrist turns the
        # gripper to point up and slightly back, so the pen sticks up out of the hand
        x = np.array([rng.uniform(0.1, 0.3), 0.0, 1.0])
        x /= np.linalg.norm(x)
        y = np.array([0.0, 1.0, 0.0])
        q_up = matrix_to_quat(np.column_stack([x, y, np.cross(x, y)]))
        over = np.array([0.33 + rng.uniform(-0.03, 0.03), 0.25 + rng.uniform(-0.03, 0.03),
                         0.48 + rng.uniform(-0.02, 0.03)])
        pl.move(np.concatenate([over, q_up]), "over_head", mean_speed=0.25, min_time=2.0,
                blend=(0.0, 0.1), bow=0.05)
        return
    # carry the lifted pen toward the checkbox (thesis Fig. 4.9 (c): "grasps marker and lifts toward
    # checkbox"), to hover over the first stroke's start; then draw the X there: two diagonal
    # strokes, each pen down, a steady stroke with the tip just above the board, pen up. Like a
    # person writing, the pen is set down and lifted deliberately (not blended into the stroke)
    # and each stroke takes about a second, so the 10 Hz recording holds each contact for about 10
    # samples (a faster X is only 2-4 samples at the board, which a DMP fitted to 10 Hz data rounds
    # off).
    board_z = box[2] + st.object_sizes.get("checkbox_robot", (0.03, 0.03, 0.002))[2] / 2
    touch_z = board_z + 0.002 + tip_below_tool
    hover_z = touch_z + rng.uniform(0.02, 0.035)
    byaw = quat_yaw(box[3:])
    R = np.array([[np.cos(byaw), -np.sin(byaw)], [np.sin(byaw), np.cos(byaw)]])
    half = 0.012 * rng.uniform(0.85, 1.1)
    c = box[:2] + rng.uniform(-0.002, 0.002, 2)
    strokes = [((half, half), (-half, -half)), ((half, -half), (-half, half))]
    steady = dict(blend=(0.0, 0.05))
    for i, (a, b) in enumerate(strokes):
        pa, pb_ = c + R @ np.array(a), c + R @ np.array(b)
        if i == 0:
            carry = "grasp_lift" if not (from_current and held == "marker") else "draw_x"
            pl.move(np.concatenate([pa, [hover_z], q_draw]), carry, **transfer)
        else:
            pl.move(np.concatenate([pa, [hover_z], q_draw]), "draw_x", mean_speed=0.06, min_time=0.8, **steady)
        pl.move(np.concatenate([pa, [touch_z], q_draw]), "draw_x", mean_speed=0.04, min_time=0.6, **steady)
        pl.move(np.concatenate([pb_, [touch_z], q_draw]), "draw_x", mean_speed=0.035, min_time=0.9, **steady)
        pl.move(np.concatenate([pb_, [hover_z], q_draw]), "draw_x", mean_speed=0.04, min_time=0.6, **steady)


def scripted_demonstration(task: str, scene_state_or_sim, rng, variant: str = "", speed: float = 1.0,
                           kinematics: Pr2Kinematics | None = None, from_current_state: bool = False,
                           arm="left", rate: float = 50.0) -> list[ArmMotion]:
    """A joint-space teacher demonstration of ``task`` (see module doc). Raises TeacherError if the
    configuration cannot be demonstrated (unknown task/variant, missing objects, unreachable poses)."""
    if task not in TASKS:
        raise TeacherError(f"unknown task {task!r}; tasks: {', '.join(TASKS)}")
    if variant not in TASKS[task]:
        raise TeacherError(f"task {task!r} has no variant {variant!r}; variants: {TASKS[task]}")
    if not (np.isfinite(speed) and speed > 0):
        raise TeacherError(f"speed must be positive, got {speed}")
    rng = _rng(rng)
    if variant == "fast":
        speed *= 1.7
    a = arm_index(arm)
    kin = kinematics if kinematics is not None else _default_kinematics()
    st = state_from(scene_state_or_sim, kin)
    from .sim import HOME_LEFT, MIRROR
    home_q = HOME_LEFT if a == 0 else HOME_LEFT * MIRROR
    home_pose = kin.fk(a, home_q)
    q0 = np.asarray(st.arm_q[a], float)
    start_pose = kin.fk(a, q0)
    pl = _Planner(start_pose, st.gripper.get(a, GRIPPER_OPEN), rng, speed)
    if task == "pick_and_place":
        _pick_and_place(st, a, pl, rng, home_pose, from_current_state, kin, q0)
    else:
        _whiteboard(st, a, pl, rng, variant, from_current_state)
    if not pl.items:
        raise TeacherError(f"nothing left to demonstrate for {task!r} from the current state")
    # every waypoint must be reachable before the whole path is solved
    for it in pl.items:
        if isinstance(it, _Move):
            res = kin.ik(a, it.pose, q0, restarts=3)
            if not res.ok:
                raise TeacherError(f"{task}: the teacher's waypoint for step {it.step!r} is out of reach "
                                   f"(tool at {np.round(it.pose[:3], 3).tolist()} in the torso frame, best "
                                   f"{res.pos_err * 1000:.0f} mm off); move the objects closer to the "
                                   f"{'left' if a == 0 else 'right'} arm")
    times, poses, grip, steps = pl.sample(rate)
    traj = kin.ik_trajectory(a, poses, q0)
    if not traj.all_ok:
        i = int(np.argmax(~traj.ok))
        raise TeacherError(f"{task}: the teacher's path is out of reach at t={times[i]:.2f} s "
                           f"(tool at {np.round(poses[i, :3], 3).tolist()} in the torso frame, "
                           f"error {traj.pos_err[i] * 1000:.1f} mm / {traj.rot_err[i]:.1f} deg); "
                           f"move the objects closer to the {ARM_NAMES[a]} arm")
    qs = _home_exactly(kin, a, times, traj.q, poses, steps, home_q)
    qs[0] = q0
    return [ArmMotion(arm=a, times=times, q=qs, gripper=grip, poses=poses, steps=steps)]


def _home_exactly(kin: Pr2Kinematics, arm: int, times, q, poses, steps, home_q) -> np.ndarray:
    """Return home in joint space too: the 7-DOF arm drifts in its null space along a Cartesian
    path, so a smooth joint offset is added (zero at the start; at each passage home the null-space
    offset to the configuration nearest home_q with the same tool pose; minimum-jerk in between),
    and every pose is re-solved from the offset configuration; the plain IK path is kept if that
    fails anywhere or is less smooth."""
    anchors = [(0.0, np.zeros(7))]
    home_p = kin.fk(arm, home_q)[:3]
    for name, t0, t_end in steps:
        if name.startswith("return_home"):
            sel = np.where((times >= t0) & (times <= t_end + 0.5))[0]
            i = int(sel[np.argmin(np.linalg.norm(poses[sel, :3] - home_p, axis=1))])
            # the configuration nearest home with the same tool pose: a null-space offset
            alt = kin.ik(arm, kin.fk(arm, q[i]), home_q, pos_tol=1e-4, rot_tol_deg=0.05, restarts=0)
            if alt.ok:
                anchors.append((times[i], alt.q - q[i]))
    if len(anchors) == 1:
        return q.copy()
    delta = np.zeros_like(q)
    for (ta, da), (tb, db) in zip(anchors[:-1], anchors[1:]):
        sel = (times >= ta) & (times <= tb)
        s = _min_jerk((times[sel] - ta) / max(tb - ta, 1e-9))
        delta[sel] = da + s[:, None] * (db - da)
    delta[times > anchors[-1][0]] = anchors[-1][1]
    # re-solve every pose from the offset configuration: IK removes only the task-space error the
    # offset causes, so the null-space part is kept
    corrected = np.empty_like(q)
    for i in range(len(q)):
        if not np.any(delta[i]):
            corrected[i] = q[i]
            continue
        res = kin.ik(arm, poses[i], q[i] + delta[i], pos_tol=2e-4, rot_tol_deg=0.05, max_iters=60, restarts=0)
        if not res.ok:
            return q.copy()
        corrected[i] = res.q
    if np.max(np.abs(np.diff(corrected, axis=0))) > max(0.08, 1.5 * np.max(np.abs(np.diff(q, axis=0)))):
        return q.copy()
    return corrected
