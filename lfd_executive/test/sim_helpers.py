"""Helpers of lfd_executive's in-process tests."""
from __future__ import annotations


def sim_world(scene_name: str):
    """Yields (scene, in-process PyBullet PR2, kinematics) for a module's replays; closes the sim."""
    from lfd_sim_bridge.kinematics import Pr2Kinematics
    from lfd_sim_bridge.scene import load_scene
    from lfd_sim_bridge.sim import Pr2Sim

    scene = load_scene(scene_name)
    sim = Pr2Sim(scene)
    try:
        yield scene, sim, Pr2Kinematics()
    finally:
        sim.close()
