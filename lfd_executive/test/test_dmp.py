"""Unit tests of the Cartesian DMP core (thesis eqs. 4.1-4.4; quaternion DMP after Ude et al. 2014)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from lfd_data.geometry import quat_angle, quat_exp, quat_multiply
from lfd_data.model import DataError
from lfd_executive.dmp import LN20, CartesianDmp, basis_functions
from test_dmp_synthetic import exemplar, extent


def _rmse(a, b) -> float:
    return float(np.sqrt(np.mean(np.sum((np.asarray(a)[:, :3] - np.asarray(b)[:, :3]) ** 2, axis=1))))


def _check_quaternions(poses):
    q = poses[:, 3:]
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
    assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0.0), "quaternion changed sign between samples"


@pytest.mark.parametrize("basis", ["fourier", "rbf"])
@pytest.mark.parametrize("n", [15, 30, 60])
def test_reproduces_demonstration(basis, n):
    t, poses, grip = exemplar(n)
    dmp = CartesianDmp.fit(t, poses, grip, basis=basis)
    assert dmp.tau == pytest.approx(t[-1])            # alpha = ln 20: s(T) = 0.05 at tau = T
    assert math.exp(-dmp.alpha * t[-1] / dmp.tau) == pytest.approx(0.05)
    res = dmp.plan(poses[0], grip[0], poses[-1], grip[-1], dt=0.1, goal_threshold=0.01)
    assert res.at_goal
    assert len(res.times) >= n and res.times[-1] <= t[-1] + 1.5
    m = n
    assert _rmse(res.poses[:m], poses) <= 0.01 * extent(poses)
    assert np.degrees(quat_angle(res.poses[:m, 3:], poses[:, 3:]).max()) <= 2.0
    assert np.abs(res.grippers[:m] - grip).max() <= 0.002
    assert np.linalg.norm(res.poses[-1, :3] - poses[-1, :3]) <= 0.01
    assert res.position_error <= 0.01 and res.orientation_error <= math.radians(2.0)
    _check_quaternions(res.poses)
    assert np.allclose(res.times, 0.1 * np.arange(len(res.times)))


def test_reproduces_noisy_demonstration():
    t, clean, grip = exemplar(30)
    _, noisy, _ = exemplar(30, noise=0.001, seed=4)  # 1 mm per axis, not smoothed by a recorder
    dmp = CartesianDmp.fit(t, noisy, grip, smoothing_window=5)
    res = dmp.plan(noisy[0], grip[0], noisy[-1], grip[-1])
    assert res.at_goal
    assert _rmse(res.poses[:30], clean) <= 0.01 * extent(clean)


def test_segment_cut_mid_motion_with_start_velocity():
    t, poses, grip = exemplar(50)
    sl = slice(8, 40)  # starts and ends while moving, as segments of a whole demonstration do
    ts, ps, gs = t[sl] - t[sl][0], poses[sl], grip[sl]
    dmp = CartesianDmp.fit(ts, ps, gs)
    v0 = np.gradient(poses[:, :3], 0.1, axis=0)[8]
    assert np.linalg.norm(dmp.demo_start_velocity[:3] - v0) <= 0.05 * np.linalg.norm(v0)
    res = dmp.plan(ps[0], gs[0], ps[-1], gs[-1], start_velocity=np.concatenate([v0, np.zeros(3)]))
    assert res.at_goal
    assert _rmse(res.poses[:len(ps)], ps) <= 0.01 * extent(ps)
    res = dmp.plan(ps[0], gs[0], ps[-1], gs[-1], start_velocity=dmp.demo_start_velocity)
    assert _rmse(res.poses[:len(ps)], ps) <= 0.005 * extent(ps)


def test_start_velocity_adds_the_critically_damped_transient():
    """Position obeys tau^2 x'' + D tau x' + K x = (terms of s, g, x0 only), with D = 2 sqrt(K): two plans
    from the same pose that differ only in the start velocity v0 differ by the homogeneous solution
    v0 t exp(-sqrt(K) t / tau). So a DMP whose exemplar starts moving, planned from rest, lags its
    exemplar by that transient (at most 0.37 |v0| tau / sqrt(K), at t = tau / sqrt(K)); planned with
    the exemplar's start velocity it reproduces it."""
    t, poses, grip = exemplar(50)
    sl = slice(8, 40)      # starts while moving
    ts, ps, gs = t[sl] - t[sl][0], poses[sl], grip[sl]
    dmp = CartesianDmp.fit(ts, ps, gs)
    v0 = dmp.demo_start_velocity
    moving = dmp.plan(ps[0], gs[0], ps[-1], gs[-1], start_velocity=v0)
    rest = dmp.plan(ps[0], gs[0], ps[-1], gs[-1])
    n = min(len(moving.times), len(rest.times))
    omega = math.sqrt(dmp.k_gain) / dmp.tau
    transient = v0[None, :3] * (moving.times[:n] * np.exp(-omega * moving.times[:n]))[:, None]
    peak = math.exp(-1.0) * np.linalg.norm(v0[:3]) / omega
    assert peak > 0.005                                                    # 5 mm: the test is not vacuous
    assert np.abs(moving.poses[:n, :3] - rest.poses[:n, :3] - transient).max() <= 0.01 * peak
    assert np.linalg.norm(rest.poses[:n, :3] - moving.poses[:n, :3], axis=1).max() == pytest.approx(peak, rel=0.02)
    m = len(ps)
    assert _rmse(moving.poses[:m], ps) <= 0.005 * extent(ps)
    assert np.linalg.norm(rest.poses[:m, :3] - ps[:, :3], axis=1).max() >= 0.8 * peak
    assert rest.at_goal and moving.at_goal                                 # both still converge to the goal


