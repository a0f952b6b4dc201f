"""End to end over DDS, with every node a separate process (thesis Algorithms 4-5).

1. ``lfd demo`` (the README's main job) learns pick-and-place from the shipped bags and replays
   it in the 5 novel configurations: all 5 must put the red block on the green one (judged from
   the simulator's ground truth). The test learns with 4 chains x 300 sweeps (about 25 s on an
   idle machine, against about 200 s for the thesis' 10 x 1000 that ``lfd demo`` runs by default):
   it is a test of the whole job over DDS; the thesis-scale figures are ``lfd demo``'s and
   benchmarks/'.
2. On a graph of our own, using that learned model: interactive correction (interrupt -> the
   robot stops -> the rest is recorded as a new demonstration -> relearn from scratch -> the
   same configuration succeeds), cancel of the replay action, and bad input (a model directory
   that does not match, an unreachable configuration, an object missing from view) failing with
   a clear reason while the graph keeps running.
"""
from __future__ import annotations

import json
import os
import pathlib
import shutil
import subprocess
import time

import numpy as np

import pytest

from harness import ROOT, call_service

pytestmark = [pytest.mark.integration, pytest.mark.slow]
NOVEL = ROOT / "lfd_executive" / "lfd_executive" / "data" / "pick_and_place_novel.yaml"


def _own_domain() -> dict:
    """The environment for an `lfd demo` subprocess: a ROS domain of its own, so its graph never
    meets the nodes this module starts on the session's domain."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(110 + int(os.environ["ROS_DOMAIN_ID"]))
    return env


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    t0 = time.monotonic()
    proc = subprocess.run([str(ROOT / ".venv" / "bin" / "lfd"), "demo", "--chains", "4", "--iterations", "300",
                           "--out", str(out)], capture_output=True,
                          text=True, timeout=900, env=_own_domain())
    wall = time.monotonic() - t0
    print(proc.stdout[-3000:], proc.stderr[-3000:], sep="\n")
    report = json.loads((out / "report.json").read_text()) if (out / "report.json").exists() else None
    return out, proc, report, wall


def test_lfd_demo_learns_from_the_bags_and_succeeds_in_5_novel_configurations(demo_run):
    out, proc, report, wall = demo_run
    assert report is not None, proc.stderr[-3000:]
    for key in ("task", "method", "trials", "successes", "trials_total"):
        assert key in report
    assert report["task"] == "pick_and_place" and report["method"] == "fixed-order" and report["trials_total"] == 5
    failed = [(t["configuration"], t["detail"]) for t in report["trials"] if not t["success"]]
    assert report["successes"] == 5, failed
    assert proc.returncode == 0
    md = (out / "report.md").read_text()
    assert "5 / 5 trials succeeded" in md and "| 5 |" in md
    # the segmentation scored against the thesis (issue 11): sharing, Hamming to the teacher's phases,
    # and how each replayed primitive's frame was decided
    scores = report["segmentation_scores"]
    assert 0.0 <= scores["shared_fraction"] <= 1.0 and 0.0 <= scores["hamming_to_teacher"] <= 1.0
    assert [d["demo_id"] for d in scores["per_demo"]] == ["pp_01", "pp_02", "pp_03", "pp_04", "pp_05"]
    assert all(p["frame_decided_by"] in ("cluster", "tie", "none") for t in report["trials"] for p in t["primitives"])
    assert "Hamming distance to the teacher's phases" in md and "from a tie-break" in md
    for fig in ("segmentation.png", "fsa_basic.png", "fsa.png"):
        assert (out / "model" / fig).stat().st_size > 10_000, fig
    assert f"report: {out / 'report.md'}" in proc.stdout
    print(f"lfd demo wall time: {wall:.0f} s")


# -- a graph of our own ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def graph(demo_run, tmp_path_factory, ros_context):
    import rclpy

    from harness import NodeProcess

    out = demo_run[0]
    model = out / "model"
    assert (model / "model.json").exists(), "needs the model learned by lfd demo"
    work = tmp_path_factory.mktemp("graph")
    node = rclpy.create_node("e2e_test")
    procs = [
        NodeProcess("lfd_sim_bridge", "sim_bridge_node", parameters={"scene": "pick_and_place"}),
        NodeProcess("lfd_sim_bridge", "demo_recorder_node", parameters={"bag_dir": str(work / "corrections")}),
        NodeProcess("lfd_executive", "dmp_planner_node"),
        NodeProcess("lfd_executive", "learning_node"),
        NodeProcess("lfd_executive", "executive_node", parameters={"model_dir": str(model), "corrections_dir": str(work / "corrections")}),
        # the stage nodes learning_node composes for the relearn
        NodeProcess("lfd_segmentation", "segmentation_node"),
        NodeProcess("lfd_frames", "frame_detection_node"),
        NodeProcess("lfd_fsa", "fsa_node"),
    ]
    try:
        procs[0].wait_for(node, services=["/lfd/reset_scene"], actions=["/lfd/execute_trajectory"], timeout=90)
        procs[2].wait_for(node, services=["/lfd/plan_dmp"], timeout=60)
        procs[4].wait_for(node, services=["/lfd/replay", "/lfd/interrupt", "/lfd/relearn"], actions=["/lfd/replay"], timeout=60)
        yield node, procs, model, work
    finally:
        for p in procs:
            code = p.stop()
            if code not in (0, -2, None):
                print(f"----- {p.executable} exited {code} -----\n{p.output()[-4000:]}")
        node.destroy_node()


def _reset(node, config: dict) -> None:
    from lfd_msgs.msg import SceneObject
    from lfd_msgs.srv import ResetScene

    from lfd_data.conversions import pose_to_msg
    from lfd_sim_bridge.scene import load_scene

    scene = load_scene("pick_and_place").with_object_poses(config)
    objects = [SceneObject(object_id=o.id, pose=pose_to_msg(o.pose)) for o in scene.objects]
    res = call_service(node, node.create_client(ResetScene, "/lfd/reset_scene"), ResetScene.Request(objects=objects), timeout=60)
    assert res.success, res.message
    return scene


def _judge(node, scene):
    """The trial judged as ``lfd demo`` judges it: the bridge's ground truth (torso frame) in the world."""
    from lfd_executive.demo import GroundTruth, ground_truth_in_world, judge_pick_and_place
    from lfd_sim_bridge.kinematics import Pr2Kinematics

    poses = GroundTruth(node).fresh(node, settle=1.0)
    return judge_pick_and_place(scene, ground_truth_in_world(scene, Pr2Kinematics(), poses))


