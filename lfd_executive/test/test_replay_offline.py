"""Replay (thesis Algorithm 5 step 5) in-process on the PyBullet PR2, against physical ground truth.

Demonstrations come from the scripted teacher, recorded with the recorder's own processing; the
segmentation is the teacher's own step boundaries (known answer), so these tests check frames ->
DMPs -> FSA -> replay -> physics without depending on the sampler. The BP-AR-HMM path is tested
end to end over DDS in tests/test_end_to_end.py.
"""
from __future__ import annotations

import pytest

from sim_helpers import sim_world

from lfd_data import DataError

STEP_LABELS = {"reach_red": 0, "grasp_lift": 1, "return_home_1": 2, "place": 3, "return_home_2": 2}
DEMO_CONFIGS = [
    ({"red_block": {"position": [0.60, 0.32]}, "green_block": {"position": [0.65, 0.05]}}, ""),
    ({"red_block": {"position": [0.55, 0.22], "yaw_deg": 20}, "green_block": {"position": [0.70, 0.12], "yaw_deg": -15}}, ""),
    ({"red_block": {"position": [0.66, 0.36], "yaw_deg": -25}, "green_block": {"position": [0.60, -0.02], "yaw_deg": 10}}, ""),
    # the fast demonstration in a configuration of its own: two demonstrations in the same
    # configuration make every frame agree for them, so a blended home segment can cluster in
    # the red block's frame instead of the torso's (a true answer of thesis 4.4.3, not the one tested here)
    ({"red_block": {"position": [0.53, 0.30], "yaw_deg": 35}, "green_block": {"position": [0.72, -0.05], "yaw_deg": 30}}, "fast"),
]
NOVEL = [
    {"red_block": {"position": [0.58, 0.27], "yaw_deg": 10}, "green_block": {"position": [0.68, 0.00]}},
    {"red_block": {"position": [0.56, 0.34], "yaw_deg": 5}, "green_block": {"position": [0.70, 0.06], "yaw_deg": -20}},
]


@pytest.fixture(scope="module")
def world():
    yield from sim_world("pick_and_place")


@pytest.fixture(scope="module")
def model(world):
    from lfd_executive.learning import model_from_segmentation
    from lfd_executive.offline import teacher_demonstration, teacher_segmentation

    scene, sim, kin = world
    demos, steps = [], []
    for i, (config, variant) in enumerate(DEMO_CONFIGS):
        sim.reset(scene.with_object_poses(config))
        demo, demo_steps = teacher_demonstration(sim, "pick_and_place", f"pp_{i + 1:02d}", seed=i, variant=variant, kinematics=kin)
        demos.append(demo)
        steps.append(demo_steps)
    return model_from_segmentation(demos, teacher_segmentation(demos, steps, STEP_LABELS))


def test_frames_of_the_teacher_segments_are_the_thesis_ones(model):
    """Reach and grasp in the red block's frame, place in the green block's, home in the torso's.

    A home segment that the teacher blended into the next move ends short of home; if that end
    is further than the clustering threshold from every other home end it is a singleton, and
    gets 'none' (thesis 4.4.3), whose goal is the exemplar's own, as the torso frame's is.
    """
    frames = [[s.coordinate_frame for s in d.segments] for d in model.segmentation.demos]
    for f in frames:
        assert f[0:2] == ["red_block", "red_block"] and f[3] == "green_block", frames
        assert f[2] in ("torso", "none") and f[4] in ("torso", "none"), frames
    homes = [x for f in frames for x in (f[2], f[4])]
    assert homes.count("torso") >= len(homes) - 1, frames


@pytest.mark.parametrize("method", ["fsa-split", "fixed-order"])
def test_replay_in_novel_configurations_puts_the_red_block_on_the_green_one(world, model, method):
    from lfd_executive.demo import judge_pick_and_place
    from lfd_executive.offline import SimRobot
    from lfd_executive.replay import TaskReplayer

    scene, sim, kin = world
    for config in NOVEL:
        trial = scene.with_object_poses(config)
        sim.reset(trial)
        result = TaskReplayer(model, SimRobot(sim, kin, model.object_ids), method=method).run(timeout=120)
        sim.step(240)  # let the blocks settle for a second
        ok, detail = judge_pick_and_place(trial, sim.world_object_poses())
        assert result.success, result.message
        assert [r.coordinate_frame for r in result.executed][:2] == ["red_block", "red_block"]
        assert [r.coordinate_frame for r in result.executed][3] == "green_block"
        assert ok, detail



