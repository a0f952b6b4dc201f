"""Pinocchio FK/IK of the PR2 arms against known answers and against PyBullet's own link poses."""
import numpy as np
import pytest

from lfd_data.geometry import quat_angle
from lfd_sim_bridge.kinematics import Pr2Kinematics, arm_joint_names
from lfd_sim_bridge.scene import load_scene
from lfd_sim_bridge.sim import Pr2Sim


@pytest.fixture(scope="module")
def kin():
    return Pr2Kinematics()


def _finite_limits(kin, arm):
    lo, hi = kin.joint_limits(arm)
    return np.where(np.isinf(lo), -np.pi, lo), np.where(np.isinf(hi), np.pi, hi)


def test_joint_names_and_limits(kin):
    assert arm_joint_names(0)[0] == "l_shoulder_pan_joint" and arm_joint_names(1)[-1] == "r_wrist_roll_joint"
    lo, hi = kin.joint_limits("left")
    # PR2 numbers (pr2_description shoulder/upper_arm/forearm xacro)
    np.testing.assert_allclose(lo[[0, 1, 2, 3, 5]], [np.pi / 4 - 1.5, -0.5236, -0.8, -2.3213, -2.18], atol=1e-4)
    np.testing.assert_allclose(hi[[0, 1, 2, 3, 5]], [np.pi / 4 + 1.5, 1.3963, 3.9, 0.0, 0.0], atol=1e-4)
    assert np.isinf(lo[4]) and np.isinf(lo[6])           # continuous forearm and wrist roll
    lo_r, hi_r = kin.joint_limits("right")
    np.testing.assert_allclose(lo_r[0], -np.pi / 4 - 1.5, atol=1e-4)


def test_fk_zero_configuration_matches_pr2_link_lengths(kin):
    # Arm straight out: shoulder at (0, 0.188, 0) + 0.1 (lift offset) + 0.4 + 0.321 + 0.18 (tool).
    p = kin.fk(0, np.zeros(7))
    np.testing.assert_allclose(p[:3], [0.1 + 0.4 + 0.321 + 0.18, 0.188, 0.0], atol=1e-9)
    np.testing.assert_allclose(np.abs(p[6]), 1.0, atol=1e-9)
    p = kin.fk(1, np.zeros(7))
    np.testing.assert_allclose(p[:3], [1.001, -0.188, 0.0], atol=1e-9)
    # Elbow at -90 deg (flex joint axis y: negative bends the forearm upwards, +z).
    p = kin.fk(0, np.array([0, 0, 0, -np.pi / 2, 0, 0, 0]))
    np.testing.assert_allclose(p[:3], [0.5, 0.188, 0.501], atol=1e-9)


def test_fk_agrees_with_pybullet(kin):
    sim = Pr2Sim(load_scene("pick_and_place"))
    try:
        rng = np.random.default_rng(3)
        import pybullet as pb
        for arm in (0, 1):
            lo, hi = _finite_limits(kin, arm)
            for _ in range(5):
                q = rng.uniform(lo, hi)
                for j, v in zip(sim._arm_idx[arm], q):
                    pb.resetJointState(sim._robot, j, float(v), physicsClientId=sim._cid)
                pose_pb = sim.ee_pose(arm)
                pose_pin = kin.fk(arm, q)
                assert np.linalg.norm(pose_pb[:3] - pose_pin[:3]) < 1e-6
                assert np.degrees(quat_angle(pose_pb[3:], pose_pin[3:])) < 1e-4
    finally:
        sim.close()


def test_ik_reaches_reachable_poses_within_5mm_2deg(kin):
    rng = np.random.default_rng(7)
    for arm in (0, 1):
        lo, hi = _finite_limits(kin, arm)
        lo_f, hi_f = kin.joint_limits(arm)
        n_ok = 0
        for _ in range(40):
            q_true = rng.uniform(lo, hi)
            target = kin.fk(arm, q_true)
            seed = np.clip(q_true + rng.normal(0, 0.6, 7), lo, hi)
            q, ok, pos_err, rot_err = kin.ik(arm, target, seed)
            reached = kin.fk(arm, q)
            pe = np.linalg.norm(reached[:3] - target[:3])
            re = np.degrees(quat_angle(reached[3:], target[3:]))
            if ok:
                n_ok += 1
                assert pe <= 0.005 and re <= 2.0           # what ok promises
                assert abs(pe - pos_err) < 1e-6 and abs(re - rot_err) < 1e-3
            assert np.all(q >= lo_f - 1e-9) and np.all(q <= hi_f + 1e-9)   # joint limits respected
        assert n_ok == 40


def test_ik_reports_unreachable(kin):
    far = np.array([1.5, 0.2, 0.0, 0, 0, 0, 1.0])
    res = kin.ik(0, far, np.zeros(7), restarts=1)
    assert not res.ok and res.pos_err > 0.3


def test_ik_trajectory_is_smooth_and_wraps_continuous_joints(kin):
    # A straight 20 cm line with the gripper pointing down, starting near a wrist roll of 3 rad.
    q0 = np.array([0.6, 0.3, 0.8, -1.4, 0.5, -0.9, 3.0])
    p0 = kin.fk(0, q0)
    s = np.linspace(0, 1, 60)
    poses = np.repeat(p0[None], 60, axis=0)
    poses[:, 1] -= 0.2 * s
    poses[:, 2] -= 0.1 * s
    traj = kin.ik_trajectory(0, poses, q0)
    assert traj.all_ok
    assert np.max(np.abs(np.diff(traj.q, axis=0))) < 0.1          # no flips between neighbours
    assert abs(traj.q[0, 6] - 3.0) < 0.2                          # stays near the seed, no 2 pi jump
    np.testing.assert_allclose(kin.fk(0, traj.q)[:, :3], poses[:, :3], atol=0.005)
    # solved tightly, not left wherever the previous seed was already within 5 mm (no staircase)
    assert traj.pos_err.max() < 5e-4
    slow = np.repeat(p0[None], 50, axis=0)
    slow[:, 0] += np.linspace(0, 0.01, 50)              # 1 cm in 50 samples
    q_slow = kin.ik_trajectory(0, slow, q0).q
    steps = np.linalg.norm(np.diff(kin.fk(0, q_slow)[:, :3], axis=0), axis=1)
    assert steps.min() > 0.5 * 0.01 / 49


def test_bad_input_raises_clear_errors(kin):
    with pytest.raises(ValueError, match="fk needs finite joint angles of shape \\(7,\\) or \\(N, 7\\), got \\(6,\\)"):
        kin.fk(0, np.zeros(6))
    with pytest.raises(ValueError, match="IK target must be a finite pose"):
        kin.ik(0, np.array([np.nan] * 7), np.zeros(7))
    with pytest.raises(ValueError, match="ik_trajectory needs poses of shape \\(N, 7\\), got \\(0, 7\\)"):
        kin.ik_trajectory(0, np.zeros((0, 7)), np.zeros(7))
    with pytest.raises(FileNotFoundError, match="cannot read URDF /nonexistent/pr2.urdf"):
        Pr2Kinematics("/nonexistent/pr2.urdf")
