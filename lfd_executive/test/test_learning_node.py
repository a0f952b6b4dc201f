"""learning_node as a separate process over DDS, composing the stage nodes (segmentation_node,
frame_detection_node, dmp_planner_node, fsa_node), each its own process:

- the graph path gives the same model files as ``learn_task`` in one process, same seed;
- bad requests answered without the node dying; the action's feedback (relayed from the segment
  goal) and progress topic; busy rejection while a job runs; cancel passed on to segmentation_node;
- 50 demonstrations inline: no message-size or timeout limit hit;
- a clean SIGINT while learning, which cancels the segment goal too;
- a stage node busy (refusing), dying during its work, or missing: a learning error naming the
  stage, no model folder left behind.

One graph of node processes serves the whole module (tests run in file order; the last stops it).
"""
from __future__ import annotations

import json
import pathlib
import time

import pytest

from harness import NodeProcess, call_service, cancel_and_wait, send_goal, spin_until

pytestmark = pytest.mark.integration
BAGS = pathlib.Path(__file__).resolve().parents[2] / "bags" / "pick_and_place"
BAG_PATHS = sorted(str(p) for p in BAGS.iterdir() if p.is_dir())
STAGE_NODES = {   # executable -> (package, what to wait for)
    "segmentation_node": ("lfd_segmentation", dict(actions=["/lfd/segment"])),
    "frame_detection_node": ("lfd_frames", dict(services=["/lfd/detect_frames"])),
    "dmp_planner_node": ("lfd_executive", dict(services=["/lfd/learn_dmp"])),
    "fsa_node": ("lfd_fsa", dict(services=["/lfd/build_fsa"])),
}
MODEL_FILES = ("segmentation.json", "frames.json", "dmps.json", "fsa_basic.json", "fsa.json")


class Graph:
    def __init__(self, node) -> None:
        self.node = node
        self.procs: dict[str, NodeProcess] = {}
        for exe, (pkg, _) in STAGE_NODES.items():   # segmentation: chains in the node's process (no worker start-up)
            self.start(exe, pkg, wait=False, parameters={"jobs": 1} if exe == "segmentation_node" else None)
        self.start_learning_node(wait=False)
        for exe, (_, waits) in STAGE_NODES.items():
            self.procs[exe].wait_for(node, timeout=60, **waits)
        self.procs["learning_node"].wait_for(node, services=["/lfd/learn_task"], actions=["/lfd/learn_task"], timeout=60)
        from lfd_msgs.srv import LearnTask

        self.learn = node.create_client(LearnTask, "/lfd/learn_task")

    def start_learning_node(self, wait: bool = True) -> NodeProcess:
        p = self.start("learning_node", "lfd_executive", wait=False, parameters={"stage_wait_timeout": 30.0, "pictures": False})
        if wait:
            p.wait_for(self.node, services=["/lfd/learn_task"], actions=["/lfd/learn_task"], timeout=60)
        return p

    def start(self, exe: str, pkg: str = "", wait: bool = True, **kwargs) -> NodeProcess:
        pkg = pkg or STAGE_NODES[exe][0]
        if exe == "segmentation_node":
            kwargs.setdefault("parameters", {"jobs": 1})
        self.procs[exe] = NodeProcess(pkg, exe, **kwargs)
        if wait:
            self.procs[exe].wait_for(self.node, timeout=60, **STAGE_NODES[exe][1])
        return self.procs[exe]

    def stop(self, exe: str) -> int:
        return self.procs[exe].stop()


@pytest.fixture(scope="module")
def graph(ros_context):
    import rclpy

    node = rclpy.create_node("lfd_test_learning_graph")
    g = None
    try:
        g = Graph(node)
        yield g
    finally:
        for p in (g.procs.values() if g else []):
            code = p.stop()
            if code not in (0, -2, 130, None):
                print(f"\n----- log of {p.executable} (exit {code}) -----\n{p.output()[-6000:]}")
        node.destroy_node()