def test_gripper_start_velocity_adds_the_same_transient_and_keeps_a_closing_grasp_closed():
    """The gripper opening is a transformation system like a position (eq. 4.1), so the same known
    answer holds for it: plans that differ only in the start rate of the opening y0' differ by
    y0' t exp(-sqrt(K) t / tau). The case that matters (issue 11): a carry cut while the grasp still
    closes (here 56 mm/s at the cut, settling on the object 5.6 mm lower). Planned with the gripper at
    rest, the opening lags the exemplar's by up to 0.37 |y0'| tau / sqrt(K) and rises above its
    start: the fingers open on the object. Planned with the exemplar's start rate (``demo_start_gripper_velocity``, kept
    by the fit) the plan follows the exemplar and never opens beyond its start."""
    t, poses, _ = exemplar(40)                               # a 3.9 s carry (positions and orientation)
    closed, rate = 0.045, -0.056
    grip = closed + (-rate * 0.1) * np.exp(t / -0.1)          # at t = 0: closing at 56 mm/s, 5.6 mm above the grasp
    dmp = CartesianDmp.fit(t, poses, grip)
    y0dot = dmp.demo_start_gripper_velocity
    assert y0dot == pytest.approx(rate, rel=0.25)             # the spline's end estimate of the cut's rate
    assert CartesianDmp.from_dict(json.loads(json.dumps(dmp.to_dict()))).demo_start_gripper_velocity == y0dot
    moving = dmp.plan(poses[0], grip[0], poses[-1], grip[-1], start_velocity=dmp.demo_start_velocity,
                      start_gripper_velocity=y0dot)
    rest = dmp.plan(poses[0], grip[0], poses[-1], grip[-1], start_velocity=dmp.demo_start_velocity)
    n = min(len(moving.times), len(rest.times))
    omega = math.sqrt(dmp.k_gain) / dmp.tau
    transient = y0dot * moving.times[:n] * np.exp(-omega * moving.times[:n])
    peak = math.exp(-1.0) * abs(y0dot) / omega
    assert peak > 0.003                                                    # 3 mm: the test is not vacuous
    assert np.abs(moving.grippers[:n] - rest.grippers[:n] - transient).max() <= 0.01 * peak
    assert np.allclose(moving.poses[:n], rest.poses[:n])                   # the arm's plan is unchanged
    assert moving.gripper_velocities[0] == pytest.approx(y0dot) and rest.gripper_velocities[0] == 0.0
    m = len(grip)
    assert np.abs(moving.grippers[:m] - grip).max() <= 0.001                # the exemplar, reproduced
    assert (rest.grippers[:m] - grip).max() >= 0.8 * peak                   # from rest it lags by the transient ...
    assert rest.grippers.max() - grip[0] >= 0.0015                          # ... and opens beyond its start
    assert moving.grippers.max() - grip[0] <= 0.0005                        # with the rate it does not
    assert rest.at_goal and moving.at_goal


