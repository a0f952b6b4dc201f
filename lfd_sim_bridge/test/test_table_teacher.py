"""The table assembly with the arms (thesis Ch. 5.4.1): the nominal grasp misses at the edges of
the trial groups for the right reasons, and from both contingencies the correction recovers and
the two-arm teacher completes the task (screwed in until tight, judged from ground truth). (The
teacher runs at 1.6x speed here to keep the suite short; the shipped bags and
benchmarks/table_assembly.py use 1x.)"""
import numpy as np
import pytest

from lfd_data.geometry import quat_to_matrix
from lfd_sim_bridge import table_assembly as ta
from lfd_sim_bridge.scene import load_configurations, load_scene
from lfd_sim_bridge.sim import Pr2Sim
from lfd_sim_bridge.table_teacher import NOMINAL_YAW_RANGE_DEG, run_in_sim, table_assembly_motions
from lfd_sim_bridge.teacher import TeacherError

SCENE = load_scene("table_assembly")
LEG0 = SCENE.object(ta.LEG_ID).pose
SPEED = 1.6


def _sim(x, y, yaw_deg):
    return Pr2Sim(SCENE.with_object_poses({ta.LEG_ID: ta.leg_pose_spec(x, y, yaw_deg)}))


def _nominal(sim, seed=3):
    run_in_sim(sim, table_assembly_motions(sim, seed, variant="nominal_grasp", speed=SPEED), settle=0.3)
    return sim.held_object(0) == ta.LEG_ID


@pytest.mark.parametrize("yaw_deg, holds", [(NOMINAL_YAW_RANGE_DEG + 10, True), (NOMINAL_YAW_RANGE_DEG + 20, False)])
def test_nominal_grasp_misses_beyond_the_difficult_angle(yaw_deg, holds):
    """The wrist follows the leg by 30 deg, the pads hold up to 15 deg off its faces: 40 deg holds,
    50 deg (the difficult-angle group starts at 55) misses with the pads on the leg's edges."""
    with _sim(LEG0[0], LEG0[1], yaw_deg) as sim:
        lifted = _nominal(sim)
        leg = sim.object_poses()[ta.LEG_ID]
        assert lifted == holds, sim.last_grasp_miss
        if holds:
            assert leg[2] > -0.2 + 0.05           # lifted off the table (torso frame)
        else:
            assert "edges" in sim.last_grasp_miss[0]
            assert sim.gripper_opening(0) < 0.01   # the hand closed on nothing


def test_nominal_grasp_reaches_a_straight_leg_at_077():
    """A straight leg centred at world x 0.77 m is still grasped at its centre (the straight group
    ends at 0.62 m; the far-away group, where it stops short, starts at 0.83: see below)."""
    with _sim(0.77, LEG0[1], 0.0) as sim:
        assert _nominal(sim)


@pytest.mark.parametrize("config", [8, 9])     # difficult angle, far away (configurations 9, 10)
def test_corrections_recover_from_the_contingencies_and_the_task_is_completed(config):
    """The nominal grasp misses (at the difficult angle: the pads on the leg's edges; far away: the
    arm fully extended short of the leg, closing on nothing); the correction from that state
    re-grasps (pulling the far leg closer first), and the two-arm task is completed: left arm picks
    up and inserts, right arm takes the top of the leg and screws it in until tight, judged from
    ground truth. (The 8 demonstration configurations are judged the same way by the bridge when
    the bags are recorded: lfd record fails on a failed demonstration.)"""
    _, configs = load_configurations(ta_configurations())
    with Pr2Sim(SCENE.with_object_poses(configs[config])) as sim:
        assert not _nominal(sim, seed=5)                       # the contingency happens
        assert ta.judge(sim).reason.startswith("missed grasp")
        if config == 8:
            assert "edges" in sim.last_grasp_miss[0]
        else:
            gap = sim.world_object_poses()[ta.LEG_ID][0] - sim.to_world(sim.ee_pose(0))[0]
            assert gap > 0.02 and sim.last_grasp_miss[0] == ""     # short of it, never touched it
        motions = run_in_sim(sim, table_assembly_motions(sim, 7, from_current_state=True, speed=SPEED))
        steps = [s[0] for m in motions for s in m.steps]
        assert steps[0] == "regrasp" and ("pull_closer" in steps) == (config == 9)
        for s in ("insert", "switch_arms", "hold_tabletop", "screw", "release"):
            assert s in steps
        assert motions[0].arm == 0 and all(m.arm == 1 for m in motions if m.steps[0][0] == "screw")
        v = ta.judge(sim)
        assert v.success, (v, sim.table_assembly.screw.state.events)
        assert sim.table_assembly.screw.state.tight
        # the last turn stops at tight: turning a tight leg on swung the tabletop with it (24 cm)
        moved = sim.world_object_poses()[ta.TABLETOP_ID][:2] - np.asarray(configs[config]["tabletop"]["position"][:2])
        assert np.linalg.norm(moved) < 0.08


