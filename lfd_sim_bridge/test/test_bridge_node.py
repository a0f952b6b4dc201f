"""sim_bridge_node as a separate process over DDS: joint states and /clock in sim time, ArUco
fiducials from rendered images near the ground truth, trajectories by topic and by action
(feedback, result, stop), scene resets, and clear refusals of bad input."""
from __future__ import annotations

import time

import numpy as np
import pytest

from harness import call_service, spin_until

pytestmark = pytest.mark.integration
S = 1_000_000_000
SERVICES = ["/lfd/stop", "/lfd/reset_scene", "/lfd/run_teacher"]


def _collect(node, seconds, subs):
    import rclpy

    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.02)


def _ns(stamp):
    return stamp.sec * S + stamp.nanosec


def _traj(names, q_end, duration, q_start=None, n=11):
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory(joint_names=list(names))
    q0 = np.asarray(q_start if q_start is not None else q_end, float)
    for k in range(n):
        a = k / (n - 1)
        t = duration * a
        msg.points.append(JointTrajectoryPoint(positions=list((1 - a) * q0 + a * np.asarray(q_end, float)),
                                               time_from_start=Duration(sec=int(t), nanosec=int(round((t % 1) * 1e9)))))
    return msg


def test_bridge_publishes_joint_states_clock_and_aruco_fiducials(ros_node, start_node):
    from lfd_msgs.msg import ObjectPoseArray
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    bridge = start_node("lfd_sim_bridge", "sim_bridge_node",
                        parameters={"scene": "pick_and_place", "real_time_factor": 1.0, "fiducial_noise": True})
    bridge.wait_for(ros_node, services=SERVICES, topics=["/joint_states", "/fiducials"])
    got = {"js": [], "clock": [], "fid": [], "gt": []}
    subs = [ros_node.create_subscription(JointState, "/joint_states", got["js"].append, 100),
            ros_node.create_subscription(Clock, "/clock", got["clock"].append, 100),
            ros_node.create_subscription(ObjectPoseArray, "/fiducials", got["fid"].append, 100),
            ros_node.create_subscription(ObjectPoseArray, "/fiducials/ground_truth", got["gt"].append, 100)]
    _collect(ros_node, 4.0, subs)
    js = got["js"]
    assert len(js) > 20
    stamps = np.array([_ns(m.header.stamp) for m in js])
    assert np.all(np.diff(stamps) > 0)
    rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / S)   # physics steps quantise single periods
    assert rate >= 49.5 and np.max(np.diff(stamps)) / S <= 1 / 48 + 1e-6, f"joint states at {rate:.1f} Hz sim time"
    names = list(js[-1].name)
    for j in ("l_shoulder_pan_joint", "r_wrist_roll_joint", "l_gripper_joint", "r_gripper_joint"):
        assert j in names
    assert js[-1].position[names.index("l_gripper_joint")] == pytest.approx(0.09, abs=0.005)  # open
    assert got["clock"] and _ns(got["clock"][-1].clock) >= stamps[0]
    # Fiducials: ArUco detections, >= 5 Hz sim time, close to the ground truth at the same stamp.
    fid = [m for m in got["fid"] if m.objects]
    assert len(fid) >= 3
    fstamps = np.array([_ns(m.header.stamp) for m in got["fid"]])
    assert (len(fstamps) - 1) / ((fstamps[-1] - fstamps[0]) / S) >= 4.95
    truth = {_ns(m.header.stamp): {o.object_id: o for o in m.objects} for m in got["gt"]}
    checked = 0
    for m in fid:
        gt = truth.get(_ns(m.header.stamp))
        if gt is None:
            continue
        assert m.header.frame_id == "torso"
        for o in m.objects:
            p, q = o.pose.pose.position, gt[o.object_id].pose.pose.position
            assert np.linalg.norm([p.x - q.x, p.y - q.y, p.z - q.z]) < 0.02, o.object_id
            assert o.reprojection_error > 0.0 and o.marker_id == gt[o.object_id].marker_id
            checked += 1
    assert checked >= 4
    assert {o.object_id for m in fid for o in m.objects} == {"red_block", "green_block"}


