"""The scripted teacher: each task completes in the simulator, in several configurations, with
seeded human-like variation, no pauses between steps, the structural variants and corrections."""
import threading

import numpy as np
import pytest

from lfd_data.geometry import quat_to_matrix
from lfd_sim_bridge.kinematics import Pr2Kinematics
from lfd_sim_bridge.scene import load_scene
from lfd_sim_bridge.sim import Pr2Sim
from lfd_sim_bridge.teacher import TeacherError, scripted_demonstration


@pytest.fixture(scope="module")
def kin():
    return Pr2Kinematics()


@pytest.fixture(scope="module")
def pp():
    s = Pr2Sim(load_scene("pick_and_place"))
    yield s
    s.close()


@pytest.fixture(scope="module")
def wb():
    s = Pr2Sim(load_scene("whiteboard"))
    yield s
    s.close()


def _execute(sim, motions, **kw):
    held = set()

    def on_step(s):
        h = s.held_object(0)
        if h:
            held.add(h)
        if kw.get("on_step"):
            kw["on_step"](s)

    for m in motions:
        ok = sim.execute(m.arm, m.times, m.q, m.gripper, stop_event=kw.get("stop_event"), on_step=on_step)
        if not ok:
            return held, False
    sim.step(120)
    return held, True


def _red_on_green(sim):
    op = sim.object_poses()
    red, green = op["red_block"], op["green_block"]
    on_top = green[2] + 0.03 + 0.0225
    return np.linalg.norm(red[:2] - green[:2]) < 0.015 and abs(red[2] - on_top) < 0.006


def _check_motion(m):
    assert m.arm == 0
    assert np.all(np.diff(m.times) > 0) and m.times[0] == 0.0
    assert m.q.shape == (len(m.times), 7) and m.gripper.shape == m.times.shape
    assert np.max(np.abs(np.diff(m.q, axis=0))) < 0.08             # smooth: no IK flips at 50 Hz


def _still_runs(m, kin, v_min=0.003):
    """[(t_start, t_end)] where the planned tool is (almost) still."""
    p = kin.fk(0, m.q)[:, :3]
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(m.times)
    runs, start = [], None
    for i, vi in enumerate(v):
        if vi < v_min and start is None:
            start = m.times[i]
        elif vi >= v_min and start is not None:
            runs.append((start, m.times[i]))
            start = None
    if start is not None:
        runs.append((start, m.times[-1]))
    return runs


def _check_no_pauses(m, kin):
    """No pause between steps: at every step boundary the tool is moving or only turning around
    (still for < 0.25 s); longer stillness only while the gripper acts (< 0.9 s)."""
    runs = _still_runs(m, kin)
    assert max(b - a for a, b in runs) < 0.9
    for _, t_b, _ in m.steps[1:]:
        for a, b in runs:
            if a - 0.02 <= t_b <= b + 0.02:
                assert b - a < 0.25, (t_b, a, b)


@pytest.mark.parametrize("cfg", [
    {},
    {"red_block": {"position": [0.52, 0.40], "yaw_deg": 35}, "green_block": {"position": [0.70, -0.02], "yaw_deg": -20}},
    {"red_block": {"position": [0.75, 0.22], "yaw_deg": -60}, "green_block": {"position": [0.58, 0.12], "yaw_deg": 10}},
])
def test_pick_and_place_in_several_configurations(pp, kin, cfg):
    pp.reset(load_scene("pick_and_place").with_object_poses(cfg))
    motions = scripted_demonstration("pick_and_place", pp, np.random.default_rng(len(cfg)), kinematics=kin)
    m = motions[0]
    _check_motion(m)
    assert [s[0] for s in m.steps] == ["reach_red", "grasp_lift", "return_home_1", "place", "return_home_2"]
    _check_no_pauses(m, kin)
    held, _ = _execute(pp, motions)
    assert held == {"red_block"}
    assert _red_on_green(pp)
    assert pp.held_object(0) is None
    np.testing.assert_allclose(pp.arm_positions(0), pp.home_configuration(0), atol=0.05)


