"""``dmp_planner_node``: learn and plan Cartesian DMPs over ROS (in the spirit of the ``dmp`` package).

Services
    ``/lfd/learn_dmp`` (lfd_msgs/srv/LearnDmp): a demonstrated trajectory (times, poses, grippers)
    in, the DMP parameters (lfd_msgs/msg/DmpParameters) and tau out.
    ``/lfd/plan_dmp`` (lfd_msgs/srv/PlanDmp): DMP parameters, start state (pose, twist,
    gripper opening and its rate), t0, goal (pose, gripper), goal threshold, tau, dt and a time limit in; the plan
    (lfd_msgs/msg/DmpPlan) and whether it reached the goal out.
Topics (latched: transient local)
    ``/lfd/dmp_plan`` (lfd_msgs/msg/DmpPlan): every plan made.
    ``/lfd/dmp_plan_markers`` (visualization_msgs/MarkerArray, frame torso): the plan as a line
    strip (green if it reached the goal, red if not), its waypoints, the goal pose as an arrow.
Parameters
    ``basis`` ("fourier"), ``num_bases`` (0: max(30, 6 per second of the demonstration)), ``k_gain``
    (100.0): defaults for requests that leave them empty; ``dt`` (0.1 s) for plan requests with dt = 0; ``goal_angle_threshold``
    (rad, 2 deg) and ``goal_gripper_threshold`` (m, 0.002) complete the position threshold of a
    plan request.

Run: ``ros2 run lfd_executive dmp_planner_node``
"""
from __future__ import annotations

import math
import sys
import threading

import numpy as np
from geometry_msgs.msg import Point, Vector3
from lfd_data.conversions import pose_from_msg, pose_to_msg
from lfd_data.model import FRAME_TORSO, DataError
from lfd_data.node_runner import spin_node
from lfd_msgs.srv import LearnDmp, PlanDmp
from lfd_msgs.msg import DmpPlan
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from lfd_executive.dmp import (
    DEFAULT_ANGLE_THRESHOLD,
    DEFAULT_GRIPPER_THRESHOLD,
    DEFAULT_K,
    CartesianDmp,
    DmpPlanResult,
)
from lfd_executive.dmp_conversions import dmp_from_msg, dmp_to_msg, plan_to_msg


def plan_markers(plan: DmpPlanResult, goal_pose: np.ndarray, stamp, frame_id: str = FRAME_TORSO,
                 ns: str = "dmp_plan") -> MarkerArray:
    """The plan as RViz/Foxglove markers: line strip, waypoint spheres, goal arrow."""
    ok = ColorRGBA(r=0.1, g=0.8, b=0.2, a=1.0) if plan.at_goal else ColorRGBA(r=0.9, g=0.2, b=0.1, a=1.0)
    pts = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in plan.poses]
    line = Marker(ns=ns, id=0, type=Marker.LINE_STRIP, action=Marker.ADD, points=pts, color=ok,
                  scale=Vector3(x=0.005, y=0.0, z=0.0))
    dots = Marker(ns=ns, id=1, type=Marker.SPHERE_LIST, action=Marker.ADD, points=pts,
                  color=ColorRGBA(r=ok.r, g=ok.g, b=ok.b, a=0.6), scale=Vector3(x=0.01, y=0.01, z=0.01))
    goal = Marker(ns=ns, id=2, type=Marker.ARROW, action=Marker.ADD, pose=pose_to_msg(goal_pose),
                  color=ColorRGBA(r=0.2, g=0.4, b=1.0, a=1.0), scale=Vector3(x=0.08, y=0.01, z=0.01))
    out = MarkerArray(markers=[line, dots, goal])
    for m in out.markers:
        m.header.frame_id = frame_id
        m.header.stamp = stamp
        if m.type != Marker.ARROW:
            m.pose.orientation.w = 1.0  # identity (the points carry the geometry)
    return out


# Request limits: a plan is at most MAX_PLAN_TIME s at a resolution of at least MIN_DT s (so at most
# 600 000 steps), a DMP has at most MAX_BASES basis functions per dimension.
MAX_PLAN_TIME = 600.0
MIN_DT = 1e-3
MAX_BASES = 500

