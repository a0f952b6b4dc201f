"""``sim_bridge_node``: the simulated PR2 (:class:`lfd_sim_bridge.sim.Pr2Sim`) on ROS 2 topics.

The physics runs in its own thread at the fixed ``physics_hz``; everything the node publishes
is stamped with sim time, and sim time is published on ``/clock``. With ``real_time_factor``
> 0 the thread paces sim time to wall time x factor; 0 runs as fast as the CPU allows (the
thread yields the interpreter after every physics step, so DDS callbacks are never starved).

Publishes
  ``/clock`` (rosgraph_msgs/Clock) with every joint state;
  ``/joint_states`` (sensor_msgs/JointState, ``joint_state_hz`` in sim time): torso, head, both
  arms, the four finger joints, and ``l_gripper_joint`` / ``r_gripper_joint`` = gripper opening
  in metres (as the real PR2 reports it);
  ``/fiducials`` (lfd_msgs/ObjectPoseArray, ``fiducial_hz`` in sim time): with ``fiducial_noise``
  (default) the head camera's rendered image goes through ArUco detection and IPPE pose
  estimation (:class:`lfd_sim_bridge.fiducials.FiducialDetector`), object poses transformed into
  the torso frame: the noise, occlusion and out-of-view behaviour are the detector's. With
  ``fiducial_noise`` false, the ground-truth poses of all objects (no rendering; for fast tests);
  ``/fiducials/ground_truth`` (ObjectPoseArray, ``ground_truth_hz`` in sim time): the true poses
  of all objects, for judging trials (no rendering, so a high rate is cheap);
  ``/fiducials/rejected`` (ObjectPoseArray, diagnostics): markers that were detected but dropped
  because their reprojection error exceeds ``fiducial_max_reprojection_error`` (the error in
  each ObjectPose), so that an object in view is never silently discarded;
  ``/lfd/execution_status`` (lfd_msgs/ExecutionStatus) when a trajectory starts and ends;
  ``/lfd/active_arm`` (std_msgs/UInt8) while the scripted teacher moves an arm: when each of
  its motions starts and with every fiducial frame after that (the real PR2's teacher presses a
  joystick button);
  ``/lfd/teacher_phases`` (std_msgs/String, reliable, transient local) when the scripted teacher
  starts: JSON ``{"task_name", "variant", "seed", "speed", "motions": [{"arm", "start_ns", "steps":
  [[name, t_start, t_end], ...]}]}`` (``start_ns``: sim time the motion was handed to the simulator;
  step times in seconds from then). Ground truth of the simulated teacher for scoring a
  segmentation (``lfd record`` keeps it beside the bag, :mod:`lfd_data.phases`); a real robot has none.
Subscribes
  ``/left_arm/command``, ``/right_arm/command`` (trajectory_msgs/JointTrajectory: the arm's 7
  joints by name, any order; followed with joint position control along the timed points);
  ``/left_gripper/command``, ``/right_gripper/command`` (lfd_msgs/GripperCommand).
Action ``/lfd/execute_trajectory`` (lfd_msgs/action/ExecuteTrajectory): feedback = fraction of
  the trajectory time elapsed, result = final joint state; cancel = stop (hold at once).
Services ``/lfd/stop`` (std_srvs/Trigger: hold at once, ends any trajectory or teacher run),
  ``/lfd/reset_scene`` (lfd_msgs/srv/ResetScene), ``/lfd/run_teacher`` (lfd_msgs/srv/RunTeacher:
  :func:`lfd_sim_bridge.teacher.scripted_demonstration` executed in the sim; answers when done;
  refused while the recorder records for another caller: during a recording the request must carry
  the ``recording_token`` that ``/lfd/start_recording`` returned, checked against the digest on the
  recorder's latched ``/lfd/recorder/status``, which also refuses ``/lfd/reset_scene`` outright).

Parameters: ``scene`` (built-in name or YAML path), ``physics_hz`` (240), ``joint_state_hz``
(50), ``fiducial_hz`` (5), ``ground_truth_hz`` (0 = the same as ``fiducial_hz``), ``gui`` (false),
``seed`` (0; the teacher's default seed), ``real_time_factor`` (0 = as fast as possible, 1 = real time), ``fiducial_noise`` (true),
``fiducial_max_reprojection_error`` (0.7 px, :data:`lfd_sim_bridge.fiducials.DEFAULT_MAX_REPROJECTION_ERROR`:
detections whose mean corner reprojection error is larger are dropped, and published on
``/fiducials/rejected``. A marker partly hidden by the arm can still be decoded with mislocated
corners, and its pose is then off by centimetres. Chosen from pose errors measured against ground
truth over the workspace (``benchmarks/bench_fiducial_limit.py``): 1.5 x the largest error of a
good detection in plain view (0.46 px); the earlier 0.3 px dropped objects in plain view). A
detection that puts its object into the table (or a checkbox into the whiteboard) is moved back
along the viewing ray onto it (the support constraint of :mod:`lfd_sim_bridge.fiducials`, from the
torso's pose in the simulator's world).
"""
from __future__ import annotations