def test_trajectories_stop_reset_and_refusals(ros_node, start_node):
    import rclpy
    from rclpy.action import ActionClient
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger
    from trajectory_msgs.msg import JointTrajectory

    from lfd_msgs.action import ExecuteTrajectory
    from lfd_msgs.msg import ExecutionStatus, GripperCommand, ObjectPoseArray, SceneObject
    from std_msgs.msg import UInt8

    from lfd_msgs.srv import ResetScene, RunTeacher
    from lfd_sim_bridge.kinematics import arm_joint_names

    bridge = start_node("lfd_sim_bridge", "sim_bridge_node",
                        parameters={"scene": "pick_and_place", "real_time_factor": 2.0, "fiducial_noise": False})
    bridge.wait_for(ros_node, services=SERVICES, actions=["/lfd/execute_trajectory"])
    halt = ros_node.create_client(Trigger, "/lfd/stop")
    reset = ros_node.create_client(ResetScene, "/lfd/reset_scene")
    teach = ros_node.create_client(RunTeacher, "/lfd/run_teacher")
    for c in (halt, reset, teach):   # then let discovery finish both ways (a first reply can be lost)
        assert c.wait_for_service(timeout_sec=30)
    latest, status, gt = {}, [], []
    ros_node.create_subscription(JointState, "/joint_states", lambda m: latest.update(js=m), 10)
    ros_node.create_subscription(ExecutionStatus, "/lfd/execution_status", status.append, 50)
    ros_node.create_subscription(ObjectPoseArray, "/fiducials/ground_truth", gt.append, 50)
    _collect(ros_node, 0.5, None)
    names = list(latest["js"].name)
    left = arm_joint_names(0)

    def q_now(arm_names):
        m = latest["js"]
        return np.array([m.position[names.index(j)] for j in arm_names])

    q0 = q_now(left)
    # 1. by topic, with completion on /lfd/execution_status
    target = q0 + np.array([-0.3, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0])
    pub = ros_node.create_publisher(JointTrajectory, "/left_arm/command", 10)
    gpub = ros_node.create_publisher(GripperCommand, "/left_gripper/command", 10)
    _collect(ros_node, 0.3, None)
    pub.publish(_traj(list(reversed(left)), list(reversed(target)), 1.0, list(reversed(q0))))  # any joint order
    gpub.publish(GripperCommand(arm=0, position=0.02))
    deadline = time.monotonic() + 20
    while not any(s.state == ExecutionStatus.SUCCEEDED for s in status) and time.monotonic() < deadline:
        rclpy.spin_once(ros_node, timeout_sec=0.05)
    assert [s.state for s in status][:1] == [ExecutionStatus.EXECUTING]
    assert any(s.state == ExecutionStatus.SUCCEEDED for s in status)
    _collect(ros_node, 0.5, None)
    np.testing.assert_allclose(q_now(left), target, atol=0.03)
    assert latest["js"].position[names.index("l_gripper_joint")] == pytest.approx(0.02, abs=0.005)

    # 2. by action: feedback and result
    client = ActionClient(ros_node, ExecuteTrajectory, "/lfd/execute_trajectory")
    assert client.wait_for_server(timeout_sec=10)
    _collect(ros_node, 0.5, None)   # discovery both ways before the first goal
    feedback = []
    goal = ExecuteTrajectory.Goal(arm=0, trajectory=_traj(left, q0, 1.0, target))
    fut = client.send_goal_async(goal, feedback_callback=lambda f: feedback.append(f.feedback.fraction))
    rclpy.spin_until_future_complete(ros_node, fut, timeout_sec=10)
    handle = fut.result()
    assert handle.accepted
    res_fut = handle.get_result_async()
    rclpy.spin_until_future_complete(ros_node, res_fut, timeout_sec=30)
    res = res_fut.result().result
    assert res.success, res.message
    assert feedback and feedback[-1] == pytest.approx(1.0) and np.all(np.diff(feedback) >= 0)
    final = dict(zip(res.final_state.name, res.final_state.position))
    np.testing.assert_allclose([final[j] for j in left], q0, atol=0.03)

    # 3. stop halts a long motion at once
    goal = ExecuteTrajectory.Goal(arm=0, trajectory=_traj(left, target, 20.0, q0))
    fut = client.send_goal_async(goal)
    rclpy.spin_until_future_complete(ros_node, fut, timeout_sec=10)
    res_fut = fut.result().get_result_async()
    _collect(ros_node, 1.0, None)
    stop = call_service(ros_node, halt, Trigger.Request(), 10)
    assert stop.success and "holding" in stop.message
    rclpy.spin_until_future_complete(ros_node, res_fut, timeout_sec=10)
    res = res_fut.result().result
    assert not res.success and res.message == "stopped"
    held = dict(zip(res.final_state.name, res.final_state.position))
    _collect(ros_node, 1.0, None)
    np.testing.assert_allclose(q_now(left), [held[j] for j in left], atol=0.01)  # it stays there
    assert abs(held[left[0]] - q0[0]) < 0.25  # far from the 20 s target

    # 4. stop also ends a teacher demonstration at once (and the teacher publishes its arm)
    arms = []
    ros_node.create_subscription(UInt8, "/lfd/active_arm", arms.append, 50)
    call_service(ros_node, reset, ResetScene.Request(), 10)
    fut = teach.call_async(RunTeacher.Request(task_name="pick_and_place", seed=2))
    # until the teacher moves (it publishes its arm then; planning takes longer on a loaded machine)
    assert spin_until(ros_node, lambda: arms or fut.done(), 60) and not fut.done(), fut.done() and fut.result().message
    _collect(ros_node, 0.5, None)
    assert call_service(ros_node, halt, Trigger.Request(), 10).success
    rclpy.spin_until_future_complete(ros_node, fut, timeout_sec=10)
    assert fut.done(), "the teacher did not end when stopped"   # (a whole demonstration takes about 15 s)
    assert not fut.result().success and "stopped" in fut.result().message
    assert arms and all(a.data == 0 for a in arms)
    q_stop = q_now(left)
    # the arm was moving when stopped: it comes to rest where it was (the hold's overshoot is
    # physics; how long that takes in wall time depends on the machine's load) and stays there
    q_held, rest_by = q_stop, time.monotonic() + 10
    while time.monotonic() < rest_by:
        _collect(ros_node, 0.2, None)
        q_next = q_now(left)
        still = np.abs(q_next - q_held).max() < 0.002
        q_held = q_next
        if still:
            break
    np.testing.assert_allclose(q_held, q_stop, atol=0.05)
    _collect(ros_node, 0.5, None)
    np.testing.assert_allclose(q_now(left), q_held, atol=0.01)

    # after a stop, the next command runs and completes (the stop does not carry over)
    status.clear()
    pub.publish(_traj(left, q_held + np.array([0.1, 0, 0, 0, 0, 0, 0]), 0.5, q_held))
    deadline = time.monotonic() + 20
    while not any(s.state in (ExecutionStatus.SUCCEEDED, ExecutionStatus.STOPPED) for s in status) \
            and time.monotonic() < deadline:
        rclpy.spin_once(ros_node, timeout_sec=0.05)
    assert [s.state for s in status][-1] == ExecutionStatus.SUCCEEDED, status

    # 5. bad input is refused with a clear answer
    bad = _traj(left[:6], q0[:6], 1.0)
    fut = client.send_goal_async(ExecuteTrajectory.Goal(arm=0, trajectory=bad))
    rclpy.spin_until_future_complete(ros_node, fut, timeout_sec=10)
    res_fut = fut.result().get_result_async()
    rclpy.spin_until_future_complete(ros_node, res_fut, timeout_sec=10)
    assert not res_fut.result().result.success and "lacks joints" in res_fut.result().result.message
    fut = client.send_goal_async(ExecuteTrajectory.Goal(arm=7, trajectory=_traj(left, q0, 1.0)))
    rclpy.spin_until_future_complete(ros_node, fut, timeout_sec=10)
    assert not fut.result().accepted

    # 6. reset the scene with new object poses (world frame)
    obj = SceneObject(object_id="red_block")
    obj.pose.position.x, obj.pose.position.y, obj.pose.position.z = 0.55, 0.25, 0.78
    obj.pose.orientation.w = 1.0
    r = call_service(ros_node, reset, ResetScene.Request(objects=[obj]), 10)
    assert r.success, r.message
    gt.clear()
    _collect(ros_node, 1.0, None)
    p = {o.object_id: o.pose.pose.position for o in gt[-1].objects}["red_block"]
    r2 = call_service(ros_node, reset, ResetScene.Request(), 10)   # back to the scene's defaults
    assert r2.success
    gt.clear()
    _collect(ros_node, 1.0, None)
    p_default = {o.object_id: o.pose.pose.position for o in gt[-1].objects}["red_block"]
    from lfd_sim_bridge.scene import load_scene

    world_default = load_scene("pick_and_place").object("red_block").pose
    # torso and world axes are parallel: the shift in the torso frame is the requested world shift
    np.testing.assert_allclose([p.x - p_default.x, p.y - p_default.y],
                               [0.55 - world_default[0], 0.25 - world_default[1]], atol=0.01)
    np.testing.assert_allclose(q_now(left), q0, atol=0.05)          # robot home again
    r = call_service(ros_node, reset, ResetScene.Request(objects=[SceneObject(object_id="unicorn")]), 10)
    assert not r.success and "unicorn" in r.message
    r = call_service(ros_node, reset, ResetScene.Request(scene="/no/such/scene.yaml"), 10)
    assert not r.success and "scene.yaml" in r.message


def test_bad_parameters_stop_the_node_with_a_clear_message(start_node):
    bridge = start_node("lfd_sim_bridge", "sim_bridge_node", parameters={"scene": "no_such_scene"})
    bridge.proc.wait(30)
    assert bridge.proc.returncode == 1 and "no_such_scene" in bridge.output()
    rec = start_node("lfd_sim_bridge", "demo_recorder_node", parameters={"smoothing": "kalman"})
    rec.proc.wait(30)
    assert rec.proc.returncode == 1 and "kalman" in rec.output()
