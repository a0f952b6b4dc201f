"""demo_recorder_node as a separate process over DDS, fed by a synthetic robot from the test:
start/stop services, refusals, the processed demonstration in the bag equals the one re-derived
from the bag's raw topics, and a SIGKILL of the recorder leaves a bag that `lfd bag repair` completes."""
from __future__ import annotations

import os
import pathlib
import signal
import threading
import time

import numpy as np
import pytest

from harness import call_service, spin_until
from lfd_data import bags

pytestmark = pytest.mark.integration
S = 1_000_000_000


class FakeRobot:
    """Publishes PR2 /joint_states at 50 Hz (robot time from 100 s) and /fiducials at 10 Hz."""

    def __init__(self, node, objects=("red_block",)):
        from lfd_msgs.msg import ObjectPoseArray
        from sensor_msgs.msg import JointState
        from std_msgs.msg import UInt8

        from lfd_sim_bridge.recording import GRIPPER_JOINTS, pr2_recorder_kinematics

        kin = pr2_recorder_kinematics()
        self.names = list(kin.arm_joint_names[0]) + list(kin.arm_joint_names[1]) + list(GRIPPER_JOINTS)
        self.js_pub = node.create_publisher(JointState, "/joint_states", 50)
        self.fid_pub = node.create_publisher(ObjectPoseArray, "/fiducials", 10)
        self.arm_pub = node.create_publisher(UInt8, "/lfd/active_arm", 10)
        self.objects = list(objects)
        self.publish_fiducials = False
        self.paused = False
        self.k = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def stamp(self, k):
        return 100 * S + k * 20_000_000

    def q(self, k):
        return [0.1 + 0.004 * k * (j % 4 == 0) for j in range(14)] + [0.08 - 0.0001 * k, 0.03]

    def _run(self):
        from lfd_msgs.msg import ObjectPose, ObjectPoseArray
        from sensor_msgs.msg import JointState

        while not self._stop.is_set():
            if self.paused:
                time.sleep(0.01)
                continue
            t = self.stamp(self.k)
            js = JointState(name=self.names, position=self.q(self.k))
            js.header.stamp.sec, js.header.stamp.nanosec = divmod(t, S)
            if self.publish_fiducials and self.k % 5 == 0:   # sent first: it is in any recording that has js
                fa = ObjectPoseArray()
                fa.header.stamp = js.header.stamp
                fa.header.frame_id = "torso"
                for i, oid in enumerate(self.objects):
                    o = ObjectPose(object_id=oid, marker_id=10 + i)
                    o.pose.header = fa.header
                    o.pose.pose.position.x, o.pose.pose.position.y = 0.6 + 0.0005 * self.k, 0.1 * i
                    o.pose.pose.orientation.w = 1.0
                    fa.objects.append(o)
                self.fid_pub.publish(fa)
            self.js_pub.publish(js)
            self.k += 1
            time.sleep(0.02)

    def switch_arm(self, arm):
        from std_msgs.msg import UInt8

        self.arm_pub.publish(UInt8(data=arm))

    def stop(self):
        self._stop.set()
        self._thread.join()


def _ready(node, *clients):
    """Wait for the services, then let discovery finish both ways: a request sent the moment a
    service appears can lose its reply (the server has not yet matched the client's reader)."""
    for c in clients:
        assert c.wait_for_service(timeout_sec=30), c.srv_name
    spin_until(node, None, 0.7)


def _start_when_seen(node, client, req, seconds=30.0):
    """Start recording once the objects are seen; a request whose reply got lost is sent again
    (then the recorder answers that it is already recording this demonstration)."""
    import rclpy

    end = time.monotonic() + seconds
    while True:
        fut = client.call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=5.0)
        if not fut.done():
            client.remove_pending_request(fut)
            r = None
        else:
            r = fut.result()
            if f"already recording {req.demo_id!r}" in r.message:
                r.success = True
            if r.success:
                return r
        if time.monotonic() > end:
            assert r is not None, f"{client.srv_name} never answered"
            return r
        spin_until(node, None, 0.3)


