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
    bridge's limit and support constraint every block is detected within 1 cm; a marker dropped for its reprojection error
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
            dets = det.detect(rgb, cam, rejected=dropped, torso_in_world=sim.torso_pose_world())   # (as the bridge)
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


WB_K = np.array([[738.644049, 0.0, 320.0], [0.0, 738.644049, 239.5], [0.0, 0.0, 1.0]])
WB_CAM = np.array([0.18076, 0.050514, 0.403647, 0.743106, -0.577204, 0.20769, -0.267383])   # head camera in the torso frame
WB_TORSO = np.array([-0.05, 0.0, 0.990675, 0.0, 0.0, 0.0, 1.0])                              # the torso in the world


@pytest.mark.parametrize("case, marker, truth, corners, before_mm", [
    # plain view: the small marker on the holder's front face at the grid's far edge, 13 mm too deep
    ("grid whiteboard, holder at (0.64, 0.40) yaw -20 (world)", 10, [0.69, 0.40, -0.198175, 0.0, 0.0, -0.173648, 0.984808],
     [[103.7944, 177.4942], [126.785, 190.2872], [132.7512, 211.5046], [110.4111, 198.6677]], 13),
    # the teacher's arm over a corner of the checkbox's marker on the whiteboard (teacher seed 1, frame 61)
    ("teacher whiteboard seed 1 frame 61, checkbox_male", 12, [0.77, 0.06, -0.227675, 0.0, 0.0, 0.0, 1.0],
     [[371.2873, 179.1698], [402.4082, 184.9205], [399.0305, 209.9013], [364.3957, 203.4717]], 29),
])
def test_a_detection_inside_its_support_is_moved_back_along_the_viewing_ray(case, marker, truth, corners, before_mm):
    """Two of the 9 wrong detections the reprojection limit and the ambiguity ratio accepted
    (benchmarks/bench_fiducial_limit.py; measured corners): both off along the viewing ray, the
    object sunk into the table / whiteboard. With the torso's pose (the support constraint) the
    pose is moved back onto its support and is within 3 mm; without it, as before."""
    from lfd_sim_bridge.fiducials import DEFAULT_MAX_REPROJECTION_ERROR

    det = FiducialDetector.for_scene(load_scene("whiteboard"), WB_K, max_reprojection_error=DEFAULT_MAX_REPROJECTION_ERROR)
    truth, corners = np.array(truth), np.array(corners)
    old, accepted = det.estimate(corners, marker, WB_CAM)
    assert accepted and old.support_correction == 0.0
    assert np.linalg.norm(old.pose[:3] - truth[:3]) == pytest.approx(before_mm / 1000, abs=0.001)
    det.reset()
    d, accepted = det.estimate(corners, marker, WB_CAM, WB_TORSO)
    assert accepted and d.reprojection_error == old.reprojection_error
    assert np.linalg.norm(d.pose[:3] - truth[:3]) < 0.003, (case, d.pose, truth)
    assert d.support_correction == pytest.approx(np.linalg.norm(d.pose[:3] - old.pose[:3]))
    ray = old.marker_pose[:3] - WB_CAM[:3]
    moved = d.pose[:3] - old.pose[:3]
    assert moved @ ray < 0 and np.linalg.norm(np.cross(moved, ray)) < 1e-9   # along the ray, toward the camera
    assert np.allclose(d.marker_pose[:3] - old.marker_pose[:3], moved) and np.allclose(d.pose[3:], old.pose[3:])


def test_a_detection_above_its_support_is_left_alone():
    """An object held above the table (here: the table 10 cm lower) is not moved: the constraint
    only says an object cannot be inside what it stands on."""
    from lfd_sim_bridge.fiducials import Support

    det = FiducialDetector.for_scene(load_scene("whiteboard"), WB_K)
    corners = np.array([[103.7944, 177.4942], [126.785, 190.2872], [132.7512, 211.5046], [110.4111, 198.6677]])
    free, _ = det.estimate(corners, 10, WB_CAM)
    det.supports[10] = Support(det.supports[10].height - 0.10, det.supports[10].shape, det.supports[10].size)
    d, _ = det.estimate(corners, 10, WB_CAM, WB_TORSO)
    assert d.support_correction == 0.0 and np.array_equal(d.pose, free.pose)