def test_asm_and_fsa_basic_fail_where_the_split_fsa_succeeds(world, model):
    """The thesis' baselines (Ch. 5.4.1, Table 5.1: all ASM and FSA-basic trials failed) fail here too,
    each for its own reason, in a configuration where fsa-split puts the red block on the green one.

    ASM: every primitive is a choice at every step; back home after the grasp it classifies the
    observation as the start of a reach, not a place, and loops until the loop guard stops it
    (a guard of 4 primitives shows the loop, home -> reach; the default of 15 takes 15 s).
    FSA-basic: the home node (L2) has two successors, place and END (perceptual aliasing); here its
    classifier answers END with the block still in the gripper, so the replay "reaches END" and
    the judge says the task failed.
    """
    from lfd_executive.demo import judge_pick_and_place
    from lfd_executive.offline import SimRobot
    from lfd_executive.replay import TaskReplayer

    scene, sim, kin = world
    trial = scene.with_object_poses(NOVEL[0])

    sim.reset(trial)
    result = TaskReplayer(model, SimRobot(sim, kin, model.object_ids), method="asm", max_primitives=4).run(timeout=120)
    nodes = [r.node for r in result.executed]
    assert not result.success
    assert result.message == "gave up after 4 primitives without reaching END (a loop?)", result.message
    assert nodes == ["L0", "L1", "L2", "L0"], nodes
    sim.step(240)
    ok, detail = judge_pick_and_place(trial, sim.world_object_poses())
    assert not ok and detail.startswith("red block not on the green block"), detail

    sim.reset(trial)
    result = TaskReplayer(model, SimRobot(sim, kin, model.object_ids), method="fsa-basic").run(timeout=120)
    nodes = [r.node for r in result.executed]
    assert result.success and nodes == ["L0", "L1", "L2"], (result.message, nodes)   # END chosen at L2
    sim.step(240)
    ok, detail = judge_pick_and_place(trial, sim.world_object_poses())
    assert not ok and detail.startswith("red block not on the green block"), detail

def test_fsa_basic_loops_where_the_split_fsa_does_not(world, model):
    """Without splitting, 'go home' (L2) has two successors; its classifier must tell the two visits apart."""
    assert set(model.fsa_basic.successors("L2")) == {"L3", "END"}
    assert [s.criterion for s in model.fsa_split.splits] == ["successor"]


def test_unreachable_goal_and_missing_objects_fail_with_a_clear_reason(world, model):
    from lfd_executive.offline import SimRobot
    from lfd_executive.replay import TaskReplayer

    scene, sim, kin = world
    far = scene.with_object_poses({"red_block": {"position": [0.62, 0.85]}, "green_block": {"position": [0.65, 0.05]}})
    sim.reset(far)
    result = TaskReplayer(model, SimRobot(sim, kin, model.object_ids, use_fiducials=False)).run(timeout=60)
    assert not result.success
    assert "unreachable" in result.message or "did not reach" in result.message, result.message

    sim.reset(scene)
    robot = SimRobot(sim, kin, model.object_ids + ["blue_block"], use_fiducials=False)
    with pytest.raises(DataError, match="missing from view: \\['blue_block'\\]"):
        robot.observe()
    bad = TaskReplayer(model, SimRobot(sim, kin, ["green_block"], use_fiducials=False)).run(timeout=10)
    assert not bad.success and "red_block" in bad.message, bad.message


def test_task_model_round_trip_and_mismatch(tmp_path, model):
    import json

    from lfd_executive.task_model import TaskModel

    model.save(tmp_path / "m")
    back = TaskModel.load(tmp_path / "m")
    assert [d.demo_id for d in back.demonstrations] == [d.demo_id for d in model.demonstrations]
    assert all(a.equals(b) for a, b in zip(model.demonstrations, back.demonstrations))
    assert back.dmps == json.loads(json.dumps(model.dmps))
    assert back.fsa_split.summary() == model.fsa_split.summary()
    with pytest.raises(DataError, match="already holds a model"):
        model.save(tmp_path / "m")
    dmps = json.loads((tmp_path / "m" / "dmps.json").read_text())
    dmps["dmps"].pop(next(iter(dmps["dmps"])))
    (tmp_path / "m" / "dmps.json").write_text(json.dumps(dmps))
    with pytest.raises(DataError, match="do not match"):
        TaskModel.load(tmp_path / "m")
    with pytest.raises(DataError, match="missing"):
        TaskModel.load(tmp_path / "nothing")