def test_teacher_refuses_what_it_cannot_do():
    with pytest.raises(TeacherError, match="variant"):
        with _sim(LEG0[0], LEG0[1], 0.0) as sim:
            next(table_assembly_motions(sim, 0, variant="fast"))
    with Pr2Sim(load_scene("pick_and_place")) as sim:
        with pytest.raises(TeacherError, match="table_assembly scene"):
            next(table_assembly_motions(sim, 0))


def ta_configurations():
    from pathlib import Path
    return Path(__file__).resolve().parents[2] / "bags" / "table_assembly" / "configurations.yaml"


def test_the_screwing_hand_turns_the_leg_about_the_hole_and_keeps_its_grip():
    """Demonstration configuration 8, teacher seed 36 (bag ta_06): the right hand takes the top of
    the leg 1-2 mm off the leg's axis. Its one twist goes about the hole's axis and the hand gives
    way to the leg's pull across its axis while it turns, so the pads stay on the leg (the opening
    within 3.5 mm of the grasp's) and the hand within 3.5 mm of the leg's axis through all the
    screwing (measured at this speed: 2.3 and 1.8 mm, the opening 0.2 mm until the hand slips on
    the tight leg; the half-turn teacher, re-planned from rest every half turn: 2.5 and 2.4 mm;
    the one twist without the hand giving way: 7.4 and 7.4 mm, as the tabletop tipped and sank
    under it). Rolling the wrist
    about its own axis pulled the pinned leg sideways every turn: the leg pushed the pads open
    (5.7 mm here, 25 mm at 1x: 0.038 -> 0.063 m), the hand drifted 5.7 mm (1x: 10 mm) off the
    leg's axis, and the recorded gripper signal cut the screwing into pieces."""
    _, configs = load_configurations(ta_configurations())
    with Pr2Sim(SCENE.with_object_poses(configs[7]), seed=31) as sim:
        rng = np.random.default_rng(36)
        openings, off_axis, grasped = [], [], None

        def log(s):
            openings.append(s.gripper_opening(1))
            tool = s._link_world(s._tool[1])
            leg = s.world_object_poses()[ta.LEG_ID]
            a = quat_to_matrix(leg[3:])[:, 2]
            r = tool[:3] - leg[:3]
            off_axis.append(float(np.linalg.norm(r - (r @ a) * a)))

        for m in table_assembly_motions(sim, rng, speed=SPEED):
            screwing = m.steps[0][0] == "screw"
            if screwing and grasped is None:
                assert sim.held_object(1) == ta.LEG_ID
                grasped = sim.gripper_opening(1)
            sim.execute(m.arm, m.times - m.times[0], m.q, m.gripper, on_step=log if screwing else None)
        sim.step(240)
        assert ta.judge(sim).success, ta.judge(sim)
    assert grasped is not None and len(openings) > 100
    assert max(abs(o - grasped) for o in openings) < 0.0035, (grasped, min(openings), max(openings))
    assert max(off_axis) < 0.0035, max(off_axis)


