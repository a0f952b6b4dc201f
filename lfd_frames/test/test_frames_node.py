"""Integration tests: frame_detection_node as a separate process over DDS, and ``lfd frames`` on bags."""
from __future__ import annotations

import json

import pytest
from frames_synthetic import EXPECTED_FRAMES, pick_and_place_set
from harness import call_service

SERVICE = "/lfd/detect_frames"


@pytest.mark.integration
def test_detect_frames_service(ros_node, start_node):
    from lfd_data.conversions import demonstration_to_msg, segmentation_from_msg, segmentation_to_msg
    from lfd_msgs.srv import DetectFrames

    proc = start_node("lfd_frames", "frame_detection_node",
                      parameters={"distance_threshold": 0.05, "object_pose_at": "end"})
    proc.wait_for(ros_node, services=[SERVICE])
    client = ros_node.create_client(DetectFrames, SERVICE)
    demos, seg = pick_and_place_set()
    req = DetectFrames.Request(demonstrations=[demonstration_to_msg(d) for d in demos],
                               segmentation=segmentation_to_msg(seg), distance_threshold=0.0)
    res = call_service(ros_node, client, req, timeout=60)
    assert res.success, res.message
    out = segmentation_from_msg(res.segmentation)
    for dl in out.demos:
        got = [s.coordinate_frame for s in dl.segments if s.label != 7]
        assert got == EXPECTED_FRAMES
    assert len(res.decisions) == len(out.segments())
    d0 = res.decisions[0]
    assert list(d0.candidate_frames) == ["red_block", "green_block", "torso"] and list(d0.cluster_sizes) == [5, 0, 0]
    # object_pose_at=end: the place segments tie between the two blocks (the still one wins).
    assert sum(d.tie for d in res.decisions) == 5 and "none=1" in res.message

    # Bad input: a NaN, a zero threshold is replaced by the parameter, an unknown demo; the node keeps serving.
    bad = [demonstration_to_msg(d) for d in demos]
    bad[3].steps[4].object_poses[0].position.x = float("nan")
    res = call_service(ros_node, client, DetectFrames.Request(demonstrations=bad, segmentation=segmentation_to_msg(seg)))
    assert not res.success and "pick_place_03" in res.message
    res = call_service(ros_node, client, DetectFrames.Request(demonstrations=req.demonstrations[:2],
                                                              segmentation=segmentation_to_msg(seg)))
    assert not res.success and "pick_place_02" in res.message
    res = call_service(ros_node, client, DetectFrames.Request(demonstrations=[], segmentation=segmentation_to_msg(seg)))
    assert not res.success and "no demonstrations" in res.message
    res = call_service(ros_node, client, req)
    assert res.success and proc.alive()


def test_lfd_frames_cli(tmp_path, capsys):
    from lfd_data.bags import write_demonstration_bag
    from lfd_data.model import Segmentation
    from lfd_executive.cli import main

    demos, seg = pick_and_place_set()
    bags = [str(write_demonstration_bag(tmp_path / d.demo_id, d)) for d in demos]
    seg_path = tmp_path / "seg.json"
    seg.save(str(seg_path))
    assert main(["frames", *bags, "--segmentation", str(seg_path)]) == 0
    out = Segmentation.load(str(tmp_path / "seg_frames.json"))
    for dl in out.demos:
        assert [s.coordinate_frame for s in dl.segments if s.label != 7] == EXPECTED_FRAMES
    dec = json.loads((tmp_path / "seg_frames_decisions.json").read_text())
    assert dec["format"] == "lfd.frame_decisions" and dec["object_pose_at"] == "start"
    assert len(dec["decisions"]) == 26 and dec["decisions"][0]["cluster_sizes"] == [5, 0, 0]
    text = capsys.readouterr().out
    assert "red_block=5" in text and "26 segments of 5 demonstrations" in text
    # Unreadable segmentation -> clear error, exit code 1.
    (tmp_path / "broken.json").write_text("{not json")
    assert main(["frames", *bags, "--segmentation", str(tmp_path / "broken.json")]) == 1
    assert "not valid JSON" in capsys.readouterr().err
