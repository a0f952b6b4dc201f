"""The pick-and-place judge that decides every trial in the tests and in ``lfd demo`` (red block
resting on the green block, the green block upright on the table) says "failure" when the task
failed: a block beside the target, fallen, still held above it, off the table, the target knocked
over. (The whiteboard judge's failures: test_whiteboard.py; the table-assembly judge's:
lfd_sim_bridge's table-assembly tests.)"""
from __future__ import annotations

import numpy as np
import pytest

from lfd_data.geometry import quat_multiply

from lfd_sim_bridge.scene import load_scene, yaw_quat

from lfd_executive.demo import judge_pick_and_place

SCENE = load_scene("pick_and_place")
RED, GREEN = SCENE.object("red_block"), SCENE.object("green_block")
TOP = SCENE.table.height


def _pose(x, y, z, q=(0.0, 0.0, 0.0, 1.0)):
    return np.array([x, y, z, *q], float)


def _about_x(deg):
    a = np.radians(deg) / 2
    return np.array([np.sin(a), 0.0, 0.0, np.cos(a)])


def _on_green(dx=0.0, dy=0.0, dz=0.0, green=None, red_q=(0, 0, 0, 1)):
    g = _pose(0.65, 0.05, TOP + GREEN.half_height) if green is None else green
    r = _pose(g[0] + dx, g[1] + dy, g[2] + GREEN.half_height + RED.half_height + dz, red_q)
    return {"red_block": r, "green_block": g}


def test_red_on_green_is_a_success_also_turned():
    ok, detail = judge_pick_and_place(SCENE, _on_green())
    assert ok and "red block on the green block" in detail
    ok, _ = judge_pick_and_place(SCENE, _on_green(dx=0.03, dy=-0.02, red_q=yaw_quat(np.radians(40))))
    assert ok


@pytest.mark.parametrize("case, poses, reason", [
    ("beside the target", {"red_block": _pose(0.65, 0.05 + 0.10, TOP + RED.half_height),
                           "green_block": _pose(0.65, 0.05, TOP + GREEN.half_height)}, "not on the green block"),
    ("on its edge, beyond the top face", _on_green(dx=GREEN.half_extents[0] + 0.01), "not on the green block"),
    ("fallen off onto the table", {"red_block": _pose(0.72, 0.05, TOP + RED.half_height, _about_x(90)),
                                   "green_block": _pose(0.65, 0.05, TOP + GREEN.half_height)}, "not on the green block"),
    ("still held 3 cm above the target", _on_green(dz=0.03), "3.0 cm above its top"),
    ("pressed into the target", _on_green(dz=-0.025), "not on the green block"),
    ("off the table (on the floor)", {"red_block": _pose(0.65, 0.70, RED.half_height),
                                      "green_block": _pose(0.65, 0.05, TOP + GREEN.half_height)}, "not on the green block"),
    ("both pushed off the table, stacked", _on_green(green=_pose(0.65, 0.75, GREEN.half_height)),
     "green block is not on the table"),
    ("green block beyond the table edge", _on_green(green=_pose(1.2, 0.05, TOP + GREEN.half_height)),
     "green block is not on the table"),
    ("green block knocked over, red on it", _on_green(green=_pose(0.65, 0.05, TOP + GREEN.half_height,
                                                                   quat_multiply(_about_x(30), yaw_quat(0.0)))),
     "knocked over"),
    ("a block missing from the ground truth", {"green_block": _pose(0.65, 0.05, TOP + GREEN.half_height)},
     "ground truth lacks a block"),
])
def test_pick_and_place_failures_are_judged_failures(case, poses, reason):
    ok, detail = judge_pick_and_place(SCENE, poses)
    assert not ok, (case, detail)
    assert reason in detail, (case, detail)
