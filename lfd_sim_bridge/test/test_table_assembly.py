"""The table assembly's screw joint, judge and scene (thesis Ch. 5.4.1), driven by a "hand" (a
fixed constraint moved step by step) instead of the arms, so every case takes a second or two."""
import numpy as np
import pybullet as pb
import pytest

from lfd_data.geometry import matrix_to_quat, pose_compose
from lfd_sim_bridge import table_assembly as ta
from lfd_sim_bridge.fiducials import FiducialDetector
from lfd_sim_bridge.scene import load_scene
from lfd_sim_bridge.sim import Pr2Sim


@pytest.fixture(scope="module")
def sim():
    s = Pr2Sim(load_scene("table_assembly"))
    yield s
    s.close()


def _rz(psi):
    return list(matrix_to_quat(np.array([[np.cos(psi), -np.sin(psi), 0], [np.sin(psi), np.cos(psi), 0], [0, 0, 1.0]])))


class Hand:
    """Holds the leg upright by a capped fixed constraint and moves it (world frame)."""

    def __init__(self, sim, offset_xy, tilt_deg=0.0):
        sim.reset()
        self.sim, self.c = sim, sim._cid
        self.leg = sim._bodies[ta.LEG_ID]
        top = sim.world_object_poses()[ta.TABLETOP_ID]
        self.hole = pose_compose(top, np.r_[ta.HOLE_IN_TOP, 0, 0, 0, 1])[:3]
        self.tilt = np.deg2rad(tilt_deg)
        # the leg's centre for its tip 1 cm above the hole (+ offset), upright (or tilted about x)
        self.pos = self.hole + np.r_[offset_xy, 0.01] + self._centre_from_tip()
        self.psi = 0.0
        pb.resetBasePositionAndOrientation(self.leg, list(self.pos), self._q(), physicsClientId=self.c)
        self.k = pb.createConstraint(self.leg, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], [0, 0, 0], list(self.pos),
                                     [0, 0, 0, 1], self._q(), physicsClientId=self.c)
        self._set()

    def _centre_from_tip(self):
        d = ta.LEG_LENGTH / 2 + ta.SCREW_LENGTH
        return np.array([0.0, -np.sin(self.tilt) * d, np.cos(self.tilt) * d])

    def _q(self):
        qx = [np.sin(self.tilt / 2), 0, 0, np.cos(self.tilt / 2)]
        from lfd_data.geometry import quat_multiply
        return list(quat_multiply(np.array(_rz(self.psi)), np.array(qx)))

    def _set(self):
        pb.changeConstraint(self.k, list(self.pos), self._q(), maxForce=100, physicsClientId=self.c)

    def move(self, dz=0.0, turns=0.0, seconds=1.0):
        n = int(seconds / self.sim.dt)
        for _ in range(n):
            self.pos = self.pos + np.r_[0, 0, dz / n]
            self.psi -= 2 * np.pi * turns / n        # clockwise seen from above
            self._set()
            self.sim.step()

    def screw_down(self, turns, seconds_per_turn=1.0):
        """Turn clockwise, following the thread down by the pitch per turn."""
        self.move(dz=-ta.PITCH * turns, turns=turns, seconds=seconds_per_turn * turns)

    def release(self, nudge=0.0):
        pb.removeConstraint(self.k, physicsClientId=self.c)
        if nudge:
            p = pb.getBasePositionAndOrientation(self.leg, physicsClientId=self.c)[0]
            pb.applyExternalForce(self.leg, -1, [nudge, 0, 0], list(np.add(p, [0, 0, 0.1])), pb.WORLD_FRAME,
                                  physicsClientId=self.c)
        self.sim.step(int(2.0 / self.sim.dt))


def _touch_down(sim, offset_xy, tilt_deg=0.0):
    hand = Hand(sim, offset_xy, tilt_deg)
    hand.move(dz=-0.0115, seconds=0.8)          # the tip to 1.5 mm below the mouth: resting on the board
    return hand


def test_scene_objects_and_their_fiducials_are_seen_by_the_head_camera(sim):
    sim.reset()
    sc = sim.scene
    assert sc.object(ta.LEG_ID).shape == "leg" and sc.object(ta.TABLETOP_ID).mass == ta.TABLETOP_MASS
    rgb, K, cam = sim.render_head_camera()
    seen = {d.object_id: d for d in FiducialDetector.for_scene(sc, K).detect(rgb, cam)}
    truth = sim.object_poses()
    assert set(seen) == {ta.LEG_ID, ta.TABLETOP_ID}
    for oid, d in seen.items():
        assert np.linalg.norm(d.pose[:3] - truth[oid][:3]) < 0.01