def _model_files(root: pathlib.Path) -> dict:
    files = {name: json.loads((root / name).read_text()) for name in MODEL_FILES}
    files["config"] = json.loads((root / "model.json").read_text())["config"]
    # how many processes ran the chains is no part of the result
    del files["config"]["jobs"], files["segmentation.json"]["model"]["config"]["jobs"]
    del files["segmentation.json"]["model"]["wall_time_s"]
    return files


def _differences(a, b, where: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        return [d for k in sorted(set(a) | set(b), key=str) for d in _differences(a.get(k), b.get(k), f"{where}.{k}")]
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _differences(x, y, f"{where}[{i}]")]
    return [] if a == b else [f"{where}: {a!r} != {b!r}"[:300]]


def test_graph_path_gives_the_in_process_model(graph, tmp_path):
    """Same bags, settings and seed: the model the stage nodes build over DDS is, file by file,
    the one ``learn_task`` builds in one process (``lfd learn``)."""
    from lfd_msgs.srv import LearnTask

    from lfd_data.bags import load_demonstrations
    from lfd_segmentation.config import parameter_defaults

    from lfd_executive.learning import LearningConfig, learn_task

    t0 = time.monotonic()
    bags = BAG_PATHS[:3]
    res = call_service(graph.node, graph.learn, LearnTask.Request(bag_paths=bags, model_dir=str(tmp_path / "graph"),
                                                                  chains=2, iterations=5, seed=5), 240)
    t_graph = time.monotonic() - t0
    assert res.success, res.message
    t0 = time.monotonic()
    # jobs=1: both chains in this process (segmentation_node runs them in 2 worker processes)
    config = LearningConfig(chains=2, iterations=5, seed=5, jobs=1, segmentation=parameter_defaults())
    learn_task(load_demonstrations(bags), config).save(tmp_path / "local")     # (no pictures)
    t_local = time.monotonic() - t0
    print(f"2 chains x 5 sweeps, 3 bags: graph {t_graph:.1f} s, in-process {t_local:.1f} s (no pictures)")
    graph_files, local_files = _model_files(tmp_path / "graph"), _model_files(tmp_path / "local")
    for name in (*MODEL_FILES, "config"):
        assert graph_files[name] == local_files[name], (f"{name} differs between the graph and the in-process path: "
                                                        f"{_differences(graph_files[name], local_files[name])[:5]}")
    assert len(graph_files["dmps.json"]["dmps"]) > 5


