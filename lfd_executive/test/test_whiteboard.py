"""The whiteboard survey (thesis Ch. 4.5.3): the judge on synthetic pen traces with known answers,
and learning + replay in-process on the PyBullet PR2 in novel configurations, judged by it.

As in test_replay_offline.py the segmentation is the teacher's own step boundaries (known answer;
the BP-AR-HMM path runs in ``lfd demo --task whiteboard``): reach the pen and draw the X share one
motion category (as the thesis found), the over-head lift has its own.
"""
from __future__ import annotations

import numpy as np
import pytest

from sim_helpers import sim_world

from lfd_data.geometry import pose_compose

from lfd_executive.offline import SimRobot
from lfd_executive.replay import joint_plan
from lfd_executive.whiteboard import BoardGeometry, judge_whiteboard, pen_tip, tip_trace

# ---- synthetic traces --------------------------------------------------------------------------
PEN_L = 0.15
BOARD_HALF = np.array([0.18, 0.25, 0.006])
BOX_HALF = np.array([0.015, 0.015, 0.001])
GEOM = BoardGeometry(PEN_L, BOARD_HALF, {"robot": BOX_HALF, "male": BOX_HALF, "female": BOX_HALF})
BOX_XY = {"robot": (-0.10, 0.04), "male": (0.0, 0.04), "female": (0.10, 0.04)}   # in the board frame


def _yaw_pose(xyz, yaw):
    return np.array([*xyz, 0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])


def _frame(yaw=0.35):
    """An arbitrary common frame (like the torso frame) in which all poses are given."""
    return _yaw_pose([0.5, -0.2, -0.3], yaw)


def _trace(tips_board, dt=0.1, frame=None, board_yaw=0.2):
    """Samples [(t, poses)] for a pen whose tip goes through ``tips_board`` (board frame, z = height
    above the board's top face), the pen upright; everything expressed in ``frame``."""
    frame = _frame() if frame is None else frame
    board = pose_compose(frame, _yaw_pose([0.7, 0.0, 0.75], board_yaw))
    boxes = {b: pose_compose(board, _yaw_pose([x, y, BOARD_HALF[2] + BOX_HALF[2]], 0.0)) for b, (x, y) in BOX_XY.items()}
    out = []
    for k, tip in enumerate(tips_board):
        tip_pose = pose_compose(board, np.array([tip[0], tip[1], BOARD_HALF[2] + tip[2], 0, 0, 0, 1.0]))
        pen = pose_compose(tip_pose, np.array([0, 0, PEN_L / 2, 0, 0, 0, 1.0]))
        out.append((k * dt, {"marker": pen, "whiteboard": board, **{f"checkbox_{b}": p for b, p in boxes.items()}}))
    return out


def _stroke(box, a, b, n=6, over_box=True, z=None):
    """n tip points from a to b (offsets from the box centre, m), touching (2 mm above the surface)."""
    cx, cy = BOX_XY[box]
    z = (2 * BOX_HALF[2] + 0.002) if z is None else z
    return [(cx + a[0] + s * (b[0] - a[0]), cy + a[1] + s * (b[1] - a[1]), z) for s in np.linspace(0, 1, n)]


def _hover(box, at, height=0.025):
    cx, cy = BOX_XY[box]
    return [(cx + at[0], cy + at[1], height)]


def _x(box, h=0.012, centre=(0.0, 0.0), n=6):
    c = np.asarray(centre)
    s1 = _stroke(box, c + (h, h), c + (-h, -h), n)
    s2 = _stroke(box, c + (h, -h), c + (-h, h), n)
    return (_hover(box, c + (h, h)) + s1 + _hover(box, c + (-h, -h)) + _hover(box, c + (h, -h)) + s2
            + _hover(box, c + (-h, h)))


def test_pen_tip_is_the_bottom_of_the_cylinder_along_its_axis():
    upright = np.array([0.1, 0.2, 0.3, 0, 0, 0, 1.0])
    np.testing.assert_allclose(pen_tip(upright, 0.15), [0.1, 0.2, 0.225])
    tilted = np.array([0.0, 0.0, 0.0, np.sin(np.pi / 4), 0, 0, np.cos(np.pi / 4)])   # 90 deg about x: the pen's z axis -> -y
    np.testing.assert_allclose(pen_tip(tilted, 0.2), [0.0, 0.1, 0.0], atol=1e-12)


def test_geometry_from_the_whiteboard_scene():
    from lfd_sim_bridge.scene import load_scene

    g = BoardGeometry.from_scene(load_scene("whiteboard"))
    assert g.pen_length == pytest.approx(0.15)
    assert set(g.boxes) == {"robot", "male", "female"}
    np.testing.assert_allclose(g.boxes["robot"], [0.015, 0.015, 0.001])
    np.testing.assert_allclose(g.board_half, [0.18, 0.25, 0.006])