def test_supports_and_lowest_points_from_the_scene():
    from lfd_sim_bridge.fiducials import Support, scene_supports
    wb = load_scene("whiteboard")
    sup = scene_supports(wb)
    assert sup[10].height == wb.table.height                          # the holder stands on the table
    assert sup[12].height == pytest.approx(wb.object("whiteboard").top_z)   # a checkbox lies on the whiteboard
    holder = wb.object("marker_holder")
    assert sup[10].lowest(holder.pose) == pytest.approx(wb.table.height)    # resting: its bottom on the table
    box = Support(0.0, "box", (0.04, 0.04, 0.02))
    tilt = np.array([0, 0, 0, np.sin(np.pi / 4 / 2), 0, 0, np.cos(np.pi / 4 / 2)])   # 45 deg about x
    assert box.lowest(np.array([0, 0, 1.0, 0, 0, np.sin(0.35), np.cos(0.35)])) == pytest.approx(0.99)
    assert box.lowest(np.r_[0, 0, 1.0, tilt[3:]]) == pytest.approx(1.0 - (0.02 + 0.01) / np.sqrt(2))
    cyl = Support(0.0, "cylinder", (0.012, 0.15))
    assert cyl.lowest(np.r_[0, 0, 1.0, tilt[3:]]) == pytest.approx(1.0 - (0.075 + 0.012) / np.sqrt(2))
    leg = Support(0.0, "leg", (0.05, 0.40, 0.008, 0.03))
    assert leg.lowest(np.array([0, 0, 1.0, 0, 0, 0, 1])) == pytest.approx(1.0 - 0.20 - 0.03)   # on its screw's tip
    side = np.array([0, 0, 1.0, np.sin(np.pi / 4), 0, 0, np.cos(np.pi / 4)])                     # lying on its side
    assert leg.lowest(side) == pytest.approx(1.0 - 0.025)


def test_the_lying_legs_ambiguous_marker_is_resolved_to_the_leg_lying_not_tipped_up():
    """The table-assembly leg lies on its side, its 3 cm marker on the upward face (its z, the
    leg's axis, horizontal). A far-away leg's marker (trial group "far away", the leg at (0.83,
    0.32) yaw 50 deg in the world; measured corners, benchmarks/bench_fiducial_limit.py --table)
    has two IPPE poses of close reprojection error: a fresh detector must take the one with the leg
    resting as the scene places it. With the object's z as the prior (as for the upright objects),
    it took the other: the leg tipped up, 105 deg and 74 mm off, its error 0.13 px, inside the limit."""
    from lfd_sim_bridge.fiducials import DEFAULT_AMBIGUITY_RATIO, DEFAULT_MAX_REPROJECTION_ERROR

    scene = load_scene("table_assembly")
    truth = np.array([0.880001, 0.320001, -0.220694, 0.640848, 0.298855, 0.298818, 0.640865])   # the leg, torso frame
    corners = np.array([[299.362457, 61.037346], [312.423645, 72.534309], [293.687073, 80.984711], [280.625214, 69.415932]])
    det = FiducialDetector.for_scene(scene, WB_K, max_reprojection_error=DEFAULT_MAX_REPROJECTION_ERROR)
    (_, e0), (_, e1) = det.marker_pose_candidates(corners, 0.03)
    assert e1 < DEFAULT_AMBIGUITY_RATIO * e0                                   # genuinely ambiguous
    d, accepted = det.estimate(corners, 21, WB_CAM, WB_TORSO)
    assert accepted and d.object_id == "leg"
    assert np.linalg.norm(d.pose[:3] - truth[:3]) < 0.005 and np.degrees(quat_angle(d.pose[3:], truth[3:])) < 2
    z_prior = FiducialDetector.for_scene(scene, WB_K, max_reprojection_error=DEFAULT_MAX_REPROJECTION_ERROR, rest_up={})
    old, accepted = z_prior.estimate(corners, 21, WB_CAM, WB_TORSO)
    assert accepted and np.degrees(quat_angle(old.pose[3:], truth[3:])) > 60   # the fault this prior removes


def test_rest_up_is_the_objects_z_except_for_the_lying_leg():
    """The prior is unchanged for every object that rests upright (all of pick_and_place and
    whiteboard, and the tabletop); the leg's is its upward (+y) face."""
    from lfd_sim_bridge.fiducials import scene_rest_up

    for name in ("pick_and_place", "whiteboard"):
        for mid, up in scene_rest_up(load_scene(name)).items():
            assert np.allclose(up, [0, 0, 1], atol=1e-9), (name, mid, up)
    ta = scene_rest_up(load_scene("table_assembly"))
    assert np.allclose(ta[20], [0, 0, 1], atol=1e-9) and np.allclose(ta[21], [0, 1, 0], atol=1e-6)


def test_the_floor_collides_but_is_not_in_the_head_cameras_image():
    """The floor is not drawn (PyBullet draws a body without a visual shape with its collision
    shape, which nearly doubled the render time): the image is the same as with no floor at all,
    and the floor still holds what falls on it."""
    import pybullet as pb

    scene = load_scene("pick_and_place")
    a, b = Pr2Sim(scene, seed=4), Pr2Sim(scene, seed=4)
    try:
        pb.removeBody(b._ground, physicsClientId=b._cid)
        img_a, _, _ = a.render_head_camera()
        img_b, _, _ = b.render_head_camera()
        assert np.array_equal(img_a, img_b)
        assert pb.getCollisionShapeData(a._ground, -1, physicsClientId=a._cid)[0][2] == pb.GEOM_BOX
    finally:
        a.close()
        b.close()