def test_recorder_services_refusals_and_bag_contents(ros_node, start_node, tmp_path):
    from lfd_msgs.srv import StartRecording, StopRecording
    from rosbags.rosbag2 import Reader

    from lfd_sim_bridge.recording import derive_demonstration

    rec = start_node("lfd_sim_bridge", "demo_recorder_node",
                     parameters={"bag_dir": str(tmp_path), "required_objects": ["red_block", "green_block"]})
    rec.wait_for(ros_node, services=["/lfd/start_recording", "/lfd/stop_recording"])
    start = ros_node.create_client(StartRecording, "/lfd/start_recording")
    stop = ros_node.create_client(StopRecording, "/lfd/stop_recording")
    _ready(ros_node, start, stop)

    r = call_service(ros_node, start, StartRecording.Request(task_name="pick_and_place"), 10)
    assert not r.success and "no /joint_states" in r.message
    r = call_service(ros_node, stop, StopRecording.Request(), 10)
    assert not r.success and "not recording" in r.message

    robot = FakeRobot(ros_node, objects=("red_block",))
    try:
        spin_until(ros_node, None, 0.5)
        robot.publish_fiducials = True
        spin_until(ros_node, None, 0.5)
        r = call_service(ros_node, start, StartRecording.Request(task_name="pick_and_place"), 10)
        assert not r.success and "green_block" in r.message and "red_block" in r.message  # names missing and seen
        req = StartRecording.Request(task_name="pick_and_place", demo_id="pp_test_01", required_objects=["red_block"],
                                     active_arm=1)
        r = call_service(ros_node, start, req, 10)
        assert r.success, r.message
        assert r.bag_path == str(tmp_path / "pp_test_01")
        assert call_service(ros_node, start, req, 10).message.startswith("already recording")
        spin_until(ros_node, None, 1.0)
        robot.switch_arm(0)
        spin_until(ros_node, None, 1.5)
        # mid-recording the bag is already readable
        assert any(t == "/joint_states" for t, _, _ in bags.iter_messages(r.bag_path))
        # only the recording's caller (who holds its token) may stop it; a refused stop leaves it recording
        for token, why in (("", "carries no recording_token"), ("0" * 32, "is not this recording's")):
            other = call_service(ros_node, stop, StopRecording.Request(recording_token=token), 10)
            assert not other.success and why in other.message, other.message
            assert "stop refused: the recorder is recording 'pp_test_01' for another caller" in other.message, other.message
        s = call_service(ros_node, stop, StopRecording.Request(recording_token=r.recording_token), 30)
        # a recording without robot data is refused, naming it; what it has is kept
        short = StartRecording.Request(task_name="pick_and_place", demo_id="pp_short", required_objects=["red_block"])
        robot.paused = True   # no robot time passes between start and stop
        spin_until(ros_node, None, 0.2)
        short_start = call_service(ros_node, start, short, 10)
        assert short_start.success, short_start.message
        import rclpy

        fut = stop.call_async(StopRecording.Request(recording_token=short_start.recording_token))
        spin_until(ros_node, None, 0.3)
        robot.paused = False   # the next joint state, sent after the stop, ends the drain
        rclpy.spin_until_future_complete(ros_node, fut, timeout_sec=30)
        bad = fut.result()
        assert not bad.success and "pp_short" in bad.message and "no joint states" in bad.message, bad.message
        assert (tmp_path / "pp_short" / "metadata.yaml").exists()
    finally:
        robot.stop()
    assert s.success, s.message
    assert s.demo_id == "pp_test_01" and s.bag_path == r.bag_path and s.num_steps >= 5
    d = bags.read_demonstration(s.bag_path)
    assert d.num_steps == s.num_steps and d.task_name == "pick_and_place" and d.object_ids == ["red_block"]
    assert d.marker_ids == [10] and d.rate_hz == 10.0 and d.source_bag == s.bag_path
    assert d.active_arm[0] == 1 and d.active_arm[-1] == 0 and len(d.arm_switches) == 1
    np.testing.assert_allclose(np.diff(d.times), 0.1, atol=1e-9)
    # The processed demonstration is exactly what the raw topics in the bag give.
    again = derive_demonstration(s.bag_path)
    assert again.equals(d), [f for f in vars(d) if not np.array_equal(np.asarray(getattr(d, f), dtype=object), np.asarray(getattr(again, f), dtype=object))]
    with Reader(s.bag_path) as reader:
        topics = {c.topic for c in reader.connections}
    assert topics == {"/joint_states", "/fiducials", "/lfd/active_arm", bags.DEMONSTRATION_TOPIC}
    assert bags.bag_custom_data(s.bag_path)[bags.STATE_KEY] == bags.STATE_COMPLETE
    # never overwritten, ids unique
    r = call_service(ros_node, start, req, 10)
    assert not r.success and "already recorded" in r.message
    r = call_service(ros_node, start, StartRecording.Request(task_name="x", bag_path=s.bag_path, required_objects=["red_block"]), 10)
    assert not r.success and "exists already" in r.message