def test_an_x_in_the_robot_box_succeeds_in_any_common_frame():
    for frame in (_frame(0.0), _frame(1.2)):
        ok, detail = judge_whiteboard(GEOM, _trace(_x("robot"), frame=frame))
        assert ok, detail
        assert "an X in the robot box" in detail and "nothing in the male / female boxes" in detail
    tr = tip_trace(_trace(_x("robot")), GEOM)
    assert len(tr.strokes) == 2 and [len(s) for s in tr.strokes] == [6, 6]
    np.testing.assert_allclose(tr.height[tr.contact], 0.002, atol=1e-9)     # over the box: its top face


def test_an_x_in_the_male_box_fails_and_says_where():
    ok, detail = judge_whiteboard(GEOM, _trace(_x("male")))
    assert not ok
    assert "no X in the robot box" in detail and "12 contact sample(s) in the male box" in detail


def test_an_x_in_the_robot_box_and_a_mark_in_the_female_box_fails():
    dot = _stroke("female", (0.0, 0.0), (0.002, 0.0), n=2)
    ok, detail = judge_whiteboard(GEOM, _trace(_x("robot") + dot))
    assert not ok and "an X in the robot box" in detail and "2 contact sample(s) in the female box" in detail


def test_a_single_stroke_is_not_an_x():
    h = 0.012
    ok, detail = judge_whiteboard(GEOM, _trace(_hover("robot", (h, h)) + _stroke("robot", (h, h), (-h, -h)) + _hover("robot", (-h, -h))))
    assert not ok and "1 stroke(s) on the board" in detail and "1 stroke(s) qualify" in detail


def test_two_parallel_strokes_are_not_an_x():
    h = 0.012
    pts = (_stroke("robot", (h, h), (-h, -h + 0.004)) + _hover("robot", (0, 0))
           + _stroke("robot", (h, h - 0.008), (-h, -h - 0.004)))
    ok, detail = judge_whiteboard(GEOM, _trace(pts))
    assert not ok and "2 stroke(s) qualify" in detail


def test_no_contact_fails():
    pts = [(x, 0.04, 0.02) for x in np.linspace(-0.12, -0.08, 10)]   # 2 cm above the board = 1.8 cm above the 2 mm box
    ok, detail = judge_whiteboard(GEOM, _trace(pts))
    assert not ok and "no contact" in detail and "1.8 cm" in detail
    # a tip below the board's surface level but beside the board (the pen in its holder) is no contact
    ok, detail = judge_whiteboard(GEOM, _trace([(-0.25, 0.30, -0.006)] * 5))
    assert not ok and "never over the board" in detail


def test_strokes_partly_outside_the_box():
    # the X's centre on the box's edge: half of each stroke outside the printed square -> not in the box
    ok, detail = judge_whiteboard(GEOM, _trace(_x("robot", centre=(0.015, 0.0))))
    assert not ok and "no X in the robot box" in detail
    # overrunning the square by 3 mm at the corners still reads as an X in the box (margin 4 mm)
    ok, detail = judge_whiteboard(GEOM, _trace(_x("robot", h=0.018)))
    assert ok, detail
    # an X whose strokes cross outside the box (shifted 2 cm to the side) fails
    ok, detail = judge_whiteboard(GEOM, _trace(_x("robot", centre=(0.0, 0.02))))
    assert not ok


def test_a_trace_without_the_pen_fails_with_a_reason():
    ok, detail = judge_whiteboard(GEOM, [(0.0, {"whiteboard": np.array([0, 0, 0, 0, 0, 0, 1.0])})])
    assert not ok and "no sample has both the pen and the board" in detail


# ---- learning and replay in-process --------------------------------------------------------------
STEP_LABELS = {"reach_marker": 0, "grasp_lift": 1, "draw_x": 0, "over_head": 2}
DEMO_CONFIGS = [   # the shipped demonstrations' configurations (bags/whiteboard/configurations.yaml)
    ({"whiteboard": {"position": [0.72, 0.02], "yaw_deg": 0}, "marker_holder": {"position": [0.58, 0.34]}}, ""),
    ({"whiteboard": {"position": [0.70, -0.04], "yaw_deg": 6}, "marker_holder": {"position": [0.55, 0.29]}}, ""),
    ({"whiteboard": {"position": [0.75, 0.06], "yaw_deg": -8}, "marker_holder": {"position": [0.62, 0.38]}}, ""),
    ({"whiteboard": {"position": [0.72, 0.02], "yaw_deg": 0}, "marker_holder": {"position": [0.58, 0.34]}}, "over_head"),
]
TRACE_EVERY = 24   # physics steps (240 Hz) between recorded poses: 10 Hz, as lfd demo records


@pytest.fixture(scope="module")
def world():
    yield from sim_world("whiteboard")


def _seen_objects_only(demo):
    """Keep the objects that carry a fiducial (holder, checkboxes), as the recorder sees them: the
    demonstrations are recorded from ground truth (no rendering, fast), which also has the pen and
    the board."""
    import dataclasses

    keep = [k for k, o in enumerate(demo.object_ids) if o.startswith(("marker_holder", "checkbox_"))]
    return dataclasses.replace(demo, object_ids=[demo.object_ids[k] for k in keep], object_poses=demo.object_poses[:, keep],
                               marker_ids=[demo.marker_ids[k] for k in keep])


