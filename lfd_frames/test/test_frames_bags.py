"""Frame detection on the shipped PR2 pick-and-place recordings (bags/pick_and_place).

The recordings carry no segmentation, so the five skills of the thesis' pick and place (Ch. 4.5.1)
are cut at simple, robust events of the recorded data: the reach above the red block ends when the
hand, before the gripper closes, was last 6 cm above its grasp height; grasp/lift ends when it is
6 cm above the grasp again; the return home ends closest to the home pose (the first sample); the
place (same motion category as grasp/lift, as in the thesis) ends 6 cm above the release; then
home. The frames must come out as in the thesis (Figure 4.5): red block, red block, torso, green
block, torso.
"""
from __future__ import annotations

import glob
import pathlib

import numpy as np
import pytest
from frames_synthetic import EXPECTED_FRAMES, segmentation_of
from lfd_data.model import ARM_LEFT, Segment
from lfd_frames import detect_frames

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _complete_bags(task: str) -> list[str]:
    import yaml

    out = []
    for meta in sorted(glob.glob(str(ROOT / "bags" / task / "*" / "metadata.yaml"))):
        info = yaml.safe_load(pathlib.Path(meta).read_text()).get("rosbag2_bagfile_information", {})
        if (info.get("custom_data") or {}).get("lfd.state") == "complete":
            out.append(str(pathlib.Path(meta).parent))
    return out


def _skills(demo) -> list[Segment]:
    g, z, pos = demo.left_gripper, demo.left_pose[:, 2], demo.left_pose[:, :3]
    closing = int(np.argmax(g < 0.08))
    closed = int(np.argmax(g < 0.05))
    opening = closed + int(np.argmax(g[closed:] > 0.06))
    assert 0 < closing < opening < demo.num_steps - 1, demo.demo_id
    reach_end = closing - int(np.argmax(z[:closing][::-1] >= z[closing] + 0.06))
    lift_end = closing + int(np.argmax(z[closing:] >= z[closing] + 0.06))
    home_end = lift_end + int(np.argmin(np.linalg.norm(pos[lift_end:opening] - pos[0], axis=1)))
    place_end = opening + int(np.argmax(z[opening:] >= z[opening] + 0.06))
    ends = [reach_end, lift_end, home_end, place_end, demo.num_steps - 1]
    assert all(a < b for a, b in zip(ends, ends[1:])), (demo.demo_id, ends)
    starts = [0] + [e + 1 for e in ends[:-1]]
    return [Segment(demo.demo_id, ARM_LEFT, a, b, lab) for a, b, lab in zip(starts, ends, [0, 1, 2, 1, 2])]


def test_frames_of_recorded_pick_and_place():
    bags = _complete_bags("pick_and_place")
    if len(bags) < 3:
        pytest.skip(f"needs at least 3 complete pick-and-place recordings under bags/, found {len(bags)}")
    from lfd_data.bags import load_demonstrations

    demos = load_demonstrations(bags)
    seg = segmentation_of(demos, [_skills(d) for d in demos])
    out, decisions = detect_frames(demos, seg)
    for dl in out.demos:
        assert [s.coordinate_frame for s in dl.segments] == EXPECTED_FRAMES, dl.demo_id
    assert not any(d.tie for d in decisions)
