"""Unit tests of coordinate frame detection (thesis Ch. 4.4.3) on synthetic data with known frames."""
from __future__ import annotations

import numpy as np
import pytest
from frames_synthetic import (
    EXPECTED_FRAMES,
    pick_and_place_set,
    segmentation_of,
    static_demo,
    yaw_quat,
)
from lfd_data.geometry import pose_relative, quat_angle
from lfd_data.model import ARM_LEFT, ARM_RIGHT, DataError, Observation
from lfd_frames import (
    FrameDecision,
    candidate_frames,
    complete_linkage_clusters,
    detect_frames,
    shift_goal,
    shift_goal_in_scene,
)

IDQ = np.array([0.0, 0.0, 0.0, 1.0])


def _obj(p) -> np.ndarray:
    return np.concatenate([np.asarray(p, float), IDQ])


def figure_4_2_set():
    """Seven segments of one motion category, objects A, B, C (and the torso): thesis Figure 4.2.

    In frame A the end points of segments 0-4 form a cluster of five; in frame B segments 0
    and 1 form a cluster of two (the candidate rejected as noise: both its points belong to the
    larger cluster in A); in frame C segments 5 and 6 form a cluster of two; everything else is
    scattered (pairwise far more than the threshold apart).
    """
    rng = np.random.default_rng(42)
    centre = {"A": np.array([0.0, 0.0, 0.1]), "B": np.array([0.05, 0.1, 0.0]), "C": np.array([-0.1, 0.0, 0.2])}
    members = {"A": {0, 1, 2, 3, 4}, "B": {0, 1}, "C": {5, 6}}
    demos, segs = [], []
    for i in range(7):
        ee_end = np.array([0.5, 0.0, 0.0]) + 0.4 * np.array([np.cos(i), np.sin(i), 0.1 * i])  # scattered in torso
        objects = {}
        for f, (name) in enumerate("ABC"):
            if i in members[name]:
                p = centre[name] + rng.uniform(-0.01, 0.01, 3)
            else:  # far from every other point in this frame
                p = np.array([1.0 + 0.3 * i, 2.0 * f, -1.0 + 0.25 * i])
            objects[name] = _obj(ee_end - p)  # identity orientation: point in frame = ee_end - origin
        d, s = static_demo(f"fig42_{i}", ee_end, objects, label=3)
        demos.append(d)
        segs.append([s])
    return demos, segmentation_of(demos, segs)


def test_figure_4_2_rejected_candidate_cluster():
    demos, seg = figure_4_2_set()
    out, decisions = detect_frames(demos, seg, distance_threshold=0.05)
    frames = [d.coordinate_frame for d in decisions]
    assert frames == ["A"] * 5 + ["C"] * 2
    assert decisions[0].candidate_frames == ["A", "B", "C", "torso"]
    # Segments 0 and 1 sit in the B cluster of two, yet no segment is assigned to B.
    assert decisions[0].cluster_sizes == [5, 2, 0, 0]
    assert decisions[1].cluster_sizes == [5, 2, 0, 0]
    assert decisions[2].cluster_sizes == [5, 0, 0, 0]
    assert decisions[5].cluster_sizes == [0, 0, 2, 0]
    assert "B" not in frames
    assert not any(d.tie for d in decisions)
    assert "largest cluster" in decisions[0].reason and "only frame" in decisions[2].reason
    assert [s.coordinate_frame for s in out.segments()] == frames
    assert all(s.coordinate_frame == "" for s in seg.segments())  # input untouched


@pytest.mark.parametrize("mode", ["end", "start"])
def test_pick_and_place_frames(mode):
    demos, seg = pick_and_place_set()
    out, decisions = detect_frames(demos, seg, object_pose_at=mode)
    for d in demos:
        dl = out.for_demo(d.demo_id, ARM_LEFT)
        got = [s.coordinate_frame for s in dl.segments if s.label != 7]
        assert got == EXPECTED_FRAMES, (d.demo_id, got)
    # The extra segment of demonstration 1, seen once, gets 'none'.
    extra = [x for x in decisions if x.motion_category == 7]
    assert len(extra) == 1 and extra[0].coordinate_frame == "none" and extra[0].demo_id == "pick_place_01"
    assert max(extra[0].cluster_sizes) == 0 and "only segment" in extra[0].reason
    # Home segments: the torso cluster holds all ten home end points.
    home = [x for x in decisions if x.motion_category == 2]
    assert all(x.cluster_sizes[x.candidate_frames.index("torso")] == 10 for x in home)


def test_pick_and_place_carried_block_tie_is_reported():
    """With object poses at the segment's end the red block sits on the green one after placing:
    both frames hold a cluster of five place end points; the tie goes to the still frame."""
    demos, seg = pick_and_place_set()
    _, decisions = detect_frames(demos, seg, object_pose_at="end")
    place = [x for x in decisions if x.motion_category == 1 and x.coordinate_frame == "green_block"]
    assert len(place) == 5
    for x in place:
        assert x.tie and x.cluster_sizes[:2] == [5, 5]
        assert "moved least" in x.reason and "red_block moved" in x.reason