def test_variation_is_seeded_and_human_like(kin):
    scene = load_scene("pick_and_place")
    a = scripted_demonstration("pick_and_place", scene, 1, kinematics=kin)[0]
    b = scripted_demonstration("pick_and_place", scene, 1, kinematics=kin)[0]
    c = scripted_demonstration("pick_and_place", scene, 2, kinematics=kin)[0]
    np.testing.assert_array_equal(a.q, b.q)
    assert abs(a.duration - c.duration) > 0.1                    # different timing per seed
    assert not np.allclose(a.poses[0:200:10], c.poses[0:200:10], atol=0.01)   # and different paths
    # paths are not straight lines: the transfer to the red block bows away from the chord
    p = a.poses[:, :3]
    reach = [s for s in a.steps if s[0] == "reach_red"][0]
    i0, i1 = 0, int(np.searchsorted(a.times, reach[2] * 0.8))
    chord = p[i1] - p[i0]
    dev = np.linalg.norm(np.cross(p[i0:i1] - p[i0], chord / np.linalg.norm(chord)), axis=1)
    assert dev.max() > 0.01
    # steps overlap (blended), rather than stopping and starting
    overlaps = [a.steps[i][2] - a.steps[i + 1][1] for i in range(len(a.steps) - 1)]
    assert max(overlaps) > 0.05


def test_fast_variant_is_faster(kin):
    scene = load_scene("pick_and_place")
    normal = np.mean([scripted_demonstration("pick_and_place", scene, s, kinematics=kin)[0].duration for s in range(3)])
    fast = np.mean([scripted_demonstration("pick_and_place", scene, s, variant="fast", kinematics=kin)[0].duration
                    for s in range(3)])
    assert fast < 0.75 * normal


def test_correction_from_current_state_carries_on_with_the_place(pp, kin):
    pp.reset()
    m = scripted_demonstration("pick_and_place", pp, 5, kinematics=kin)[0]
    t_home = [s for s in m.steps if s[0] == "return_home_1"][0][1]
    stop = threading.Event()
    t0 = pp.time
    _execute(pp, [m], stop_event=stop, on_step=lambda s: stop.set() if s.time - t0 > t_home + 0.5 else None)
    assert pp.held_object(0) == "red_block"
    rest = scripted_demonstration("pick_and_place", pp, 6, kinematics=kin, from_current_state=True)
    assert [s[0] for s in rest[0].steps] == ["place", "return_home_2"]
    np.testing.assert_allclose(rest[0].q[0], pp.arm_positions(0), atol=1e-9)    # starts where the arm is
    held, _ = _execute(pp, rest)
    assert _red_on_green(pp)
    again = scripted_demonstration("pick_and_place", pp, 7, kinematics=kin, from_current_state=True)
    assert [s[0] for s in again[0].steps] == ["return_home"]


def _pen_tip(sim):
    p = sim.object_poses()["marker"]
    R = quat_to_matrix(p[3:])
    return p[:3] - R[:, 2] * 0.075, np.degrees(np.arccos(min(1.0, abs(R[2, 2]))))