def test_refusals_feedback_busy_and_cancel(graph, tmp_path):
    import rclpy
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient

    from lfd_msgs.action import LearnTask as LearnTaskAction
    from lfd_msgs.msg import Progress
    from lfd_msgs.srv import LearnTask, SegmentDemonstrations

    node, client = graph.node, graph.learn
    progress = []
    sub = node.create_subscription(Progress, "/lfd/learning/progress", progress.append, 100)

    # 1. bad requests: clear refusals naming the problem, the node lives on
    res = call_service(node, client, LearnTask.Request(bag_paths=BAG_PATHS, seed=-1), 30)
    assert not res.success and "model_dir is empty" in res.message
    res = call_service(node, client, LearnTask.Request(bag_paths=[str(tmp_path / "no_such_bag")],
                                                       model_dir=str(tmp_path / "m"), seed=-1), 30)
    assert not res.success and "no_such_bag" in res.message
    assert graph.procs["learning_node"].alive()

    # 2. action: feedback (relayed from segmentation_node's goal) and progress while it runs;
    #    service and a second goal refused as busy
    ac = ActionClient(node, LearnTaskAction, "/lfd/learn_task")
    assert ac.wait_for_server(timeout_sec=10)
    feedback = []
    goal = LearnTaskAction.Goal(bag_paths=BAG_PATHS, model_dir=str(tmp_path / "model"), chains=1, iterations=100000, seed=0)
    handle = send_goal(node, ac, goal, feedback_callback=lambda f: feedback.append(f.feedback.progress))
    assert handle is not None and handle.accepted
    assert spin_until(node, lambda: any(f.iteration > 0 for f in feedback), 60), [f.message for f in feedback]
    assert all(f.stage == "segment" and 0.0 <= f.fraction <= 0.8 for f in feedback if f.iteration > 0)
    assert spin_until(node, lambda: any(p.task == "learn" and p.iteration > 0 for p in progress), 10)
    busy = call_service(node, client, LearnTask.Request(bag_paths=BAG_PATHS, model_dir=str(tmp_path / "other"), seed=-1), 10)
    assert not busy.success and busy.message == "busy: a learning job is running; try again when it is done"
    assert not send_goal(node, ac, goal).accepted

    # 3. cancel: the goal ends canceled within about a second, no model written, and the cancel
    #    reached segmentation_node (free again: a direct request there is not refused as busy)
    result, seconds = cancel_and_wait(node, handle, 15)
    assert result is not None, "no result after the cancel"
    assert seconds < 3.0
    assert result.status == GoalStatus.STATUS_CANCELED
    assert not result.result.success and "cancel" in result.result.message
    assert not (tmp_path / "model").exists()
    seg = call_service(node, node.create_client(SegmentDemonstrations, "/lfd/segment"),
                       SegmentDemonstrations.Request(bag_paths=BAG_PATHS[:1], chains=1, iterations=2, seed=0), 60)
    assert seg.success, seg.message

    # 4. free again after the cancel: the next request is not refused as busy
    res = call_service(node, client, LearnTask.Request(bag_paths=BAG_PATHS, seed=-1), 30)
    assert not res.success and "model_dir is empty" in res.message
    node.destroy_subscription(sub)


def test_fifty_demonstrations_through_every_stage(graph):
    """50 demonstrations the size of the shipped bags' (synthetic, 160 steps, with their known
    segmentation, and the PR2 joint states of a shipped bag: about 8 MB as messages): every
    stage node takes them in one request (the segment goal, frame detection, the FSA; a DMP
    request per segment, 200, pipelined) without a message-size or time limit. (learning_node
    sends them in the same messages, through the same GraphStages.)"""
    import threading

    import rclpy
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import MultiThreadedExecutor

    from lfd_data.conversions import demonstration_to_msg
    from lfd_fsa.synthetic import synthetic_task
    from lfd_segmentation.config import SegmentationConfig

    from lfd_executive.stage_clients import GraphStages

    import numpy as np

    from lfd_data.bags import load_demonstrations
    from rclpy.serialization import serialize_message

    demos, known = synthetic_task([["L0/leg/40", "L1/leg/40", "L2/torso/40", "L3/table/40"]] * 50, noise=0.002, seed=0)
    pr2 = load_demonstrations(BAG_PATHS[:1])[0]
    for d in demos:
        d.joint_names = list(pr2.joint_names)
        d.joint_positions = np.tile(pr2.joint_positions[0], (d.num_steps, 1))
    size = sum(len(serialize_message(demonstration_to_msg(d))) for d in demos[:5]) * 10
    assert size > 7e6, size
    node = rclpy.create_node("lfd_test_fifty")
    runner = MultiThreadedExecutor(num_threads=2)
    runner.add_node(node)
    spin = threading.Thread(target=runner.spin, daemon=True)
    spin.start()
    try:
        stages = GraphStages(node, callback_group=ReentrantCallbackGroup(), wait_timeout=10.0, call_timeout=120.0)
        stages.check()
        t0 = time.monotonic()
        seg = stages.segment(demos, SegmentationConfig(chains=1, iterations=1, seed=0))
        t1 = time.monotonic()
        assert len(seg.demos) == 50
        framed, decisions = stages.detect_frames(demos, known)
        assert len(decisions) == 200 and {d["coordinate_frame"] for d in decisions} >= {"leg", "table"}
        t2 = time.monotonic()
        by_id = {d.demo_id: d for d in demos}
        trajectories = [(by_id[s.demo_id].times[s.start:s.end + 1] - by_id[s.demo_id].times[s.start],
                         by_id[s.demo_id].ee_pose(s.arm)[s.start:s.end + 1], by_id[s.demo_id].gripper(s.arm)[s.start:s.end + 1])
                        for s in framed.segments()]
        dmps = stages.learn_dmps(trajectories)
        assert len(dmps) == 200
        t3 = time.monotonic()
        basic, split = stages.build_fsa(demos, framed)
        assert sum(len(basic.exemplars_of(n)) for n in basic.nodes) == 200
        t4 = time.monotonic()
        print(f"50 demonstrations: segment goal (1 sweep) {t1 - t0:.1f} s, frames {t2 - t1:.1f} s, "
              f"200 DMPs {t3 - t2:.1f} s, FSA {t4 - t3:.1f} s")
    finally:
        runner.shutdown(timeout_sec=2)
        node.destroy_node()


