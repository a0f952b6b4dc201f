"""sim_bridge_node's ``ground_truth_hz``: /fiducials/ground_truth at its own rate (in sim time),
independent of ``fiducial_hz``; by default (0) at the fiducial rate, as before the parameter."""
from __future__ import annotations

import time

import numpy as np
import pytest

pytestmark = pytest.mark.integration
S = 1_000_000_000


def _rates(ros_node, seconds: float) -> dict[str, float]:
    """Messages per second of sim time on /fiducials and /fiducials/ground_truth."""
    import rclpy
    from lfd_msgs.msg import ObjectPoseArray

    got: dict[str, list[int]] = {"/fiducials": [], "/fiducials/ground_truth": []}
    subs = [ros_node.create_subscription(ObjectPoseArray, topic, lambda m, t=topic: got[t].append(
        m.header.stamp.sec * S + m.header.stamp.nanosec), 1000) for topic in got]
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(ros_node, timeout_sec=0.02)
    for s in subs:
        ros_node.destroy_subscription(s)
    out = {}
    for topic, stamps in got.items():
        stamps = np.array(stamps)
        assert len(stamps) >= 5, f"too few messages on {topic}: {len(stamps)}"
        assert np.all(np.diff(stamps) > 0), f"{topic} stamps not increasing"
        out[topic] = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / S)
    return out


@pytest.mark.parametrize("params, fid_hz, gt_hz", [
    ({"fiducial_hz": 4.0, "ground_truth_hz": 20.0}, 4.0, 20.0),
    ({"fiducial_hz": 8.0}, 8.0, 8.0),                       # default: ground truth at the fiducial rate
])
def test_ground_truth_rate_is_its_own_parameter(ros_node, start_node, params, fid_hz, gt_hz):
    bridge = start_node("lfd_sim_bridge", "sim_bridge_node",
                        parameters={"scene": "pick_and_place", "real_time_factor": 1.0, "fiducial_noise": False, **params})
    bridge.wait_for(ros_node, topics=["/fiducials", "/fiducials/ground_truth"])
    rates = _rates(ros_node, 3.0)
    assert rates["/fiducials"] == pytest.approx(fid_hz, rel=0.05), rates
    assert rates["/fiducials/ground_truth"] == pytest.approx(gt_hz, rel=0.05), rates
    assert f"ground truth {gt_hz:g} Hz" in bridge.output()


def test_negative_ground_truth_rate_is_refused(start_node):
    bridge = start_node("lfd_sim_bridge", "sim_bridge_node", parameters={"ground_truth_hz": -1.0})
    bridge.proc.wait(30)
    assert bridge.proc.returncode == 1 and "ground_truth_hz" in bridge.output()