def _arm_travel(node, duration: float = 1.0) -> float:
    """How far (rad, largest over the arm joints) the arms move during ``duration`` seconds of /joint_states."""
    import rclpy
    from sensor_msgs.msg import JointState

    seen = []
    sub = node.create_subscription(JointState, "/joint_states", lambda m: seen.append(
        [p for n, p in zip(m.name, m.position) if n[:2] in ("l_", "r_") and "gripper" not in n]), 10)
    t0 = time.monotonic()
    while time.monotonic() - t0 < duration:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_subscription(sub)
    assert len(seen) > 5, "no /joint_states"
    q = np.array(seen)
    return float(np.max(np.abs(q - q[0])))


def _replay_async(node, model_dir: str = "", method: str = ""):
    from lfd_msgs.srv import Replay

    client = node.create_client(Replay, "/lfd/replay")
    assert client.wait_for_service(timeout_sec=10)
    return client.call_async(Replay.Request(model_dir=model_dir, method=method, timeout=180.0))


def _wait_progress(node, count: int, timeout: float = 60.0) -> list:
    import rclpy
    from lfd_msgs.msg import Progress

    seen = []
    sub = node.create_subscription(Progress, "/lfd/replay/progress", seen.append, 10)
    t0 = time.monotonic()
    while len(seen) < count and time.monotonic() - t0 < timeout:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_subscription(sub)
    assert len(seen) >= count, f"saw {len(seen)} primitives in {timeout} s"
    return seen


CONFIG = {"red_block": {"position": [0.57, 0.30], "yaw_deg": 12}, "green_block": {"position": [0.69, 0.03]}}