def test_a_lost_stage_answer_is_asked_for_again(graph):
    """A stage request whose answer never comes (here: a DMP request whose future is never
    completed, as when DDS loses the request or the response) is sent again after
    ``retry_after`` s while dmp_planner_node is there, and the answer to the copy is used; with
    the node gone the error still names the stage (not a wait of ``call_timeout``)."""
    import threading

    import rclpy
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.task import Future

    from lfd_data.bags import load_demonstrations

    from lfd_executive import stage_clients
    from lfd_executive.stage_clients import GraphStages

    d = load_demonstrations(BAG_PATHS[:1])[0]
    trajectory = (d.times[:40] - d.times[0], d.ee_pose(0)[:40], d.gripper(0)[:40])
    node = rclpy.create_node("lfd_test_lost_answer")
    runner = MultiThreadedExecutor(num_threads=2)
    runner.add_node(node)
    threading.Thread(target=runner.spin, daemon=True).start()
    lost = []
    try:
        stages = GraphStages(node, callback_group=ReentrantCallbackGroup(), wait_timeout=10.0, call_timeout=20.0,
                             retry_after=0.5)
        stages.check()
        dmp_call = stages._dmp.call_async

        def lose_the_first(request):          # the first copy's answer never arrives
            if not lost:
                lost.append(request)
                dmp_call(request)              # sent, but its answer goes to a future nobody completes
                return Future()
            return dmp_call(request)

        stages._dmp.call_async = lose_the_first
        t0 = time.monotonic()
        dmps = stages.learn_dmps([trajectory])
        waited = time.monotonic() - t0
        assert len(lost) == 1 and len(dmps) == 1 and dmps[0]["num_bases"] > 0
        assert 0.5 <= waited < 10.0, waited
        # every copy lost: the stage's error after call_timeout, not a hang
        stages._dmp.call_async = lambda request: Future()
        stages.call_timeout = 1.5
        with pytest.raises(stage_clients.StageError, match="DMP learning.*did not answer within 1.5 s .3 copies"):
            stages.learn_dmps([trajectory])
    finally:
        runner.shutdown(timeout_sec=2)
        node.destroy_node()