def test_a_lagging_recorder_records_from_the_start_call_to_the_stop_call(ros_node, start_node, tmp_path):
    """A recorder that falls behind the robot (here: SIGSTOPped, as on a loaded machine) still
    spans exactly the robot time of the start and stop calls, and times an arm switch by the
    joint states sent around it, not by what it happened to have taken from its queues."""
    import rclpy
    from lfd_msgs.srv import StartRecording, StopRecording

    from lfd_sim_bridge.recording import derive_demonstration

    rec = start_node("lfd_sim_bridge", "demo_recorder_node", parameters={"bag_dir": str(tmp_path)})
    rec.wait_for(ros_node, services=["/lfd/start_recording", "/lfd/stop_recording"])
    start = ros_node.create_client(StartRecording, "/lfd/start_recording")
    stop = ros_node.create_client(StopRecording, "/lfd/stop_recording")
    _ready(ros_node, start, stop)
    robot = FakeRobot(ros_node, objects=("red_block",))

    def lagging(call):
        """Run ``call`` while the recorder is stopped 0.6 s behind the robot; the robot's message
        counter just before and just after it, or, for a service call, until it is answered (the
        recorder takes the call in between)."""
        os.killpg(rec.proc.pid, signal.SIGSTOP)
        try:
            time.sleep(0.6)
            k0 = robot.k
            out = call()
            k1 = robot.k
            time.sleep(0.1)
        finally:
            os.killpg(rec.proc.pid, signal.SIGCONT)
        if hasattr(out, "done"):
            rclpy.spin_until_future_complete(ros_node, out, timeout_sec=30)
            assert out.done(), "the recorder did not answer"
            out, k1 = out.result(), robot.k
        return out, k0, k1

    try:
        robot.publish_fiducials = True
        spin_until(ros_node, None, 1.0)
        req = StartRecording.Request(task_name="pick_and_place", demo_id="lagging", required_objects=["red_block"],
                                     active_arm=1)
        r, ks0, ks1 = lagging(lambda: start.call_async(req))
        assert r.success, r.message
        spin_until(ros_node, None, 1.0)
        _, ka0, ka1 = lagging(lambda: robot.switch_arm(0))
        spin_until(ros_node, None, 1.0)
        s, ke0, ke1 = lagging(lambda: stop.call_async(StopRecording.Request(recording_token=r.recording_token)))
    finally:
        robot.stop()
    assert s is not None and s.success, s and s.message
    d = bags.read_demonstration(s.bag_path)
    # start: the latest joint state sent before the recorder took the start call (not the latest
    # it had taken from its queue then, 0.6 s older); end: the same for the stop call
    assert robot.stamp(ks0 - 1) <= d.start_ns <= robot.stamp(ks1), (d.start_ns, robot.stamp(ks0), robot.stamp(ks1))
    end_ns = d.start_ns + int(round(d.times[-1] * 1e9))
    assert robot.stamp(ke0 - 1) - 100_000_000 < end_ns <= robot.stamp(ke1), (end_ns, robot.stamp(ke0), robot.stamp(ke1))
    # the arm switch: at the first step at or after the robot time the button was pressed
    assert d.active_arm[0] == 1 and d.active_arm[-1] == 0 and len(d.arm_switches) == 1
    t_switch = d.start_ns + int(round(d.times[int(np.argmax(d.active_arm == 0))] * 1e9))
    assert robot.stamp(ka0 - 1) <= t_switch < robot.stamp(ka1) + 100_000_000, (t_switch, robot.stamp(ka0), robot.stamp(ka1))
    # joint positions: the robot's own at every step (its joint 0 moves linearly with k)
    k_of_step = (d.start_ns + np.round(d.times * 1e9).astype(np.int64) - 100 * S) / 20_000_000
    j0 = d.joint_names.index(robot.names[0])
    np.testing.assert_allclose(d.joint_positions[:, j0], 0.1 + 0.004 * k_of_step, atol=1e-9)
    # object poses: the latest fiducial (every 5th joint state: x = 0.6 + 0.0005 k) at or before each step
    k_fid = np.floor(k_of_step / 5 + 1e-9) * 5
    np.testing.assert_allclose(d.object_poses[:, 0, 0], 0.6 + 0.0005 * k_fid, atol=1e-9)
    assert derive_demonstration(s.bag_path).equals(d)


def test_sigkill_of_the_recorder_leaves_a_readable_bag(ros_node, start_node, tmp_path):
    from lfd_msgs.srv import StartRecording

    from lfd_sim_bridge import bag_cli

    rec = start_node("lfd_sim_bridge", "demo_recorder_node", parameters={"bag_dir": str(tmp_path)})
    rec.wait_for(ros_node, services=["/lfd/start_recording"])
    start = ros_node.create_client(StartRecording, "/lfd/start_recording")
    _ready(ros_node, start)
    robot = FakeRobot(ros_node, objects=("red_block", "green_block"))
    try:
        robot.publish_fiducials = True
        spin_until(ros_node, None, 0.6)
        r = call_service(ros_node, start, StartRecording.Request(task_name="pick_and_place", demo_id="killed",
                                                                 required_objects=["red_block", "green_block"]), 10)
        assert r.success, r.message
        spin_until(ros_node, None, 2.0)
        os.killpg(rec.proc.pid, signal.SIGKILL)
        rec.proc.wait(5)
        spin_until(ros_node, None, 0.3)
    finally:
        robot.stop()
    msgs = list(bags.iter_messages(r.bag_path))
    assert sum(1 for m in msgs if m[0] == "/joint_states") > 20
    assert bags.bag_custom_data(r.bag_path)[bags.STATE_KEY] == bags.STATE_RECORDING
    assert bag_cli.repair(tmp_path / "killed") == 0
    d = bags.read_demonstration(r.bag_path)
    assert d.demo_id == "killed" and d.object_ids == ["red_block", "green_block"] and d.num_steps > 5


