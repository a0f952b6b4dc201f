"""The PyBullet PR2: joints, home posture, position control, real-time factor, reset and hold."""
import threading

import numpy as np
import pytest

from lfd_sim_bridge.kinematics import Pr2Kinematics
from lfd_sim_bridge.scene import load_scene
from lfd_sim_bridge.sim import Pr2Sim


@pytest.fixture(scope="module")
def sim():
    s = Pr2Sim(load_scene("pick_and_place"), seed=0)
    yield s
    s.close()


def test_joint_names_are_pr2_names(sim):
    names = sim.joint_names
    assert names[:3] == ["torso_lift_joint", "head_pan_joint", "head_tilt_joint"]
    assert names[3:10] == sim.arm_joint_names(0) and names[10:17] == sim.arm_joint_names(1)
    assert names[3] == "l_shoulder_pan_joint" and names[16] == "r_wrist_roll_joint"
    assert "l_gripper_l_finger_joint" in names and "r_gripper_r_finger_joint" in names
    assert sim.joint_positions().shape == (len(names),) and sim.joint_velocities().shape == (len(names),)


def test_home_posture_keeps_arms_out_of_view_and_objects_on_table(sim):
    sim.reset()
    sim.step(120)
    np.testing.assert_allclose(sim.arm_positions(0), sim.home_configuration(0), atol=0.02)
    np.testing.assert_allclose(sim.arm_positions(1), sim.home_configuration(1), atol=0.02)
    rgb, K, cam = sim.render_head_camera()
    from lfd_data.geometry import pose_compose, pose_inverse
    for arm_links in (["l_elbow_flex_link", "l_wrist_flex_link", "l_gripper_tool_frame"],
                      ["r_elbow_flex_link", "r_wrist_flex_link", "r_gripper_tool_frame"]):
        for link in arm_links:
            pc = pose_compose(pose_inverse(cam), sim.link_pose(link))[:3]
            uv = (K @ pc)[:2] / pc[2]
            inside = pc[2] > 0 and 0 <= uv[0] < rgb.shape[1] and 0 <= uv[1] < rgb.shape[0]
            assert not inside, f"{link} visible at {uv}"
    # objects rest where the scene puts them (world frame)
    for obj in sim.scene.objects:
        np.testing.assert_allclose(sim.world_object_poses()[obj.id][:3], obj.pose[:3], atol=0.003)


def test_position_control_tracks_a_trajectory_and_runs_faster_than_real_time(sim):
    sim.reset()
    kin = Pr2Kinematics()
    q0 = sim.home_configuration(0)
    q1 = np.array([0.5, 0.2, 0.6, -1.5, 0.3, -1.0, 0.5])
    t = np.linspace(0, 3.0, 151)[1:]
    s = t / 3.0
    s = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    q = q0 + (q1 - q0) * s[:, None]
    assert sim.execute(0, t, q, gripper=np.full(len(t), 0.05))   # speed: benchmarks/bench_latency.py
    sim.step(60)
    np.testing.assert_allclose(sim.arm_positions(0), q1, atol=0.01)
    assert np.linalg.norm(sim.ee_pose(0)[:3] - kin.fk(0, q1)[:3]) < 0.005
    assert abs(sim.gripper_opening(0) - 0.05) < 0.003


def test_hold_stops_at_once_and_stop_event_interrupts(sim):
    sim.reset()
    q0 = sim.home_configuration(0)
    q1 = np.array([0.5, 0.2, 0.6, -1.5, 0.3, -1.0, 0.5])
    t = np.linspace(0.02, 4.0, 200)
    q = q0 + (q1 - q0) * (t / 4.0)[:, None]
    stop = threading.Event()
    calls = []

    def on_step(s):
        calls.append(s.time)
        if len(calls) == 240:
            stop.set()

    assert sim.execute(0, t, q, stop_event=stop, on_step=on_step) is False
    assert not sim.trajectory_active(0)
    held = sim.arm_positions(0)
    sim.step(240)
    assert np.max(np.abs(sim.arm_positions(0) - held)) < 0.03
    assert np.max(np.abs(sim.arm_positions(0) - q1)) > 0.3      # did not go on to the goal


def test_time_advances_by_fixed_steps():
    s = Pr2Sim(load_scene("pick_and_place"), physics_hz=200)
    try:
        s.step(50)
        assert s.time == pytest.approx(0.25)
        s.reset()
        assert s.time == pytest.approx(0.25)                  # /clock never goes backwards
    finally:
        s.close()


def test_bad_trajectories_raise(sim):
    with pytest.raises(ValueError, match="trajectory needs times \\(N,\\) and q \\(N, 7\\)"):
        sim.execute(0, [0.1, 0.2], np.zeros((3, 7)))
    with pytest.raises(ValueError, match="times must start at >= 0 and increase strictly"):
        sim.execute(0, [0.2, 0.1], np.zeros((2, 7)))
    with pytest.raises(ValueError, match="arm targets must be 7 finite joint angles"):
        sim.set_arm_targets(0, [np.nan] * 7)


def test_gui_without_a_display_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="display"):
        Pr2Sim(load_scene("pick_and_place"), gui=True)


def test_targets_respect_joint_position_and_velocity_limits(sim):
    sim.reset()
    q0 = sim.arm_positions(0)
    target = q0.copy()
    target[3] = 1.0          # elbow flex beyond its upper limit 0
    target[0] = q0[0] - 1.0  # shoulder pan: a 1 rad jump
    sim.set_arm_targets(0, target)
    vmax_pan = 3.48
    peak, elbow_max = 0.0, -np.inf
    for _ in range(240):
        sim.step()
        peak = max(peak, abs(sim.joint_velocities()[3]))
        elbow_max = max(elbow_max, sim.arm_positions(0)[3])
    assert elbow_max < 0.005                                     # no overshoot past the stop
    assert abs(sim.arm_positions(0)[3]) < 0.002                  # and it settles at the limit
    assert peak <= vmax_pan * 1.05                               # rate-limited at the PR2's 3.48 rad/s
    np.testing.assert_allclose(sim.arm_positions(0)[0], q0[0] - 1.0, atol=0.02)   # ... but gets there