def test_interactive_correction_is_recorded_and_relearned(graph):
    import rclpy
    from lfd_msgs.srv import Interrupt, LearnTask

    from lfd_data.bags import read_demonstration
    from lfd_executive.task_model import TaskModel

    node, procs, model, work = graph
    scene = _reset(node, CONFIG)
    future = _replay_async(node)
    _wait_progress(node, 2)                       # reach and grasp done: interrupt mid-task
    res = call_service(node, node.create_client(Interrupt, "/lfd/interrupt"),
                       Interrupt.Request(reason="test correction", record_correction=True), timeout=10)
    assert res.success and res.correction_bag, res.message
    rclpy.spin_until_future_complete(node, future, timeout_sec=30)
    assert future.done() and not future.result().success
    assert "stopped" in future.result().message or "interrupted" in future.result().message, future.result().message

    bag = pathlib.Path(res.correction_bag)
    deadline = time.monotonic() + 180
    correction = None
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.2)
        try:
            correction = read_demonstration(bag)
            break
        except Exception:
            time.sleep(0.5)
    assert correction is not None, f"no correction bag at {bag}:\n{procs[4].output()[-3000:]}"
    assert correction.is_correction and correction.num_steps > 20
    assert _judge(node, scene)[0], "the teacher's correction should have finished the task"

    before = {p: p.stat().st_mtime for p in (model / "demonstrations").rglob("*") if p.is_file()}
    relearned = work / "relearned"
    res = call_service(node, node.create_client(LearnTask, "/lfd/relearn"),
                       # a short relearn (4 chains x 300 sweeps, as the demo_run fixture's, instead of the
                       # thesis' 10 x 1000): the test is of Algorithm 5's loop (correction appended, relearned
                       # from scratch, the trial succeeds)
                       LearnTask.Request(model_dir=str(relearned), seed=-1, chains=4, iterations=300), timeout=600)
    assert res.success, res.message
    new = TaskModel.load(relearned)
    old = TaskModel.load(model)
    assert len(new.demonstrations) == len(old.demonstrations) + 1
    assert [d.demo_id for d in new.demonstrations][:-1] == [d.demo_id for d in old.demonstrations]
    assert new.demonstrations[-1].is_correction
    assert before == {p: p.stat().st_mtime for p in (model / "demonstrations").rglob("*") if p.is_file()}, "demonstrations were touched"

    scene = _reset(node, CONFIG)
    rclpy.spin_until_future_complete(node, fut := _replay_async(node, str(relearned)), timeout_sec=240)
    assert fut.done() and fut.result().success, fut.result().message
    ok, detail = _judge(node, scene)
    assert ok, detail


def test_cancel_stops_the_robot(graph):
    import rclpy
    from lfd_msgs.action import Replay
    from rclpy.action import ActionClient

    node, procs, model, work = graph
    _reset(node, CONFIG)
    client = ActionClient(node, Replay, "/lfd/replay")
    assert client.wait_for_server(timeout_sec=10)
    feedback = []
    goal_future = client.send_goal_async(Replay.Goal(model_dir=str(model), timeout=120.0), feedback_callback=feedback.append)
    rclpy.spin_until_future_complete(node, goal_future, timeout_sec=10)
    handle = goal_future.result()
    assert handle.accepted
    t0 = time.monotonic()
    while not feedback and time.monotonic() - t0 < 60:
        rclpy.spin_once(node, timeout_sec=0.05)
    assert feedback and feedback[0].feedback.progress.primitive.node, "no per-primitive feedback"
    p = feedback[0].feedback.progress.primitive
    assert p.exemplar and p.coordinate_frame
    time.sleep(0.5)                               # in the middle of the next primitive
    cancel = handle.cancel_goal_async()
    rclpy.spin_until_future_complete(node, cancel, timeout_sec=10)
    result = handle.get_result_async()
    rclpy.spin_until_future_complete(node, result, timeout_sec=30)
    assert result.done() and not result.result().result.success
    time.sleep(0.3)
    # halted: over the next second the arm drifts by less than 0.01 rad (the primitive it was
    # executing moves the joints by tenths of a radian per second)
    assert _arm_travel(node) < 0.01, "the arm keeps moving after cancel"


