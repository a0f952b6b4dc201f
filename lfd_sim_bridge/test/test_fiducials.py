"""ArUco fiducials: rendered head-camera images -> object poses in the torso frame."""
import numpy as np
import pytest

from lfd_data.geometry import quat_angle
from lfd_sim_bridge.fiducials import FiducialDetector, marker_image
from lfd_sim_bridge.kinematics import Pr2Kinematics
from lfd_sim_bridge.scene import load_scene
from lfd_sim_bridge.sim import Pr2Sim
from lfd_sim_bridge.teacher import down_quat


def test_marker_images_decode_to_their_ids():
    det = FiducialDetector(np.array([[500.0, 0, 200], [0, 500, 200], [0, 0, 1]]), {i: 0.05 for i in range(50)})
    for mid in (0, 1, 2, 10, 13, 49):
        img = np.full((400, 400), 255, np.uint8)
        m = marker_image(mid)
        img[80:80 + m.shape[0], 80:80 + m.shape[1]] = m
        corners, ids = det.detect_markers(np.repeat(img[:, :, None], 3, axis=2))
        assert ids == [mid]


@pytest.fixture(scope="module")
def pp_sim():
    s = Pr2Sim(load_scene("pick_and_place"))
    yield s
    s.close()


def _errors(sim, dets):
    gt = sim.object_poses()
    return {d.object_id: (np.linalg.norm(d.pose[:3] - gt[d.object_id][:3]),
                          np.degrees(quat_angle(d.pose[3:], gt[d.object_id][3:]))) for d in dets}


def test_pose_error_within_1cm_3deg_at_table_distance(pp_sim):
    base = load_scene("pick_and_place")
    rng = np.random.default_rng(11)
    n = 0
    for _ in range(6):
        cfg = {"red_block": {"position": [rng.uniform(0.5, 0.8), rng.uniform(0.15, 0.45)], "yaw_deg": rng.uniform(-45, 45)},
               "green_block": {"position": [rng.uniform(0.55, 0.8), rng.uniform(-0.1, 0.08)], "yaw_deg": rng.uniform(-45, 45)}}
        pp_sim.reset(base.with_object_poses(cfg))
        rgb, K, cam = pp_sim.render_head_camera()
        assert rgb.dtype == np.uint8 and rgb.shape == (base.camera.height, base.camera.width, 3)
        dets = FiducialDetector.for_scene(pp_sim.scene, K).detect(rgb, cam)
        errs = _errors(pp_sim, dets)
        assert set(errs) == {"red_block", "green_block"}
        for oid, (pe, re) in errs.items():
            assert pe < 0.01 and re < 3.0, (oid, pe, re)
            n += 1
    assert n == 12


def test_ambiguous_steep_view_is_resolved_upright(pp_sim):
    """At the image's left edge the red block's marker has two IPPE poses of nearly equal
    reprojection error (one tilted by ~95 deg); a fresh detector must report the upright one."""
    pp_sim.reset(load_scene("pick_and_place").with_object_poses(
        {"red_block": {"position": [0.6467, 0.4429], "yaw_deg": 25}}))
    rgb, K, cam = pp_sim.render_head_camera()
    det = FiducialDetector.for_scene(pp_sim.scene, K)
    corners, ids = det.detect_markers(rgb)
    cands = det.marker_pose_candidates(corners[ids.index(1)], 0.038)
    assert len(cands) == 2 and cands[1][1] < 1.6 * cands[0][1]          # genuinely ambiguous
    pe, re = _errors(pp_sim, det.detect(rgb, cam))["red_block"]
    assert pe < 0.01 and re < 3.0


def test_whiteboard_objects_are_detected_accurately():
    sim = Pr2Sim(load_scene("whiteboard"))
    try:
        rgb, K, cam = sim.render_head_camera()
        errs = _errors(sim, FiducialDetector.for_scene(sim.scene, K).detect(rgb, cam))
        assert set(errs) == {"marker_holder", "checkbox_robot", "checkbox_male", "checkbox_female"}
        for oid, (pe, re) in errs.items():
            assert pe < 0.01 and re < 3.0, (oid, pe, re)
    finally:
        sim.close()