def test_tie_between_still_frames_uses_candidate_order():
    """P and Q share their origin below the end point, Q turned by a yaw that differs between
    demonstrations: not one rigid body (their relative orientation changes), equally still,
    equally near: a tie, broken by candidate order."""
    demos, segs = [], []
    for i in range(3):
        ee = np.array([0.5 + 0.2 * i, 0.1 * i, 0.0])
        q = np.concatenate([ee - [0, 0, 0.1], yaw_quat(0.6 * i)])
        d, s = static_demo(f"tie_{i}", ee, {"P": _obj(ee - [0, 0, 0.1]), "Q": q})
        demos.append(d)
        segs.append([s])
    _, dec = detect_frames(demos, segmentation_of(demos, segs))
    assert [x.coordinate_frame for x in dec] == ["P"] * 3
    assert all(x.tie and "candidate order" in x.reason for x in dec)


def _board_set(moves: float, yaw_step: float = 0.0, noise: float = 0.0):
    """Three checkboxes on one board (fixed offsets on it), the board moved by ``moves`` m and
    turned by ``yaw_step`` rad between demonstrations; the segment ends at box_here."""
    from lfd_data.geometry import pose_compose

    rng = np.random.default_rng(5)
    demos, segs = [], []
    for i in range(3):
        board = np.concatenate([[0.5 + moves * i, moves * 0.5 * i, 0.0], yaw_quat(yaw_step * i)])
        boxes = {name: pose_compose(board, _obj(off)) for name, off in
                 (("box_far", [0.2, 0, 0]), ("box_here", [0, 0, 0]), ("box_mid", [0.1, 0, 0]))}
        boxes = {k: v + np.concatenate([rng.normal(0, noise, 3), [0, 0, 0, 0]]) for k, v in boxes.items()}
        d, s = static_demo(f"board_{i}", boxes["box_here"][:3] + [0, 0, 0.02], boxes)
        demos.append(d)
        segs.append([s])
    return demos, segmentation_of(demos, segs)


def test_parts_of_one_rigid_body_hold_one_cluster_named_by_the_nearest_part():
    """Parts of one rigid body (three checkboxes on a board the demonstrations move and turn)
    hold the same cluster: decided by the cluster, not a tie; the nearest part names it."""
    from lfd_frames.detection import rigid_bodies

    demos, seg = _board_set(moves=0.2, yaw_step=0.4, noise=0.002)
    assert rigid_bodies(demos, candidate_frames(demos), 0.05) == {b: frozenset({"box_far", "box_here", "box_mid"})
                                                                  for b in ("box_far", "box_here", "box_mid")}
    _, dec = detect_frames(demos, seg)
    assert [x.coordinate_frame for x in dec] == ["box_here"] * 3
    assert all(not x.tie and x.decided_by == "cluster" for x in dec)
    assert all("parts of one rigid body" in x.reason and "nearest" in x.reason for x in dec)


def test_a_body_the_demonstrations_never_moved_gives_no_evidence_and_stays_a_tie():
    """The same board, never moved between demonstrations: its parts' constant relative pose is
    no evidence (two objects that stood still would look the same), so the tie is reported."""
    from lfd_frames.detection import rigid_bodies

    demos, seg = _board_set(moves=0.0, noise=0.002)
    assert rigid_bodies(demos, candidate_frames(demos), 0.05) == {}
    _, dec = detect_frames(demos, seg)
    assert [x.coordinate_frame for x in dec] == ["box_here"] * 3
    assert all(x.tie and x.decided_by == "tie" and "nearest" in x.reason for x in dec)


def test_parts_that_slide_on_the_body_are_not_rigid():
    """One checkbox that moves on the board by 3 cm in one demonstration is not part of the body."""
    from lfd_frames.detection import rigid_bodies

    demos, _ = _board_set(moves=0.2)
    d = demos[1]
    j = d.object_ids.index("box_far")
    d.object_poses[:, j, 0] += 0.03
    bodies = rigid_bodies(demos, candidate_frames(demos), 0.05)
    assert bodies == {b: frozenset({"box_here", "box_mid"}) for b in ("box_here", "box_mid")}


def test_segments_decided_per_arm():
    demos, segs = [], []
    for i in range(4):
        arm = ARM_LEFT if i < 2 else ARM_RIGHT
        ee = np.array([0.4 + 0.3 * i, 0.2 * i, 0.0])
        near = "P" if arm == ARM_LEFT else "Q"
        objs = {"P": _obj([5.0 * i, 0, 0]), "Q": _obj([0, 5.0 * i, 1])}
        objs[near] = _obj(ee - [0, 0, 0.1])
        d, s = static_demo(f"arm_{i}", ee, objs, label=1, arm=arm)
        demos.append(d)
        segs.append([s])
    _, dec = detect_frames(demos, segmentation_of(demos, segs))
    assert [x.coordinate_frame for x in dec] == ["P", "P", "Q", "Q"]
    assert [x.arm for x in dec] == [ARM_LEFT, ARM_LEFT, ARM_RIGHT, ARM_RIGHT]


