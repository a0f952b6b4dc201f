"""executive_node: replay a learned task on the robot, take interactive corrections, relearn.

Thesis Algorithm 5 steps 5-6. Talks to the robot (lfd_sim_bridge's sim_bridge_node, or a real
PR2 with the same interfaces) and to dmp_planner_node over DDS:

- service ``/lfd/replay`` (lfd_msgs/srv/Replay) and action ``/lfd/replay`` (lfd_msgs/action/Replay,
  feedback per primitive: node, exemplar, frame, planned goal; cancel stops the robot);
  progress per primitive on ``/lfd/replay/progress`` (lfd_msgs/msg/Progress);
- service ``/lfd/interrupt`` (lfd_msgs/srv/Interrupt): stop the robot at once; with
  ``record_correction`` record the rest of the task as a correction demonstration (through
  demo_recorder_node; in simulation the scripted teacher demonstrates it, standing in for the
  human) — corrections are new bags, appended to the demonstration set, never replacing any;
- service ``/lfd/relearn`` (lfd_msgs/srv/LearnTask): segment all demonstrations and corrections
  from scratch, redetect frames, rebuild the FSA (through learning_node), then load that model.

Uses: ``/joint_states``, ``/fiducials`` (observation), action ``/lfd/execute_trajectory`` and
service ``/lfd/stop`` (robot), ``/lfd/plan_dmp`` (planner). Never blocks a callback on another
callback of its own group: the replay runs in a worker thread and waits on futures that other
executor threads complete.
"""
from __future__ import annotations

import os
import pathlib
import threading
import time
import traceback

import numpy as np
from lfd_msgs.action import ExecuteTrajectory
from lfd_msgs.action import Replay as ReplayAction
from lfd_msgs.msg import ObjectPoseArray, PrimitiveExecution, Progress
from lfd_msgs.srv import Interrupt, LearnTask, PlanDmp, Replay, RunTeacher, StartRecording, StopRecording
from rclpy.action import ActionServer, CancelResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from lfd_data import DataError, Observation
from lfd_data.conversions import duration_to_msg, pose_from_msg, pose_to_msg
from lfd_data.node_runner import (ExclusiveJob, action_client, answer_errors, finish_goal, hold_recording, spin_node,
                                   watch_cancel)

from lfd_executive.replay import METHODS, PrimitiveRecord, TaskReplayer, Unreachable, joint_plan, observation_from_joints
from lfd_executive.task_model import TaskModel


def wait_future(future, timeout: float, what: str, cancel: threading.Event | None = None):
    """Wait (from a worker thread) for a future completed by the executor's other threads."""
    deadline = time.monotonic() + timeout
    while not future.done():
        if cancel is not None and cancel.is_set():
            raise InterruptedError(f"{what}: interrupted")
        if time.monotonic() > deadline:
            raise TimeoutError(f"{what}: no answer in {timeout:.0f} s")
        time.sleep(0.01)
    return future.result()


MAX_REPLAY_TIMEOUT = 24 * 3600.0   # s: the longest replay a request may ask for
# s for the robot to accept a trajectory goal: 10 s went unanswered once at load 13 on the 2 cores
# (lfd demo pick-and-place seed 2, one trial lost with the block already placed)
GOAL_ANSWER_TIMEOUT = 30.0