class DmpPlannerNode(Node):
    """Serves /lfd/learn_dmp and /lfd/plan_dmp; publishes plans and their markers."""

    def __init__(self) -> None:
        super().__init__("dmp_planner")
        self.declare_parameter("basis", "fourier")
        self.declare_parameter("num_bases", 0)
        self.declare_parameter("k_gain", DEFAULT_K)
        self.declare_parameter("dt", 0.1)
        self.declare_parameter("goal_angle_threshold", DEFAULT_ANGLE_THRESHOLD)
        self.declare_parameter("goal_gripper_threshold", DEFAULT_GRIPPER_THRESHOLD)
        self._warm_up()
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.plan_pub = self.create_publisher(DmpPlan, "/lfd/dmp_plan", latched)
        self.marker_pub = self.create_publisher(MarkerArray, "/lfd/dmp_plan_markers", latched)
        self._pub_lock = threading.Lock()
        self.create_service(LearnDmp, "/lfd/learn_dmp", self._learn, callback_group=MutuallyExclusiveCallbackGroup())
        self.create_service(PlanDmp, "/lfd/plan_dmp", self._plan, callback_group=MutuallyExclusiveCallbackGroup())
        self.get_logger().info("DMP planner ready: /lfd/learn_dmp, /lfd/plan_dmp")

    def _warm_up(self) -> None:
        """Compile (or load from cache) the numba integrator before serving, so the first plan is fast."""
        t = np.arange(5) * 0.1
        poses = np.tile([0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], (5, 1))
        poses[:, 0] += np.linspace(0, 0.05, 5)
        for basis in ("fourier", "rbf"):
            CartesianDmp.fit(t, poses, None, basis=basis, num_bases=3).plan(poses[0], 0.0, poses[-1], 0.0, max_time=0.5)

    # -- services ---------------------------------------------------------------------------
    def _learn(self, request, response):
        try:
            from lfd_data.checks import check_count, check_number, check_request_numbers

            check_request_numbers(request)
            check_count(request.num_bases, "num_bases", 1, MAX_BASES, default_zero=True)
            check_number(request.k_gain, "k_gain", maximum=1e6)
            if len(request.poses) != len(request.times):
                raise DataError(f"{len(request.poses)} poses for {len(request.times)} times")
            poses = np.array([pose_from_msg(p) for p in request.poses], float).reshape(-1, 7)
            grippers = np.asarray(request.grippers, float) if len(request.grippers) else None
            basis = request.basis or str(self.get_parameter("basis").value)
            num_bases = int(request.num_bases) or int(self.get_parameter("num_bases").value) or None
            k_gain = float(request.k_gain) if request.k_gain > 0 else float(self.get_parameter("k_gain").value)
            dmp = CartesianDmp.fit(np.asarray(request.times, float), poses, grippers, basis=basis, num_bases=num_bases,
                                   k_gain=k_gain, name="learn_dmp request")
            dmp_msg = dmp_to_msg(dmp)
        except DataError as exc:
            return self._fail(response, str(exc))
        except Exception as exc:  # the node keeps serving whatever arrives
            return self._fail(response, f"learning failed: {type(exc).__name__}: {exc}")
        response.dmp = dmp_msg
        response.tau = float(dmp.tau)
        response.success = True
        response.message = (f"learned a {dmp.basis} DMP ({dmp.num_bases} bases, K={dmp.k_gain:g}, D={dmp.d_gain:.3g}) "
                            f"from {len(poses)} samples over {dmp.demo_duration:.2f} s; tau={dmp.tau:.3f} s")
        return response

    def _plan(self, request, response):
        try:
            from lfd_data.checks import check_number, check_request_numbers

            check_request_numbers(request)
            if request.arm not in (0, 1):
                raise DataError(f"arm must be 0 (left) or 1 (right), got {request.arm}")
            if request.dt != 0.0:
                check_number(request.dt, "dt (s)", minimum=MIN_DT, maximum=1.0)
            check_number(request.tau, "tau (s)", maximum=MAX_PLAN_TIME)
            check_number(request.max_time, "max_time (s)", maximum=MAX_PLAN_TIME)
            check_number(request.t0, "t0 (s)", minimum=0.0, maximum=MAX_PLAN_TIME)
            dmp = dmp_from_msg(request.dmp)
            tw = request.start_velocity
            velocity = np.array([tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z])
            dt = float(request.dt)
            if dt == 0.0:
                dt = float(self.get_parameter("dt").value)
            if not (math.isfinite(request.goal_threshold) and request.goal_threshold > 0):
                raise DataError(f"goal_threshold must be > 0 m, got {request.goal_threshold}")
            plan = dmp.plan(pose_from_msg(request.start_pose), request.start_gripper, pose_from_msg(request.goal_pose),
                            request.goal_gripper, start_velocity=velocity,
                            start_gripper_velocity=float(request.start_gripper_velocity), tau=request.tau if request.tau > 0 else None,
                            dt=dt, goal_threshold=request.goal_threshold,
                            max_time=request.max_time if request.max_time > 0 else None, t0=request.t0,
                            goal_angle_threshold=float(self.get_parameter("goal_angle_threshold").value),
                            goal_gripper_threshold=float(self.get_parameter("goal_gripper_threshold").value))
        except DataError as exc:
            return self._fail(response, str(exc))
        except Exception as exc:
            return self._fail(response, f"planning failed: {type(exc).__name__}: {exc}")
        stamp = self.get_clock().now().to_msg()
        response.plan = plan_to_msg(plan, request.arm, stamp)
        response.at_goal = bool(plan.at_goal)
        response.success = True
        response.message = (f"{len(plan.times)} points over {plan.times[-1]:.1f} s; "
                            f"{'reached' if plan.at_goal else 'did NOT reach'} the goal "
                            f"(final error {1000 * plan.position_error:.1f} mm, {math.degrees(plan.orientation_error):.2f} deg)")
        with self._pub_lock:
            self.plan_pub.publish(response.plan)
            self.marker_pub.publish(plan_markers(plan, pose_from_msg(request.goal_pose), stamp))
        return response

    def _fail(self, response, message: str):
        response.success = False
        response.message = message
        self.get_logger().warn(message)
        return response


def main(args=None) -> int:
    return spin_node(DmpPlannerNode, args, executor="multi", num_threads=2)


if __name__ == "__main__":
    sys.exit(main())