def test_bridge_and_recorder_record_a_teacher_demonstration(ros_node, start_node, tmp_path):
    """The graph as separate processes: reset -> start recording -> run teacher -> stop; the bag
    round-trips, is readable by rosbags and by mcap, and its demonstration is physically right."""
    from lfd_msgs.srv import ResetScene, RunTeacher, StartRecording, StopRecording
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.rosbag2 import Reader

    from lfd_sim_bridge.recording import derive_demonstration

    bridge = start_node("lfd_sim_bridge", "sim_bridge_node",
                        parameters={"scene": "pick_and_place", "real_time_factor": 3.0, "fiducial_noise": False, "seed": 3})
    rec = start_node("lfd_sim_bridge", "demo_recorder_node", parameters={"bag_dir": str(tmp_path)})
    bridge.wait_for(ros_node, services=["/lfd/run_teacher", "/lfd/reset_scene"])
    rec.wait_for(ros_node, services=["/lfd/start_recording", "/lfd/stop_recording"])
    reset = ros_node.create_client(ResetScene, "/lfd/reset_scene")
    teach = ros_node.create_client(RunTeacher, "/lfd/run_teacher")
    start = ros_node.create_client(StartRecording, "/lfd/start_recording")
    stop = ros_node.create_client(StopRecording, "/lfd/stop_recording")
    _ready(ros_node, reset, teach, start, stop)
    from lfd_data.conversions import pose_from_msg
    from lfd_msgs.msg import ObjectPoseArray
    from rclpy.qos import QoSProfile

    truth = []   # (stamp ns, {object: pose}) of the bridge's ground truth, to check every step against
    ros_node.create_subscription(ObjectPoseArray, "/fiducials/ground_truth", lambda m: truth.append(
        (m.header.stamp.sec * S + m.header.stamp.nanosec, {o.object_id: pose_from_msg(o.pose.pose) for o in m.objects})),
        QoSProfile(depth=10000))
    assert call_service(ros_node, reset, ResetScene.Request(), 20).success
    deadline = time.monotonic() + 10
    while not truth and time.monotonic() < deadline:   # this subscription is matched before the start
        spin_until(ros_node, None, 0.1)
    req = StartRecording.Request(task_name="pick_and_place", demo_id="sim_demo_01",
                                 required_objects=["red_block", "green_block"], active_arm=0)
    r = _start_when_seen(ros_node, start, req)
    assert r.success, r.message
    import hashlib
    import json

    import rclpy
    from rclpy.qos import DurabilityPolicy
    from std_msgs.msg import String

    # only this caller, holding the recording's token, may run the teacher under the recording;
    # the latched status shows the token's digest, never the token
    status = []
    ros_node.create_subscription(String, "/lfd/recorder/status", lambda m: status.append(json.loads(m.data)),
                                 QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    assert spin_until(ros_node, lambda: status and status[-1]["state"] == "recording", 10), status
    assert len(r.recording_token) == 32 and r.recording_token not in json.dumps(status[-1])
    assert status[-1]["token_sha256"] == hashlib.sha256(r.recording_token.encode()).hexdigest()
    spin_until(ros_node, None, 1.0)   # the bridge's own subscription has it too
    for token, why in (("", "carries no recording_token"), ("0" * 32, "is not this recording's")):
        other = call_service(ros_node, teach, RunTeacher.Request(task_name="pick_and_place", recording_token=token), 20)
        assert not other.success and "recording 'sim_demo_01' for another caller" in other.message, other.message
        assert why in other.message, other.message
    fut = teach.call_async(RunTeacher.Request(task_name="pick_and_place", variant="fast", seed=5,
                                              recording_token=r.recording_token))
    spin_until(ros_node, None, 0.5)
    busy = call_service(ros_node, teach, RunTeacher.Request(task_name="pick_and_place", recording_token=r.recording_token), 20)
    assert not busy.success and "busy with teacher" in busy.message              # one teacher at a time
    rclpy.spin_until_future_complete(ros_node, fut, timeout_sec=120)
    t = fut.result()
    assert t is not None and t.success, t and t.message
    s = call_service(ros_node, stop, StopRecording.Request(recording_token=r.recording_token), 60)
    assert s.success, s.message
    spin_until(ros_node, None, 0.5)   # the ground truth sent before the stop, still queued here
    bad = call_service(ros_node, teach, RunTeacher.Request(task_name="unknown_task"), 20)
    assert not bad.success and "unknown task" in bad.message

    d = bags.read_demonstration(s.bag_path)
    assert d.equals(derive_demonstration(s.bag_path))          # bag round trip, exact
    assert d.demo_id == "sim_demo_01" and d.object_ids == ["red_block", "green_block"] and d.marker_ids == [1, 2]
    import re

    taught = float(re.search(r"([0-9.]+) s sim time", t.message).group(1))
    # nothing of the teacher's motion is cut off (the end may run on while the stop call travels)
    assert taught - 0.1 <= d.duration < taught + 8.0
    assert np.all(d.active_arm == 0) and not d.arm_switches
    # every step's object poses are the latest observation at or before it (ground-truth
    # fiducials: exactly the sim's poses), from the start of the recording to its end
    t_truth = np.array([t for t, _ in truth])
    assert np.all(np.diff(t_truth) > 0) and np.max(np.diff(t_truth)) < 0.25 * S
    steps = d.start_ns + np.round(d.times * 1e9).astype(np.int64)
    assert t_truth[0] <= steps[0] and steps[-1] <= t_truth[-1] + 0.25 * S
    for k, t in enumerate(steps):
        seen = truth[int(np.searchsorted(t_truth, t, side="right")) - 1][1]
        for i, oid in enumerate(d.object_ids):
            np.testing.assert_allclose(d.object_poses[k, i], seen[oid], atol=1e-9, err_msg=f"{oid} at step {k}")
    red0, green0 = d.object_poses[0, 0], d.object_poses[0, 1]
    red1 = d.object_poses[-1, 0]
    assert np.hypot(*(red1[:2] - green0[:2])) < 0.03 and red1[2] > green0[2] + 0.03   # stacked on the green block
    grasp = int(np.argmax(d.left_gripper < 0.06))                                     # first closing step
    assert grasp > 0 and np.linalg.norm(d.left_pose[grasp, :3] - red0[:3]) < 0.04     # FK puts the hand at the block
    np.testing.assert_allclose(np.linalg.norm(d.left_pose[:, 3:], axis=1), 1.0, atol=1e-9)
    with Reader(s.bag_path) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts[bags.DEMONSTRATION_TOPIC] == 1 and counts["/joint_states"] >= 45 * d.duration
    assert counts["/fiducials"] >= 4.5 * d.duration
    with open(pathlib.Path(s.bag_path) / "sim_demo_01.mcap", "rb") as f:
        decoded = [m for m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=[bags.DEMONSTRATION_TOPIC])]
    assert len(decoded) == 1 and decoded[0].decoded_message.demo_id == "sim_demo_01"
    assert len(decoded[0].decoded_message.steps) == d.num_steps


