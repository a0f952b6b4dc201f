"""Cartesian DMPs and plans <-> lfd_msgs messages (DmpParameters, DmpPlan, CartesianPlanPoint).

Kept apart from :mod:`lfd_executive.dmp` so that the core imports no ROS message packages.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Twist, Vector3
from lfd_data.conversions import duration_from_msg, duration_to_msg, pose_from_msg, pose_to_msg
from lfd_data.model import FRAME_TORSO, DataError
from lfd_msgs.msg import CartesianPlanPoint, DmpParameters, DmpPlan

from lfd_executive.dmp import FORCING_DIMENSIONS, CartesianDmp, DmpPlanResult


def dmp_to_msg(dmp: CartesianDmp) -> DmpParameters:
    """CartesianDmp -> DmpParameters (a multi-turn DMP with its twist chart: axis and total angle; the exemplar's
    start velocity, gripper included)."""
    twist = dmp.twist_axis is not None
    return DmpParameters(basis=dmp.basis, num_bases=int(dmp.num_bases), k_gain=float(dmp.k_gain), d_gain=float(dmp.d_gain),
                         alpha=float(dmp.alpha), tau=float(dmp.tau), forcing_dimensions=FORCING_DIMENSIONS,
                         weights=[float(w) for w in dmp.weights.reshape(-1)], start_pose=pose_to_msg(dmp.start_pose),
                         goal_pose=pose_to_msg(dmp.goal_pose), start_gripper=float(dmp.start_gripper),
                         goal_gripper=float(dmp.goal_gripper), demo_duration=float(dmp.demo_duration),
                         demo_start_velocity=Twist(linear=_vec(dmp.demo_start_velocity[:3]), angular=_vec(dmp.demo_start_velocity[3:])),
                         demo_start_gripper_velocity=float(dmp.demo_start_gripper_velocity),
                         orientation_chart="twist" if twist else "goal",
                         twist_axis=_vec(dmp.twist_axis if twist else np.zeros(3)),
                         twist_angle=float(dmp.twist_angle) if twist else 0.0)


def dmp_from_msg(m) -> CartesianDmp:
    """DmpParameters -> CartesianDmp; raises DataError if the message is inconsistent."""
    if int(m.forcing_dimensions) != FORCING_DIMENSIONS:
        raise DataError(f"DMP has {m.forcing_dimensions} forcing dimensions; expected {FORCING_DIMENSIONS} "
                        "(3 position, 3 orientation, 1 gripper)")
    if int(m.num_bases) < 1 or len(m.weights) != FORCING_DIMENSIONS * int(m.num_bases):
        raise DataError(f"DMP has {len(m.weights)} weights for {m.forcing_dimensions} x {m.num_bases} (empty or unlearned DMP?)")
    if m.orientation_chart not in ("", "goal", "twist"):
        raise DataError(f"DMP orientation_chart {m.orientation_chart!r}: expected 'goal' or 'twist'")
    v = m.demo_start_velocity
    twist = m.orientation_chart == "twist"
    return CartesianDmp(m.basis, int(m.num_bases), m.k_gain, m.d_gain, m.alpha, m.tau, np.asarray(m.weights, float),
                        pose_from_msg(m.start_pose), pose_from_msg(m.goal_pose), m.start_gripper, m.goal_gripper,
                        m.demo_duration, [v.linear.x, v.linear.y, v.linear.z, v.angular.x, v.angular.y, v.angular.z],
                        twist_axis=[m.twist_axis.x, m.twist_axis.y, m.twist_axis.z] if twist else None,
                        twist_angle=float(m.twist_angle) if twist else 0.0,
                        demo_start_gripper_velocity=float(m.demo_start_gripper_velocity))


def _vec(v) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def plan_to_msg(plan: DmpPlanResult, arm: int, stamp=None, frame_id: str = FRAME_TORSO) -> DmpPlan:
    msg = DmpPlan(arm=int(arm), at_goal=bool(plan.at_goal))
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    gv = plan.gripper_velocities if len(plan.gripper_velocities) == len(plan.times) else np.zeros(len(plan.times))
    msg.points = [CartesianPlanPoint(time_from_start=duration_to_msg(t), pose=pose_to_msg(p),
                                     velocity=Twist(linear=_vec(v[:3]), angular=_vec(v[3:])), gripper=float(g),
                                     gripper_velocity=float(gd))
                  for t, p, v, g, gd in zip(plan.times, plan.poses, plan.velocities, plan.grippers, gv)]
    return msg


def plan_from_msg(m) -> DmpPlanResult:
    pts = list(m.points)
    return DmpPlanResult(
        times=np.array([duration_from_msg(p.time_from_start) for p in pts], float),
        poses=np.array([pose_from_msg(p.pose) for p in pts], float).reshape(-1, 7),
        velocities=np.array([[p.velocity.linear.x, p.velocity.linear.y, p.velocity.linear.z,
                              p.velocity.angular.x, p.velocity.angular.y, p.velocity.angular.z] for p in pts], float).reshape(-1, 6),
        grippers=np.array([p.gripper for p in pts], float),
        at_goal=bool(m.at_goal),
        gripper_velocities=np.array([p.gripper_velocity for p in pts], float))