def test_sigint_while_learning_cancels_the_segment_goal(graph, tmp_path):
    """Ctrl-C while learning: learning_node ends within a few seconds, no traceback, no model, and
    its segment goal on segmentation_node is cancelled (that node is free at once). Then a new
    learning_node for the tests after this one."""
    from rclpy.action import ActionClient

    from lfd_msgs.action import LearnTask as LearnTaskAction
    from lfd_msgs.srv import SegmentDemonstrations

    node = graph.node
    ac = ActionClient(node, LearnTaskAction, "/lfd/learn_task")
    feedback = []
    goal = LearnTaskAction.Goal(bag_paths=BAG_PATHS, model_dir=str(tmp_path / "model"), chains=1, iterations=100000, seed=0)
    handle = send_goal(node, ac, goal, feedback_callback=lambda f: feedback.append(f.feedback.progress))
    assert handle is not None and handle.accepted
    assert spin_until(node, lambda: any(f.iteration > 0 for f in feedback), 60)
    proc = graph.procs["learning_node"]
    t0 = time.monotonic()
    code = proc.stop()
    assert time.monotonic() - t0 < 6.0
    assert code in (0, -2, 130), code
    log = proc.output()
    assert "Traceback" not in log and "[ERROR]" not in log, log
    assert not (tmp_path / "model").exists()
    seg = call_service(node, node.create_client(SegmentDemonstrations, "/lfd/segment"),
                       SegmentDemonstrations.Request(bag_paths=BAG_PATHS[:1], chains=1, iterations=2, seed=0), 60)
    assert seg.success, seg.message      # not "busy": the goal of the stopped learning_node was cancelled
    graph.start_learning_node()


def test_stage_node_busy_dying_or_missing_is_a_learning_error(graph, tmp_path):
    import rclpy
    from rclpy.action import ActionClient

    from lfd_msgs.action import LearnTask as LearnTaskAction
    from lfd_msgs.action import Segment
    from lfd_msgs.srv import LearnTask

    node, client = graph.node, graph.learn

    # 1. segmentation_node refuses (busy with a goal of its own): the error names the stage
    seg = ActionClient(node, Segment, "/lfd/segment")
    other = send_goal(node, seg, Segment.Goal(bag_paths=BAG_PATHS[:1], chains=1, iterations=100000, seed=0))
    assert other is not None and other.accepted
    res = call_service(node, client, LearnTask.Request(bag_paths=BAG_PATHS, model_dir=str(tmp_path / "busy"), seed=0,
                                                       chains=1, iterations=5), 60)
    assert not res.success
    assert res.message.startswith("segmentation stage (segmentation_node, action /lfd/segment): ") and "rejected" in res.message
    assert not (tmp_path / "busy").exists()
    cancel_and_wait(node, other, 10)

    # 2. segmentation_node dies while it works: the job ends with an error naming the stage
    ac = ActionClient(node, LearnTaskAction, "/lfd/learn_task")
    feedback = []
    handle = send_goal(node, ac, LearnTaskAction.Goal(bag_paths=BAG_PATHS, model_dir=str(tmp_path / "died"), chains=1,
                                                      iterations=100000, seed=0),
                       feedback_callback=lambda f: feedback.append(f.feedback.progress))
    assert handle is not None and handle.accepted
    assert spin_until(node, lambda: any(f.iteration > 0 for f in feedback), 60)
    graph.stop("segmentation_node")
    result = handle.get_result_async()
    rclpy.spin_until_future_complete(node, result, timeout_sec=20)
    assert result.done()
    assert not result.result().result.success
    assert result.result().result.message.startswith("segmentation stage (segmentation_node, action /lfd/segment): ")
    assert not (tmp_path / "died").exists()

    # 3. stage nodes missing (segmentation_node is gone, fsa_node too): refused before any work,
    #    naming both (stage_wait_timeout set to 3 s at run time). (Last test of the module: the
    #    stage nodes stay down.)
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=3.0)
    res = call_service(node, node.create_client(SetParameters, "/learning_node/set_parameters"),
                       SetParameters.Request(parameters=[Parameter(name="stage_wait_timeout", value=value)]), 30)
    assert res.results[0].successful
    graph.stop("fsa_node")
    t0 = time.monotonic()
    res = call_service(node, client, LearnTask.Request(bag_paths=BAG_PATHS, model_dir=str(tmp_path / "missing"), seed=0), 30)
    assert not res.success and time.monotonic() - t0 < 10
    assert res.message.startswith("segmentation stage (segmentation_node, action /lfd/segment): not reachable within 3 s "
                                  "(nor the FSA construction stage (fsa_node, service /lfd/build_fsa))"), res.message
    assert not (tmp_path / "missing").exists()
