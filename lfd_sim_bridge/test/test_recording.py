"""The recorder's pure core on synthetic joint logs whose forward kinematics is known exactly."""
from __future__ import annotations

import numpy as np
import pytest

from lfd_data import ARM_LEFT, ARM_RIGHT, DataError
from lfd_data.geometry import quat_angle
from lfd_sim_bridge import recording as rec

ARM_JOINTS = [[f"l_j{i}" for i in range(7)], [f"r_j{i}" for i in range(7)]]
GRIPPERS = ["l_gripper_joint", "r_gripper_joint"]
NAMES = ARM_JOINTS[0] + ARM_JOINTS[1] + GRIPPERS + ["head_pan_joint"]


def z_quat(angle):
    a = np.asarray(angle, float)
    return np.stack([0 * a, 0 * a, np.sin(a / 2), np.cos(a / 2)], axis=-1)


def toy_fk(arm, q):
    """Position = joints 0-2 plus an arm offset; orientation = rotation about z by joint 3."""
    offset = np.array([0.0, 0.2 if arm == ARM_LEFT else -0.2, 0.0])
    return np.concatenate([np.asarray(q[:3]) + offset, z_quat(q[3])])


KIN = rec.RecorderKinematics(ARM_JOINTS, toy_fk, GRIPPERS, lambda arm, x: 2.0 * x)
S = 1_000_000_000


def joint_log(duration=4.0, hz=50.0, t0=100 * S, motion=None, names=NAMES):
    log = rec.JointLog()
    for k in range(int(duration * hz) + 1):
        t = k / hz
        q = motion(t) if motion is not None else linear_motion(t)
        log.append(t0 + int(round(t * S)), names, [q[n] for n in names])
    return log


def linear_motion(t):
    q = {n: 0.0 for n in NAMES}
    q["l_j0"], q["l_j1"], q["l_j2"], q["l_j3"] = 0.5 + 0.1 * t, -0.05 * t, 0.8, 0.2 * t
    q["r_j0"], q["r_j3"] = 0.4, -0.1 * t
    q["l_gripper_joint"], q["r_gripper_joint"] = 0.01 * t, 0.02
    return q


def fiducial_log(t0=100 * S):
    log = rec.FiducialLog()
    log.append(t0 - S, "red_block", 7, [0.6, 0.1, 0.0, 0, 0, 0, 1])      # seen before the start
    log.append(t0 - S, "bowl", 3, [0.7, -0.1, 0.0, 0, 0, 0, 1])
    log.append(t0 + 2 * S, "red_block", 7, [0.65, 0.12, 0.05, 0, 0, 0, 1])  # moved at 2 s
    log.append(t0 + 3 * S, "bowl", 3, [np.nan] * 7)                        # a broken detection is ignored
    return log


def build(**kw):
    args = dict(joints=joint_log(), fiducials=fiducial_log(), arm_events=rec.ArmLog(), kinematics=KIN,
                start_ns=100 * S, end_ns=104 * S)
    args.update(kw)
    return rec.build_demonstration("demo_t", "toy_task", **args)


