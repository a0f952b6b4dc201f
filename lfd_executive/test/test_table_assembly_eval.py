"""Thesis Table 5.1 on the table assembly (lfd_executive.table_assembly_eval): the ten novel trials
and their groups, the simulated operator's rule (moves of at most 5 cm, only onto a grasp or the
hole it ended beside, never a turn), and the Table 5.1 summary."""
from __future__ import annotations

import numpy as np
import pytest

from lfd_data import DataError
from lfd_data.geometry import matrix_to_quat, quat_to_matrix

from lfd_executive import table_assembly_eval as tae

ta = pytest.importorskip("lfd_sim_bridge.table_assembly")


def _down_tool(pos, yaw):
    """A top-down tool pose (x axis down, closing axis (-sin yaw, cos yaw, 0))."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[0, -s, c], [0, c, s], [-1, 0, 0.0]])     # columns: x down, y (closing), z
    R[:, 2] = np.cross(R[:, 0], R[:, 1])
    return np.r_[pos, matrix_to_quat(R)]


def _lying_leg(pos, yaw_deg):
    return np.r_[pos, ta.lying_leg_quat(yaw_deg)]


def test_ten_trials_in_their_groups():
    trials = tae.load_trials()
    groups = [t["group"] for t in trials]
    assert groups.count("straight") == 4 and groups.count("far_away") == 3 and groups.count("difficult_angle") == 3
    from lfd_sim_bridge.scene import load_configurations

    _, demo_configs = load_configurations(tae.pathlib.Path(tae.__file__).resolve().parents[2] / "bags" / "table_assembly"
                                          / "configurations.yaml")
    for t in trials:
        g = ta.TRIAL_GROUPS[t["group"]]
        leg = t["configuration"]["leg"]
        x, y = leg["position"][:2]
        yaw = ta.leg_yaw_deg(np.r_[leg["position"], leg["quaternion"]])
        assert g["x"][0] <= x <= g["x"][1] and g["y"][0] <= y <= g["y"][1]
        assert g["yaw_deg"][0] - 1e-6 <= abs(yaw) <= g["yaw_deg"][1] + 1e-6
        assert all(leg != d["leg"] for d in demo_configs)


def test_trial_lists():
    assert tae.parse_trials("", 10) == list(range(1, 11))
    assert tae.parse_trials("1,5-7", 10) == [1, 5, 6, 7]
    for bad in ("0", "3-11", "x", "4-2"):
        with pytest.raises(DataError, match="--trials"):
            tae.parse_trials(bad, 10)


def test_grasp_assist_slides_a_leg_beside_the_pads_and_nothing_else():
    leg = _lying_leg([0.55, 0.35, -0.18], 0.0)             # axis along -y, faces along x and z
    axis = quat_to_matrix(leg[3:])[:, 2]
    # pads centred over the leg, closing along x (across it): no assist needed
    over = _down_tool(leg[:3] - tae.PAD_MIDDLE * np.array([0, 0, -1.0]), np.pi / 2)
    assert tae.grasp_assist_offset(over, leg) is None
    # 3 cm beside it in the closing direction: the leg is slid 3 cm under the pads
    beside = over.copy()
    beside[0] += 0.03
    off = tae.grasp_assist_offset(beside, leg)
    assert off is not None and np.allclose(off, [0.03, 0.0], atol=1e-6)
    # 6 cm beside it: more than the rule allows
    far = over.copy()
    far[0] += 0.06
    assert tae.grasp_assist_offset(far, leg) is None
    # pads at the leg's end (along its axis, 1 cm past the end): slid along the axis, <= 5 cm
    end = over.copy()
    end[:3] += axis * (ta.LEG_LENGTH / 2 + 0.01)
    off = tae.grasp_assist_offset(end, leg)
    assert off is not None and np.linalg.norm(off) <= tae.MAX_ASSIST_MOVE + 1e-9
    # the pads 30 deg off the leg's faces (a difficult angle): a turn would be needed, no assist
    turned = _down_tool(beside[:3], np.pi / 2 + np.deg2rad(30.0))
    assert tae.grasp_assist_offset(turned, leg) is None


def _upright_leg_with_tip_at(tip):
    leg = np.r_[np.zeros(3), 0, 0, 0, 1.0]
    tip_in_leg = np.array([0, 0, -(ta.LEG_LENGTH / 2 + ta.SCREW_LENGTH)])
    leg[:3] = tip - tip_in_leg
    return leg, tip_in_leg


def test_insertion_assist_moves_the_tabletop_under_a_tip_beside_the_hole():
    top = np.r_[0.62, 0.0, 0.765, 0, 0, 0, 1.0]
    hole = top[:3] + ta.HOLE_IN_TOP
    leg, tip_in_leg = _upright_leg_with_tip_at(hole + [0.02, -0.01, 0.0])
    off = tae.insertion_assist_offset(leg, top, tip_in_leg, engaged=False)
    assert off is not None and np.allclose(off, [0.02, -0.01])
    assert tae.insertion_assist_offset(leg, top, tip_in_leg, engaged=True) is None
    # within the joint's tolerance it slides in by itself: nothing to do
    leg2, _ = _upright_leg_with_tip_at(hole + [0.002, 0.0, 0.0])
    assert tae.insertion_assist_offset(leg2, top, tip_in_leg, engaged=False) is None
    # 6 cm off, or 5 cm above the board, or leaning 20 deg: not the operator's to fix
    leg3, _ = _upright_leg_with_tip_at(hole + [0.06, 0.0, 0.0])
    assert tae.insertion_assist_offset(leg3, top, tip_in_leg, engaged=False) is None
    leg4, _ = _upright_leg_with_tip_at(hole + [0.02, 0.0, 0.05])
    assert tae.insertion_assist_offset(leg4, top, tip_in_leg, engaged=False) is None
    leg5 = leg.copy()
    a = np.deg2rad(20.0)
    leg5[3:] = [np.sin(a / 2), 0, 0, np.cos(a / 2)]
    leg5[:3] = hole + [0.02, -0.01, 0.0] - quat_to_matrix(leg5[3:]) @ tip_in_leg
    assert tae.insertion_assist_offset(leg5, top, tip_in_leg, engaged=False) is None


def test_press_assist_pushes_a_held_tip_over_the_hole_down_to_its_mouth():
    top = np.r_[0.62, 0.0, 0.765, 0, 0, 0, 1.0]
    hole = top[:3] + ta.HOLE_IN_TOP
    leg, tip_in_leg = _upright_leg_with_tip_at(hole + [0.001, 0.0, 0.009])      # 9 mm above, over the hole
    assert tae.press_assist_depth(leg, top, tip_in_leg, engaged=False) == pytest.approx(0.010)   # to 1 mm below
    assert tae.press_assist_depth(leg, top, tip_in_leg, engaged=True) is None
    # within the joint's 2 mm window it engages by itself; 6 cm above is more than the rule allows
    for above in (0.0015, 0.06):
        leg2, _ = _upright_leg_with_tip_at(hole + [0.0, 0.0, above])
        assert tae.press_assist_depth(leg2, top, tip_in_leg, engaged=False) is None
    # beside the hole (the tabletop slide's case) or leaning 20 deg: no push
    leg3, _ = _upright_leg_with_tip_at(hole + [0.005, 0.0, 0.009])
    assert tae.press_assist_depth(leg3, top, tip_in_leg, engaged=False) is None
    leg4 = leg.copy()
    a = np.deg2rad(20.0)
    leg4[3:] = [np.sin(a / 2), 0, 0, np.cos(a / 2)]
    leg4[:3] = hole + [0.0, 0.0, 0.009] - quat_to_matrix(leg4[3:]) @ tip_in_leg
    assert tae.press_assist_depth(leg4, top, tip_in_leg, engaged=False) is None


def test_table_summary_counts_fails_and_averages_assists_of_successes():
    def r(ok, n):
        return {"success": ok, "assists": n, "verdict": "", "replay_message": "", "assist_moves": []}

    trials = [{"index": 1, "group": "straight", "methods": {"fsa-split": {"with_assists": r(True, 1)},
                                                            "fsa-ic": {"with_assists": r(True, 2)}}},
              {"index": 2, "group": "far_away", "methods": {"fsa-split": {"with_assists": r(False, 3)},
                                                            "fsa-ic": {"with_assists": r(True, 1)}}},
              {"index": 3, "group": "difficult_angle", "methods": {"fsa-split": {"with_assists": r(True, 2)},
                                                                   "fsa-ic": {"with_assists": r(True, 0)}}}]
    s = tae.summarise(trials, ["fsa-split", "fsa-ic"], "with_assists")
    assert s["fsa-split"] == {"successes": 2, "trials": 3, "average_assists": 1.5}
    assert s["fsa-ic"] == {"successes": 3, "trials": 3, "average_assists": 1.0}
    md = "\n".join(tae.table_markdown(trials, ["fsa-split", "fsa-ic"], "with_assists", "t"))
    assert "| 2 | far_away | Fail | 1 |" in md and "| **successes** | | 2 / 3 | 3 / 3 |" in md


def test_operator_counts_its_moves_in_the_simulator_and_stops_at_its_limit():
    from lfd_sim_bridge.scene import load_scene
    from lfd_sim_bridge.sim import Pr2Sim

    op = tae.SimulatedOperator(max_assists=1)
    with Pr2Sim(load_scene("table_assembly"), seed=0) as sim:
        before = sim.object_poses()["leg"]
        op._move_body(sim, "leg", np.array([0.03, -0.02]), "test")
        after = sim.object_poses()["leg"]
        assert np.allclose(after[:2] - before[:2], [0.03, -0.02], atol=1e-6) and op.count == 1
        assert op.moves[0]["distance_m"] == pytest.approx(np.hypot(0.03, 0.02), abs=1e-4)
        assert not op._allowed()                       # max_assists reached: no further moves
        tool = sim.to_torso(sim._link_world(sim._tool[0]))
        op.before_close(sim, 0)                        # nothing happens once the limit is reached
        assert op.count == 1 and np.allclose(sim.object_poses()["leg"], after) and tool is not None
    assert not tae.SimulatedOperator(enabled=False)._allowed()


def test_operator_robot_watches_the_closing_sample_and_the_idle_arm_holds_its_pose():
    """A plan of the left arm that descends 2 cm and closes the gripper: the operator is asked once,
    at the first closing sample, before the gripper closes; the right arm holds its joints."""
    from types import SimpleNamespace

    from lfd_sim_bridge.kinematics import Pr2Kinematics
    from lfd_sim_bridge.scene import load_scene
    from lfd_sim_bridge.sim import Pr2Sim

    kin = Pr2Kinematics()
    calls = []

    class Spy(tae.SimulatedOperator):
        def before_close(self, sim, arm):
            calls.append(("close", arm, sim.gripper_target(arm)))

        def after_primitive(self, sim, arm):
            calls.append(("after", arm, sim.gripper_target(arm)))

    with Pr2Sim(load_scene("table_assembly"), seed=0) as sim:
        sim.step(int(round(0.3 / sim.dt)))
        right0 = sim.arm_positions(1)
        start = kin.fk(0, sim.arm_positions(0))
        n = 21
        times = np.linspace(0.0, 2.0, n)
        poses = np.tile(start, (n, 1))
        poses[:, 2] -= np.linspace(0.0, 0.02, n)
        grippers = np.where(times < 1.5, sim.gripper_opening(0), sim.gripper_opening(0) - 0.03)
        robot = tae.make_operator_robot(sim, kin, ["tabletop", "leg"], Spy(), use_fiducials=False)
        ok, detail = robot.execute_plan(0, SimpleNamespace(times=times, poses=poses, grippers=grippers), None)
        assert ok, detail
        assert [c[:2] for c in calls] == [("close", 0), ("after", 0)]
        assert calls[0][2] > 0.01            # asked before the closing command
        assert calls[1][2] == 0.0            # the plan closed the gripper after it
        assert np.max(np.abs(sim.arm_positions(1) - right0)) < 0.01
        assert np.linalg.norm(kin.fk(0, sim.arm_positions(0))[:3] - poses[-1, :3]) < 0.01


def test_a_plan_just_beyond_reach_goes_as_far_as_the_arm_reaches():
    """reach_joint_plan: a plan ending a few cm beyond the left arm's reach is followed as far as the
    arm reaches (its last pose that much short of the plan's), one over 10 cm beyond is refused."""
    from lfd_executive.dmp import DmpPlanResult
    from lfd_executive.replay import Unreachable
    from lfd_sim_bridge.kinematics import Pr2Kinematics
    from lfd_sim_bridge.sim import HOME_LEFT

    kin = Pr2Kinematics()
    start = np.asarray(kin.fk(0, HOME_LEFT), float)
    line = np.tile(start, (14, 1))
    line[:, 0] += np.linspace(0.0, 0.52, 14)                 # straight ahead, 4 cm apart
    err = kin.ik_trajectory(0, line, HOME_LEFT).pos_err
    edge = int(np.argmax(err > 0.005))                        # the first pose beyond reach
    assert 2 < edge < 10 and err[-1] > tae.REACH_SHORT_LIMIT

    def plan(poses):
        return DmpPlanResult(times=0.1 * np.arange(len(poses)), poses=poses, velocities=np.zeros((len(poses), 6)),
                             grippers=np.full(len(poses), 0.08), at_goal=True)

    jp, short = tae.reach_joint_plan(kin, 0, plan(line[: edge + 1]), HOME_LEFT)
    assert "went as far as the arm reaches" in short
    gap = float(np.linalg.norm(np.asarray(kin.fk(0, jp.positions[-1]))[:3] - line[edge, :3]))
    assert gap == pytest.approx(err[edge], abs=0.003) and gap > 0.005
    assert tae.reach_joint_plan(kin, 0, plan(line[:edge]), HOME_LEFT)[1] == ""       # within reach: as planned
    with pytest.raises(Unreachable):
        tae.reach_joint_plan(kin, 0, plan(line[[0, -1]]), HOME_LEFT)


def test_demo_method_fsa_ic_learns_only_the_model_with_the_corrections(tmp_path, monkeypatch):
    """``lfd demo --task table_assembly --method fsa-ic``: the argument is accepted and only the
    FSA-IC model is learned, from the demonstrations and the corrections (the model without them
    is not: FSA-IC is the only column); any other task refuses it."""
    import argparse

    from lfd_executive import demo

    p = argparse.ArgumentParser()
    demo.add_arguments(p)
    args = p.parse_args(["--task", "table_assembly", "--method", "fsa-ic", "--out", str(tmp_path / "out"),
                         "--chains", "1", "--iterations", "2", "--trials", "1", "--assists", "on"])
    assert args.method == "fsa-ic"

    class Demo:
        def __init__(self, demo_id, is_correction):
            self.demo_id, self.is_correction = demo_id, is_correction

    loaded = [Demo("ta_01", False), Demo("ta_02", False), Demo("ta_corr_01", True)]
    monkeypatch.setattr("lfd_data.bags.load_demonstrations", lambda paths: loaded)
    monkeypatch.setattr(tae, "default_bags", lambda root: (["d"], ["c"]))
    monkeypatch.setattr(tae, "correction_contingencies", lambda corrections, root: {g: "ta_corr" for g in tae.CORRECTIONS})
    learned = []

    class Stop(Exception):
        pass

    def learn(demos, out, **kw):
        learned.append((out.name, [d.demo_id for d in demos]))
        raise Stop

    monkeypatch.setattr(tae, "learn", learn)
    with pytest.raises(Stop):
        demo.run(args)
    assert learned == [("model_ic", ["ta_01", "ta_02", "ta_corr_01"])]

    other = p.parse_args(["--task", "pick_and_place", "--method", "fsa-ic", "--out", str(tmp_path / "pp")])
    with pytest.raises(DataError, match="fsa-ic"):
        demo.check_arguments(other, tmp_path / "pp")
    with pytest.raises(SystemExit):
        p.parse_args(["--task", "table_assembly", "--method", "fsa-icc"])


def test_shipped_corrections_are_recorded_from_the_beginning_of_execution():
    """Thesis Ch. 5.3.4: the robot records "from the beginning of execution" and the correction is
    that recording plus the demonstration of the rest of the task. Each shipped correction bag
    starts where the demonstrations start (both arms at home, grippers open, the leg lying where its
    configuration put it) and holds the failed attempt (the left gripper closes on the leg's
    configuration without the leg leaving the table, then opens again) before the correction's
    grasp lifts the leg. A correction recorded only from the failed state on starts with the hand
    closed at the leg: its first segment then hangs off START in the FSA, and no edge leads from
    the failed grasp to the re-grasp."""
    import pathlib

    from lfd_data.bags import load_demonstrations

    root = pathlib.Path(__file__).resolve().parents[2]
    demo_bags, corr_bags = tae.default_bags(root)
    if not corr_bags:
        pytest.skip("no shipped table-assembly bags")
    first = load_demonstrations(demo_bags[:1])[0].observation(0)
    corrections = load_demonstrations(corr_bags)
    assert sorted(tae.correction_contingencies(corrections, root)) == sorted(tae.CORRECTIONS)
    for d in corrections:
        o = d.observation(0)
        for pose, home in ((o.left_pose, first.left_pose), (o.right_pose, first.right_pose)):
            assert np.linalg.norm(pose[:3] - home[:3]) < 0.02, d.demo_id
        assert min(o.left_gripper, o.right_gripper) > 0.08, d.demo_id
        grip = np.array([d.observation(k).left_gripper for k in range(d.num_steps)])
        leg_z = np.array([d.object_pose("leg", k)[2] for k in range(d.num_steps)])
        lifted = int(np.flatnonzero(leg_z > leg_z[0] + 0.02)[0])
        closed = np.flatnonzero(grip[:lifted] < 0.01)
        assert len(closed), f"{d.demo_id}: no grasp attempt before the leg is first lifted"
        assert np.any(grip[closed[0]:lifted] > 0.08), f"{d.demo_id}: the hand never opens again after the failed attempt"