def test_lfd_record_makes_one_bag_per_demonstration_and_never_overwrites(tmp_path):
    """`lfd record` (the command that regenerates bags/) brings the graph up and drives it."""
    import subprocess

    root = pathlib.Path(__file__).resolve().parents[2]
    cfg = tmp_path / "configs.yaml"
    cfg.write_text("scene: whiteboard\nconfigurations:\n"
                   "  - whiteboard: {position: [0.70, -0.04], yaw_deg: 6}\n    marker_holder: {position: [0.55, 0.29]}\n")
    cmd = [str(root / ".venv" / "bin" / "lfd"), "record", "--task", "whiteboard", "--configurations", str(cfg),
           "--out", str(tmp_path / "out"), "--variant", "over_head", "--seed", "4", "--ground-truth-fiducials",
           "--real-time-factor", "3", "--domain-id", os.environ["ROS_DOMAIN_ID"]]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "wb_01: configuration 1, variant over_head, seed 4" in p.stdout
    d = bags.read_demonstration(tmp_path / "out" / "wb_01")
    assert d.demo_id == "wb_01" and d.task_name == "whiteboard"
    assert d.object_ids == ["marker_holder", "checkbox_robot", "checkbox_male", "checkbox_female"]
    # the holder was seen where the configuration put it (in the torso frame)
    from lfd_sim_bridge.scene import load_scene
    from lfd_sim_bridge.sim import Pr2Sim

    with Pr2Sim(load_scene("whiteboard").with_object_poses({"whiteboard": {"position": [0.70, -0.04], "yaw_deg": 6},
                                                             "marker_holder": {"position": [0.55, 0.29]}})) as sim:
        truth = sim.object_poses()
    np.testing.assert_allclose(d.object_poses[0, 0, :3], truth["marker_holder"][:3], atol=0.01)
    np.testing.assert_allclose(d.object_poses[0, 1, :3], truth["checkbox_robot"][:3], atol=0.01)
    assert d.left_pose[-1, 2] > d.left_pose[0, 2] + 0.3          # over_head: the hand ends up high
    # the teacher's own steps beside the bag (scoring only), in the demonstration's time: the
    # gripper closes in the grasp, the hand rises over the head in the last step
    from lfd_data.phases import load_phases

    ph = load_phases(tmp_path / "out" / "wb_01")
    assert [n for n, _, _ in ph.phases] == ["reach_marker", "grasp_lift", "over_head"] and ph.teacher_seed == 4
    closed = d.left_gripper < 0.5 * (d.left_gripper.max() + d.left_gripper.min())
    assert ph.step_names(d.times)[int(np.argmax(closed))] == "grasp_lift"
    _, t0, t1 = ph.phases[-1]
    assert np.interp(t1, d.times, d.left_pose[:, 2]) > np.interp(t0, d.times, d.left_pose[:, 2]) + 0.2
    assert abs(np.interp(t1, d.times, d.left_pose[:, 2]) - d.left_pose[-1, 2]) < 0.01
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert again.returncode == 2 and "exist already" in again.stderr