@pytest.mark.parametrize("offset_mm, tilt_deg, engaged", [
    ((2.0, 0.0), 0.0, True), ((0.0, 2.5), 6.0, True),            # within 3 mm and 10 deg
    ((4.5, 0.0), 0.0, False), ((0.0, 0.0), 14.0, False),          # beside the hole / leaning
])
def test_screw_engages_only_within_the_holes_tolerance(sim, offset_mm, tilt_deg, engaged):
    hand = _touch_down(sim, np.array(offset_mm) / 1000, tilt_deg)
    st = sim.table_assembly.screw.state
    assert st.engaged == engaged, st.events
    m = sim.table_assembly.screw.measure()
    if not engaged:     # the screw rests on the board's surface instead
        assert abs(m["depth"]) < 0.003
    hand.release()


def test_each_turn_advances_by_the_pitch_and_four_turns_make_it_tight(sim):
    hand = _touch_down(sim, np.array([0.001, -0.001]))
    screw = sim.table_assembly.screw
    assert screw.state.engaged and abs(screw.measure()["depth"] - ta.PILOT_DEPTH) < 0.001
    depths = []
    for _ in range(3):
        hand.screw_down(1.0)
        depths.append(screw.measure()["depth"])
    assert np.allclose(np.diff([ta.PILOT_DEPTH] + depths), ta.PITCH, atol=0.0004), depths
    assert not screw.state.tight and screw.state.standing
    hand.screw_down(0.9)
    assert not screw.state.tight                      # 3.9 turns
    hand.screw_down(0.15)
    assert screw.state.tight and abs(screw.state.turns - ta.TURNS_TO_TIGHT) < 0.02
    assert abs(screw.measure()["depth"] - ta.SCREW_LENGTH) < 0.001
    # tight: turning further does not drive it deeper
    hand.move(turns=0.25, seconds=0.3)
    assert abs(screw.measure()["depth"] - ta.SCREW_LENGTH) < 0.0015
    sim.table_assembly.screw.state.leg_ever_held = True        # (the hand stands in for a gripper)
    hand.release(nudge=3.0)
    m = screw.measure()
    assert m["tilt_deg"] < 1.0 and m["lateral"] < 0.001         # the released tight leg stands
    v = ta.judge(sim)
    assert v.success, v


def test_loose_leg_falls_when_released_and_the_judge_says_why(sim):
    hand = _touch_down(sim, np.array([0.0, 0.0]))
    hand.screw_down(1.0)                               # 5 mm: under the 9.5 mm it needs to stand
    screw = sim.table_assembly.screw
    assert screw.state.engaged and not screw.state.standing
    screw.state.leg_ever_held = True
    hand.release(nudge=1.0)                            # the gripper opening nudges it
    assert screw.measure()["tilt_deg"] > 45
    v = ta.judge(sim)
    assert not v.success and v.reason.startswith("leg fell"), v


def test_judge_names_the_failure(sim):
    sim.reset()
    v = ta.judge(sim)
    assert not v.success and v.reason.startswith("missed grasp")
    assert ta.judge(sim, teacher_error="the leg is too far").reason.startswith("out of reach")
    hand = _touch_down(sim, np.array([0.006, 0.0]))     # stands on its screw beside the hole
    screw = sim.table_assembly.screw
    screw.state.leg_ever_held = True
    hand.release()
    v = ta.judge(sim)
    assert not v.success and v.reason.startswith(("screw not engaged", "leg dropped")), v
    sim.reset()
    pb.resetBasePositionAndOrientation(sim._bodies[ta.LEG_ID], [0.6, 0.9, 0.3], [0, 0, 0, 1], physicsClientId=sim._cid)
    screw.state.leg_ever_held = True
    assert ta.judge(sim).reason.startswith("off the table")


def test_trial_group_configurations_keep_the_leg_clear_of_the_tabletop():
    rng = np.random.default_rng(0)
    scene = load_scene("table_assembly")
    for group, g in ta.TRIAL_GROUPS.items():
        for _ in range(20):
            c = ta.random_configuration(group, rng)
            moved = scene.with_object_poses(c)
            leg = moved.object(ta.LEG_ID).pose
            assert g["x"][0] <= leg[0] <= g["x"][1] and g["y"][0] <= leg[1] <= g["y"][1]
            assert g["yaw_deg"][0] - 1e-6 <= abs(ta.leg_yaw_deg(leg)) <= g["yaw_deg"][1] + 1e-6
