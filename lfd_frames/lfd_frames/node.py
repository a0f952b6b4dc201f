"""``frame_detection_node``: the coordinate frame detection service (thesis Ch. 4.4.3).

Service ``/lfd/detect_frames`` (lfd_msgs/srv/DetectFrames): demonstrations + segmentation in,
the segmentation with ``Segment.coordinate_frame`` filled and one ``FrameDecision`` per segment
(cluster sizes per candidate frame, tie flag, reason) out.

Parameters: ``distance_threshold`` (m, default 0.05; used when a request gives <= 0),
``object_pose_at`` ("start", default, or "end": which recorded object pose of a segment defines
the object frame; see :mod:`lfd_frames.detection`).

Run: ``ros2 run lfd_frames frame_detection_node --ros-args -p distance_threshold:=0.04``
"""
from __future__ import annotations

import sys

from lfd_data.conversions import demonstration_from_msg, segmentation_from_msg, segmentation_to_msg
from lfd_data.model import DataError
from lfd_data.node_runner import spin_node
from lfd_msgs.msg import FrameDecision as FrameDecisionMsg
from lfd_msgs.srv import DetectFrames
from rclpy.node import Node

from lfd_frames.detection import DEFAULT_DISTANCE_THRESHOLD, FrameDecision, detect_frames


def decision_to_msg(d: FrameDecision) -> FrameDecisionMsg:
    return FrameDecisionMsg(demo_id=d.demo_id, arm=int(d.arm), segment_index=int(d.segment_index),
                            motion_category=int(d.motion_category), coordinate_frame=d.coordinate_frame,
                            candidate_frames=list(d.candidate_frames), cluster_sizes=[int(x) for x in d.cluster_sizes],
                            tie=bool(d.tie), reason=d.reason)


def decision_from_msg(m) -> FrameDecision:
    return FrameDecision(m.demo_id, int(m.arm), int(m.segment_index), int(m.motion_category), m.coordinate_frame,
                         list(m.candidate_frames), [int(x) for x in m.cluster_sizes], bool(m.tie), m.reason)


class FrameDetectionNode(Node):
    """Serves ``/lfd/detect_frames``."""

    def __init__(self) -> None:
        super().__init__("frame_detection")
        self.declare_parameter("distance_threshold", DEFAULT_DISTANCE_THRESHOLD)
        self.declare_parameter("object_pose_at", "start")
        self.create_service(DetectFrames, "/lfd/detect_frames", self._detect)
        self.get_logger().info(
            f"frame detection ready on /lfd/detect_frames (distance_threshold="
            f"{self.get_parameter('distance_threshold').value} m)")

    def _detect(self, request, response):
        try:
            from lfd_data.checks import check_number, check_request_numbers

            check_request_numbers(request)
            threshold = check_number(request.distance_threshold, "distance_threshold", maximum=10.0)
            if threshold <= 0:
                threshold = float(self.get_parameter("distance_threshold").value)
            demos = [demonstration_from_msg(m) for m in request.demonstrations]
            seg = segmentation_from_msg(request.segmentation)
            out, decisions = detect_frames(demos, seg, distance_threshold=threshold,
                                           include_gripper=bool(request.include_gripper_frame),
                                           include_world=bool(request.include_world_frame),
                                           object_pose_at=str(self.get_parameter("object_pose_at").value))
        except DataError as exc:
            response.success, response.message = False, str(exc)
            self.get_logger().warn(f"detect_frames rejected: {exc}")
            return response
        except Exception as exc:  # never let a bad request take the node down
            response.success, response.message = False, f"frame detection failed: {type(exc).__name__}: {exc}"
            self.get_logger().error(response.message)
            return response
        response.segmentation = segmentation_to_msg(out)
        response.segmentation.header = request.segmentation.header
        response.decisions = [decision_to_msg(d) for d in decisions]
        counts: dict[str, int] = {}
        for d in decisions:
            counts[d.coordinate_frame] = counts.get(d.coordinate_frame, 0) + 1
        ties = sum(d.tie for d in decisions)
        response.success = True
        response.message = (f"{len(decisions)} segments of {len(demos)} demonstrations, threshold {threshold:.3f} m: "
                            + ", ".join(f"{k}={v}" for k, v in sorted(counts.items())) + f"; {ties} ties")
        self.get_logger().info(response.message)
        return response


def main(args=None) -> int:
    return spin_node(FrameDetectionNode, args, executor="single")


if __name__ == "__main__":
    sys.exit(main())