def test_resamples_to_10hz_and_fk_of_linear_motion_is_exact():
    d = build()
    assert d.rate_hz == 10.0 and d.num_steps == 41
    np.testing.assert_allclose(d.times, np.arange(41) * 0.1, atol=1e-12)
    assert d.start_ns == 100 * S
    t = d.times
    # Savitzky-Golay (quadratic) leaves linear positions unchanged.
    np.testing.assert_allclose(d.left_pose[:, 0], 0.5 + 0.1 * t, atol=1e-12)
    np.testing.assert_allclose(d.left_pose[:, 1], 0.2 - 0.05 * t, atol=1e-12)
    np.testing.assert_allclose(d.right_pose[:, :3], np.tile([0.4, -0.2, 0.0], (41, 1)), atol=1e-12)
    # Orientation: rotation about z by 0.2 t; smoothing barely changes a smooth rotation.
    assert np.max(quat_angle(d.left_pose[:, 3:], z_quat(0.2 * t))) < 1e-4
    np.testing.assert_allclose(np.linalg.norm(d.left_pose[:, 3:], axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(d.left_gripper, 0.02 * t, atol=1e-12)  # opening = 2 * joint
    np.testing.assert_allclose(d.right_gripper, 0.04, atol=1e-12)
    assert d.joint_names == NAMES and d.joint_positions.shape == (41, len(NAMES))


def test_object_poses_are_the_last_observed_and_markers_kept():
    d = build()
    assert d.object_ids == ["red_block", "bowl"] and d.marker_ids == [7, 3]
    k = d.object_ids.index("red_block")
    np.testing.assert_allclose(d.object_poses[:20, k, :3], np.tile([0.6, 0.1, 0.0], (20, 1)))
    np.testing.assert_allclose(d.object_poses[20:, k, :3], np.tile([0.65, 0.12, 0.05], (21, 1)))
    np.testing.assert_allclose(d.object_poses[:, 1, :3], np.tile([0.7, -0.1, 0.0], (41, 1)))
    d2 = build(object_ids=["bowl"])
    assert d2.object_ids == ["bowl"] and d2.object_poses.shape == (41, 1, 7)


def test_active_arm_and_switches():
    arms = rec.ArmLog()
    arms.append(101 * S + S // 2, ARM_RIGHT)   # 1.5 s
    arms.append(103 * S, ARM_LEFT)             # 3.0 s
    d = build(arm_events=arms, initial_arm=ARM_LEFT)
    assert list(d.active_arm[:15]) == [ARM_LEFT] * 15
    assert list(d.active_arm[15:30]) == [ARM_RIGHT] * 15
    assert list(d.active_arm[30:]) == [ARM_LEFT] * 11
    assert [(s.step_index, s.from_arm, s.to_arm) for s in d.arm_switches] == [(15, 0, 1), (30, 1, 0)]


def test_joint_order_may_change_between_messages():
    log = joint_log(duration=2.0)
    rev = list(reversed(NAMES))
    q = linear_motion(2.02)
    log.append(102 * S + 20_000_000, rev, [q[n] for n in rev])
    d = build(joints=log, end_ns=102 * S)
    np.testing.assert_allclose(d.left_pose[-1, 0], 0.5 + 0.1 * 2.0, atol=1e-12)


def test_smoothing_reduces_noise_and_keeps_quaternions_unit_and_continuous():
    rng = np.random.default_rng(4)
    noise = {n: rng.normal(0, 0.01, 1000) for n in NAMES}

    def noisy(t):
        q = linear_motion(t)
        k = int(round(t * 50))
        return {n: q[n] + noise[n][k] for n in NAMES}

    raw = build(joints=joint_log(motion=noisy), smoothing="none")
    sm = build(joints=joint_log(motion=noisy), smoothing="savgol")
    ma = build(joints=joint_log(motion=noisy), smoothing="moving_average")
    truth = 0.5 + 0.1 * raw.times
    err = lambda d: np.sqrt(np.mean((d.left_pose[:, 0] - truth) ** 2))
    assert err(sm) < 0.85 * err(raw) and err(ma) < 0.85 * err(raw)
    for d in (sm, ma):
        np.testing.assert_allclose(np.linalg.norm(d.left_pose[:, 3:], axis=1), 1.0, atol=1e-12)
        assert np.all(np.sum(d.left_pose[1:, 3:] * d.left_pose[:-1, 3:], axis=1) > 0)
    # moving average keeps the end points
    assert ma.left_pose[0, 0] == pytest.approx(raw.left_pose[0, 0])


def test_quaternion_smoothing_handles_sign_flips():
    t = np.linspace(0, 1, 21)
    q = np.stack([z_quat(a) for a in 0.5 * t])
    flipped = q.copy()
    flipped[::2] *= -1.0  # same orientations, alternating representative
    out = rec.smooth_quaternions(flipped, "savgol")
    assert np.all(np.sum(out[1:] * out[:-1], axis=1) > 0)
    assert np.max(quat_angle(out, q)) < 1e-4
    # a rotation through 180 degrees about x stays continuous too
    qx = np.stack([[np.sin(a / 2), 0, 0, np.cos(a / 2)] for a in np.linspace(0, 2 * np.pi, 41)])
    out = rec.smooth_quaternions(qx, "moving_average")
    assert np.max(quat_angle(out, qx)) < 0.05


def test_time_grid_and_interpolation():
    g = rec.time_grid(5 * S, 5 * S + 999_999_999, 10.0)
    assert len(g) == 10 and g[-1] == 5 * S + 900_000_000
    assert len(rec.time_grid(0, S, 10.0)) == 11
    q = rec.interpolate_joints(np.array([0, S]), np.array([[0.0], [1.0]]), np.array([0, S // 4, S, 2 * S]))
    np.testing.assert_allclose(q[:, 0], [0.0, 0.25, 1.0, 1.0])


@pytest.mark.parametrize("kw, match", [
    (dict(joints=rec.JointLog()), "no joint states"),
    (dict(end_ns=100 * S + 50_000_000), "too short"),
    (dict(end_ns=99 * S), "ends before it starts"),
    (dict(smoothing="kalman"), "unknown smoothing"),
    (dict(object_ids=["red_block", "mug"]), "'mug' was never observed"),
    (dict(rate_hz=0.0), "rate_hz must be positive"),
])
def test_bad_recordings_are_refused_naming_the_demonstration(kw, match):
    with pytest.raises(DataError, match=match) as info:
        build(**kw)
    assert "demo_t" in str(info.value)


def test_missing_joints_and_nan_are_refused():
    names = [n for n in NAMES if n != "l_j4"]
    with pytest.raises(DataError, match="left arm joints"):
        build(joints=joint_log(names=names))
    log = joint_log()
    log.append(105 * S, NAMES, [np.nan] * len(NAMES))
    with pytest.raises(DataError, match="NaN"):
        build(joints=log)
    with pytest.raises(DataError, match="names and"):
        rec.JointLog().append(0, ["a"], [1.0, 2.0])


def test_logs_from_messages_reads_bag_like_objects():
    from types import SimpleNamespace as NS

    stamp = lambda ns: NS(stamp=NS(sec=ns // S, nanosec=ns % S))
    pose = NS(position=NS(x=1.0, y=2.0, z=3.0), orientation=NS(x=0.0, y=0.0, z=0.0, w=1.0))
    msgs = [
        ("/joint_states", 5 * S, NS(header=stamp(4 * S), name=["a"], position=[0.5])),
        ("/fiducials", 6 * S, NS(header=stamp(0), objects=[NS(object_id="cup", marker_id=2, pose=NS(pose=pose))])),
        ("/lfd/active_arm", 7 * S, NS(data=1)),
        ("/other", 8 * S, NS()),
    ]
    j, f, a = rec.logs_from_messages(msgs)
    assert j.times_ns == [4 * S] and j.names == ["a"]
    assert f.entries[0][0] == 6 * S and f.entries[0][1:3] == ("cup", 2)   # zero stamp -> bag time
    np.testing.assert_allclose(f.entries[0][3], [1, 2, 3, 0, 0, 0, 1])
    assert a.events == [(7 * S, 1)]