class DdsRobot:
    """The Robot of lfd_executive.replay over DDS: observation from topics, execution by action."""

    def __init__(self, node: Node, group) -> None:
        from lfd_sim_bridge.kinematics import Pr2Kinematics

        self.node = node
        self.kinematics = Pr2Kinematics()
        self._lock = threading.Lock()
        self._joints: JointState | None = None
        self._objects: dict[str, np.ndarray] = {}
        self.object_ids: list[str] = []
        node.create_subscription(JointState, "/joint_states", self._on_joints, 10, callback_group=group)
        node.create_subscription(ObjectPoseArray, "/fiducials", self._on_fiducials, 10, callback_group=group)
        self._execute = action_client(node, ExecuteTrajectory, "/lfd/execute_trajectory", callback_group=group)
        self._stop = node.create_client(Trigger, "/lfd/stop", callback_group=group)

    def _on_joints(self, msg: JointState) -> None:
        with self._lock:
            self._joints = msg

    def _on_fiducials(self, msg: ObjectPoseArray) -> None:
        with self._lock:
            for o in msg.objects:
                self._objects[o.object_id] = pose_from_msg(o.pose.pose)

    def forget_objects(self) -> None:
        """Drop remembered object poses (a new trial: only fresh detections count)."""
        with self._lock:
            self._objects.clear()

    def joint_positions(self, names: list[str]) -> np.ndarray:
        with self._lock:
            js = self._joints
        if js is None:
            raise DataError("no /joint_states received from the robot")
        index = {n: i for i, n in enumerate(js.name)}
        missing = [n for n in names if n not in index]
        if missing:
            raise DataError(f"/joint_states lacks joints {missing}")
        return np.array([js.position[index[n]] for n in names], float)

    def observe(self, wait: float = 5.0) -> Observation:
        deadline = time.monotonic() + wait
        while True:
            with self._lock:
                js = self._joints
                missing = [o for o in self.object_ids if o not in self._objects]
                objects = [self._objects.get(o) for o in self.object_ids]
            if js is not None and not missing:
                break
            if time.monotonic() > deadline:
                if js is None:
                    raise DataError("no /joint_states received from the robot")
                raise DataError(f"task objects missing from view: {missing} (no fiducial detection)")
            time.sleep(0.05)
        return observation_from_joints(self.kinematics, list(js.name), js.position, self.object_ids, objects)

    def execute_plan(self, arm: int, plan, cancel: threading.Event | None) -> tuple[bool, str]:
        try:
            jp = joint_plan(self.kinematics, arm, plan, self.joint_positions(self.kinematics.arm_joint_names(arm)))
        except Unreachable as exc:
            return False, str(exc)
        traj = JointTrajectory(joint_names=self.kinematics.arm_joint_names(arm))
        traj.header.frame_id = "torso_lift_link"
        traj.points = [JointTrajectoryPoint(positions=jp.positions[i].tolist(), velocities=jp.velocities[i].tolist(),
                                            time_from_start=duration_to_msg(jp.times[i])) for i in range(len(jp.times))]
        goal = ExecuteTrajectory.Goal(arm=int(arm), trajectory=traj, gripper_positions=jp.grippers.tolist())
        if not self._execute.wait_for_server(timeout_sec=5.0):
            return False, "the robot's /lfd/execute_trajectory action is not available"
        try:
            handle = wait_future(self._execute.send_goal_async(goal), GOAL_ANSWER_TIMEOUT, "sending the trajectory")
        except TimeoutError as exc:
            self.stop()       # (a goal accepted after all must not move the arm unwatched)
            return False, str(exc)
        if not handle.accepted:
            return False, "the robot rejected the trajectory"
        result_future = handle.get_result_async()
        try:
            wait_future(result_future, float(jp.times[-1]) + 30.0, "executing the trajectory", cancel)
        except (InterruptedError, TimeoutError) as exc:
            handle.cancel_goal_async()
            self.stop()
            return False, str(exc)
        result = result_future.result().result
        return bool(result.success), result.message

    def stop(self) -> None:
        if self._stop.service_is_ready():
            self._stop.call_async(Trigger.Request())


