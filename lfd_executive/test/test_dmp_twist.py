"""Multi-turn orientation DMPs (the twist chart of lfd_executive.dmp): a screwing motion of several
turns learned and replayed to new goals with its number of turns; rotations shorter than pi unchanged."""
from __future__ import annotations

import math

import numpy as np
import pytest
from lfd_data.geometry import quat_angle, quat_conjugate, quat_exp, quat_log, quat_multiply
from lfd_data.model import DataError
from lfd_executive.dmp import CartesianDmp

DOWN = np.array([1.0, 0.0, 0.0, 0.0])            # tool z axis pointing down (rotation of pi about x)


def _min_jerk(t, T):
    u = np.clip(t / T, 0.0, 1.0)
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def _yaw(angle):
    return quat_exp(np.array([0.0, 0.0, 0.5 * angle]))


def screw_demo(angle, T=8.0, wobble=0.02):
    """A screwing demonstration: the tool (pointing down) turns by ``angle`` about its own axis
    while moving 12 mm down, with a wobble of ``wobble`` rad about a perpendicular axis."""
    t = np.linspace(0.0, T, int(T * 10) + 1)
    s = _min_jerk(t, T)
    q0 = quat_multiply(_yaw(0.2), DOWN)
    q = [quat_multiply(quat_multiply(q0, quat_exp(np.array([0.5 * wobble * math.sin(2 * math.pi * ti / T), 0, 0]))),
                       quat_exp(np.array([0.0, 0.0, 0.5 * angle * si]))) for ti, si in zip(t, s)]
    pos = np.stack([0.6 + 0 * t, 0.1 + 0 * t, 0.8 - 0.012 * s], 1)
    return t, np.hstack([pos, np.array(q)]), np.full(len(t), 0.02)


def turned(poses, axis_body):
    """The plan's rotation about a body axis, summed along it (rad): its turns, however many."""
    q = poses[:, 3:]
    rel = quat_multiply(quat_conjugate(q[:-1]), q[1:])
    rel = np.where(rel[:, 3:4] < 0, -rel, rel)
    return float(np.sum(2.0 * quat_log(rel) @ axis_body))


@pytest.mark.parametrize("angle", [8 * math.pi + 0.3, -6 * math.pi + 0.5])   # 4 turns screwing in; 3 unscrewing
def test_multi_turn_rotation_learned_and_replayed_to_a_new_goal(angle):
    t, poses, grip = screw_demo(angle)
    dmp = CartesianDmp.fit(t, poses, grip)
    assert dmp.twist_axis is not None
    assert abs(abs(dmp.twist_axis[2]) - 1.0) < 1e-3                     # the tool's own axis (body z)
    assert dmp.twist_angle * dmp.twist_axis[2] == pytest.approx(angle, abs=0.02)
    axis = np.array([0.0, 0.0, 1.0])
    again = CartesianDmp.from_dict(dmp.to_dict())
    assert again.to_dict() == dmp.to_dict() and dmp.to_dict()["version"] == 2

    # Same start and goal: the demonstration, every turn of it.
    res = dmp.plan(poses[0], grip[0], poses[-1], grip[-1])
    assert res.at_goal and res.orientation_error <= math.radians(2.0)
    assert turned(res.poses, axis) == pytest.approx(angle, abs=0.02)
    n = len(poses)
    assert np.degrees(quat_angle(res.poses[:n, 3:], poses[:, 3:])).max() <= 1.0
    assert np.abs(res.poses[:n, :3] - poses[:, :3]).max() <= 1e-3
    assert np.allclose(np.linalg.norm(res.poses[:, 3:], axis=1), 1.0)
    assert np.all(np.sum(res.poses[1:, 3:] * res.poses[:-1, 3:], axis=1) > 0.0)   # sign-continuous

    # A new start (the tool yawed -0.4 rad about the world vertical, 5 cm away) and a new goal (+0.5
    # rad, from a coordinate frame): the tool points down, so its axis is minus the world's z and
    # the body twist is the demonstrated one minus 0.9 rad; the number of turns is the demonstration's.
    start = poses[0].copy()
    start[3:] = quat_multiply(_yaw(-0.4), poses[0, 3:])
    start[:3] += [0.05, -0.02, 0.01]
    goal = poses[-1].copy()
    goal[3:] = quat_multiply(_yaw(0.5), poses[-1, 3:])
    goal[:3] += [0.05, -0.02, 0.0]
    res = dmp.plan(start, grip[0], goal, grip[-1])
    assert res.at_goal
    assert res.orientation_error <= math.radians(2.0) and res.position_error <= 0.01
    assert turned(res.poses, axis) == pytest.approx(angle - 0.9, abs=0.05)   # within the 2 deg goal threshold
    # Each 0.1 s step turns less than pi (an IK seeded with the previous point follows the turns).
    steps = quat_angle(res.poses[1:, 3:], res.poses[:-1, 3:])
    assert steps.max() < 1.0
    # The plan's angular velocity is that of its orientations (central differences).
    rel = quat_multiply(res.poses[2:, 3:], quat_conjugate(res.poses[:-2, 3:]))
    rel = np.where(rel[:, 3:4] < 0, -rel, rel)
    fd = 2.0 * quat_log(rel) / (2 * res.dt)
    assert np.abs(fd - res.velocities[1:-1, 3:]).max() <= 0.02 * np.abs(res.velocities[:, 3:]).max()


