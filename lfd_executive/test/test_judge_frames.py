"""lfd demo judges pick-and-place trials on what the bridge publishes: /fiducials/ground_truth in
the TORSO frame (Pr2Sim.object_poses), converted to the world frame the judge's table is in."""
import numpy as np

from lfd_data.geometry import pose_compose, pose_inverse

from lfd_executive.demo import ground_truth_in_world, judge_pick_and_place


def test_the_judge_sees_the_bridges_torso_frame_ground_truth_in_the_world():
    from lfd_sim_bridge.kinematics import Pr2Kinematics
    from lfd_sim_bridge.scene import load_scene
    from lfd_sim_bridge.sim import Pr2Sim

    scene = load_scene("pick_and_place")
    kin = Pr2Kinematics()
    with Pr2Sim(scene) as sim:
        published = sim.object_poses()                     # what /fiducials/ground_truth carries
        torso_world = sim.torso_pose_world()
    world = ground_truth_in_world(scene, kin, published)
    for o in scene.objects:                                 # the scene's own (world) poses, settled
        np.testing.assert_allclose(world[o.id][:3], o.pose[:3], atol=0.01)
    ok, detail = judge_pick_and_place(scene, world)         # blocks side by side: a failure, of the right kind
    assert not ok and detail.startswith("red block not on the green block"), detail
    ok, detail = judge_pick_and_place(scene, published)     # torso-frame poses fed directly: "off the table"
    assert not ok and "not on the table" in detail
    # the red block set on the green one (world), published in the torso frame, judged a success
    green = world["green_block"]
    red = green.copy()
    red[2] += scene.object("green_block").half_height + scene.object("red_block").half_height + 0.002
    torso_inv = pose_inverse(torso_world)                  # through the simulator's own torso pose
    back = ground_truth_in_world(scene, kin, {"green_block": published["green_block"],
                                              "red_block": pose_compose(torso_inv, red)})
    ok, detail = judge_pick_and_place(scene, back)
    assert ok, detail