class DdsPlanner:
    """The Planner of lfd_executive.replay: dmp_planner_node's /lfd/plan_dmp service."""

    def __init__(self, node: Node, group) -> None:
        self.client = node.create_client(PlanDmp, "/lfd/plan_dmp", callback_group=group)

    def plan(self, dmp, arm, start_pose, start_gripper, goal_pose, goal_gripper, dt, goal_threshold, max_time,
             start_velocity=None, start_gripper_velocity=0.0):
        from geometry_msgs.msg import Twist, Vector3

        from lfd_executive.dmp import CartesianDmp
        from lfd_executive.dmp_conversions import dmp_to_msg, plan_from_msg

        v = np.zeros(6) if start_velocity is None else np.asarray(start_velocity, float).reshape(6)

        if not self.client.wait_for_service(timeout_sec=5.0):
            raise DataError("the DMP planner (/lfd/plan_dmp) is not available")
        req = PlanDmp.Request(dmp=dmp_to_msg(CartesianDmp.from_dict(dmp)), arm=int(arm), start_pose=pose_to_msg(start_pose),
                              start_velocity=Twist(linear=Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2])),
                                                   angular=Vector3(x=float(v[3]), y=float(v[4]), z=float(v[5]))),
                              start_gripper=float(start_gripper), start_gripper_velocity=float(start_gripper_velocity or 0.0),
                              t0=0.0, goal_pose=pose_to_msg(goal_pose),
                              goal_gripper=float(goal_gripper), goal_threshold=float(goal_threshold), tau=0.0,
                              dt=float(dt), max_time=float(max_time))
        res = wait_future(self.client.call_async(req), 30.0, "planning the DMP")
        if not res.success:
            raise DataError(f"DMP planning failed: {res.message}")
        return plan_from_msg(res.plan)


def record_to_msg(r: PrimitiveRecord) -> PrimitiveExecution:
    return PrimitiveExecution(node=r.node, exemplar=r.exemplar, coordinate_frame=r.coordinate_frame, arm=int(r.arm),
                              planned_goal=pose_to_msg(np.asarray(r.planned_goal)), planned_gripper=float(r.planned_gripper),
                              plan_points=int(r.plan_points), success=bool(r.success), detail=r.detail)


