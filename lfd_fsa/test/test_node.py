"""Message conversions and the ``fsa_node`` executable over DDS."""
import numpy as np
import pytest

from lfd_data.conversions import demonstration_to_msg, observation_to_msg, segmentation_to_msg
from lfd_fsa import END, START, build_fsa, semantic_split
from lfd_fsa.conversions import exemplar_from_msg, exemplar_to_msg, fsa_from_msg, fsa_to_msg
from lfd_fsa.synthetic import synthetic_task
from harness import call_service

MAIN = ["L1/leg/10", "L2/leg/8", "L3/leg/6", "L4/torso/9", "L2/table/8", "L3/table/6", "R5/table/12"]


def leg_at(y):
    return {"leg": [0.7, y, 0.7], "table": [0.8, 0.0, 0.7]}


def task():
    specs = [MAIN, MAIN, ["L6/torso/7"] + MAIN, ["L6/torso/8"] + MAIN]
    positions = [leg_at(0.2), leg_at(0.25), leg_at(-0.2), leg_at(-0.25)]
    return synthetic_task(specs, object_positions=positions, seed=11)


def test_message_round_trip():
    demos, seg = task()
    split = semantic_split(build_fsa(demos, seg))
    msg = fsa_to_msg(split, stamp_ns=123)
    assert msg.split and [n.name for n in msg.nodes] == split.node_names
    node = {n.name: n for n in msg.nodes}
    assert node["L2-A"].split_tag == "A" and node["L2-A"].coordinate_frames == ["leg"]
    assert node[START].has_classifier and node[START].successors == ["L1", "L6"]
    assert not node["L1"].has_classifier and len(node["L1"].exemplars) == 4
    assert [(e.from_node, e.to_node, e.count) for e in msg.edges] == [(a, b, c) for (a, b), c in split.edges().items()]
    assert [(s.node, s.criterion) for s in msg.splits] == [("L2", "frame"), ("L3", "frame")]
    assert fsa_from_msg(msg).to_json() == split.to_json()
    ex = split.exemplars_of("L3-B")[0]
    back = exemplar_from_msg(exemplar_to_msg(ex), split.object_ids)
    assert back.segment == ex.segment and back.next_node == "R5" and back.previous_node == "L2-B"
    assert np.allclose(back.final_observation.feature_vector(), ex.final_observation.feature_vector())


@pytest.mark.integration
def test_fsa_node_builds_and_classifies(ros_node, start_node, tmp_path):
    from lfd_msgs.srv import BuildFsa, ClassifyNextNode

    demos, seg = task()
    proc = start_node("lfd_fsa", "fsa_node")
    proc.wait_for(ros_node, services=["/lfd/build_fsa", "/lfd/classify_next_node"])
    build = ros_node.create_client(BuildFsa, "/lfd/build_fsa")
    classify = ros_node.create_client(ClassifyNextNode, "/lfd/classify_next_node")

    # no FSA yet
    req = ClassifyNextNode.Request(current_node=START, observation=observation_to_msg(demos[0].observation(0)))
    res = call_service(ros_node, classify, req, 30)
    assert not res.success and "no FSA yet" in res.message

    # bad input: empty demonstrations; a segmentation that does not match
    res = call_service(ros_node, build, BuildFsa.Request(segmentation=segmentation_to_msg(seg)), 30)
    assert not res.success and "no demonstrations" in res.message
    res = call_service(ros_node, build, BuildFsa.Request(demonstrations=[demonstration_to_msg(demos[0])],
                                                         segmentation=segmentation_to_msg(seg)), 30)
    assert not res.success and "demo_01" in res.message

    out = tmp_path / "fsa.json"
    req = BuildFsa.Request(demonstrations=[demonstration_to_msg(d) for d in demos],
                           segmentation=segmentation_to_msg(seg), output_path=str(out))
    res = call_service(ros_node, build, req, 60)
    assert res.success, res.message
    assert not res.fsa_basic.split and res.fsa.split
    assert [s.node for s in res.fsa.splits] == ["L2", "L3"]
    assert out.is_file() and (tmp_path / "fsa_basic.json").is_file()
    # the node count of its message is the one of the Fsa message (START and END included), as everywhere
    assert f"{len(res.fsa_basic.nodes)} nodes ({len(res.fsa_basic.nodes) - 2} skills, START, END) before" in res.message
    assert f"{len(res.fsa.nodes)} nodes ({len(res.fsa.nodes) - 2} skills, START, END) after" in res.message

    # START: the leg on the right -> L6, with the nearest exemplar
    obs = demos[2].observation(0)
    res = call_service(ros_node, classify, ClassifyNextNode.Request(current_node=START, observation=observation_to_msg(obs),
                                                                    object_ids=list(obs.object_ids)), 30)
    assert res.success, res.message
    assert res.next_node == "L6" and res.exemplar.segment.demo_id == "demo_02"
    assert res.distance == pytest.approx(0.0, abs=1e-9)
    # the basic FSA from the saved file, at the branching L3 node
    split = semantic_split(build_fsa(demos, seg))
    leg_phase_l3 = [e for e in split.exemplars_of("L3-A")][0]
    res = call_service(ros_node, classify, ClassifyNextNode.Request(
        fsa_path=str(tmp_path / "fsa_basic.json"), method="fsa-basic", current_node="L3",
        observation=observation_to_msg(leg_phase_l3.final_observation)), 30)
    assert res.success, res.message
    assert res.next_node == "L4"
    # the last node leads to END
    res = call_service(ros_node, classify, ClassifyNextNode.Request(
        current_node="R5", observation=observation_to_msg(obs)), 30)
    assert res.success and res.next_node == END
    # bad requests: unknown node, unknown method, wrong number of objects
    res = call_service(ros_node, classify, ClassifyNextNode.Request(current_node="R42", observation=observation_to_msg(obs)), 30)
    assert not res.success and "R42" in res.message
    res = call_service(ros_node, classify, ClassifyNextNode.Request(method="magic", observation=observation_to_msg(obs)), 30)
    assert not res.success and "unknown method" in res.message
    res = call_service(ros_node, classify, ClassifyNextNode.Request(observation=observation_to_msg(obs), object_ids=["leg"]), 30)
    assert not res.success and "object" in res.message
    assert proc.alive()