def test_out_of_view_and_occluded_markers_are_not_detected(pp_sim):
    base = load_scene("pick_and_place")
    # red block beyond the camera's right edge, on the table
    pp_sim.reset(base.with_object_poses({"red_block": {"position": [0.5, -0.5]}}))
    rgb, K, cam = pp_sim.render_head_camera()
    ids = [d.object_id for d in FiducialDetector.for_scene(pp_sim.scene, K).detect(rgb, cam)]
    assert ids == ["green_block"]
    # the open gripper hovering over the red block hides its marker from the head camera
    pp_sim.reset()
    red = pp_sim.object_poses()["red_block"]
    kin = Pr2Kinematics()
    q = kin.ik(0, np.concatenate([red[:3] + [0, 0, 0.06], down_quat(0.0)]), pp_sim.arm_positions(0), restarts=8).q
    pp_sim.set_arm_targets(0, q)
    pp_sim.step(480)
    rgb, K, cam = pp_sim.render_head_camera()
    ids = [d.object_id for d in FiducialDetector.for_scene(pp_sim.scene, K).detect(rgb, cam)]
    assert "red_block" not in ids and "green_block" in ids


def test_detection_noise_is_realistic_not_zero(pp_sim):
    """Detection error comes from the image: it varies with the configuration, and it is never 0."""
    base = load_scene("pick_and_place")
    errs = []
    for x in (0.55, 0.65, 0.75):
        pp_sim.reset(base.with_object_poses({"red_block": {"position": [x, 0.3], "yaw_deg": 17}}))
        rgb, K, cam = pp_sim.render_head_camera()
        errs.append(_errors(pp_sim, FiducialDetector.for_scene(pp_sim.scene, K).detect(rgb, cam))["red_block"][0])
    assert min(errs) > 1e-5 and len(set(np.round(errs, 6))) == 3


def test_sensor_noise_is_seeded_and_jitters_detections():
    scene = load_scene("pick_and_place")
    a, b = Pr2Sim(scene, seed=1), Pr2Sim(scene, seed=1)
    try:
        img_a1, K, cam = a.render_head_camera()
        img_a2, _, _ = a.render_head_camera()
        img_b1, _, _ = b.render_head_camera()
        assert np.array_equal(img_a1, img_b1)                 # same seed, same noise
        assert not np.array_equal(img_a1, img_a2)             # a new frame, new noise
        det = FiducialDetector.for_scene(scene, K)
        p1 = {d.object_id: d.pose for d in det.detect(img_a1, cam)}
        p2 = {d.object_id: d.pose for d in det.detect(img_a2, cam)}
        assert set(p1) == set(p2) == {"red_block", "green_block"}
        jitter = max(np.linalg.norm(p1[k][:3] - p2[k][:3]) for k in p1)
        assert 0 < jitter < 0.005
    finally:
        a.close()
        b.close()


def test_bad_images():
    det = FiducialDetector(np.eye(3), {1: 0.03})
    assert det.detect(np.zeros((48, 64, 3), np.uint8), np.array([0, 0, 0, 0, 0, 0, 1.0])) == []
    with pytest.raises(ValueError, match="expected an 8-bit RGB or grey image, got float32"):
        det.detect(np.zeros((48, 64, 3), np.float32), np.array([0, 0, 0, 0, 0, 0, 1.0]))
    with pytest.raises(ValueError, match="K must be 3x3"):
        FiducialDetector(np.eye(2), {1: 0.03})


def test_reprojection_limit_is_chosen_from_pose_errors_in_plain_view():
    from lfd_sim_bridge.fiducials import choose_reprojection_limit

    err = [0.10, 0.20, 0.05, 0.60, 0.15]
    pos = [0.002, 0.004, 0.030, 0.050, 0.001]       # the third and fourth are bad (3 and 5 cm off)
    ang = [1.0, 1.0, 1.0, 1.0, 8.0]                 # the fifth is bad (8 deg)
    plain = [True, True, True, False, True]
    assert choose_reprojection_limit(err, pos, ang, plain, margin=1.5) == pytest.approx(0.30)
    with pytest.raises(ValueError, match="no good detection of an object in plain view"):
        choose_reprojection_limit(err, pos, ang, [False] * 5)


