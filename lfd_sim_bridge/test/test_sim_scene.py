"""Scenes from YAML: the built-ins, moving objects, round trips, configuration files, errors."""
import numpy as np
import pytest

from lfd_sim_bridge.scene import SceneError, load_configurations, load_scene, quat_yaw


def test_builtin_pick_and_place_matches_the_thesis_scene():
    s = load_scene("pick_and_place")
    red, green = s.object("red_block"), s.object("green_block")
    assert red.size[0] < green.size[0] and red.mass < green.mass          # small red, larger heavier green
    assert red.rgba[0] > 0.8 and green.rgba[1] > 0.6
    assert red.pose[2] == pytest.approx(s.table.height + red.size[2] / 2)  # resting on the table
    assert s.marker_sizes == {1: 0.038, 2: 0.075}


def test_builtin_whiteboard_has_pen_holder_and_three_checkboxes_with_fiducials():
    s = load_scene("whiteboard")
    assert {"marker", "marker_holder", "checkbox_robot", "checkbox_male", "checkbox_female"} <= set(s.object_ids)
    assert s.object("marker").marker is None and s.object("marker_holder").marker.face == "front"
    for cb in ("checkbox_robot", "checkbox_male", "checkbox_female"):
        off = s.object(cb).marker.offset
        assert off[1] == pytest.approx(0.015 + 0.0254 + 0.04 * 7 / 6 / 2, abs=1e-3)   # one inch to the left


def test_with_object_poses_moves_objects_and_their_attachments():
    s = load_scene("whiteboard")
    s2 = s.with_object_poses({"marker_holder": {"position": [0.55, 0.25], "yaw_deg": 30},
                              "whiteboard": {"position": [0.70, -0.02]}})
    h = s2.object("marker_holder")
    assert h.pose[:2] == pytest.approx([0.55, 0.25]) and np.degrees(quat_yaw(h.pose[3:])) == pytest.approx(30)
    pen = s2.object("marker")
    assert pen.pose[:2] == pytest.approx([0.55, 0.25], abs=1e-9)             # pen follows its holder
    d_old = s.object("checkbox_robot").pose[:2] - s.object("whiteboard").pose[:2]
    d_new = s2.object("checkbox_robot").pose[:2] - s2.object("whiteboard").pose[:2]
    assert d_new == pytest.approx(d_old)                                     # checkboxes follow the board
    assert s.object("marker_holder").pose[:2] == pytest.approx([0.58, 0.34])  # original untouched
    q = [0, 0, np.sin(0.25), np.cos(0.25)]
    s3 = load_scene("pick_and_place").with_object_poses({"red_block": [0.6, 0.2, 0.8, *q]})
    assert s3.object("red_block").pose == pytest.approx([0.6, 0.2, 0.8, *q])


def test_to_yaml_round_trip(tmp_path):
    s = load_scene("whiteboard").with_object_poses({"checkbox_robot": {"position": [0.65, 0.10], "yaw_deg": -10}})
    p = tmp_path / "scene.yaml"
    p.write_text(s.to_yaml())
    s2 = load_scene(p)
    assert s2.object_ids == s.object_ids
    for a, b in zip(s.objects, s2.objects):
        assert a.pose == pytest.approx(b.pose, abs=1e-6) and a.size == b.size and a.attached_to == b.attached_to
        if a.marker:
            assert a.marker.id == b.marker.id and a.marker.offset == pytest.approx(b.marker.offset, abs=1e-6)


def test_configurations_file(tmp_path):
    p = tmp_path / "configs.yaml"
    p.write_text("scene: pick_and_place\nconfigurations:\n"
                 "  - red_block: {position: [0.62, 0.28], yaw_deg: 10}\n    green_block: {position: [0.70, 0.02]}\n"
                 "  - red_block: {position: [0.55, 0.20]}\n")
    name, configs = load_configurations(p)
    assert name == "pick_and_place" and len(configs) == 2
    s = load_scene(name).with_object_poses(configs[0])
    assert s.object("red_block").pose[:2] == pytest.approx([0.62, 0.28])


@pytest.mark.parametrize("text, match", [
    ("objects: [{id: a, shape: sphere, size: [1, 1, 1]}]", "shape"),
    ("objects: [{id: a, shape: box, size: [1, 1]}]", "size"),
    ("objects: [{id: a, size: [0.1, 0.1, 0.1]}, {id: a, size: [0.1, 0.1, 0.1]}]", "duplicate"),
    ("objects: [{id: a, size: [0.1, 0.1, 0.1], marker: {id: 99, size: 0.05}}]", "marker id"),
    ("objects: [{id: a, size: [0.1, 0.1, 0.1], pose: {position: [0.5, .nan]}}]", "finite"),
    ("objects: [{id: a, size: [0.1, 0.1, 0.1], attached_to: b}]", "attached_to"),
    ("robot: {torso_lift: 0.5}", "torso_lift"),
    ("objects: [{id: a, size: [0.1, 0.1, 0.1]", "YAML"),
])
def test_bad_scene_files_give_clear_errors(tmp_path, text, match):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(SceneError, match=match) as e:
        load_scene(p)
    assert "bad.yaml" in str(e.value)


def test_unknown_scene_and_object():
    with pytest.raises(SceneError, match="built-in scenes"):
        load_scene("no_such_scene")
    with pytest.raises(SceneError, match="no object 'blue_block'"):
        load_scene("pick_and_place").with_object_poses({"blue_block": {"position": [0.5, 0.5]}})
