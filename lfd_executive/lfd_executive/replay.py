"""Task replay (thesis Algorithm 5 step 5; Algorithm 4 step 4 as the "fixed-order" method).

From START: classify the current observation to choose the next node, choose the exemplar whose
first observation is nearest, take its DMP, shift its goal by the exemplar's coordinate frame,
plan from the robot's current state at 0.1 s resolution, execute, observe, transition; until END,
a time-out, a stop or a failure. Pure core: the robot and the DMP planner are interfaces, so the
same loop runs in-process (tests) and inside the executive node over DDS.

Goal shifting (Ch. 5.3.3): "the goal is shifted ... so that the relative 6-DOF offset of the goal
from the current origin of the coordinate frame is the same as it was in the exemplar". At replay
the frame's current origin is observed when the primitive starts, so the exemplar's frame pose is
taken at the exemplar's start too (for a static object start = end; for an object the skill itself
moves, e.g. a grasp-and-lift, only the start pose is the one the skill was aimed at).

Start state (DMP eqs. 4.1-4.3: the transformation system starts at ``x0, v0``). A segment cut from
a continuous demonstration usually starts in motion (the boundary falls while the previous skill
is still moving), and its DMP is fitted to that motion: started at rest, the plan differs from the
exemplar by the critically damped transient ``-v0 t exp(-sqrt(K) t / tau)`` (with ``tau`` the
exemplar's duration, about ``0.37 v0 tau / sqrt(K)`` at its largest, at ``t = tau / sqrt(K)``). For the
whiteboard's X under the shared segmentation defaults (an exemplar of about 6 s that starts at
50 mm/s, the carry to the board still moving) that is 1 cm of lag about 0.6 s in, enough to keep
the first pen-down stroke off the board (0 / 3 trials from rest; issue 11 notes). The exemplar
itself begins at the sample before its segment's first label (lfd_executive.learning), where the
previous primitive ends, so the robot stands at the exemplar's start pose. The robot arrives at
every primitive at rest (each joint plan ends at zero velocity and the executive waits for it), so
its measured velocity is no help. By default (``start_velocity="exemplar"``) the plan therefore
starts at the robot's current pose with the exemplar's own start velocity (``demo_start_velocity``,
in the torso frame, the frame of the forcing term) and the exemplar's start rate of the gripper
opening (``demo_start_gripper_velocity``): the DMP's trajectory is the exemplar's, moved to the new
start and goal, and the arm's position controller takes up the step from rest to that velocity
within its first samples (0.1 s apart), as it does for the teacher's own trajectories. The gripper
matters as much as the arm: a carry cut as the grasp still closes (56 mm/s in a pick-and-place
exemplar) and planned with the gripper at rest opens by the same transient, 4.9 mm there, enough
for the held block to slip out of the fingers (the simulator releases it above the grasp opening
plus 4 mm). ``start_velocity="rest"`` plans every DMP from rest (arm and gripper), as this
executive did before.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from lfd_data import ARM_NAMES, DataError, Observation
from lfd_data.model import FRAME_GRIPPER, FRAME_NONE, FRAME_TORSO, FRAME_WORLD

from lfd_executive.task_model import TaskModel, exemplar_key

METHODS = ("fsa-split", "fsa-basic", "asm", "fixed-order")
START_VELOCITIES = ("exemplar", "rest")
END = "END"


class Robot(Protocol):
    def observe(self) -> Observation: ...

    def execute_plan(self, arm: int, plan, cancel: threading.Event | None) -> tuple[bool, str]: ...

    def stop(self) -> None: ...


class Planner(Protocol):
    def plan(self, dmp: dict, arm: int, start_pose: np.ndarray, start_gripper: float, goal_pose: np.ndarray,
             goal_gripper: float, dt: float, goal_threshold: float, max_time: float,
             start_velocity: np.ndarray | None = None, start_gripper_velocity: float = 0.0): ...


class CorePlanner:
    """Plans with lfd_executive.dmp in-process."""

    def plan(self, dmp, arm, start_pose, start_gripper, goal_pose, goal_gripper, dt, goal_threshold, max_time,
             start_velocity=None, start_gripper_velocity=0.0):
        from lfd_executive.dmp import CartesianDmp

        return CartesianDmp.from_dict(dmp).plan(start_pose, start_gripper, goal_pose, goal_gripper,
                                                start_velocity=start_velocity,
                                                start_gripper_velocity=start_gripper_velocity, dt=dt,
                                                goal_threshold=goal_threshold, max_time=max_time)


@dataclass
class PrimitiveRecord:
    """One executed primitive (mirrors lfd_msgs/msg/PrimitiveExecution)."""

    node: str
    exemplar: str
    coordinate_frame: str
    arm: int
    planned_goal: list[float]
    planned_gripper: float
    plan_points: int
    success: bool
    detail: str


@dataclass
class ReplayResult:
    success: bool                     # reached END
    message: str
    executed: list[PrimitiveRecord] = field(default_factory=list)
    duration: float = 0.0


class Unreachable(DataError):
    """A plan the arm cannot follow (IK fails)."""


@dataclass
class JointPlan:
    """A DMP plan converted to joint space: what the robot executes."""

    times: np.ndarray        # (N,) from 0
    positions: np.ndarray    # (N, 7)
    velocities: np.ndarray   # (N, 7), zero at both ends
    grippers: np.ndarray     # (N,)


CLOSING = 0.005   # m below the skill's starting opening: the plan is closing the gripper


def gripper_commands(grippers: np.ndarray) -> np.ndarray:
    """Gripper targets for a planned gripper opening profile.

    Demonstrations record the measured opening, so a closing skill ends at the width where the
    fingers met the object; commanding exactly that width leaves no grip force (measured: the
    24 mm pen slips and tilts, the grasp assist never engages). Like the PR2 gripper action (a
    position plus a maximum effort) and like the teacher's own joystick command, wherever the
    plan closes the gripper (more than CLOSING below its starting opening) the target is fully
    closed and the fingers stop on the object; elsewhere it is the planned opening.
    """
    g = np.asarray(grippers, float).copy()
    g[g < g[0] - CLOSING] = 0.0
    return g


def joint_plan(kinematics, arm: int, plan, q_seed: np.ndarray) -> JointPlan:
    """Cartesian plan -> smooth joint trajectory (thesis 4.4.4: IK, then spline timing).

    IK is solved point by point, each seeded with the previous solution (no branch flips);
    velocities are finite differences of the IK solution on the plan's time grid, zero at the
    ends, so the robot's spline interpolation through the points is smooth. Gripper targets come
    from :func:`gripper_commands`.
    """
    ik = kinematics.ik_trajectory(arm, plan.poses, q_seed)
    if not ik.all_ok:
        worst = int(np.argmax(ik.pos_err))
        raise Unreachable(f"unreachable: IK fails at {int(np.sum(~ik.ok))} of {len(ik.ok)} plan points "
                          f"(worst {1000 * ik.pos_err[worst]:.0f} mm / {ik.rot_err[worst]:.1f} deg at t={plan.times[worst]:.1f} s)")
    times = np.asarray(plan.times, float) - float(plan.times[0])
    velocities = np.gradient(ik.q, times, axis=0) if len(times) > 1 else np.zeros_like(ik.q)
    velocities[0] = velocities[-1] = 0.0
    return JointPlan(times, ik.q, velocities, gripper_commands(plan.grippers))


def observation_from_joints(kinematics, joint_names, joint_positions, object_ids, object_poses) -> Observation:
    """The observation of Ch. 5.3.2 from a joint state (FK of both arms, gripper joints) and object poses."""
    from lfd_sim_bridge.recording import GRIPPER_JOINTS

    index = {n: i for i, n in enumerate(joint_names)}
    q = np.asarray(joint_positions, float)

    def pick(names):
        missing = [n for n in names if n not in index]
        if missing:
            raise DataError(f"the joint state lacks joints {missing}")
        return q[[index[n] for n in names]]

    poses = [kinematics.fk(arm, pick(kinematics.arm_joint_names(arm))) for arm in (0, 1)]
    grippers = pick(list(GRIPPER_JOINTS))
    return Observation(left_pose=poses[0], right_pose=poses[1], left_gripper=float(grippers[0]),
                       right_gripper=float(grippers[1]), object_ids=list(object_ids),
                       object_poses=np.asarray(object_poses, float).reshape(len(object_ids), 7),
                       joint_names=list(joint_names), joint_positions=q)


def shifted_goal(model: TaskModel, exemplar, observation: Observation) -> tuple[np.ndarray, float]:
    """The exemplar's goal (pose, gripper), shifted by its coordinate frame (see module docstring)."""
    from lfd_frames import shift_goal

    seg = exemplar.segment
    demo = model.demonstration(seg.demo_id)
    goal = demo.ee_pose(seg.arm)[seg.end].copy()
    gripper = float(demo.gripper(seg.arm)[seg.end])
    frame = seg.coordinate_frame or FRAME_NONE
    if frame in (FRAME_TORSO, FRAME_NONE, FRAME_WORLD):
        return goal, gripper  # the torso is the planning frame; world is fixed to it here
    if frame == FRAME_GRIPPER:
        demo_frame = demo.ee_pose(seg.arm)[seg.start]
        current_frame = observation.ee_pose(seg.arm)
    else:
        if frame not in observation.object_ids:
            raise DataError(f"exemplar {exemplar_key(seg)} is in the frame of {frame!r}, which is not observed now "
                            f"(seen: {observation.object_ids})")
        demo_frame = demo.object_pose(frame, seg.start)
        current_frame = observation.object_pose(frame)
    return np.asarray(shift_goal(goal, frame, demo_frame, current_frame), float), gripper