def test_bad_input_fails_the_trial_with_a_clear_reason_and_the_graph_keeps_running(graph, tmp_path):
    import rclpy

    node, procs, model, work = graph
    broken = tmp_path / "broken_model"
    shutil.copytree(model, broken)
    (broken / "fsa.json").write_text("{not json")
    rclpy.spin_until_future_complete(node, f := _replay_async(node, str(broken)), timeout_sec=30)
    assert not f.result().success and "fsa.json" in f.result().message, f.result().message

    rclpy.spin_until_future_complete(node, f := _replay_async(node, str(tmp_path / "no_such_model")), timeout_sec=30)
    assert not f.result().success and "model.json" in f.result().message, f.result().message

    # in view of the head camera, out of the left arm's reach (Algorithm 4: every goal is shifted
    # by an identified frame, so the first reach aims at the red block)
    _reset(node, {"red_block": {"position": [0.95, 0.0]}, "green_block": {"position": [0.65, 0.05]}})
    rclpy.spin_until_future_complete(node, f := _replay_async(node, str(model), "fixed-order"), timeout_sec=200)
    assert not f.result().success and "unreachable" in f.result().message, f.result().message

    # within reach, out of the head camera's view
    _reset(node, {"red_block": {"position": [0.50, 0.55]}, "green_block": {"position": [0.65, 0.05]}})
    rclpy.spin_until_future_complete(node, f := _replay_async(node, str(model)), timeout_sec=60)
    assert not f.result().success and "missing from view" in f.result().message, f.result().message
    assert all(p.alive() for p in procs), [p.executable for p in procs if not p.alive()]


def test_user_configurations_report_unreachable_ones_as_such(demo_run, tmp_path):
    """`lfd demo --configurations FILE.yaml`: a configuration out of reach is reported, not hidden
    or counted as a success; a reachable one is replayed (with the model lfd demo learned)."""
    out = demo_run[0]
    cfg = tmp_path / "configs.yaml"
    cfg.write_text("scene: pick_and_place\nconfigurations:\n"
                   "  - red_block: {position: [0.95, 0.0]}\n    green_block: {position: [0.65, 0.05]}\n"
                   "  - red_block: {position: [0.61, 0.29], yaw_deg: -5}\n    green_block: {position: [0.67, 0.02], yaw_deg: 8}\n")
    proc = subprocess.run([str(ROOT / ".venv" / "bin" / "lfd"), "demo", "--model", str(out / "model"), "--configurations",
                           str(cfg), "--out", str(tmp_path / "run")], capture_output=True, text=True, timeout=600,
                          env=_own_domain())
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    assert [t["status"] for t in report["trials"]] == ["unreachable", "success"], report["trials"]
    assert "out of the left arm's reach" in report["trials"][0]["detail"]
    assert report["successes"] == 1 and report["trials_total"] == 2 and report["unreachable"] == 1
    assert proc.returncode == 3, "not every trial succeeded: the exit status says so"


def test_lfd_demo_whiteboard_draws_the_x_in_the_three_novel_configurations(tmp_path):
    """`lfd demo --task whiteboard` (thesis Ch. 4.5.3): learned from the shipped whiteboard bags with
    the BP-AR-HMM defaults that every task uses (no setting of its own, issue 11: the X's DMP starts
    mid-motion; it is learned from the sample before its segment and planned with its exemplar's start
    velocity), and replayed with Algorithm 4 in 3 novel configurations: an X in the "robot" box and
    no mark in the others, judged from the simulator's ground truth of the pen."""
    # a short learn (4 chains x 500 sweeps against the thesis' 10 x 1000); `lfd demo --task whiteboard`
    # itself learns with 10 x 1000
    proc = subprocess.run([str(ROOT / ".venv" / "bin" / "lfd"), "demo", "--task", "whiteboard", "--chains", "4",
                           "--iterations", "500", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=900, env=_own_domain())
    print(proc.stdout[-3000:], proc.stderr[-3000:], sep="\n")
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["task"] == "whiteboard" and report["trials_total"] == 3
    assert report["segmentation_settings"] == {}                   # the defaults, as for every task
    failed = [(t["configuration"], t["detail"]) for t in report["trials"] if not t["success"]]
    assert report["successes"] == 3, failed
    for t in report["trials"]:
        assert "an X in the robot box" in t["detail"] and "nothing in the male / female boxes" in t["detail"]
    assert proc.returncode == 0