def test_the_screwing_is_one_continuous_twist_that_ends_tight():
    """Demonstration configuration 4 (teacher seed 34): the right hand screws the leg in with one
    motion, turning the whole thread (4 turns and 10 deg) without a stop: once the wrist roll has
    sped up it stays above a third of its peak speed until it slows down at the end, and the leg is
    tight when it ends (the thesis' "continuous twisting required to screw a piece in", Sec. 5.2).
    (The half-turn teacher before 2026-12-24 made 9 motions here, each from rest to rest.)"""
    _, configs = load_configurations(ta_configurations())
    with Pr2Sim(SCENE.with_object_poses(configs[3]), seed=31) as sim:
        roll, screws, n_hooks = [], [], []
        hooks = list(sim._step_hooks)
        for m in table_assembly_motions(sim, 34, speed=SPEED):
            screwing = m.steps[0][0] == "screw"
            if screwing:
                screws.append(m)
            sim.execute(m.arm, m.times - m.times[0], m.q, m.gripper,
                        on_step=(lambda s: roll.append(s.arm_positions(1)[6]) or n_hooks.append(len(s._step_hooks)))
                        if screwing else None)
            if screwing:
                assert sim.table_assembly.screw.state.tight, sim.table_assembly.screw.state.events
        assert sim._step_hooks == hooks          # the hand's feedback (a step hook) ran only while it turned
        sim.step(240)
        assert ta.judge(sim).success, ta.judge(sim)
        dt = sim.dt
    assert len(screws) == 1, [round(m.duration, 2) for m in screws]
    assert n_hooks[0] == len(hooks) + 1 and n_hooks[-1] == len(hooks)   # attached while turning, then gone
    roll = np.asarray(roll)
    speed = np.abs(np.diff(roll)) / dt
    fast = np.flatnonzero(speed > 0.5 * speed.max())
    i0, i1 = fast[0], fast[-1]
    assert speed[i0:i1 + 1].min() > speed.max() / 3, (speed[i0:i1 + 1].min(), speed.max())
    assert abs(roll[i1] - roll[i0]) / (2 * np.pi) > 3.5       # nearly all of it at speed
    assert 3.95 < abs(roll[-1] - roll[0]) / (2 * np.pi) < 4.2


def test_a_closer_end_just_beyond_a_top_down_reach_is_grasped_with_the_hand_leaning_out():
    """A far-away leg (benchmarks/table_assembly.py, seed 0, far_away configuration 1) whose closer
    end lies 7 mm beyond the left arm's top-down reach: the teacher's pull-closer grasp leans the
    hand out about its closing axis and the pads close on the leg (before: 'out of reach', as were
    all 4 failures of the last 8-per-group benchmark's far-away teacher runs)."""
    cfg = {"tabletop": {"position": [0.6499, 0.0287], "yaw_deg": 3.71},
           "leg": {"position": [0.8495, 0.3013, 0.7701], "quaternion": [0.62481899, 0.33106077, 0.33106077, 0.62481899]}}
    with Pr2Sim(SCENE.with_object_poses(cfg), seed=1) as sim:
        motions = table_assembly_motions(sim, 1)
        m = next(motions)
        assert m.steps[0][0] == "pull_closer"
        sim.execute(m.arm, m.times - m.times[0], m.q, m.gripper)
        assert sim.held_object(0) == ta.LEG_ID, sim.last_grasp_miss
        x = quat_to_matrix(sim.ee_pose(0)[3:])[:, 0]
        assert 5.0 < np.degrees(np.arccos(-x[2])) < 35.0          # leaning, not top-down


def test_a_carry_whose_sweep_passes_out_of_reach_is_made_in_steps_and_the_screw_goes_in(monkeypatch):
    """benchmarks/table_assembly.py --seed 0 --per-group 20: 4 of 60 teacher runs (difficult angle
    14, 17, 19, far away 17) failed 'carrying the leg over the hole is out of the left arm's reach'
    (5-7 mm off, the wrist turned far or the arm extended). The carry is then lifted, swung over
    and lowered in three moves, and the screw slides into the hole (all 4 then succeed, 37-48 s sim;
    difficult angle 14 passes this test too, left out for the suite's time)."""
    cfg = {"tabletop": {"position": [0.6472, -0.026], "yaw_deg": 0.24},       # far away 17
           "leg": {"position": [0.8307, 0.2698, 0.7701], "quaternion": [0.6021, 0.3708, 0.3708, 0.6021]}}
    seed = 17
    import lfd_sim_bridge.table_teacher as tt

    used = []
    real = tt._carry_in_steps
    monkeypatch.setattr(tt, "_carry_in_steps", lambda *a: used.append(1) or real(*a))
    with Pr2Sim(SCENE.with_object_poses(cfg), seed=seed) as sim:
        for m in table_assembly_motions(sim, seed, speed=SPEED):
            if m.steps[0][0] == "screw":
                break
            sim.execute(m.arm, m.times - m.times[0], m.q, m.gripper)
        assert used, "the one-sweep carry was within reach: this configuration no longer tests the fallback"
        assert sim.table_assembly.screw.state.engaged