def test_whiteboard_draws_an_x_in_the_robot_checkbox(wb, kin):
    for seed, cfg in [(0, {}), (1, {"marker_holder": {"position": [0.55, 0.40], "yaw_deg": 20},
                                    "whiteboard": {"position": [0.74, -0.02], "yaw_deg": 10}})]:
        wb.reset(load_scene("whiteboard").with_object_poses(cfg))
        box = wb.object_poses()["checkbox_robot"]
        m = scripted_demonstration("whiteboard", wb, seed, kinematics=kin)[0]
        _check_motion(m)
        assert [s[0] for s in m.steps] == ["reach_marker", "grasp_lift", "draw_x"]
        _check_no_pauses(m, kin)
        draw = [s for s in m.steps if s[0] == "draw_x"][0]
        t0 = wb.time
        touches = []

        def on_step(s):
            if draw[1] <= s.time - t0 <= draw[2]:
                tip, tilt = _pen_tip(s)
                if tip[2] - (box[2] + 0.001) < 0.006:
                    touches.append((*(tip[:2] - box[:2]), tilt))

        held, _ = _execute(wb, [m], on_step=on_step)
        assert held == {"marker"}
        t = np.array(touches)
        assert len(t) > 100                                   # the tip is on the board for the strokes
        assert np.max(np.abs(t[:, :2])) < 0.02                # ... inside the robot checkbox's area
        assert np.ptp(t[:, 0]) > 0.015 and np.ptp(t[:, 1]) > 0.015   # both diagonals drawn
        assert t[:, 2].max() < 8.0                            # the pen stays upright in the hand


def test_whiteboard_correction_with_the_pen_in_hand_goes_on_to_draw(wb, kin):
    wb.reset()
    m = scripted_demonstration("whiteboard", wb, 4, kinematics=kin)[0]
    t_draw = [s for s in m.steps if s[0] == "draw_x"][0][1]
    stop = threading.Event()
    t0 = wb.time
    _execute(wb, [m], stop_event=stop, on_step=lambda s: stop.set() if s.time - t0 > t_draw - 0.2 else None)
    assert wb.held_object(0) == "marker"
    rest = scripted_demonstration("whiteboard", wb, 8, kinematics=kin, from_current_state=True)
    assert [s[0] for s in rest[0].steps] == ["draw_x"]
    box = wb.object_poses()["checkbox_robot"]
    touches = []

    def on_step(s):
        tip, _ = _pen_tip(s)
        if tip[2] - (box[2] + 0.001) < 0.006:
            touches.append(tip[:2] - box[:2])

    _execute(wb, rest, on_step=on_step)
    t = np.array(touches)
    assert len(t) > 100 and np.max(np.abs(t)) < 0.02


def test_whiteboard_over_head_variant_shares_the_first_steps(wb, kin):
    wb.reset()
    m = scripted_demonstration("whiteboard", wb, 3, variant="over_head", kinematics=kin)[0]
    assert [s[0] for s in m.steps] == ["reach_marker", "grasp_lift", "over_head"]
    held, _ = _execute(wb, [m])
    assert held == {"marker"} and wb.held_object(0) == "marker"
    assert wb.object_poses()["marker"][2] > 0.5              # above the head (head top ~0.5 m over the torso)


def test_teacher_errors(kin):
    scene = load_scene("pick_and_place")
    with pytest.raises(TeacherError, match="unknown task"):
        scripted_demonstration("juggle", scene, 0, kinematics=kin)
    with pytest.raises(TeacherError, match="variant"):
        scripted_demonstration("pick_and_place", scene, 0, variant="over_head", kinematics=kin)
    with pytest.raises(TeacherError, match="out of the left arm's reach"):
        scripted_demonstration("pick_and_place", scene.with_object_poses({"red_block": {"position": [1.05, -0.5]}}),
                               0, kinematics=kin)
    with pytest.raises(TeacherError, match="needs an object"):
        scripted_demonstration("whiteboard", scene, 0, kinematics=kin)


def test_scene_state_matches_the_simulator(kin):
    """Planning from a Scene (robot at home) sees the objects where the simulator has them."""
    from lfd_sim_bridge.teacher import state_from
    scene = load_scene("whiteboard")
    sim = Pr2Sim(scene)
    try:
        a, b = state_from(scene, kin), state_from(sim)
        for oid in scene.object_ids:
            np.testing.assert_allclose(a.object_poses[oid][:3], b.object_poses[oid][:3], atol=2e-3)
        np.testing.assert_allclose(a.arm_q[0], b.arm_q[0], atol=1e-6)
    finally:
        sim.close()