@pytest.mark.integration
def test_fsa_node_loads_fsa_path_at_start(ros_node, start_node, tmp_path):
    from lfd_msgs.srv import ClassifyNextNode

    demos, seg = task()
    split = semantic_split(build_fsa(demos, seg))
    path = tmp_path / "task_fsa.json"
    split.save(path)
    proc = start_node("lfd_fsa", "fsa_node", parameters={"fsa_path": str(path)})
    proc.wait_for(ros_node, services=["/lfd/classify_next_node"])
    classify = ros_node.create_client(ClassifyNextNode, "/lfd/classify_next_node")
    for method, expected in (("fsa-split", "L1"), ("asm", "L1"), ("fixed-order", "L1")):
        res = call_service(ros_node, classify, ClassifyNextNode.Request(
            method=method, current_node=START, observation=observation_to_msg(demos[0].observation(0))), 30)
        assert res.success, res.message
        assert res.next_node == expected and res.exemplar.segment.demo_id == "demo_00"


def test_second_build_while_busy_is_refused(ros_context):
    from lfd_msgs.srv import BuildFsa

    from lfd_fsa.node import FsaServer

    node = FsaServer()
    try:
        node._busy.acquire()
        res = node._on_build(BuildFsa.Request(), BuildFsa.Response())
        assert not res.success and "busy" in res.message
        node._busy.release()
        res = node._on_build(BuildFsa.Request(), BuildFsa.Response())
        assert not res.success and "no demonstrations" in res.message
        assert node._busy.acquire(blocking=False)      # released after the failed build
        node._busy.release()
    finally:
        node.destroy_node()


def test_a_parameter_of_the_wrong_type_is_refused_with_exit_1():
    """`-p alpha:=1` (an integer for a double) ends the node with one line and exit status 1, not a
    traceback (as `ros2 run` / `ros2 launch` users type it)."""
    import os
    import subprocess

    from lfd_executive.processes import find_executable

    proc = subprocess.run([str(find_executable("lfd_fsa", "fsa_node")), "--ros-args", "-p", "alpha:=1"],
                          capture_output=True, text=True, timeout=60, env=dict(os.environ))
    assert proc.returncode == 1, (proc.returncode, proc.stderr[-2000:])
    assert "expecting type 'DOUBLE'" in proc.stderr and "Traceback" not in proc.stderr + proc.stdout