def test_rotation_between_half_and_full_turn_keeps_its_direction():
    """200 deg about the tool axis: the goal chart replays this as 160 deg the other way round;
    the twist chart turns the demonstrated way."""
    t, poses, grip = screw_demo(math.radians(200.0), T=4.0, wobble=0.0)
    dmp = CartesianDmp.fit(t, poses, grip)
    assert dmp.twist_axis is not None
    res = dmp.plan(poses[0], grip[0], poses[-1], grip[-1])
    assert res.at_goal
    assert turned(res.poses, np.array([0.0, 0.0, 1.0])) == pytest.approx(math.radians(200.0), abs=0.02)


def _short_demo(angle, T=4.0):
    t = np.linspace(0.0, T, int(T * 10) + 1)
    s = _min_jerk(t, T)
    q = quat_multiply(np.broadcast_to(DOWN, (len(t), 4)), quat_exp(np.stack([0 * t, 0 * t, 0.5 * angle * s], 1)))
    pos = np.stack([0.5 + 0.1 * s, 0.2 + 0 * t, 0.7 + 0.05 * np.sin(math.pi * t / T)], 1)
    return t, np.hstack([pos, q]), 0.08 - 0.06 * s


@pytest.mark.parametrize("demonstrated_deg, goal_deg", [(170.0, 190.0), (178.0, 184.0), (-175.0, -186.0), (120.0, 200.0)])
def test_a_half_turn_to_a_goal_past_180_deg_turns_the_demonstrated_way(demonstrated_deg, goal_deg):
    """A half turn of the screwing (~180 deg) replayed to another demonstration's goal, which lies
    past 180 deg from the new start: the goal chart would turn 360 - |goal| the other way
    (unscrewing); the twist chart turns on the demonstrated way to the goal."""
    t, poses, grip = screw_demo(math.radians(demonstrated_deg), T=4.0, wobble=0.0)
    dmp = CartesianDmp.fit(t, poses, grip)
    assert dmp.twist_axis is not None
    goal = poses[-1].copy()
    goal[3:] = quat_multiply(poses[0, 3:], quat_exp(np.array([0.0, 0.0, 0.5 * math.radians(goal_deg)])))
    res = dmp.plan(poses[0], grip[0], goal, grip[-1])
    assert res.at_goal
    # (at_goal: within the plan's 2 deg orientation threshold)
    assert turned(res.poses, np.array([0.0, 0.0, 1.0])) == pytest.approx(math.radians(goal_deg), abs=math.radians(2.5))


def test_rotation_shorter_than_a_quarter_turn_is_unchanged():
    """A rotation shorter than pi / 2 keeps the goal chart: version-1 parameters and the plan that the
    DMP gave before the twist chart existed (values pinned from that version, commit d661ece)."""
    for angle in (1.0, math.radians(85.0)):
        t, poses, grip = _short_demo(angle)
        d = CartesianDmp.fit(t, poses, grip).to_dict()
        assert d["version"] == 1 and "twist_axis" not in d and "orientation_chart" not in d
    t, poses, grip = _short_demo(1.0)
    start = poses[0].copy()
    start[:3] += [0.02, 0.01, 0.0]
    goal = poses[-1].copy()
    goal[3:] = quat_multiply(quat_exp(np.array([0.0, 0.0, 0.1])), goal[3:])
    res = CartesianDmp.fit(t, poses, grip).plan(start, grip[0], goal, grip[-1])
    assert len(res.times) == 41 and res.at_goal
    assert res.poses[10] == pytest.approx([0.526188, 0.207908, 0.732137, 0.999522, -0.030927, 0.0, 0.0], abs=2e-6)
    assert res.poses[25] == pytest.approx([0.578608, 0.203063, 0.74603, 0.95737, -0.288866, 0.0, 0.0], abs=2e-6)


def test_twist_chart_parameters_checked():
    t, poses, grip = screw_demo(4 * math.pi, T=4.0)
    d = CartesianDmp.fit(t, poses, grip).to_dict()
    with pytest.raises(DataError, match="unit vector"):
        CartesianDmp.from_dict({**d, "twist_axis": [0.0, 0.0, 2.0]})
    with pytest.raises(DataError, match="orientation chart"):
        CartesianDmp.from_dict({**d, "orientation_chart": "euler"})
    with pytest.raises(DataError, match="not supported"):
        CartesianDmp.from_dict({**d, "version": 3})
    from lfd_executive.dmp_conversions import dmp_from_msg, dmp_to_msg

    # over DDS (lfd_msgs/DmpParameters) a multi-turn DMP keeps its chart, axis and turns; a plan
    # from the received one is the plan from the sent one
    sent = CartesianDmp.from_dict(d)
    msg = dmp_to_msg(sent)
    assert msg.orientation_chart == "twist" and msg.twist_angle == pytest.approx(4 * math.pi, rel=0.02)
    got = dmp_from_msg(msg)
    assert got.twist_axis == pytest.approx(sent.twist_axis) and got.twist_angle == sent.twist_angle
    a, b = sent.plan(poses[0], grip[0], poses[-1], grip[-1]), got.plan(poses[0], grip[0], poses[-1], grip[-1])
    assert np.allclose(a.poses, b.poses, atol=1e-6)
    plain = dmp_to_msg(CartesianDmp.fit(t[:5], poses[:5], grip[:5]))
    assert plain.orientation_chart == "goal" and dmp_from_msg(plain).twist_axis is None
    msg.orientation_chart = "euler"
    with pytest.raises(DataError, match="orientation_chart"):
        dmp_from_msg(msg)
