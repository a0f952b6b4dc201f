"""Message conversions and the dmp_planner_node executable over DDS."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from harness import call_service
from test_dmp_synthetic import exemplar, extent

LEARN, PLAN = "/lfd/learn_dmp", "/lfd/plan_dmp"


def test_message_round_trips():
    from lfd_executive.dmp import CartesianDmp
    from lfd_executive.dmp_conversions import dmp_from_msg, dmp_to_msg, plan_from_msg, plan_to_msg

    t, poses, grip = exemplar(20)
    dmp = CartesianDmp.fit(t, poses, grip, basis="rbf", num_bases=9)
    back = dmp_from_msg(dmp_to_msg(dmp))
    assert back.to_dict() == dmp.to_dict()    # exact, demo_start_velocity included (a DmpParameters field)
    assert np.any(dmp.demo_start_velocity != 0)
    cut = CartesianDmp.fit(t[5:] - t[5], poses[5:], grip[5:])     # starts while the gripper closes
    assert cut.demo_start_gripper_velocity < -0.01
    assert dmp_to_msg(cut).demo_start_gripper_velocity == cut.demo_start_gripper_velocity
    assert dmp_from_msg(dmp_to_msg(cut)).to_dict() == cut.to_dict()
    plan = dmp.plan(poses[0], grip[0], poses[-1], grip[-1])
    msg = plan_to_msg(plan, arm=1)
    assert msg.header.frame_id == "torso" and msg.arm == 1 and msg.at_goal == plan.at_goal
    p2 = plan_from_msg(msg)
    assert np.allclose(p2.times, plan.times, atol=1e-9) and np.array_equal(p2.poses, plan.poses)
    assert np.array_equal(p2.velocities, plan.velocities) and np.array_equal(p2.grippers, plan.grippers)
    bad = dmp_to_msg(dmp)
    bad.weights = bad.weights[:-1]
    from lfd_data.model import DataError
    with pytest.raises(DataError, match="weights"):
        dmp_from_msg(bad)


@pytest.mark.integration
def test_dmp_planner_node(ros_node, start_node):
    from geometry_msgs.msg import Twist
    from lfd_data.conversions import pose_from_msg, pose_to_msg
    from lfd_executive.dmp_conversions import plan_from_msg
    from lfd_msgs.msg import DmpPlan
    from lfd_msgs.srv import LearnDmp, PlanDmp
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from visualization_msgs.msg import MarkerArray

    proc = start_node("lfd_executive", "dmp_planner_node", parameters={"num_bases": 25})
    proc.wait_for(ros_node, services=[LEARN, PLAN], topics=["/lfd/dmp_plan_markers", "/lfd/dmp_plan"], timeout=60)
    learn = ros_node.create_client(LearnDmp, LEARN)
    plan = ros_node.create_client(PlanDmp, PLAN)
    got: dict = {}
    qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    ros_node.create_subscription(MarkerArray, "/lfd/dmp_plan_markers", lambda m: got.__setitem__("markers", m), qos)
    ros_node.create_subscription(DmpPlan, "/lfd/dmp_plan", lambda m: got.__setitem__("plan", m), qos)

    t, poses, grip = exemplar(30)
    req = LearnDmp.Request(times=t.tolist(), poses=[pose_to_msg(p) for p in poses], grippers=grip.tolist())
    res = call_service(ros_node, learn, req)
    assert res.success, res.message
    assert res.dmp.basis == "fourier" and res.dmp.num_bases == 25 and res.dmp.forcing_dimensions == 7
    assert len(res.dmp.weights) == 7 * 25 and res.tau == pytest.approx(t[-1])
    assert res.dmp.d_gain == pytest.approx(2 * math.sqrt(res.dmp.k_gain))
    dmp_msg = res.dmp

    preq = PlanDmp.Request(dmp=dmp_msg, arm=0, start_pose=pose_to_msg(poses[0]), start_velocity=Twist(),
                           start_gripper=float(grip[0]), t0=0.0, goal_pose=pose_to_msg(poses[-1]),
                           goal_gripper=float(grip[-1]), goal_threshold=0.01, tau=0.0, dt=0.1, max_time=0.0)
    pres = call_service(ros_node, plan, preq)
    assert pres.success and pres.at_goal, pres.message
    p = plan_from_msg(pres.plan)
    assert p.at_goal and len(p.times) >= 30 and p.times[1] == pytest.approx(0.1)
    rmse = np.sqrt(np.mean(np.sum((p.poses[:30, :3] - poses[:, :3]) ** 2, axis=1)))
    assert rmse <= 0.01 * extent(poses)
    assert np.allclose(np.linalg.norm(p.poses[:, 3:], axis=1), 1.0)
    deadline = time.monotonic() + 10
    while ("markers" not in got or "plan" not in got) and time.monotonic() < deadline:
        import rclpy
        rclpy.spin_once(ros_node, timeout_sec=0.1)
    assert "markers" in got and "plan" in got
    m = got["markers"].markers
    assert m[0].type == m[0].LINE_STRIP and len(m[0].points) == len(p.times) and m[0].header.frame_id == "torso"
    assert np.allclose(pose_from_msg(m[2].pose), poses[-1])
    assert len(got["plan"].points) == len(p.times)

    # Bad input: each is a clear error, and the node keeps serving.
    short = LearnDmp.Request(times=t[:2].tolist(), poses=req.poses[:2], grippers=grip[:2].tolist())
    r = call_service(ros_node, learn, short)
    assert not r.success and "at least 3" in r.message
    nan = LearnDmp.Request(times=t.tolist(), poses=[pose_to_msg(p) for p in poses], grippers=grip.tolist())
    nan.poses[4].position.y = float("nan")
    r = call_service(ros_node, learn, nan)
    assert not r.success and "NaN" in r.message
    zero = PlanDmp.Request(dmp=dmp_msg, start_pose=preq.start_pose, goal_pose=preq.goal_pose, goal_threshold=0.0, dt=0.1)
    r = call_service(ros_node, plan, zero)
    assert not r.success and "goal_threshold" in r.message
    empty = PlanDmp.Request(start_pose=preq.start_pose, goal_pose=preq.goal_pose, goal_threshold=0.01)
    r = call_service(ros_node, plan, empty)
    assert not r.success and "forcing dimensions" in r.message
    short_plan = PlanDmp.Request(dmp=dmp_msg, start_pose=preq.start_pose, goal_pose=preq.goal_pose,
                                 start_gripper=float(grip[0]), goal_gripper=float(grip[-1]), goal_threshold=0.01,
                                 dt=0.0, max_time=1.0)
    r = call_service(ros_node, plan, short_plan)
    assert r.success and not r.at_goal and "did NOT reach" in r.message
    assert plan_from_msg(r.plan).times[1] == pytest.approx(0.1)  # dt = 0 -> the node's dt parameter
    assert proc.alive()
    r = call_service(ros_node, plan, preq)
    assert r.success and r.at_goal
    # the gripper's start rate (PlanDmp.start_gripper_velocity): the plan starts closing at it
    closing = PlanDmp.Request(dmp=dmp_msg, arm=0, start_pose=preq.start_pose, start_gripper=float(grip[0]),
                              start_gripper_velocity=-0.05, goal_pose=preq.goal_pose, goal_gripper=float(grip[-1]),
                              goal_threshold=0.01, dt=0.1)
    r = call_service(ros_node, plan, closing)
    assert r.success and r.at_goal, r.message
    pc = plan_from_msg(r.plan)
    assert pc.gripper_velocities[0] == pytest.approx(-0.05) and pc.grippers[1] - p.grippers[1] < -0.002
