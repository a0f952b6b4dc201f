"""Grasping: the closed gripper holds the red block through a lift and a carry, and lets go."""
import numpy as np

from lfd_data.geometry import matrix_to_quat
from lfd_sim_bridge.kinematics import Pr2Kinematics
from lfd_sim_bridge.scene import load_scene
from lfd_sim_bridge.sim import Pr2Sim

DOWN = matrix_to_quat(np.column_stack([[0, 0, -1], [0, 1, 0], [1, 0, 0]]).astype(float))


def _line(p0, p1, duration, rate=50.0):
    s = np.linspace(0, 1, int(duration * rate) + 1)[1:]
    s = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    return np.array([np.concatenate([p0 + (p1 - p0) * si, DOWN]) for si in s])


def _run(sim, kin, segments, q_start):
    """segments: (start xyz, end xyz, duration, gripper opening) in the torso frame."""
    times, qs, gs = [], [], []
    q, t0 = q_start, 0.0
    for a, b, dur, g in segments:
        poses = _line(np.asarray(a, float), np.asarray(b, float), dur)
        tr = kin.ik_trajectory(0, poses, q)
        assert tr.all_ok
        q = tr.q[-1]
        ts = t0 + np.arange(1, len(poses) + 1) / 50.0
        t0 = ts[-1]
        times.append(ts), qs.append(tr.q), gs.append(np.full(len(ts), g))
    assert sim.execute(0, np.concatenate(times), np.vstack(qs), np.concatenate(gs))
    return q


def test_grasp_holds_through_lift_and_carry_then_releases():
    kin = Pr2Kinematics()
    sim = Pr2Sim(load_scene("pick_and_place"))
    try:
        red0 = sim.object_poses()["red_block"]
        above = red0[:3] + [0, 0, 0.12]
        grasp = red0[:3] + [0, 0, 0.005]
        # get above the block with the gripper pointing down (IK from home)
        q_above = kin.ik(0, np.concatenate([above, DOWN]), sim.arm_positions(0), restarts=8).q
        t = np.linspace(0.02, 3.0, 150)
        q0 = sim.arm_positions(0)
        assert sim.execute(0, t, q0 + (q_above - q0) * (t / 3.0)[:, None])
        q = _run(sim, kin, [(above, grasp, 1.5, 0.09), (grasp, grasp, 0.8, 0.0)], q_above)
        assert sim.held_object(0) == "red_block"
        carry_to = above + np.array([-0.10, -0.20, 0.08])   # clear of the green block
        q = _run(sim, kin, [(grasp, above, 1.5, 0.0), (above, carry_to, 2.5, 0.0)], q)
        sim.step(120)
        red = sim.object_poses()["red_block"]
        ee = sim.ee_pose(0)
        assert red[2] > red0[2] + 0.15                        # lifted
        assert np.linalg.norm(red[:2] - red0[:2]) > 0.2      # carried
        assert np.linalg.norm(red[:3] - ee[:3]) < 0.03       # still in the hand
        assert sim.gripper_opening(0) > 0.035                # pads on the block, not closed through it
        # lower onto the table far from the green block and open: it stays there
        place = carry_to - [0, 0, carry_to[2] - grasp[2] - 0.003]
        q = _run(sim, kin, [(carry_to, place, 2.0, 0.0), (place, place, 0.6, 0.09),
                            (place, place + [0, 0, 0.12], 1.0, 0.09)], q)
        assert sim.held_object(0) is None
        sim.step(120)
        red = sim.object_poses()["red_block"]
        assert abs(red[2] - red0[2]) < 0.01 and np.linalg.norm(red[:2] - place[:2]) < 0.03
    finally:
        sim.close()