def test_lfd_record_correction_continues_the_task_from_the_current_state(ros_node, start_node, tmp_path):
    """An interrupted teacher demonstration, then `lfd record --attach --correction`: the new bag
    is a correction that starts from where the robot stopped and completes the task."""
    import subprocess

    import rclpy
    from std_srvs.srv import Trigger

    from lfd_msgs.srv import RunTeacher

    root = pathlib.Path(__file__).resolve().parents[2]
    bridge = start_node("lfd_sim_bridge", "sim_bridge_node",
                        parameters={"scene": "pick_and_place", "real_time_factor": 3.0, "fiducial_noise": False})
    rec = start_node("lfd_sim_bridge", "demo_recorder_node", parameters={"bag_dir": str(tmp_path)})
    bridge.wait_for(ros_node, services=["/lfd/run_teacher", "/lfd/stop"])
    rec.wait_for(ros_node, services=["/lfd/start_recording"])
    teach = ros_node.create_client(RunTeacher, "/lfd/run_teacher")
    halt = ros_node.create_client(Trigger, "/lfd/stop")
    _ready(ros_node, teach, halt)
    fut = teach.call_async(RunTeacher.Request(task_name="pick_and_place", variant="fast", seed=1))
    spin_until(ros_node, None, 1.5)   # <= 4.5 s of the ~9 s demonstration: before the place (grasped or not yet)
    call_service(ros_node, halt, Trigger.Request(), 10)
    rclpy.spin_until_future_complete(ros_node, fut, timeout_sec=20)
    assert not fut.result().success
    cmd = [str(root / ".venv" / "bin" / "lfd"), "record", "--task", "pick_and_place", "--attach", "--correction",
           "--out", str(tmp_path / "corr"), "--prefix", "pp_corr", "--domain-id", os.environ["ROS_DOMAIN_ID"]]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, p.stdout + p.stderr
    d = bags.read_demonstration(tmp_path / "corr" / "pp_corr_01")
    assert d.is_correction and d.demo_id == "pp_corr_01"
    red1, green1 = d.object_poses[-1, 0], d.object_poses[-1, 1]
    assert np.hypot(*(red1[:2] - green1[:2])) < 0.03 and red1[2] > green1[2] + 0.03   # task completed
    red0 = d.object_poses[0, 0]
    assert np.hypot(*(red0[:2] - green1[:2])) > 0.05                                   # not placed at the start