def test_object_missing_from_some_demonstrations():
    demos, segs = [], []
    for i in range(4):
        ee = np.array([0.4 + 0.3 * i, 0.2 * i, 0.0])
        objs = {"P": _obj(ee - [0, 0, 0.1])}
        if i < 2:
            objs["Q"] = _obj(ee - [0.1, 0.1, 0.1])  # only two demonstrations saw Q
        d, s = static_demo(f"miss_{i}", ee, objs)
        demos.append(d)
        segs.append([s])
    _, dec = detect_frames(demos, segmentation_of(demos, segs))
    assert dec[0].candidate_frames == ["P", "Q", "torso"]
    assert [x.coordinate_frame for x in dec] == ["P"] * 4
    assert [x.cluster_sizes for x in dec] == [[4, 2, 0], [4, 2, 0], [4, 0, 0], [4, 0, 0]]


def test_complete_linkage_does_not_chain():
    pts = np.array([[0.04 * i, 0, 0] for i in range(6)])
    labels = complete_linkage_clusters(pts, 0.05)
    for lab in set(labels):
        grp = pts[labels == lab]
        assert np.max(np.linalg.norm(grp[:, None] - grp[None], axis=-1)) <= 0.05
    assert len(set(labels)) == 3  # pairs, never one chain of six


def test_gripper_and_world_candidates():
    demos, seg = pick_and_place_set()
    assert candidate_frames(demos) == ["red_block", "green_block", "torso"]
    assert candidate_frames(demos, True, True) == ["red_block", "green_block", "torso", "gripper", "world"]
    _, dec = detect_frames(demos, seg, include_gripper=True, include_world=True)
    assert all(len(x.cluster_sizes) == 5 for x in dec)
    home = [x for x in dec if x.motion_category == 2]
    assert all(x.coordinate_frame == "torso" and x.tie for x in home)  # world == torso here; torso comes first


def test_bad_input_is_a_data_error():
    demos, seg = pick_and_place_set()
    with pytest.raises(DataError, match="distance_threshold"):
        detect_frames(demos, seg, distance_threshold=0.0)
    demos[2].object_poses[5, 0, 1] = np.nan
    with pytest.raises(DataError, match="pick_place_02"):
        detect_frames(demos, seg)
    demos, seg = pick_and_place_set()
    with pytest.raises(DataError, match="pick_place_04"):
        detect_frames(demos[:4], seg)


def test_shift_goal_keeps_6dof_offset():
    goal = np.concatenate([[0.6, 0.1, 0.15], yaw_quat(0.3)])
    demo_frame = np.concatenate([[0.55, 0.05, 0.0], yaw_quat(-0.4)])
    current = np.concatenate([[0.7, -0.2, 0.02], yaw_quat(1.1)])
    shifted = shift_goal(goal, "red_block", demo_frame, current)
    a, b = pose_relative(demo_frame, goal), pose_relative(current, shifted)
    assert np.allclose(a[:3], b[:3], atol=1e-12) and quat_angle(a[3:], b[3:]) < 1e-9
    assert abs(np.linalg.norm(shifted[3:]) - 1) < 1e-12
    assert np.allclose(shift_goal(goal, "torso", demo_frame, current), goal)
    assert np.allclose(shift_goal(goal, "none"), goal)
    with pytest.raises(DataError, match="frame 'red_block' needs both its pose in the demonstration and its current pose"):
        shift_goal(goal, "red_block", demo_frame, None)
    with pytest.raises(DataError, match="NaN"):
        shift_goal(goal, "red_block", demo_frame, np.full(7, np.nan))


def test_shift_goal_in_scene_unknown_object():
    demos, _ = pick_and_place_set()
    obs = demos[0].observation(10)
    goal = demos[0].left_pose[20]
    other = Observation(obs.left_pose, obs.right_pose, 0.08, 0.08, ["blue_block"], np.array([_obj([0.5, 0, 0])]))
    with pytest.raises(DataError, match="red_block"):
        shift_goal_in_scene(goal, "red_block", obs, other, ARM_LEFT)
    moved = demos[1].observation(0)
    g2 = shift_goal_in_scene(goal, "red_block", obs, moved, ARM_LEFT)
    assert np.allclose(pose_relative(moved.object_pose("red_block"), g2)[:3],
                       pose_relative(obs.object_pose("red_block"), goal)[:3])


def test_frame_decision_fields_mirror_message():
    from lfd_msgs.msg import FrameDecision as FrameDecisionMsg

    assert set(FrameDecision.__dataclass_fields__) == set(FrameDecisionMsg.get_fields_and_field_types())
