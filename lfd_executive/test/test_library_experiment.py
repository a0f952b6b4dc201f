"""Thesis Exp. 2 (Ch. 4.5.2) on the robot's data (lfd_executive.library_experiment): a skill library
from one pre-segmented pick-and-place demonstration, a new demonstration segmented with it, the
model learned from the two.

The pre-segmentation here is the teacher's own phases of pp_01 (a known answer, test only; the
command takes it from an earlier segmentation)."""
import dataclasses
import pathlib

import numpy as np
import pytest

from lfd_data import DemoLabels, Segmentation, segments_from_labels
from lfd_data.bags import read_demonstration
from lfd_data.phases import load_phases
from lfd_segmentation.config import SegmentationConfig

from lfd_executive.library_experiment import learn_with_library, library_segmentation

BAGS = pathlib.Path(__file__).resolve().parents[2] / "bags" / "pick_and_place"
SKILLS = {"rest": 0, "reach_red": 1, "grasp_lift": 2, "return_home": 3, "place": 4}


def _pre_segmented(demo_id: str):
    demo = read_demonstration(BAGS / demo_id)
    lab = np.array([SKILLS[n] for n in load_phases(BAGS / demo_id).labels(demo.times)])
    return demo, Segmentation([DemoLabels(demo_id, 0, lab, segments_from_labels(lab, demo_id, 0))], len(SKILLS), 0.0, 0)


def _recognised(model, new_id: str) -> tuple[float, dict]:
    """Fraction of the new demonstration's steps labelled with the library's label of the
    teacher's skill there (no matching: the library's ids), and skill -> majority label."""
    new = model.demonstration(new_id)
    truth = np.array([SKILLS[n] for n in load_phases(BAGS / new_id).labels(new.times)])
    labels = next(d.labels for d in model.segmentation.demos if d.demo_id == new_id)
    major = {s: int(np.bincount(labels[truth == k] - labels.min()).argmax() + labels.min())
             for s, k in SKILLS.items() if np.any(truth == k)}
    return float(np.mean(labels == truth)), major


def test_the_librarys_own_demonstration_is_recognised_skill_by_skill(tmp_path):
    """The pre-segmented demonstration shown again as a new one: every segment is a library skill,
    each skill the library's own label; the model from the two has each skill in the frame of
    its cluster; the library round-trips through its file."""
    from lfd_segmentation.library import SkillLibrary

    demo, pre = _pre_segmented("pp_01")
    again = dataclasses.replace(demo, demo_id="pp_01_again")
    cfg = SegmentationConfig(chains=2, iterations=60, seed=0, jobs=1)
    model, report = learn_with_library(demo, pre, [again], cfg)
    assert report["library_categories"] == [0, 1, 2, 3, 4] and report["all_segments_recognised"], report
    labels = next(d.labels for d in model.segmentation.demos if d.demo_id == "pp_01_again")
    assert np.mean(labels == pre.demos[0].labels) >= 0.9
    frames = {(d["demo_id"], d["motion_category"]): d["coordinate_frame"] for d in model.frame_decisions}
    assert frames[("pp_01", SKILLS["grasp_lift"])] == "red_block" and frames[("pp_01", SKILLS["return_home"])] == "torso"
    lib = SkillLibrary.from_labelled([demo], pre, cfg)
    lib.save(str(tmp_path / "lib.json"))
    back = SkillLibrary.load(str(tmp_path / "lib.json")).arm_entry(0)
    np.testing.assert_allclose(back.A, lib.arm_entry(0).A)
    # the pre-segmentation of one demonstration from a segmentation file, and clear errors
    pre.save(str(tmp_path / "seg.json"))
    seg, demo_id = library_segmentation(tmp_path / "seg.json", None)
    assert demo_id == "pp_01" and seg.num_motion_categories == 5
    with pytest.raises(Exception, match="no segmentation of demonstration 'pp_09'"):
        library_segmentation(tmp_path / "seg.json", "pp_09")
    with pytest.raises(Exception, match="is the library's own demonstration"):
        learn_with_library(demo, pre, [demo], cfg)


@pytest.mark.xfail(strict=True, reason="issue 11: with today's BP-AR-HMM the library's skills are not recognised in "
                                       "another configuration (pp_02: 2-29 % of the steps, new categories born); "
                                       "strict: passes -> remove this marker")
def test_a_new_demonstration_in_another_configuration_is_recognised_skill_by_skill():
    demo, pre = _pre_segmented("pp_01")
    new = read_demonstration(BAGS / "pp_02")
    model, report = learn_with_library(demo, pre, [new], SegmentationConfig(chains=2, iterations=100, seed=0, jobs=1))
    agree, major = _recognised(model, "pp_02")
    assert major == {s: k for s, k in SKILLS.items() if s in major} and agree >= 0.8, (agree, major, report)
