"""bag_player_node as a separate process: every topic comes back on its name and type, with the
recorded contents, spaced by bag time / rate, and /clock follows the bag's time."""
from __future__ import annotations

import time

import numpy as np
import pytest

pytestmark = pytest.mark.integration
S = 1_000_000_000
N_JS = 8


def _bag(path):
    from lfd_msgs.msg import ObjectPose, ObjectPoseArray
    from sensor_msgs.msg import JointState

    from lfd_data import Demonstration, bags

    raw = []
    for k in range(N_JS):  # joint states every 0.4 s of bag time from 50 s
        js = JointState(name=["a", "b"], position=[float(k), -float(k)])
        js.header.stamp.sec, js.header.stamp.nanosec = 50 + (4 * k) // 10, ((4 * k) % 10) * 100_000_000
        raw.append(("/joint_states", js, 50 * S + k * 400_000_000))
    fa = ObjectPoseArray(objects=[ObjectPose(object_id="cup", marker_id=3)])  # at 50.9 s
    fa.objects[0].pose.pose.position.x = 0.7
    raw.append(("/fiducials", fa, 50 * S + 900_000_000))
    T = 5
    pose = np.tile([0.5, 0.1, 0.2, 0.0, 0.0, 0.0, 1.0], (T, 1))
    demo = Demonstration("played_01", "pick_and_place", np.arange(T) * 0.1, pose, pose, np.zeros(T), np.zeros(T),
                         np.zeros(T, int), ["cup"], pose[:, None, :], start_ns=50 * S)
    bags.write_demonstration_bag(path, demo, raw=sorted(raw, key=lambda r: r[2]))
    return demo


def test_player_replays_topics_in_time_with_clock(ros_node, start_node, tmp_path):
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from lfd_data.conversions import demonstration_from_msg
    from lfd_msgs.msg import Demonstration as DemoMsg
    from lfd_msgs.msg import ObjectPoseArray

    demo = _bag(tmp_path / "bag")
    got = {"js": [], "fid": [], "clock": [], "demo": []}
    ros_node.create_subscription(JointState, "/joint_states", lambda m: got["js"].append((time.monotonic(), m)), 50)
    ros_node.create_subscription(ObjectPoseArray, "/fiducials", got["fid"].append, 50)
    ros_node.create_subscription(Clock, "/clock", got["clock"].append, 500)
    ros_node.create_subscription(DemoMsg, "/lfd/demonstration", got["demo"].append,
                                 QoSProfile(depth=5, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    player = start_node("lfd_sim_bridge", "bag_player_node",
                        parameters={"bag": str(tmp_path / "bag"), "rate": 2.0, "start_delay": 1.0,
                                    "wait_for_subscribers": True})
    deadline = time.monotonic() + 20
    while (not got["demo"] or len(got["js"]) < N_JS) and time.monotonic() < deadline:
        rclpy.spin_once(ros_node, timeout_sec=0.02)
    player.proc.wait(10)
    assert player.proc.returncode == 0, player.output()
    assert [list(m.position) for _, m in got["js"]] == [[float(k), -float(k)] for k in range(N_JS)]
    arrivals = np.array([t for t, _ in got["js"]])
    # 0.4 s of bag time at rate 2 (single arrivals can lag on a loaded machine, e.g. the first
    # ones while discovery settles: the median gap and the span of the later ones are checked)
    assert abs(np.median(np.diff(arrivals)) - 0.2) < 0.05
    assert abs((arrivals[-1] - arrivals[3]) - 0.2 * (N_JS - 4)) < 0.2
    assert got["fid"][0].objects[0].object_id == "cup" and got["fid"][0].objects[0].pose.pose.position.x == 0.7
    back = demonstration_from_msg(got["demo"][0])
    assert back.equals(demo)
    clock = [c.clock.sec * S + c.clock.nanosec for c in got["clock"]]
    assert clock[0] == 50 * S and np.all(np.diff(clock) >= 0) and clock[-1] >= 50 * S + (N_JS - 1) * 400_000_000 - 100_000_000
    assert np.max(np.diff(clock[-30:])) <= 20_000_000  # ticks through the gaps


def test_player_refuses_a_missing_bag(start_node, tmp_path):
    player = start_node("lfd_sim_bridge", "bag_player_node", parameters={"bag": str(tmp_path / "nope")})
    player.proc.wait(20)
    assert player.proc.returncode == 1
    assert "does not exist" in player.output()
