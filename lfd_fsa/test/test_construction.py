"""FSA construction (thesis Ch. 5.3.2) on synthetic segment sequences with known answers."""
import numpy as np
import pytest

from lfd_data.model import ARM_LEFT, ARM_RIGHT, DataError, DemoLabels, Segment, Segmentation
from lfd_fsa import END, START, build_fsa, node_name
from lfd_fsa.synthetic import synthetic_task


def test_node_names_follow_the_thesis_figure():
    assert node_name(ARM_LEFT, 3) == "L3"
    assert node_name(ARM_RIGHT, 12, "AB") == "R12-AB"


def test_nodes_exemplars_and_transitions():
    demos, seg = synthetic_task([["L1/leg/5", "L2/leg/4", "R7/table/6"],
                                 ["L1/leg/6", "R7/table/5", "L2/torso/3"]], seed=3)
    fsa = build_fsa(demos, seg)
    assert fsa.node_names == [START, "L1", "L2", "R7", END]
    assert not fsa.is_split and fsa.splits == []
    assert fsa.edges() == {(START, "L1"): 2, ("L1", "L2"): 1, ("L1", "R7"): 1, ("L2", "R7"): 1,
                           ("L2", END): 1, ("R7", "L2"): 1, ("R7", END): 1}
    names, T = fsa.transition_matrix()
    expected = np.zeros((5, 5), int)
    for a, b in [(START, "L1"), ("L1", "L2"), ("L1", "R7"), ("L2", "R7"), ("L2", END), ("R7", "L2"), ("R7", END)]:
        expected[names.index(a), names.index(b)] = 1
    assert np.array_equal(T, expected)
    assert fsa.successors("L1") == ["L2", "R7"] and fsa.parents("L2") == ["L1", "R7"]
    # every exemplar: previous/next node, frame, length, first and final observation
    ex = fsa.exemplars_of("L2")
    assert [(e.demo_id, e.previous_node, e.next_node, e.coordinate_frame, e.length) for e in ex] == [
        ("demo_00", "L1", "R7", "leg", 4), ("demo_01", "R7", END, "torso", 3)]
    d1 = demos[1]
    e = ex[1]
    assert (e.start, e.end, e.arm, e.motion_category) == (11, 13, ARM_LEFT, 2)
    assert np.array_equal(e.first_observation.left_pose, d1.left_pose[11])
    assert np.array_equal(e.final_observation.left_pose, d1.left_pose[13])
    assert np.array_equal(e.final_observation.object_poses, d1.object_poses[13])
    assert fsa.coordinate_frames("L2") == ["leg", "torso"]
    assert [n for _, n in fsa.start_examples()] == ["L1", "L1"]


def test_arms_are_interleaved_by_start_index():
    # Left arm: one segment over steps 0-9; right arm: 3-5 and 10-12 (hand-made segmentation).
    demos, _ = synthetic_task([["L1/torso/13"]], seed=1)
    T = demos[0].num_steps
    left = np.full(T, -1)
    left[0:10] = 1
    right = np.full(T, -1)
    right[3:6] = 4
    right[10:13] = 5
    seg = Segmentation([DemoLabels("demo_00", ARM_LEFT, left, [Segment("demo_00", ARM_LEFT, 0, 9, 1, "torso")]),
                        DemoLabels("demo_00", ARM_RIGHT, right, [Segment("demo_00", ARM_RIGHT, 3, 5, 4, "torso"),
                                                                  Segment("demo_00", ARM_RIGHT, 10, 12, 5, "torso")])],
                       3, 0.0, 0)
    fsa = build_fsa(demos, seg)
    assert list(fsa.edges()) == [(START, "L1"), ("L1", "R4"), ("R4", "R5"), ("R5", END)]


def test_same_motion_category_on_two_arms_gives_two_nodes():
    demos, seg = synthetic_task([["L3/torso/4", "R3/torso/4"]], seed=0)
    fsa = build_fsa(demos, seg)
    assert fsa.node_names == [START, "L3", "R3", END]


def test_bad_input_gets_a_clear_error():
    demos, seg = synthetic_task([["L1/leg/5", "L2/leg/4"], ["L1/leg/5", "L2/leg/4"]], seed=0)
    with pytest.raises(DataError, match="no demonstrations"):
        build_fsa([], seg)
    with pytest.raises(DataError, match="segmentation is empty"):
        build_fsa(demos, Segmentation([], 0, 0.0, 0))
    # a segmentation that names a demonstration that is not given
    with pytest.raises(DataError, match="demo_01"):
        build_fsa(demos[:1], seg)
    # a demonstration without segments
    only_first = Segmentation([d for d in seg.demos if d.demo_id == "demo_00"], 2, 0.0, 0)
    with pytest.raises(DataError, match="demo_01.*no segments"):
        build_fsa(demos, only_first)
    # labels that do not fit the demonstration's length
    short = synthetic_task([["L1/leg/5", "L2/leg/3"], ["L1/leg/5", "L2/leg/4"]], seed=0)[0]
    with pytest.raises(DataError, match="demo_00.*labels for 8 steps"):
        build_fsa(short, seg)
    # NaN in a demonstration
    bad = synthetic_task([["L1/leg/5", "L2/leg/4"], ["L1/leg/5", "L2/leg/4"]], seed=0)[0]
    bad[1].left_pose[2, 0] = np.nan
    with pytest.raises(DataError, match="demo_01.*NaN"):
        build_fsa(bad, seg)
    # overlapping segments of one arm
    d0 = seg.demos[0]
    overlapping = Segmentation([DemoLabels("demo_00", ARM_LEFT, d0.labels, [Segment("demo_00", ARM_LEFT, 0, 5, 1, "leg"),
                                                                             Segment("demo_00", ARM_LEFT, 4, 8, 2, "leg")])],
                               2, 0.0, 0)
    with pytest.raises(DataError, match="overlap"):
        build_fsa(demos[:1], overlapping)


def test_exemplars_compare_by_the_steps_they_are():
    import dataclasses

    demos, seg = synthetic_task([["L1/leg/5", "L2/leg/4"]], seed=3)
    a = build_fsa(demos, seg).exemplars[0]
    b = build_fsa(demos, seg).exemplars[0]
    assert a is not b and a == b and hash(a) == hash(b) and len({a, b}) == 1
    assert a.key == ("demo_00", ARM_LEFT, 0, 4)
    assert a != dataclasses.replace(a, next_node="R9")
