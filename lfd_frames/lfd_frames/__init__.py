"""Coordinate frame detection for demonstration segments (Niekum 2013 Ch. 4.4.3): core library and ROS service node.

Core API (no rclpy)::

    from lfd_frames import detect_frames, FrameDecision, shift_goal
    seg_with_frames, decisions = detect_frames(demos, seg, distance_threshold=0.05)
    goal = shift_goal(exemplar_goal_pose, frame, demo_frame_pose, current_frame_pose)
"""
from lfd_frames.detection import (  # noqa: F401
    DEFAULT_DISTANCE_THRESHOLD,
    FrameDecision,
    candidate_frames,
    complete_linkage_clusters,
    detect_frames,
    frame_pose,
    shift_goal,
    shift_goal_in_scene,
)
