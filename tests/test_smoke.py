"""Foundation smoke test: a node executable started as its own process (what ``ros2 run`` starts)
answers a service call over DDS, rejects bad input without dying, and stops cleanly on SIGINT."""
from __future__ import annotations

import numpy as np
import pytest

from lfd_data import ARM_LEFT, DemoLabels, Demonstration, Segmentation, segments_from_labels
from lfd_data.conversions import demonstration_to_msg, segmentation_to_msg

pytestmark = pytest.mark.integration


def _demo() -> Demonstration:
    T = 20
    pose = np.tile([0.5, 0.2, 0.1, 0, 0, 0, 1.0], (T, 1))
    pose[:, 0] += np.linspace(0, 0.2, T)
    return Demonstration("smoke", "smoke_task", np.arange(T) * 0.1, pose, pose.copy(), np.zeros(T), np.zeros(T),
                         np.zeros(T, int), ["block"], np.tile([0.7, 0.2, 0.0, 0, 0, 0, 1.0], (T, 1, 1)))


def test_a_node_process_answers_over_dds(ros_node, start_node):
    from lfd_msgs.srv import DetectFrames

    from harness import call_service

    proc = start_node("lfd_frames", "frame_detection_node")
    proc.wait_for(ros_node, services=["/lfd/detect_frames"])
    client = ros_node.create_client(DetectFrames, "/lfd/detect_frames")

    demo = _demo()
    labels = np.repeat([0, 1], 10)
    seg = Segmentation([DemoLabels("smoke", ARM_LEFT, labels, segments_from_labels(labels, "smoke", ARM_LEFT))], 2, -1.0, 7)
    # (a client made just before its first call: resent after 5 s without an answer, see call_service;
    # detect_frames is idempotent)
    res = call_service(ros_node, client, DetectFrames.Request(demonstrations=[demonstration_to_msg(demo)],
                                                              segmentation=segmentation_to_msg(seg)), resend_after=5.0)
    assert res.success, res.message
    # Each motion category is seen once: no cluster can form, so every segment gets 'none' (thesis 4.4.3).
    assert [s.coordinate_frame for d in res.segmentation.demos for s in d.segments] == ["none", "none"]

    other = _demo()
    other.demo_id = "other"
    bad = call_service(ros_node, client, DetectFrames.Request(demonstrations=[demonstration_to_msg(other)],
                                                              segmentation=segmentation_to_msg(seg)))
    assert not bad.success and "smoke" in bad.message, bad.message
    assert proc.alive(), "a bad request must not take the node down"
    assert proc.stop() in (0, -2), proc.output()