def test_objects_in_plain_view_over_the_workspace_are_reported_not_dropped():
    """A grid of block poses across the table (the configuration of issue 14 included): with the
    bridge's limit every block is detected within 1 cm; a marker dropped for its reprojection error
    is still reported (the bridge publishes those on /fiducials/rejected)."""
    from lfd_sim_bridge.fiducials import DEFAULT_MAX_REPROJECTION_ERROR
    from lfd_sim_bridge.scene import check_configuration

    base = load_scene("pick_and_place")
    sim = Pr2Sim(base, seed=3)
    try:
        det = FiducialDetector.for_scene(base, sim.camera_matrix(), max_reprojection_error=DEFAULT_MAX_REPROJECTION_ERROR)
        strict = FiducialDetector.for_scene(base, sim.camera_matrix(), max_reprojection_error=1e-4)
        issue = {"red_block": {"position": [0.63, 0.23], "yaw_deg": 15}, "green_block": {"position": [0.61, 0.08], "yaw_deg": 15}}
        configs = [issue]
        for x, y, yaw in ((0.58, -0.05, -25), (0.78, 0.12, 0), (0.58, 0.35, 30), (0.78, 0.35, -30)):
            configs.append({"red_block": {"position": [x, y], "yaw_deg": yaw},
                            "green_block": {"position": [x, y - 0.17 if y > 0 else y + 0.17], "yaw_deg": -yaw}})
        seen = 0
        for cfg in configs:
            sim.reset(check_configuration(base.with_object_poses(cfg)))
            sim.step(24)
            rgb, K, cam = sim.render_head_camera()
            dropped = []
            dets = det.detect(rgb, cam, rejected=dropped)
            assert dropped == [], (cfg, [(d.object_id, d.reprojection_error) for d in dropped])   # nothing in view dropped
            errors = _errors(sim, dets)
            assert all(pos <= 0.010 for pos, _ in errors.values()), (cfg, errors)
            seen += len(errors)
            if cfg is issue:
                assert sorted(errors) == ["green_block", "red_block"]
            rejected = []
            assert strict.detect(rgb, cam, rejected=rejected) == []
            assert sorted(d.object_id for d in rejected) == sorted(errors)   # reported, with their error
            assert all(d.reprojection_error > 1e-4 for d in rejected)
        assert seen >= 2 * len(configs) - 2   # (a block at the edge of the camera's view may be out of it)
    finally:
        sim.close()


def test_a_partly_hidden_marker_does_not_flip_to_the_wrong_ippe_solution():
    """The whiteboard teacher's arm over the marker holder (benchmarks/bench_fiducial_limit.py,
    teacher seed 1, frames 38 and 45): at frame 45 a corner is mislocated and the wrong IPPE solution
    (the holder tipped over by 112 deg) has the lower error, by a ratio of 1.88. The default
    ambiguity ratio makes it a history decision, and the history-consistent pose's error is over the
    limit: the marker is dropped and reported as rejected, not reported 112 deg off."""
    from lfd_sim_bridge.fiducials import DEFAULT_AMBIGUITY_RATIO, DEFAULT_MAX_REPROJECTION_ERROR

    scene = load_scene("whiteboard")
    K = np.array([[738.644049, 0.0, 320.0], [0.0, 738.644049, 239.5], [0.0, 0.0, 1.0]])
    cam = np.array([0.18076, 0.050514, 0.403647, 0.743106, -0.577203, 0.20769, -0.267384])
    truth = np.array([0.63, 0.34, -0.198175, 0.0, 0.0, 0.0, 1.0])   # the holder, upright (ground truth)
    frame38 = np.array([[134.8993, 234.3627], [166.6267, 240.2643], [171.6258, 261.3368], [141.3937, 254.8993]])
    frame45 = np.array([[137.9405, 234.6995], [166.6591, 240.4005], [171.6095, 261.2719], [140.6098, 254.8445]])

    def run(ratio):
        det = FiducialDetector.for_scene(scene, K, max_reprojection_error=DEFAULT_MAX_REPROJECTION_ERROR, ambiguity_ratio=ratio)
        first, ok = det.estimate(frame38, 10, cam)
        assert ok and first.object_id == "marker_holder" and np.linalg.norm(first.pose[:3] - truth[:3]) < 0.01
        return det.estimate(frame45, 10, cam)

    old, accepted = run(1.6)   # the earlier setting: reported, tipped over
    assert accepted and np.degrees(quat_angle(old.pose[3:], truth[3:])) > 100 and old.reprojection_error < 0.5
    d, accepted = run(DEFAULT_AMBIGUITY_RATIO)
    assert not accepted and d.reprojection_error > DEFAULT_MAX_REPROJECTION_ERROR   # (goes to /fiducials/rejected)
    assert np.degrees(quat_angle(d.pose[3:], truth[3:])) < 10
