"""Teacher phases beside a bag (lfd_data.phases): labelling, file round trip, and the shipped bags'
annotations lining up with what the robot recorded."""
import pathlib

import numpy as np
import pytest

from lfd_data import DataError
from lfd_data.phases import REST, TeacherPhases, load_phases, save_phases, skill_of

BAGS = pathlib.Path(__file__).resolve().parents[2] / "bags"


def test_labels_rest_overlap_midpoint_and_skills():
    ph = TeacherPhases("d", "pick_and_place", "left",
                       [("reach", 1.0, 3.0), ("grasp", 2.0, 4.0), ("return_home_1", 4.5, 6.0), ("return_home_2", 6.0, 7.0)])
    t = np.array([0.0, 0.99, 1.0, 2.49, 2.51, 4.2, 4.6, 6.5, 7.0, 7.01])
    assert ph.step_names(t).tolist() == [REST, REST, "reach", "reach", "grasp", "grasp", "return_home_1",
                                         "return_home_2", "return_home_2", REST]
    # a gap between steps belongs to the earlier step; numbered steps are one skill
    assert ph.labels(t).tolist()[6:9] == ["return_home", "return_home", "return_home"]
    assert skill_of("place") == "place" and skill_of("return_home_12") == "return_home"


def test_round_trip_and_errors(tmp_path):
    ph = TeacherPhases("pp_09", "pick_and_place", 1, [("a", 0.1, 1.0), ("b", 0.9, 2.0)], variant="fast",
                       teacher_seed=7, source="test", alignment={"rms_path_error_m": 0.001})
    save_phases(tmp_path, ph)
    back = load_phases(tmp_path)
    assert back.to_dict() == ph.to_dict() and back.arm == 1
    assert load_phases(tmp_path / "nothing") is None
    (tmp_path / "teacher_phases.yaml").write_text("format: something_else\n")
    with pytest.raises(DataError, match="not a teacher-phases file"):
        load_phases(tmp_path)
    with pytest.raises(DataError, match="not in time order"):
        TeacherPhases("d", "t", 0, [("a", 2.0, 3.0), ("b", 1.0, 2.0)])
    with pytest.raises(DataError, match="start"):
        TeacherPhases("d", "t", 0, [("a", 2.0, 1.0)])


@pytest.mark.parametrize("task", ["pick_and_place", "whiteboard", "pick_and_place_b"])
def test_shipped_bags_have_aligned_phases(task):
    """Every shipped bag has its teacher's phases; they span the recording, the regenerated
    timeline matched the recorded tool path (annotate_phases.py), and the gripper closes and
    opens inside the steps that grasp / release (an independent check of the timing)."""
    from lfd_data.bags import read_demonstration

    dirs = sorted(p for p in (BAGS / task).iterdir() if p.is_dir())
    assert len(dirs) >= 5
    for bag in dirs:
        ph = load_phases(bag)
        assert ph is not None, f"{bag} has no teacher_phases.yaml"
        demo = read_demonstration(bag)
        assert ph.demo_id == demo.demo_id and ph.task_name == demo.task_name
        if ph.alignment:    # regenerated (annotate_phases.py); recorded ones come from the bridge itself
            assert ph.alignment["rms_path_error_m"] < 0.005 and ph.alignment["best_shift_s"] == 0.0
        names = ph.step_names(demo.times)
        assert 0 <= ph.phases[0][1] < 1.5 and ph.phases[-1][2] <= demo.times[-1] + 0.2
        assert np.mean(names == REST) < 0.25   # wb_07: 1 s still before, 0.8 s after
        g = demo.gripper(ph.arm)
        closed = g < 0.5 * (g.max() + g.min())
        close_at = int(np.argmax(closed))
        assert closed.any() and names[close_at] == "grasp_lift", (bag.name, names[close_at])
        if task.startswith("pick_and_place"):
            open_at = close_at + int(np.argmax(~closed[close_at:]))
            assert names[open_at] == "place", (bag.name, names[open_at])