class ExecutiveNode(Node):
    def __init__(self) -> None:
        super().__init__("executive_node")
        self.declare_parameter("model_dir", "")
        self.declare_parameter("method", "fsa-split")
        self.declare_parameter("timeout", 300.0)
        self.declare_parameter("dt", 0.1)
        self.declare_parameter("goal_threshold", 0.01)
        self.declare_parameter("corrections_dir", "corrections")
        self.declare_parameter("teacher_corrections", True)   # simulation: the scripted teacher records corrections
        self.declare_parameter("task_name", "")
        self._job = ExclusiveJob()           # one replay, correction or relearn at a time
        self._cancel = threading.Event()
        self._model: TaskModel | None = None
        self._model_dir = ""
        self.corrections: list[str] = []
        io = ReentrantCallbackGroup()
        self.robot = DdsRobot(self, io)
        self.planner = DdsPlanner(self, io)
        self._recorder_start = self.create_client(StartRecording, "/lfd/start_recording", callback_group=io)
        self._recorder_stop = self.create_client(StopRecording, "/lfd/stop_recording", callback_group=io)
        self._teacher = self.create_client(RunTeacher, "/lfd/run_teacher", callback_group=io)
        self._learn = self.create_client(LearnTask, "/lfd/learn_task", callback_group=io)
        self._progress = self.create_publisher(Progress, "/lfd/replay/progress", 10)
        work = ReentrantCallbackGroup()
        self.create_service(Replay, "/lfd/replay", self._on_replay, callback_group=work)
        self.create_service(Interrupt, "/lfd/interrupt", self._on_interrupt, callback_group=MutuallyExclusiveCallbackGroup())
        self.create_service(LearnTask, "/lfd/relearn", self._on_relearn, callback_group=work)
        self._action = ActionServer(self, ReplayAction, "/lfd/replay", execute_callback=self._on_replay_action,
                                    goal_callback=self._on_goal, cancel_callback=lambda _: CancelResponse.ACCEPT,
                                    callback_group=work)
        if self.get_parameter("model_dir").value:
            try:
                self._load(self.get_parameter("model_dir").value)
            except DataError as exc:
                self.get_logger().error(f"cannot load the model: {exc}")
        self.get_logger().info("ready: /lfd/replay (service, action), /lfd/interrupt, /lfd/relearn")

    # -- model ------------------------------------------------------------------------------
    def _load(self, model_dir: str) -> TaskModel:
        if model_dir and (self._model is None or os.path.abspath(model_dir) != os.path.abspath(self._model_dir)):
            self._model = TaskModel.load(model_dir)
            self._model_dir = model_dir
            self.get_logger().info(f"loaded model {model_dir}: {len(self._model.demonstrations)} demonstrations, "
                                   f"{len(self._model.fsa_split.nodes)} FSA nodes")
        if self._model is None:
            raise DataError("no model loaded: give model_dir (in the request or as a parameter)")
        return self._model

    # -- replay -----------------------------------------------------------------------------
    def _replay(self, model_dir: str, method: str, timeout: float, feedback=None):
        from lfd_data.checks import check_number

        # the request is checked before its model becomes the current one: a refused request
        # leaves the executive's model as it was
        method = method or self.get_parameter("method").value
        if method not in METHODS:
            raise DataError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
        check_number(timeout, "timeout (s)", maximum=MAX_REPLAY_TIMEOUT)
        model = self._load(model_dir)
        self.robot.object_ids = model.object_ids
        self.robot.forget_objects()  # only detections made from now on describe this trial's scene
        replayer = TaskReplayer(model, self.robot, self.planner, method=method, dt=float(self.get_parameter("dt").value),
                                goal_threshold=float(self.get_parameter("goal_threshold").value))

        def progress(record: PrimitiveRecord, count: int) -> None:
            msg = Progress(task="replay", stage="executing", iteration=count, primitive=record_to_msg(record),
                           message=f"{record.node} ({record.exemplar}, frame {record.coordinate_frame}): "
                                   f"{'ok' if record.success else 'FAILED ' + record.detail}")
            msg.header.stamp = self.get_clock().now().to_msg()
            self._progress.publish(msg)
            if feedback is not None:
                feedback(msg)

        timeout = timeout if timeout > 0 else float(self.get_parameter("timeout").value)
        self.get_logger().info(f"replaying {model.task_name} with {method}")
        result = replayer.run(timeout=timeout, progress=progress, cancel=self._cancel)
        self.get_logger().info(f"replay: {result.message}")
        return result

    def _run_exclusive(self, fn, response):
        def work():
            self._cancel.clear()
            with answer_errors(response, self.get_logger()):
                return fn(response)
            return response

        return self._job.run(response, "busy: a replay, correction or relearn is running", work)

    def _on_replay(self, request, response):
        def work(resp):
            result = self._replay(request.model_dir, request.method, request.timeout)
            resp.success, resp.message = result.success, result.message
            resp.executed = [record_to_msg(r) for r in result.executed]
            return resp

        return self._run_exclusive(work, response)

    def _on_goal(self, goal_request):
        return self._job.goal_response()

    def _stop_replay(self) -> None:
        self._cancel.set()
        self.robot.stop()

    def _on_replay_action(self, goal_handle):
        result_msg = ReplayAction.Result()
        req = goal_handle.request

        def work(resp):
            result = self._replay(req.model_dir, req.method, req.timeout,
                                  feedback=lambda m: goal_handle.publish_feedback(ReplayAction.Feedback(progress=m)))
            resp.success, resp.message = result.success, result.message
            resp.executed = [record_to_msg(r) for r in result.executed]
            return resp

        with watch_cancel(goal_handle, self._stop_replay, period=0.05):
            self._run_exclusive(work, result_msg)
        finish_goal(goal_handle, canceled=goal_handle.is_cancel_requested, succeeded=result_msg.success,
                    logger=self.get_logger())
        return result_msg

    # -- interactive corrections -------------------------------------------------------------
    def _on_interrupt(self, request, response):
        """Stop at once (thesis 5.3.4); optionally record the rest of the task as a correction."""
        self._cancel.set()
        self.robot.stop()
        response.success, response.message = True, f"stopped ({request.reason or 'interrupt'})"
        if not request.record_correction:
            return response
        threading.Thread(target=self._record_correction, args=(request.reason,), daemon=True).start()
        corrections_dir = pathlib.Path(self.get_parameter("corrections_dir").value).resolve()
        response.correction_bag = str(corrections_dir / f"correction_{len(self.corrections) + 1:02d}")
        response.message += f"; recording a correction into {response.correction_bag}"
        return response

    def _record_correction(self, reason: str) -> None:
        # Wait for the replay worker to notice the interrupt and release the robot.
        deadline = time.monotonic() + 30.0
        while self._job.running and time.monotonic() < deadline:
            time.sleep(0.05)
        if not self._job.try_start():
            self.get_logger().error("cannot record a correction: the replay did not stop")
            return
        owner = None
        try:
            model = self._model
            corrections_dir = pathlib.Path(self.get_parameter("corrections_dir").value).resolve()
            corrections_dir.mkdir(parents=True, exist_ok=True)
            bag = corrections_dir / f"correction_{len(self.corrections) + 1:02d}"
            task = (model.task_name if model else "") or self.get_parameter("task_name").value
            objects = model.object_ids if model else []
            start = wait_future(self._recorder_start.call_async(StartRecording.Request(
                task_name=task, demo_id=bag.name, bag_path=str(bag), required_objects=objects, is_correction=True)),
                30.0, "starting the correction recording")
            if not start.success:
                self.get_logger().error(f"correction not recorded: {start.message}")
                return
            if self.get_parameter("teacher_corrections").value:
                # this node owns the recording while the teacher corrects (the recorder closes it,
                # marked interrupted, if this node dies before its stop: lfd_sim_bridge.recorder_node)
                owner = hold_recording(self, start.recording_token, self.get_name(), bag.name)
                taught = wait_future(self._teacher.call_async(RunTeacher.Request(task_name=task, from_current_state=True, seed=len(self.corrections),
                                                                       recording_token=start.recording_token)),
                                     300.0, "the teacher's correction")
                if not taught.success:
                    self.get_logger().error(f"the teacher could not demonstrate the correction: {taught.message}")
            else:
                self.get_logger().info("recording the correction: demonstrate the rest of the task, then call /lfd/stop_recording "
                                       f"(it, and a /lfd/run_teacher meanwhile, need recording_token {start.recording_token!r})")
                return
            stop = wait_future(self._recorder_stop.call_async(StopRecording.Request(recording_token=start.recording_token)),
                               60.0, "stopping the recording")
            if stop.success:
                self.corrections.append(stop.bag_path)
                self.get_logger().info(f"correction recorded: {stop.bag_path} ({stop.num_steps} steps)")
            else:
                self.get_logger().error(f"correction recording failed: {stop.message}")
        except Exception:
            self.get_logger().error(traceback.format_exc())
        finally:
            if owner is not None:
                self.destroy_publisher(owner)
            self._job.finish()

    def _on_relearn(self, request, response):
        """Segment everything (demonstrations + corrections) from scratch and rebuild the model."""
        def work(resp):
            from lfd_data.checks import check_mcmc_budget, check_path

            check_mcmc_budget(request)
            if request.model_dir:
                check_path(request.model_dir, "model_dir")
            model = self._load(self._model_dir or self.get_parameter("model_dir").value)
            bags = [str(pathlib.Path(self._model_dir) / "demonstrations" / d.demo_id) for d in model.demonstrations]
            bags += [c for c in list(request.bag_paths) + self.corrections if c not in bags]
            out = request.model_dir or f"{self._model_dir.rstrip('/')}_relearned_{len(self.corrections)}"
            if not self._learn.wait_for_service(timeout_sec=5.0):
                raise DataError("the learning node (/lfd/learn_task) is not available")
            res = wait_future(self._learn.call_async(LearnTask.Request(
                bag_paths=bags, model_dir=out, overwrite=request.overwrite, chains=request.chains,
                iterations=request.iterations, seed=request.seed)), 3600.0, "relearning")
            if res.success:
                self._model = None
                self._load(res.model_dir)
            for field in ("success", "message", "model_dir", "segmentation", "fsa"):
                setattr(resp, field, getattr(res, field))
            return resp

        return self._run_exclusive(work, response)


def main(args=None) -> int:
    return spin_node(ExecutiveNode, args, executor="multi", num_threads=6)


if __name__ == "__main__":
    main()