def test_a_dmp_learned_before_the_gripper_start_velocity_was_kept_plans_its_gripper_from_rest():
    t, poses, grip = exemplar(30)
    d = CartesianDmp.fit(t, poses, grip).to_dict()
    del d["demo_start_gripper_velocity"]
    old = CartesianDmp.from_dict(d)
    assert old.demo_start_gripper_velocity == 0.0
    with pytest.raises(DataError, match="start gripper velocity"):
        old.plan(poses[0], grip[0], poses[-1], grip[-1], start_gripper_velocity=float("nan"))


def test_translated_start_and_goal_translate_the_plan():
    t, poses, grip = exemplar(30)
    dmp = CartesianDmp.fit(t, poses, grip)
    d = np.array([0.1, -0.2, 0.05, 0, 0, 0, 0])
    a = dmp.plan(poses[0], grip[0], poses[-1], grip[-1])
    b = dmp.plan(poses[0] + d, grip[0], poses[-1] + d, grip[-1])
    assert len(a.times) == len(b.times)
    assert np.allclose(b.poses[:, :3], a.poses[:, :3] + d[:3], atol=1e-9)
    assert np.allclose(b.poses[:, 3:], a.poses[:, 3:], atol=1e-9)


def test_shifted_goal_reached_and_shape_preserved():
    """The transformation system is linear in (x, g): moving the goal by delta adds delta * h(t),
    h rising monotonically from 0 to 1 (critically damped response to 1 - s): the demonstrated
    shape is kept, the plan is only pulled along delta."""
    t, poses, grip = exemplar(30)
    dmp = CartesianDmp.fit(t, poses, grip)
    base = dmp.plan(poses[0], grip[0], poses[-1], grip[-1], max_time=10.0, goal_threshold=1e-9)  # runs 10 s
    delta = np.array([0.05, -0.08, 0.03])
    goal = poses[-1].copy()
    goal[:3] += delta
    res = dmp.plan(poses[0], grip[0], goal, grip[-1], goal_threshold=0.002, max_time=10.0)
    assert res.at_goal and np.linalg.norm(res.poses[-1, :3] - goal[:3]) <= 0.002
    m = min(len(base.times), len(res.times))
    diff = res.poses[:m, :3] - base.poses[:m, :3]
    along = diff @ delta / np.linalg.norm(delta)
    perp = diff - np.outer(along, delta / np.linalg.norm(delta))
    assert np.abs(perp).max() <= 1e-9
    h = along / np.linalg.norm(delta)
    assert h[0] == pytest.approx(0.0, abs=1e-12) and np.all(np.diff(h) >= -1e-12) and h.max() <= 1.0 + 1e-9
    assert len(base.times) > len(res.times)
    assert h[-1] >= 1.0 - 0.003 / np.linalg.norm(delta)  # the shifted plan ended within 2 mm of its goal