class TaskReplayer:
    """Replays a learned task with one sequencing method."""

    def __init__(self, model: TaskModel, robot: Robot, planner: Planner | None = None, method: str = "fsa-split",
                 dt: float = 0.1, goal_threshold: float = 0.01, max_primitives: int = 0,
                 start_velocity: str = "exemplar") -> None:
        from lfd_fsa import make_sequencer

        if method not in METHODS:
            raise DataError(f"unknown sequencing method {method!r}; choose one of {', '.join(METHODS)}")
        if start_velocity not in START_VELOCITIES:
            raise DataError(f"unknown start velocity {start_velocity!r}; choose one of {', '.join(START_VELOCITIES)}")
        self.start_velocity = start_velocity
        self.model, self.robot, self.method = model, robot, method
        self.planner = planner or CorePlanner()
        self.dt, self.goal_threshold = dt, goal_threshold
        longest = max((len([s for s in model.segmentation.segments() if s.demo_id == d.demo_id]) for d in model.demonstrations), default=1)
        self.max_primitives = max_primitives or 3 * longest
        self.sequencer = make_sequencer(method, fsa_basic=model.fsa_basic, fsa_split=model.fsa_split,
                                        demos=model.demonstrations)

    def run(self, timeout: float = 300.0, progress: Callable[[PrimitiveRecord, int], None] | None = None,
            cancel: threading.Event | None = None) -> ReplayResult:
        start = time.monotonic()
        executed: list[PrimitiveRecord] = []

        def result(ok: bool, message: str) -> ReplayResult:
            return ReplayResult(ok, message, executed, time.monotonic() - start)

        self.sequencer.reset()
        try:
            observation = self.robot.observe()
            node = self.sequencer.start(observation)
            while node != END:
                if cancel is not None and cancel.is_set():
                    self.robot.stop()
                    return result(False, f"stopped before {node}")
                if time.monotonic() - start > timeout:
                    self.robot.stop()
                    return result(False, f"time-out after {timeout:.0f} s, before {node}")
                if len(executed) >= self.max_primitives:
                    return result(False, f"gave up after {len(executed)} primitives without reaching END (a loop?)")
                record = self._execute_node(node, observation, cancel)
                executed.append(record)
                if progress is not None:
                    progress(record, len(executed))
                if not record.success:
                    return result(False, f"primitive {node} failed: {record.detail}")
                observation = self.robot.observe()
                node = self.sequencer.next_node(node, observation)
        except DataError as exc:
            self.robot.stop()
            return result(False, str(exc))
        return result(True, f"reached END after {len(executed)} primitives")

    def plan_start_velocity(self, dmp: dict) -> np.ndarray:
        """The DMP's start velocity (6,: linear m/s, angular rad/s, torso frame); see the module docstring."""
        v = dmp.get("demo_start_velocity") if self.start_velocity == "exemplar" else None
        return np.zeros(6) if v is None else np.asarray(v, float).reshape(6)

    def plan_start_gripper_velocity(self, dmp: dict) -> float:
        """The DMP's start rate of the gripper opening (m/s; 0 for a model learned before it was kept)."""
        v = dmp.get("demo_start_gripper_velocity") if self.start_velocity == "exemplar" else None
        return float(v or 0.0)

    def _execute_node(self, node: str, observation: Observation, cancel) -> PrimitiveRecord:
        exemplar = self.sequencer.choose_exemplar(node, observation)
        seg = exemplar.segment
        key = exemplar_key(seg)
        goal, goal_gripper = shifted_goal(self.model, exemplar, observation)
        if key not in self.model.dmps:
            # Every exemplar of this node is shorter than a DMP can be learned from (a blip of a
            # step or two between two real skills): nothing to execute, go on to the successor.
            return PrimitiveRecord(node=node, exemplar=key, coordinate_frame=seg.coordinate_frame or FRAME_NONE,
                                   arm=seg.arm, planned_goal=[float(x) for x in goal], planned_gripper=goal_gripper,
                                   plan_points=0, success=True,
                                   detail=f"skipped: its exemplars ({seg.length} steps) are too short for a DMP")
        demo_duration = float(self.model.dmps[key].get("demo_duration", 0.0) or 0.0)
        max_time = max(3.0, 3.0 * demo_duration)
        plan = self.planner.plan(self.model.dmps[key], seg.arm, observation.ee_pose(seg.arm), observation.gripper(seg.arm),
                                 goal, goal_gripper, self.dt, self.goal_threshold, max_time,
                                 start_velocity=self.plan_start_velocity(self.model.dmps[key]),
                                 start_gripper_velocity=self.plan_start_gripper_velocity(self.model.dmps[key]))
        record = PrimitiveRecord(node=node, exemplar=key, coordinate_frame=seg.coordinate_frame or FRAME_NONE, arm=seg.arm,
                                 planned_goal=[float(x) for x in goal], planned_gripper=goal_gripper,
                                 plan_points=len(plan.times), success=False, detail="")
        if not plan.at_goal:
            record.detail = f"the DMP plan did not reach the goal within {max_time:.1f} s"
            return record
        ok, detail = self.robot.execute_plan(seg.arm, plan, cancel)
        record.success, record.detail = ok, detail or f"{ARM_NAMES[seg.arm]} arm: {len(plan.times)} points"
        return record