def test_a_robot_that_goes_silent_interrupts_the_recording_and_says_so(ros_node, start_node, tmp_path):
    """The robot driver dies mid-recording (its joint states stop): the recorder says so at once on
    /lfd/recorder/status (within its joint_state_timeout), keeps what it recorded, marks the bag
    interrupted, /lfd/stop_recording answers success=False with the reason, and `lfd bag check`
    fails the bag. (Before: a required object the bridge saw but rejected is named as such.)"""
    import json

    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String

    from lfd_msgs.srv import StartRecording, StopRecording

    from lfd_sim_bridge import bag_cli

    rec = start_node("lfd_sim_bridge", "demo_recorder_node", parameters={"bag_dir": str(tmp_path), "joint_state_timeout": 2.0})
    rec.wait_for(ros_node, services=["/lfd/start_recording"])
    status = []
    ros_node.create_subscription(String, "/lfd/recorder/status", lambda m: status.append(json.loads(m.data)),
                                 QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    start = ros_node.create_client(StartRecording, "/lfd/start_recording")
    stop = ros_node.create_client(StopRecording, "/lfd/stop_recording")
    _ready(ros_node, start, stop)
    from lfd_msgs.msg import ObjectPose, ObjectPoseArray

    rejected_pub = ros_node.create_publisher(ObjectPoseArray, "/fiducials/rejected", 10)
    robot = FakeRobot(ros_node)
    try:
        spin_until(ros_node, None, 0.5)
        # an object seen but dropped by the bridge: the refusal says so, with its error
        rejected_pub.publish(ObjectPoseArray(objects=[ObjectPose(object_id="green_block", marker_id=11, reprojection_error=0.36)]))
        spin_until(ros_node, None, 0.3)
        r = call_service(ros_node, start, StartRecording.Request(task_name="pick_and_place", demo_id="unseen",
                                                                 required_objects=["green_block"]), 10)
        assert not r.success and "green_block: detected but rejected by the bridge, reprojection error 0.36 px" in r.message, r.message
        r = call_service(ros_node, start, StartRecording.Request(task_name="pick_and_place", demo_id="silent"), 10)
        assert r.success, r.message
        assert spin_until(ros_node, lambda: status and status[-1].get("state") == "recording", 5)
        spin_until(ros_node, None, 1.5)
        assert "fault" not in status[-1], status[-1]
        robot.paused = True                      # the driver dies: no more joint states, and its publisher goes
        spin_until(ros_node, None, 0.2)
        ros_node.destroy_publisher(robot.js_pub)
        assert spin_until(ros_node, lambda: status and "fault" in status[-1], 15), status
        assert "and no publisher of them left: the robot driver" in status[-1]["fault"] and status[-1]["demo_id"] == "silent"
        res = call_service(ros_node, stop, StopRecording.Request(recording_token=r.recording_token), 30)
    finally:
        robot.stop()
    assert not res.success and "recording 'silent' interrupted: no /joint_states for" in res.message, res.message
    assert bags.bag_custom_data(r.bag_path)[bags.INTERRUPTED_KEY].startswith("no /joint_states")
    assert sum(1 for m in bags.iter_messages(r.bag_path) if m[0] == "/joint_states") > 5   # what was recorded is kept
    assert bag_cli.check([pathlib.Path(r.bag_path)]) == 1
    assert spin_until(ros_node, lambda: status[-1] == {"state": "idle"}, 5)
    assert rec.alive()


def test_a_bag_that_cannot_be_written_stops_the_recording_at_once(ros_node, tmp_path):
    """A full disk, made real with a file-size limit on the recorder process (writes past 8 KiB
    fail with EFBIG, as ENOSPC would): the recorder stops writing at the first failure, says so at
    once on /lfd/recorder/status and in one log line (not one per message), keeps what it wrote,
    and answers /lfd/stop_recording with success=False and the reason; it stays alive."""
    import json
    import subprocess

    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String

    from lfd_executive.processes import find_executable
    from lfd_msgs.srv import StartRecording, StopRecording

    exe = find_executable("lfd_sim_bridge", "demo_recorder_node")
    log = tmp_path / "recorder.log"
    with open(log, "w") as out:   # SIGXFSZ ignored: a write past the limit fails instead of killing
        proc = subprocess.Popen(["bash", "-c", f'trap "" XFSZ; ulimit -f 8; exec "{exe}" --ros-args -p bag_dir:={tmp_path / "bags"}'],
                                stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    status = []
    ros_node.create_subscription(String, "/lfd/recorder/status", lambda m: status.append(json.loads(m.data)),
                                 QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    start = ros_node.create_client(StartRecording, "/lfd/start_recording")
    stop = ros_node.create_client(StopRecording, "/lfd/stop_recording")
    robot = FakeRobot(ros_node)
    try:
        _ready(ros_node, start, stop)
        spin_until(ros_node, None, 0.5)
        r = call_service(ros_node, start, StartRecording.Request(task_name="pick_and_place", demo_id="full"), 10)
        assert r.success, r.message
        assert spin_until(ros_node, lambda: status and "fault" in status[-1], 30), status
        assert "File too large" in status[-1]["fault"] and status[-1]["demo_id"] == "full"
        spin_until(ros_node, None, 1.0)            # the robot goes on sending: nothing more is tried
        res = call_service(ros_node, stop, StopRecording.Request(recording_token=r.recording_token), 30)
        assert not res.success and "recording 'full' interrupted: cannot write" in res.message, res.message
        assert proc.poll() is None
    finally:
        robot.stop()
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(15)
    assert log.read_text().count("interrupted: cannot write") <= 2, log.read_text()[-3000:]
    msgs, _ = bags.scan_mcap(pathlib.Path(r.bag_path) / "full.mcap")
    assert sum(1 for m in msgs if m[0] == "/joint_states") > 10   # what fit on the disk is kept, readable


OWNER = """
import sys, rclpy
from std_msgs.msg import String
from rclpy.qos import DurabilityPolicy, QoSProfile
rclpy.init()
node = rclpy.create_node("killed_owner")
node.create_publisher(String, sys.argv[1], QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
print("ready", flush=True)
while True:
    rclpy.spin_once(node, timeout_sec=0.1)
"""
# Fast DDS forgets a participant that stopped announcing itself after its lease (20 s by default);
# the owner process of the test announces a 1 s lease, so its SIGKILL is seen within seconds
SHORT_LEASE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="short_lease" is_default_profile="true"><rtps><builtin><discovery_config>
    <leaseDuration><sec>1</sec></leaseDuration><leaseAnnouncement><nanosec>250000000</nanosec></leaseAnnouncement>
  </discovery_config></builtin></rtps></participant>
</profiles>
"""


def test_a_recording_whose_owner_left_the_graph_is_closed_marked_interrupted(ros_node, start_node, tmp_path):
    """The recording's owner holds a publisher on its owner topic; when its process is SIGKILLed
    (its node leaves the graph once its DDS lease runs out) the recorder closes the bag itself
    after owner_timeout, complete with its demonstration, marked interrupted (`lfd bag check`
    fails it), and is idle again. A recording whose owner never showed itself is closed by an
    operator with /lfd/recorder/close_orphaned, which is refused while an owner is in the graph."""
    import json
    import subprocess
    import sys

    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from lfd_data.checks import recording_owner_topic, token_digest
    from lfd_msgs.srv import StartRecording, StopRecording

    from lfd_sim_bridge import bag_cli

    rec = start_node("lfd_sim_bridge", "demo_recorder_node", parameters={"bag_dir": str(tmp_path), "owner_timeout": 1.0})
    rec.wait_for(ros_node, services=["/lfd/start_recording", "/lfd/recorder/close_orphaned"])
    status = []
    ros_node.create_subscription(String, "/lfd/recorder/status", lambda m: status.append(json.loads(m.data)),
                                 QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    start = ros_node.create_client(StartRecording, "/lfd/start_recording")
    stop = ros_node.create_client(StopRecording, "/lfd/stop_recording")
    close = ros_node.create_client(Trigger, "/lfd/recorder/close_orphaned")
    _ready(ros_node, start, stop, close)
    me = "/killed_owner"
    (tmp_path / "lease.xml").write_text(SHORT_LEASE)
    robot = FakeRobot(ros_node)
    owner = None
    try:
        spin_until(ros_node, None, 0.5)
        r = call_service(ros_node, start, StartRecording.Request(task_name="pick_and_place", demo_id="orphan"), 10)
        assert r.success, r.message
        owner = subprocess.Popen([sys.executable, "-c", OWNER, recording_owner_topic(token_digest(r.recording_token))],
                                 stdout=subprocess.PIPE, text=True, env=dict(os.environ, FASTRTPS_DEFAULT_PROFILES_FILE=str(
                                     tmp_path / "lease.xml")))
        assert owner.stdout.readline().strip() == "ready"
        assert spin_until(ros_node, lambda: status and status[-1].get("owner") == me, 15), status[-1:]
        res = call_service(ros_node, close, Trigger.Request(), 10)   # the owner is there: not an orphan
        assert not res.success and f"'orphan' is not orphaned: its owner {me} is in the graph" in res.message, res.message
        spin_until(ros_node, None, 1.0)
        assert status[-1].get("state") == "recording" and "closing" not in status[-1]
        owner.kill()                               # the owner dies: SIGKILL
        owner.wait()
        assert spin_until(ros_node, lambda: status and status[-1] == {"state": "idle"}, 60), status[-3:]
        assert any(f"its owner ({me}) left the graph" in x.get("closing", "") for x in status), status
        res = call_service(ros_node, stop, StopRecording.Request(recording_token=r.recording_token), 10)
        assert not res.success and res.message == "not recording", res.message   # (closed already)

        # an owner that never showed itself: only an operator closes it
        r2 = call_service(ros_node, start, StartRecording.Request(task_name="pick_and_place", demo_id="silent_owner"), 10)
        assert r2.success, r2.message
        spin_until(ros_node, None, 2.0)
        assert status[-1].get("state") == "recording" and "owner" not in status[-1]   # (not closed by itself)
        res = call_service(ros_node, close, Trigger.Request(), 30)
        assert res.success and "marked interrupted: closed by an operator" in res.message, res.message
        assert spin_until(ros_node, lambda: status[-1] == {"state": "idle"}, 10)
    finally:
        robot.stop()
        if owner is not None and owner.poll() is None:
            owner.kill()
            owner.wait()
    for bag, why in ((r.bag_path, f"its owner ({me}) left the graph without stopping it"),
                     (r2.bag_path, "closed by an operator (/lfd/recorder/close_orphaned): its owner never showed itself")):
        custom = bags.bag_custom_data(bag)
        assert custom[bags.STATE_KEY] == bags.STATE_COMPLETE and custom[bags.INTERRUPTED_KEY].startswith(why), custom
        d = bags.read_demonstration(bag)       # complete: no `lfd bag repair` needed
        n_js = sum(1 for m in bags.iter_messages(bag) if m[0] == "/joint_states")
        assert d.num_steps >= 10 and n_js > 50, (d.num_steps, n_js)   # what was recorded is kept
        assert bag_cli.check([pathlib.Path(bag)]) == 1
    assert rec.alive()