@pytest.fixture(scope="module")
def demonstrations(world):
    """The teacher's demonstrations in the shipped configurations, with its steps."""
    from lfd_executive.offline import teacher_demonstration

    scene, sim, kin = world
    demos, steps = [], []
    for i, (config, variant) in enumerate(DEMO_CONFIGS):
        sim.reset(scene.with_object_poses(config))
        demo, demo_steps = teacher_demonstration(sim, "whiteboard", f"wb_{i + 1:02d}", seed=i, variant=variant, kinematics=kin)
        demos.append(_seen_objects_only(demo))
        steps.append(demo_steps)
    return demos, steps


def _model(demos, steps):
    from lfd_executive.learning import model_from_segmentation
    from lfd_executive.offline import teacher_segmentation

    return model_from_segmentation(demos, teacher_segmentation(demos, steps, STEP_LABELS), task_name="whiteboard")


@pytest.fixture(scope="module")
def model(demonstrations):
    """All four demonstrations (three surveys and the over-head lift)."""
    return _model(*demonstrations)


@pytest.fixture(scope="module")
def survey_model(demonstrations):
    """The three survey demonstrations only: with the over-head lift, which starts in the same
    configuration as wb_01, the node after the grasp has two successors (draw / lift over the head)
    that no observation of the world tells apart, so its transition classifier guesses."""
    demos, steps = demonstrations
    return _model(demos[:3], steps[:3])


def test_reach_and_draw_share_a_category_and_are_split_by_frame(model):
    """Reach (to the pen) and draw (in the robot box) are one motion category in two frames (the pen
    has no fiducial: its holder's); the grasp, which lifts the pen and carries it toward the box,
    ends in the box's frame (thesis Fig. 4.9: marker frame, robot checkbox frame, robot checkbox
    frame); the over-head lift ends at a place fixed in the torso frame (or, as a singleton,
    'none': thesis 4.4.3)."""
    frames = [[s.coordinate_frame for s in d.segments] for d in model.segmentation.demos]
    for f in frames[:3]:
        assert f == ["marker_holder", "checkbox_robot", "checkbox_robot"], frames
    assert frames[3][0] == "marker_holder" and frames[3][2] in ("torso", "none"), frames
    assert "frame" in [s.criterion for s in model.fsa_split.splits]
    assert len(model.fsa_split.nodes) > len(model.fsa_basic.nodes)
    # the over-head lift is a node of its own, a successor of a grasp node beside the drawing
    over_head = [n for n in model.fsa_split.nodes if n.startswith("L2")]
    assert len(over_head) == 1
    assert any(over_head[0] in model.fsa_split.successors(n) for n in model.fsa_split.nodes if n.startswith("L1"))


class TracingRobot(SimRobot):
    """SimRobot that also records the ground-truth object poses (torso frame) at 10 Hz while it moves,
    like lfd demo's /fiducials/ground_truth subscription; it executes the executive's own joint plans
    and gripper commands (replay.joint_plan)."""

    def __init__(self, sim, kinematics, object_ids, trace: list) -> None:
        super().__init__(sim, kinematics, object_ids)
        self.trace = trace

    def execute_plan(self, arm, plan, cancel):
        jp = joint_plan(self.kinematics, arm, plan, self.sim.arm_positions(arm))
        grippers = jp.grippers
        count = [0]

        def log(s):
            if count[0] % TRACE_EVERY == 0:
                self.trace.append((s.time, s.object_poses()))
            count[0] += 1

        done = self.sim.execute(arm, jp.times, jp.positions, grippers, stop_event=cancel, settle=0.3, on_step=log)
        return (True, "") if done else (False, "interrupted")


@pytest.mark.parametrize("method,trial", [("fixed-order", 0), ("fixed-order", 1), ("fixed-order", 2), ("fsa-split", 1)])
def test_replay_in_a_novel_configuration_draws_the_x_in_the_robot_box(world, survey_model, method, trial):
    """The novel configurations of whiteboard_novel.yaml: Algorithm 4 (the thesis' method for this
    task) in all three, FSA-split in one."""
    from lfd_executive.replay import TaskReplayer
    from lfd_sim_bridge.scene import load_configurations

    from lfd_executive.demo import TASKS

    scene, sim, kin = world
    _, novel = load_configurations(TASKS["whiteboard"]["configurations"])
    config = scene.with_object_poses(novel[trial])
    sim.reset(config)
    trace = [(sim.time, sim.object_poses())]
    model = survey_model
    result = TaskReplayer(model, TracingRobot(sim, kin, model.object_ids, trace), method=method).run(timeout=120)
    assert result.success, result.message
    frames = [r.coordinate_frame for r in result.executed]
    assert frames == ["marker_holder", "checkbox_robot", "checkbox_robot"], frames
    assert sim.held_object(0) == "marker"
    ok, detail = judge_whiteboard(config, trace)
    assert ok, detail