import json
import sys
import threading
import time

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String, UInt8
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from lfd_data import ARM_LEFT, ARM_NAMES, ARM_RIGHT, DataError
from lfd_data.conversions import duration_from_msg, pose_from_msg, pose_to_msg
from lfd_data.node_runner import PARAMETER_ERRORS, spin_node
from lfd_msgs.action import ExecuteTrajectory
from lfd_msgs.msg import ExecutionStatus, GripperCommand, ObjectPose, ObjectPoseArray
from lfd_msgs.srv import ResetScene, RunTeacher
from lfd_sim_bridge.scene import load_scene
from lfd_sim_bridge.sim import Pr2Sim

GRIPPER_JOINTS = ("l_gripper_joint", "r_gripper_joint")


def _stamp(t: float) -> TimeMsg:
    ns = int(round(t * 1e9))
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def trajectory_arrays(msg: JointTrajectory, arm_joints: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(times (N,), q (N, 7)) of a JointTrajectory for one arm, joints matched by name."""
    names = list(msg.joint_names)
    missing = [j for j in arm_joints if j not in names]
    if missing:
        raise DataError(f"trajectory lacks joints {missing} (has {names})")
    if not msg.points:
        raise DataError("trajectory has no points")
    idx = [names.index(j) for j in arm_joints]
    q, times = [], []
    for k, p in enumerate(msg.points):
        if len(p.positions) != len(names):
            raise DataError(f"trajectory point {k} has {len(p.positions)} positions for {len(names)} joints")
        q.append([p.positions[i] for i in idx])
        times.append(duration_from_msg(p.time_from_start))
    times, q = np.asarray(times, float), np.asarray(q, float)
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(times))):
        raise DataError("trajectory has NaN or infinite values")
    if times[0] < 0 or np.any(np.diff(times) <= 0):
        raise DataError("trajectory times_from_start must be >= 0 and strictly increasing")
    return times, q


MAX_TEACHER_SPEED = 10.0   # the scripted teacher's fastest speed factor (its motions stay within joint limits)

CLOSED_LOOP_TASKS = ("table_assembly",)   # teachers planning each motion after the previous one


class SimBridgeNode(Node):
    def __init__(self) -> None:
        super().__init__("sim_bridge")
        self.scene_name = str(self.declare_parameter("scene", "pick_and_place").value)
        self.physics_hz = float(self.declare_parameter("physics_hz", 240.0).value)
        self.joint_state_hz = float(self.declare_parameter("joint_state_hz", 50.0).value)
        self.fiducial_hz = float(self.declare_parameter("fiducial_hz", 5.0).value)
        self.ground_truth_hz = float(self.declare_parameter("ground_truth_hz", 0.0).value)  # 0: fiducial_hz
        gui = bool(self.declare_parameter("gui", False).value)
        self.seed = int(self.declare_parameter("seed", 0).value)
        self.real_time_factor = float(self.declare_parameter("real_time_factor", 0.0).value)
        self.fiducial_noise = bool(self.declare_parameter("fiducial_noise", True).value)
        from lfd_sim_bridge.fiducials import DEFAULT_MAX_REPROJECTION_ERROR

        self.max_reprojection_error = float(self.declare_parameter("fiducial_max_reprojection_error",
                                                                   DEFAULT_MAX_REPROJECTION_ERROR).value)
        for name, v in (("physics_hz", self.physics_hz), ("joint_state_hz", self.joint_state_hz), ("fiducial_hz", self.fiducial_hz)):
            if not v > 0:
                raise DataError(f"parameter {name} must be positive, got {v}")
        if self.ground_truth_hz < 0:
            raise DataError(f"parameter ground_truth_hz must be >= 0 (0 = fiducial_hz), got {self.ground_truth_hz}")
        self.ground_truth_hz = self.ground_truth_hz or self.fiducial_hz
        if self.real_time_factor < 0:
            raise DataError(f"parameter real_time_factor must be >= 0, got {self.real_time_factor}")

        self.scene = load_scene(self.scene_name)
        self.sim = Pr2Sim(self.scene, gui=gui, physics_hz=self.physics_hz, seed=self.seed)
        self._detector = None
        self._lock = threading.RLock()             # guards self.sim
        self._stop_event = threading.Event()       # set by /lfd/stop and cancels
        self._busy: str | None = None              # "teacher" / "trajectory <arm>" while one runs
        self._busy_lock = threading.Lock()
        self._sequence = 0
        self._running = True
        self._teacher_arm: int | None = None      # the arm the teacher moves now
        self._stop_count = 0                        # /lfd/stop calls so far
        self._accepted: dict[bytes, int] = {}       # goal id -> stop count when it was accepted

        qos = QoSProfile(depth=1000)   # reliable, deep: a lagging recorder loses nothing (20 s at 50 Hz)
        self.clock_pub = self.create_publisher(Clock, "/clock", 10)
        self.js_pub = self.create_publisher(JointState, "/joint_states", qos)
        self.fid_pub = self.create_publisher(ObjectPoseArray, "/fiducials", qos)
        self.gt_pub = self.create_publisher(ObjectPoseArray, "/fiducials/ground_truth", qos)
        self.rejected_pub = self.create_publisher(ObjectPoseArray, "/fiducials/rejected", qos)   # diagnostics
        self.status_pub = self.create_publisher(ExecutionStatus, "/lfd/execution_status", 10)
        self.arm_pub = self.create_publisher(UInt8, "/lfd/active_arm", 10)
        self.phases_pub = self.create_publisher(
            String, "/lfd/teacher_phases", QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))

        commands = MutuallyExclusiveCallbackGroup()
        control = MutuallyExclusiveCallbackGroup()     # stop: always answered at once
        long_running = ReentrantCallbackGroup()        # teacher, action goals (they wait on sim time)
        for arm, topic in ((ARM_LEFT, "/left_arm/command"), (ARM_RIGHT, "/right_arm/command")):
            self.create_subscription(JointTrajectory, topic, lambda m, a=arm: self._on_arm_command(a, m), 10,
                                     callback_group=commands)
        for arm, topic in ((ARM_LEFT, "/left_gripper/command"), (ARM_RIGHT, "/right_gripper/command")):
            self.create_subscription(GripperCommand, topic, lambda m, a=arm: self._on_gripper_command(a, m), 10,
                                     callback_group=commands)
        self.create_service(Trigger, "/lfd/stop", self._on_stop, callback_group=control)
        self.create_service(ResetScene, "/lfd/reset_scene", self._on_reset, callback_group=commands)
        # the recorder's latched status: no scene reset under a recording (it would move the objects mid-demonstration)
        self._recorder: dict = {}
        self.create_subscription(String, "/lfd/recorder/status", self._on_recorder_status,
                                 QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL), callback_group=commands)
        self.create_service(RunTeacher, "/lfd/run_teacher", self._on_run_teacher, callback_group=long_running)
        self._action = ActionServer(self, ExecuteTrajectory, "/lfd/execute_trajectory", self._execute_goal,
                                    goal_callback=self._accept_goal, cancel_callback=lambda _: CancelResponse.ACCEPT,
                                    handle_accepted_callback=self._on_goal_accepted,
                                    callback_group=long_running)

        self._thread = threading.Thread(target=self._physics_loop, name="physics", daemon=True)
        self._thread.start()
        self.get_logger().info(
            f"sim bridge: scene {self.scene.name!r}, physics {self.physics_hz:g} Hz, joint states {self.joint_state_hz:g} Hz, "
            f"fiducials {self.fiducial_hz:g} Hz ({'ArUco detection' if self.fiducial_noise else 'ground truth'}), "
            f"ground truth {self.ground_truth_hz:g} Hz, "
            f"real_time_factor {self.real_time_factor:g}, seed {self.seed}")

    # -- physics thread ---------------------------------------------------------------------
    def _physics_loop(self) -> None:
        js_period, fid_period, gt_period = 1.0 / self.joint_state_hz, 1.0 / self.fiducial_hz, 1.0 / self.ground_truth_hz
        with self._lock:
            next_js = next_fid = next_gt = self.sim.time
        wall0, sim0 = time.monotonic(), self.sim.time
        while self._running:
            with self._lock:
                t = self.sim.time
                try:
                    if t >= next_js - 1e-9:
                        self._publish_joint_states(t)
                        next_js += js_period
                    if t >= next_gt - 1e-9:
                        self._publish_ground_truth(t)
                        next_gt += gt_period
                    if t >= next_fid - 1e-9:
                        self._publish_fiducials(t)
                        next_fid += fid_period
                        if self._teacher_arm is not None:  # the teacher keeps its button pressed
                            self.arm_pub.publish(UInt8(data=self._teacher_arm))
                except Exception:  # the context goes away on SIGINT before this thread is joined
                    if not self.context.ok():
                        return
                    raise
                self.sim.step()
                t = self.sim.time
            if self.real_time_factor > 0:
                ahead = (t - sim0) / self.real_time_factor - (time.monotonic() - wall0)
                if ahead > 0:
                    time.sleep(ahead)
                elif ahead < -0.5:  # cannot keep up (e.g. rendering): do not try to catch up later
                    wall0, sim0 = time.monotonic(), t
            else:
                time.sleep(0)

    def _publish_joint_states(self, t: float) -> None:
        stamp = _stamp(t)
        self.clock_pub.publish(Clock(clock=stamp))
        msg = JointState()
        msg.header.stamp = stamp
        msg.name = list(self.sim.joint_names) + list(GRIPPER_JOINTS)
        msg.position = [float(x) for x in self.sim.joint_positions()] + [self.sim.gripper_opening(a) for a in (0, 1)]
        msg.velocity = [float(x) for x in self.sim.joint_velocities()] + [0.0, 0.0]
        self.js_pub.publish(msg)

    def _object_pose_array(self, t: float, poses) -> ObjectPoseArray:
        msg = ObjectPoseArray()
        msg.header.stamp, msg.header.frame_id = _stamp(t), "torso"
        for oid, marker_id, pose, err in poses:
            o = ObjectPose(object_id=oid, marker_id=int(marker_id), reprojection_error=float(err))
            o.pose.header = msg.header
            o.pose.pose = pose_to_msg(pose)
            msg.objects.append(o)
        return msg

    def _true_poses(self) -> list:
        markers = {o.id: (o.marker.id if o.marker is not None else -1) for o in self.sim.scene.objects}
        return [(oid, markers.get(oid, -1), p, 0.0) for oid, p in self.sim.object_poses().items()]

    def _publish_ground_truth(self, t: float) -> None:
        self.gt_pub.publish(self._object_pose_array(t, self._true_poses()))

    def _publish_fiducials(self, t: float) -> None:
        if not self.fiducial_noise:
            self.fid_pub.publish(self._object_pose_array(t, [x for x in self._true_poses() if x[1] >= 0]))
            return
        try:
            rgb, K, cam = self.sim.render_head_camera()
            if self._detector is None or not np.array_equal(self._detector.K, K):
                from lfd_sim_bridge.fiducials import FiducialDetector

                self._detector = FiducialDetector.for_scene(self.sim.scene, K,
                                                            max_reprojection_error=self.max_reprojection_error)
            rejected: list = []
            seen = [(d.object_id, d.marker_id, d.pose, d.reprojection_error)   # (the support constraint: the torso's pose)
                    for d in self._detector.detect(rgb, cam, rejected=rejected, torso_in_world=self.sim.torso_pose_world())]
        except (ValueError, RuntimeError, ImportError) as exc:  # a failed render must not stop the physics
            self.get_logger().error(f"fiducial detection failed: {exc}", throttle_duration_sec=5.0)
            return
        self.fid_pub.publish(self._object_pose_array(t, seen))
        if rejected:   # seen, but dropped for their reprojection error: said, not silently discarded
            self.rejected_pub.publish(self._object_pose_array(
                t, [(d.object_id, d.marker_id, d.pose, d.reprojection_error) for d in rejected]))

    def _sim_time_wait(self, done, stop: threading.Event, poll: float = 0.002) -> bool:
        """Block (wall time) until ``done()`` is true (checked under the lock); False if stopped."""
        while self._running:
            if stop.is_set():
                return False
            with self._lock:
                if done():
                    # a stop holds the arm, which also ends its trajectory: that is no success
                    return not stop.is_set()
            time.sleep(poll)
        return False

    # -- busy flag --------------------------------------------------------------------------
    def _claim(self, what: str) -> str | None:
        """Take the busy flag; returns the current holder if it is taken."""
        with self._busy_lock:
            if self._busy is not None:
                return self._busy
            self._busy = what
            self._stop_event = threading.Event()   # a fresh one: an earlier stop does not carry over
            return None

    def _release(self) -> None:
        with self._busy_lock:
            self._busy = None

    def _status(self, arm: int, state: int, detail: str) -> None:
        msg = ExecutionStatus(arm=arm, sequence=self._sequence, state=state, detail=detail)
        with self._lock:
            msg.header.stamp = _stamp(self.sim.time)
        self.status_pub.publish(msg)

    # -- commands ---------------------------------------------------------------------------
    def _on_arm_command(self, arm: int, msg: JointTrajectory) -> None:
        try:
            times, q = trajectory_arrays(msg, self.sim.arm_joint_names(arm))
        except DataError as exc:
            self.get_logger().error(f"{ARM_NAMES[arm]} arm command refused: {exc}")
            self._status(arm, ExecutionStatus.ABORTED, str(exc))
            return
        if self._busy is not None:
            self.get_logger().error(f"{ARM_NAMES[arm]} arm command refused: busy with {self._busy}")
            self._status(arm, ExecutionStatus.ABORTED, f"busy with {self._busy}")
            return
        with self._busy_lock:
            self._stop_event = stop = threading.Event()
        with self._lock:
            self.sim.set_trajectory(arm, times, q)
        self._sequence += 1
        self._status(arm, ExecutionStatus.EXECUTING, f"{len(times)} points, {times[-1]:.2f} s")
        seq = self._sequence
        threading.Thread(target=self._report_when_done, args=(arm, seq, stop), daemon=True).start()

    def _report_when_done(self, arm: int, seq: int, stop: threading.Event) -> None:
        ok = self._sim_time_wait(lambda: not self.sim.trajectory_active(arm), stop)
        if seq == self._sequence:
            self._status(arm, ExecutionStatus.SUCCEEDED if ok else ExecutionStatus.STOPPED, "done" if ok else "stopped")

    def _on_gripper_command(self, arm: int, msg: GripperCommand) -> None:
        if not np.isfinite(msg.position):
            self.get_logger().error(f"{ARM_NAMES[arm]} gripper command refused: position {msg.position}")
            return
        with self._lock:
            self.sim.set_gripper_target(arm, float(msg.position))

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response):
        self._stop_count += 1
        self._stop_event.set()
        with self._lock:
            self.sim.hold()
            t = self.sim.time
        response.success = True
        response.message = f"holding at sim time {t:.3f} s" + (f" (stopped {self._busy})" if self._busy else "")
        self.get_logger().info(response.message)
        return response

    def _on_recorder_status(self, msg: String) -> None:
        try:
            self._recorder = dict(json.loads(msg.data))
        except (ValueError, TypeError):
            self._recorder = {}

    def _on_reset(self, request: ResetScene.Request, response: ResetScene.Response):
        response.success = False
        if self._recorder.get("state") == "recording":
            response.message = (f"reset refused: the recorder is recording {self._recorder.get('demo_id')!r}; "
                                f"stop the recording first (/lfd/stop_recording)")
            return response
        holder = self._claim("reset")
        if holder is not None:
            response.message = f"cannot reset while busy with {holder}; call /lfd/stop first"
            return response
        try:
            from lfd_data.checks import check_request_numbers

            check_request_numbers(request)   # a NaN pose never reaches the simulator
            base = load_scene(request.scene) if request.scene else self.scene   # default object poses
            scene = base
            if request.objects:
                scene = scene.with_object_poses({o.object_id: pose_from_msg(o.pose) for o in request.objects})
            with self._lock:
                self.sim.reset(scene)
                self._detector = None   # markers, supports and pose history of the new scene (built at the next frame)
                t = self.sim.time
            self.scene = base
            response.success = True
            response.message = (f"scene {scene.name!r} reset at sim time {t:.3f} s: "
                                + ", ".join(f"{o.id} at ({o.pose[0]:.3f}, {o.pose[1]:.3f})" for o in scene.objects))
            self.get_logger().info(response.message)
        except (DataError, ValueError) as exc:
            response.message = f"reset refused: {exc}"
        finally:
            self._release()
        return response

    def _on_run_teacher(self, request: RunTeacher.Request, response: RunTeacher.Response):
        response.success = False
        holder = self._claim("teacher")
        if holder is not None:
            response.message = f"busy with {holder}; try again when it is done (or call /lfd/stop)"
            return response
        stop = self._stop_event
        try:
            from lfd_sim_bridge.teacher import scripted_demonstration

            from lfd_data.checks import check_number, check_recording_owner, check_request_numbers, check_seed

            check_request_numbers(request)
            seed = check_seed(request.seed, default_marker=None) if request.seed else self.seed
            rng = np.random.default_rng(seed)
            speed = check_number(request.speed, "speed", maximum=MAX_TEACHER_SPEED) if request.speed > 0 else 1.0
            try:   # while the recorder records, only its caller (who holds the recording's token) may teach
                check_recording_owner(self._recorder, request.recording_token, "teacher run")
            except DataError as exc:
                response.message = str(exc)
                self.get_logger().warning(response.message)
                return response
            if request.task_name in CLOSED_LOOP_TASKS:
                return self._run_closed_loop_teacher(request, response, rng, seed, speed, stop)
            with self._lock:
                t0 = self.sim.time
                motions = scripted_demonstration(request.task_name, self.sim, rng, variant=request.variant,
                                                 speed=speed, from_current_state=bool(request.from_current_state))
            # Motion times are from the start of the demonstration: each starts on schedule (and
            # once its arm finished the previous motion), relative times handed to the sim.
            demo_t0 = t0 - (float(motions[0].times[0]) if motions else 0.0)
            phases = {"task_name": request.task_name, "variant": request.variant, "seed": seed, "speed": speed, "motions": []}
            for k, m in enumerate(motions):
                arm = int(m.arm)
                ready = lambda a=arm, ts=demo_t0 + float(m.times[0]): (  # noqa: E731
                    self.sim.time >= ts - 1e-9 and not self.sim.trajectory_active(a))
                if not self._sim_time_wait(ready, stop):
                    break
                with self._lock:
                    self._teacher_arm = arm
                    self.arm_pub.publish(UInt8(data=arm))
                    self.sim.set_trajectory(arm, m.times - m.times[0], m.q, m.gripper)
                    phases["motions"].append({"arm": arm, "start_ns": int(round(self.sim.time * 1e9)),
                                              "steps": [[n, a - float(m.times[0]), b - float(m.times[0])] for n, a, b in m.steps]})
                    self.phases_pub.publish(String(data=json.dumps(phases)))
                self._sequence += 1
                self._status(arm, ExecutionStatus.EXECUTING, f"teacher motion {k + 1}/{len(motions)}")
            done = self._sim_time_wait(lambda: not any(self.sim.trajectory_active(a) for a in (0, 1)), stop)
            if not done or stop.is_set():
                self._status(int(motions[-1].arm) if motions else 0, ExecutionStatus.STOPPED, "teacher stopped")
                response.message = "teacher stopped by /lfd/stop"
                return response
            self._status(int(motions[-1].arm) if motions else 0, ExecutionStatus.SUCCEEDED, "teacher done")
            with self._lock:
                t1 = self.sim.time
            response.success = True
            response.message = (f"teacher demonstrated {request.task_name!r}"
                                f"{' (' + request.variant + ')' if request.variant else ''}: {len(motions)} motions, "
                                f"{t1 - t0:.2f} s sim time, seed {seed}, speed {speed:g}")
            self.get_logger().info(response.message)
        except (DataError, ValueError, KeyError) as exc:
            response.message = f"teacher failed: {exc}"
            self.get_logger().error(response.message)
        finally:
            self._teacher_arm = None
            self._release()
        return response

    def _run_closed_loop_teacher(self, request, response, rng, seed, speed, stop):
        """A teacher that plans each motion from the state the previous one left (the table
        assembly's, :mod:`lfd_sim_bridge.table_teacher`): the next motion is planned under the
        lock once both arms are idle, its arm published on /lfd/active_arm as it starts."""
        from lfd_sim_bridge.table_teacher import table_assembly_motions

        with self._lock:
            t0 = self.sim.time
            motions = table_assembly_motions(self.sim, rng, variant=request.variant, speed=speed,
                                             from_current_state=bool(request.from_current_state))
        n, arm = 0, 0
        phases = {"task_name": request.task_name, "variant": request.variant, "seed": seed, "speed": speed, "motions": []}
        while True:
            # planned from the present state without holding the physics (the arms are idle, the
            # joint states keep flowing; PyBullet calls are atomic under the GIL)
            m = next(motions, None)
            if m is None:
                break
            with self._lock:
                arm = int(m.arm)
                self._teacher_arm = arm
                self.arm_pub.publish(UInt8(data=arm))
                self.sim.set_trajectory(arm, m.times - m.times[0], m.q, m.gripper)
                phases["motions"].append({"arm": arm, "start_ns": int(round(self.sim.time * 1e9)),
                                          "steps": [[s, a - float(m.times[0]), b - float(m.times[0])] for s, a, b in m.steps]})
                self.phases_pub.publish(String(data=json.dumps(phases)))
            n += 1
            self._sequence += 1
            self._status(arm, ExecutionStatus.EXECUTING, f"teacher motion {n}")
            if not self._sim_time_wait(lambda: not any(self.sim.trajectory_active(a) for a in (0, 1)), stop) \
                    or stop.is_set():
                self._status(arm, ExecutionStatus.STOPPED, "teacher stopped")
                response.message = "teacher stopped by /lfd/stop"
                return response
        from lfd_sim_bridge.table_assembly import judge

        with self._lock:
            t1 = self.sim.time
            verdict = judge(self.sim)      # ground truth: did the leg end up standing, screwed in?
        # the full demonstration must succeed; a variant that only attempts a grasp may fail
        response.success = verdict.success or bool(request.variant)
        self._status(arm, ExecutionStatus.SUCCEEDED if response.success else ExecutionStatus.ABORTED, "teacher done")
        response.message = (f"teacher demonstrated {request.task_name!r}"
                            f"{' (' + request.variant + ')' if request.variant else ''}: {n} motions, "
                            f"{t1 - t0:.2f} s sim time, seed {seed}, speed {speed:g}; judge: {verdict}")
        self.get_logger().info(response.message)
        return response

    # -- action -----------------------------------------------------------------------------
    def _accept_goal(self, goal: ExecuteTrajectory.Goal) -> GoalResponse:
        if goal.arm not in (ARM_LEFT, ARM_RIGHT):
            self.get_logger().error(f"execute_trajectory refused: arm {goal.arm}")
            return GoalResponse.REJECT
        if self._busy is not None:
            self.get_logger().error(f"execute_trajectory refused: busy with {self._busy}")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _on_goal_accepted(self, goal_handle) -> None:
        self._accepted[bytes(goal_handle.goal_id.uuid)] = self._stop_count
        goal_handle.execute()

    def _final_state(self) -> JointState:
        with self._lock:
            msg = JointState(name=list(self.sim.joint_names) + list(GRIPPER_JOINTS),
                             position=[float(x) for x in self.sim.joint_positions()] + [self.sim.gripper_opening(a) for a in (0, 1)])
            msg.header.stamp = _stamp(self.sim.time)
        return msg

    def _execute_goal(self, goal_handle):
        goal = goal_handle.request
        arm = int(goal.arm)
        result = ExecuteTrajectory.Result()
        holder = self._claim(f"trajectory ({ARM_NAMES[arm]} arm)")
        if holder is not None:
            goal_handle.abort()
            result.message = f"busy with {holder}"
            result.final_state = self._final_state()
            return result
        try:
            if self._accepted.pop(bytes(goal_handle.goal_id.uuid), self._stop_count) != self._stop_count:
                # /lfd/stop came between acceptance and execution: it stops this goal too
                self._status(arm, ExecutionStatus.STOPPED, "stopped before it started")
                goal_handle.abort()
                result.message = "stopped"
                result.final_state = self._final_state()
                return result
            times, q = trajectory_arrays(goal.trajectory, self.sim.arm_joint_names(arm))
            gripper = np.asarray(goal.gripper_positions, float) if len(goal.gripper_positions) else None
            if gripper is not None and gripper.shape != times.shape:
                raise DataError(f"{len(gripper)} gripper positions for {len(times)} trajectory points")
            with self._lock:
                self.sim.set_trajectory(arm, times, q, gripper)
                t0 = self.sim.time
            self._sequence += 1
            self._status(arm, ExecutionStatus.EXECUTING, f"{len(times)} points, {times[-1]:.2f} s")
            duration = max(float(times[-1]), 1e-9)
            stop = self._stop_event
            last_fb = -1.0
            while True:
                if goal_handle.is_cancel_requested:
                    stop.set()
                    with self._lock:
                        self.sim.hold()
                if stop.is_set():
                    self._status(arm, ExecutionStatus.STOPPED, "stopped")
                    result.message = "stopped"
                    result.final_state = self._final_state()
                    if goal_handle.is_cancel_requested:
                        goal_handle.canceled()
                    else:
                        goal_handle.abort()
                    return result
                with self._lock:
                    active = self.sim.trajectory_active(arm)
                    frac = min(1.0, (self.sim.time - t0) / duration)
                if frac - last_fb >= 0.05 or not active:
                    goal_handle.publish_feedback(ExecuteTrajectory.Feedback(fraction=float(frac)))
                    last_fb = frac
                if not active and not stop.is_set():  # (a stop also ends the trajectory: loop once more)
                    break
                time.sleep(0.005)
            self._status(arm, ExecutionStatus.SUCCEEDED, "done")
            goal_handle.succeed()
            result.success, result.message = True, f"executed {len(times)} points ({duration:.2f} s)"
        except (DataError, ValueError) as exc:
            self._status(arm, ExecutionStatus.ABORTED, str(exc))
            goal_handle.abort()
            result.message = f"trajectory refused: {exc}"
        finally:
            self._release()
        result.final_state = self._final_state()
        return result

    def shutdown(self) -> None:
        self._running = False
        self._stop_event.set()
        self._thread.join(timeout=5.0)
        with self._lock:
            self.sim.close()


def main(args=None) -> None:
    if spin_node(SimBridgeNode, args, executor="multi", num_threads=4, program="sim_bridge_node",
                 startup_errors=PARAMETER_ERRORS, before_destroy=SimBridgeNode.shutdown):
        sys.exit(1)   # bad parameters (said on stderr)


if __name__ == "__main__":
    main()
