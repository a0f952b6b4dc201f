"""DMPs on the simulated PR2's demonstrations.

The scripted pick-and-place teacher of lfd_sim_bridge gives a joint-space trajectory of the PR2
arm; its end-effector poses come from the same Pinocchio forward kinematics the demo recorder
uses, sampled at 10 Hz and smoothed with the recorder's own filter (``smooth_poses``), as the
recorder does. (The teacher's joints come from IK with a 5 mm tolerance, so the raw FK jitters by
a few millimetres between samples; the recorder's smoothing is part of a recorded demonstration.)
Each of its five steps (reach above the red block,
grasp and lift, home, place, home) is learned as a DMP and reproduced from its own start state
(pose and velocity, ``dmp.demo_start_velocity``: steps blend into each other, so most start
moving) to its own goal.
When recorded bags are shipped under bags/, a segment of one of them is reproduced as well.
"""
from __future__ import annotations

import glob
import math
import pathlib

import numpy as np
import pytest
from lfd_data.geometry import quat_angle
from lfd_executive.dmp import CartesianDmp
from test_dmp_synthetic import extent

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _check_reproduction(times, poses, grippers):
    dmp = CartesianDmp.fit(times - times[0], poses, grippers)
    res = dmp.plan(poses[0], grippers[0], poses[-1], grippers[-1], start_velocity=dmp.demo_start_velocity)
    n = len(poses)
    rmse = np.sqrt(np.mean(np.sum((res.poses[:n, :3] - poses[:n, :3]) ** 2, axis=1)))
    ang = math.degrees(quat_angle(res.poses[:n, 3:], poses[:n, 3:]).max())
    assert res.at_goal
    assert rmse <= 0.01 * extent(poses), (rmse, extent(poses))
    assert ang <= 2.0
    assert np.allclose(np.linalg.norm(res.poses[:, 3:], axis=1), 1.0)
    assert np.all(np.sum(res.poses[1:, 3:] * res.poses[:-1, 3:], axis=1) > 0)
    return rmse / extent(poses), ang


def _complete_bags() -> list[str]:
    """Shipped bags whose recording finished (metadata custom_data lfd.state: complete)."""
    import yaml

    out = []
    for meta in sorted(glob.glob(str(ROOT / "bags" / "**" / "metadata.yaml"), recursive=True)):
        info = yaml.safe_load(pathlib.Path(meta).read_text()).get("rosbag2_bagfile_information", {})
        # the table assembly's screwing turns the wrist by a full turn and more within a 2.5 s
        # window (no single quaternion DMP between equal start and goal orientations reproduces
        # that), and its arms rest at home in windows of no extent: not one-arm windows to check
        if pathlib.Path(meta).parent.parent.name.startswith("table_assembly"):
            continue
        if (info.get("custom_data") or {}).get("lfd.state") == "complete":
            out.append(str(pathlib.Path(meta).parent))
    return out


def test_pr2_teacher_pick_and_place_steps():
    pytest.importorskip("pinocchio")
    from lfd_sim_bridge.kinematics import Pr2Kinematics
    from lfd_sim_bridge.recording import smooth_poses
    from lfd_sim_bridge.scene import load_scene
    from lfd_sim_bridge.teacher import scripted_demonstration

    kin = Pr2Kinematics()
    motions = scripted_demonstration("pick_and_place", load_scene("pick_and_place"), 3, kinematics=kin)
    assert len(motions) == 1
    m = motions[0]
    grid = np.arange(m.times[0], m.times[-1] + 1e-9, 0.1)  # the recorder's 10 Hz
    q = np.stack([np.interp(grid, m.times, m.q[:, j]) for j in range(m.q.shape[1])], axis=1)
    poses = smooth_poses(np.array([kin.fk(m.arm, qi) for qi in q]))
    grip = np.interp(grid, m.times, m.gripper)
    names = [s[0] for s in m.steps]
    assert names == ["reach_red", "grasp_lift", "return_home_1", "place", "return_home_2"]
    for name, t_start, t_end in m.steps:
        sl = (grid >= t_start - 1e-9) & (grid <= t_end + 1e-9)
        assert sl.sum() >= 15, name
        err, ang = _check_reproduction(grid[sl], poses[sl], grip[sl])
        print(f"{name}: {sl.sum()} samples, position RMSE {100 * err:.2f}% of the extent, worst angle {ang:.2f} deg")


def test_recorded_bag_segments():
    """Every 2.5 s window (25 samples, the length of a typical segment) of the shipped recordings."""
    bags = _complete_bags()
    if not bags:
        pytest.skip("no recorded bags under bags/ yet (lfd_sim_bridge ships them)")
    from lfd_data.bags import load_demonstrations

    worst = 0.0
    for demo in load_demonstrations(bags):
        for arm in (0, 1):
            for a, b in demo.active_runs(arm):
                for start in range(a, b - 24 + 1, 25):
                    sl = slice(start, start + 25)
                    err, ang = _check_reproduction(demo.times[sl], demo.ee_pose(arm)[sl], demo.gripper(arm)[sl])
                    worst = max(worst, err)
    print(f"{len(bags)} bags: worst position RMSE {100 * worst:.2f}% of the extent")