@pytest.mark.parametrize("scale", [0.5, 1.5])
def test_spatial_scaling(scale):
    t, poses, grip = exemplar(30)
    dmp = CartesianDmp.fit(t, poses, grip)
    goal = poses[-1].copy()
    goal[:3] = poses[0, :3] + scale * (poses[-1, :3] - poses[0, :3])
    res = dmp.plan(poses[0], grip[0], goal, grip[-1], max_time=10.0)
    assert res.at_goal and res.position_error <= 0.01
    # The demonstrated bump (the rise above the straight start-goal line) keeps its size.
    def bump(p, g):
        d = (g - p[0, :3]) / np.linalg.norm(g - p[0, :3])
        rel = p[:, :3] - p[0, :3]
        return np.max(np.linalg.norm(rel - np.outer(rel @ d, d), axis=1))
    assert bump(res.poses, goal[:3]) == pytest.approx(bump(poses, poses[-1, :3]), rel=0.05)
    # Smooth: second differences of the same order as the demonstration's.
    acc = np.abs(np.diff(res.poses[:, :3], 2, axis=0)).max()
    assert acc <= 1.5 * max(scale, 1.0) * np.abs(np.diff(poses[:, :3], 2, axis=0)).max()


def test_temporal_scaling():
    t, poses, grip = exemplar(30)
    dmp = CartesianDmp.fit(t, poses, grip)
    a = dmp.plan(poses[0], grip[0], poses[-1], grip[-1], dt=0.1)
    b = dmp.plan(poses[0], grip[0], poses[-1], grip[-1], dt=0.1, tau=2 * dmp.tau)
    assert a.at_goal and b.at_goal
    assert b.times[-1] >= 1.8 * t[-1]
    m = min(len(a.times), (len(b.times) + 1) // 2)
    assert np.abs(b.poses[: 2 * m : 2, :3] - a.poses[:m, :3]).max() <= 1e-3
    assert np.degrees(quat_angle(b.poses[: 2 * m : 2, 3:], a.poses[:m, 3:]).max()) <= 0.2
    # Half the speed everywhere.
    assert np.abs(b.velocities[: 2 * m : 2, :3] - 0.5 * a.velocities[:m, :3]).max() <= 0.01


@pytest.mark.parametrize("rotation", [0.0, 2.0, 3.0])
def test_quaternions_unit_and_sign_continuous(rotation):
    t, poses, grip = exemplar(40, rotation=rotation)
    dmp = CartesianDmp.fit(t, poses, grip)
    for start_sign in (1, -1):
        for goal_sign in (1, -1):
            start, goal = poses[0].copy(), poses[-1].copy()
            start[3:] *= start_sign
            goal[3:] *= goal_sign
            res = dmp.plan(start, grip[0], goal, grip[-1], max_time=12.0)
            _check_quaternions(res.poses)
            assert np.dot(res.poses[0, 3:], start[3:]) > 0.999
            assert res.at_goal and res.orientation_error <= math.radians(2.0)
            assert np.degrees(quat_angle(res.poses[:40, 3:], poses[:, 3:]).max()) <= 2.0


def test_orientation_goal_shift():
    t, poses, grip = exemplar(30)
    dmp = CartesianDmp.fit(t, poses, grip)
    goal = poses[-1].copy()
    goal[3:] = quat_multiply(quat_exp(np.array([0.0, 0.0, 0.4])), goal[3:])  # 46 degrees more about z
    res = dmp.plan(poses[0], grip[0], goal, grip[-1], max_time=10.0)
    assert res.at_goal and res.orientation_error <= math.radians(2.0)
    _check_quaternions(res.poses)


def test_at_goal_is_honest():
    t, poses, grip = exemplar(30)
    dmp = CartesianDmp.fit(t, poses, grip)
    res = dmp.plan(poses[0], grip[0], poses[-1], grip[-1], max_time=1.0)
    assert not res.at_goal and res.position_error > 0.01
    assert res.times[-1] == pytest.approx(1.0)
    far = poses[-1].copy()
    far[:3] += 2.0
    res = dmp.plan(poses[0], grip[0], far, grip[-1], max_time=3.0, goal_threshold=1e-4)
    assert not res.at_goal


def test_fast_movement_stays_stable():
    t, poses, grip = exemplar(30)
    dmp = CartesianDmp.fit(t, poses, grip)
    res = dmp.plan(poses[0], grip[0], poses[-1], grip[-1], tau=0.05, dt=0.01)
    assert res.at_goal and np.all(np.isfinite(res.poses))
    _check_quaternions(res.poses)


def test_partial_plan_from_t0():
    t, poses, grip = exemplar(30)
    dmp = CartesianDmp.fit(t, poses, grip)
    full = dmp.plan(poses[0], grip[0], poses[-1], grip[-1])
    k = 10
    vel = np.concatenate([full.velocities[k]])
    part = dmp.plan(full.poses[k], full.grippers[k], poses[-1], grip[-1], start_velocity=vel, t0=k * 0.1)
    assert part.at_goal and len(part.times) < len(full.times)


def test_round_trip_dict():
    t, poses, grip = exemplar(25)
    for basis in ("fourier", "rbf"):
        dmp = CartesianDmp.fit(t, poses, grip, basis=basis, num_bases=12, k_gain=150.0)
        assert dmp.d_gain == pytest.approx(2 * math.sqrt(150.0))
        d = json.loads(json.dumps(dmp.to_dict()))
        assert d["format"] == "lfd.cartesian_dmp" and d["version"] == 1
        back = CartesianDmp.from_dict(d)
        a = dmp.plan(poses[0], grip[0], poses[-1], grip[-1])
        b = back.plan(poses[0], grip[0], poses[-1], grip[-1])
        assert np.array_equal(a.poses, b.poses) and a.at_goal == b.at_goal
    with pytest.raises(DataError, match="not a Cartesian DMP \\(format 'something else'\\)"):
        CartesianDmp.from_dict({"format": "something else"})
    with pytest.raises(DataError, match="version 99 is not supported"):
        CartesianDmp.from_dict({**dmp.to_dict(), "version": 99})


def test_bases():
    u = np.linspace(0, 1.5, 7)
    f = basis_functions("fourier", 4, u)
    assert np.allclose(f[:, 0], 1.0) and np.allclose(f[:, 1], np.cos(np.pi * u / 1.5))
    r = basis_functions("rbf", 5, u)
    assert np.allclose(r.sum(axis=1), 1.0)
    assert LN20 == pytest.approx(math.log(20))


def test_bad_input():
    t, poses, grip = exemplar(30)
    for n in (1, 2):
        with pytest.raises(DataError, match="at least 3"):
            CartesianDmp.fit(t[:n], poses[:n], grip[:n], name="segment 4 of demo_x")
    bad = poses.copy()
    bad[5, 1] = np.nan
    with pytest.raises(DataError, match="NaN"):
        CartesianDmp.fit(t, bad, grip)
    with pytest.raises(DataError, match="strictly increasing"):
        CartesianDmp.fit(t[::-1], poses, grip)
    with pytest.raises(DataError, match="shape"):
        CartesianDmp.fit(t, poses[:, :6], grip)
    with pytest.raises(DataError, match="basis"):
        CartesianDmp.fit(t, poses, grip, basis="wavelet")
    dmp = CartesianDmp.fit(t, poses, grip)
    with pytest.raises(DataError, match="goal threshold"):
        dmp.plan(poses[0], grip[0], poses[-1], grip[-1], goal_threshold=0.0)
    with pytest.raises(DataError, match="NaN"):
        dmp.plan(bad[5], grip[0], poses[-1], grip[-1])
    with pytest.raises(DataError, match="dt"):
        dmp.plan(poses[0], grip[0], poses[-1], grip[-1], dt=0.0)
    zero_q = poses[-1].copy()
    zero_q[3:] = 0
    with pytest.raises(DataError, match="not unit"):
        dmp.plan(poses[0], grip[0], zero_q, grip[-1])
    with pytest.raises(DataError, match="start velocity"):
        dmp.plan(poses[0], grip[0], poses[-1], grip[-1], start_velocity=[0, 0, np.nan, 0, 0, 0])
