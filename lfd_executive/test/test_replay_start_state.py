"""The DMP start state at replay (lfd_executive.replay, module docstring "Start state") and the
exemplar each DMP is learned from (lfd_executive.learning: a segment is the motion from the sample
before its first label, under the VAR(1) model).

A segment cut from a continuous demonstration starts in motion. The replayer plans its DMP from
the robot's current pose with the exemplar's own start velocity (``start_velocity="exemplar"``,
the default), so the plan is the exemplar's movement; planned from rest (``"rest"``) it lags the
exemplar by the critically damped transient ``v0 t exp(-sqrt(K) t / tau)`` of eqs. 4.1-4.2.

Pure core: the synthetic 3-skill task of test_replayer_guards (straight moves at constant speed,
every skill boundary mid-motion), learned with ``model_from_segmentation``, replayed with the
in-process DMP planner against a robot that records each plan and moves to its last pose.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from lfd_data import DataError
from test_replayer_guards import REST, FakeClock, FakeRobot, model  # noqa: F401  (model: the fixture)


class RecordingRobot(FakeRobot):
    def __init__(self) -> None:
        super().__init__(FakeClock())
        self.executed = []

    def execute_plan(self, arm, plan, cancel):
        self.executed.append(plan)
        return super().execute_plan(arm, plan, cancel)


class RecordingPlanner:
    """The in-process planner, remembering the start velocity of every request."""

    def __init__(self) -> None:
        from lfd_executive.replay import CorePlanner

        self.core, self.start_velocities, self.gripper_velocities = CorePlanner(), [], []

    def plan(self, *args, start_velocity=None, start_gripper_velocity=0.0, **kw):
        self.start_velocities.append(None if start_velocity is None else np.asarray(start_velocity, float))
        self.gripper_velocities.append(start_gripper_velocity)
        return self.core.plan(*args, start_velocity=start_velocity, start_gripper_velocity=start_gripper_velocity, **kw)


def replay(model, start_velocity, planner=None):
    from lfd_executive.replay import TaskReplayer

    robot, planner = RecordingRobot(), planner or RecordingPlanner()
    result = TaskReplayer(model, robot, planner, method="fixed-order", start_velocity=start_velocity).run(timeout=60)
    assert result.success, result.message
    return result, robot.executed, planner.start_velocities


def test_a_primitive_that_starts_in_motion_is_planned_with_its_exemplars_start_velocity(model):
    moving, plans, v_moving = replay(model, "exemplar")
    still, plans_rest, v_rest = replay(model, "rest")
    assert [r.exemplar for r in moving.executed] == [r.exemplar for r in still.executed]
    first = moving.executed[0].exemplar
    seg = next(s for s in model.segmentation.segments() if f"{s.demo_id}:left:{s.start}-{s.end}" == first)
    demo = model.demonstration(seg.demo_id)
    exemplar = demo.left_pose[seg.start:seg.end + 1, :3]
    assert np.allclose(exemplar[0], REST[:3])           # the robot starts where the exemplar starts ...
    v_demo = (exemplar[-1] - exemplar[0]) / (demo.times[seg.end] - demo.times[seg.start])
    assert np.linalg.norm(v_demo) > 0.4                  # ... which is already moving at 0.42 m/s
    dmp = model.dmps[first]
    # the planner is asked for the exemplar's start velocity, or for rest
    assert len(v_moving) == len(plans) == 3 and len(v_rest) == 3
    for key, v in zip((r.exemplar for r in moving.executed), v_moving):
        assert np.array_equal(v, np.asarray(model.dmps[key]["demo_start_velocity"]))
    assert all(np.array_equal(v, np.zeros(6)) for v in v_rest)
    assert np.linalg.norm(v_moving[0][:3] - v_demo) <= 0.05 * np.linalg.norm(v_demo)
    # the known answer: the two plans of the first primitive (same start pose) differ by the transient
    a, b = plans[0], plans_rest[0]
    n = min(len(a.times), len(b.times))
    omega = math.sqrt(dmp["k_gain"]) / dmp["tau"]
    v0 = v_moving[0][:3]
    transient = v0[None, :] * (a.times[:n] * np.exp(-omega * a.times[:n]))[:, None]
    assert np.abs(a.poses[:n, :3] - b.poses[:n, :3] - transient).max() <= 5e-4
    peak = math.exp(-1.0) * np.linalg.norm(v0) / omega        # 14 mm for this 0.9 s exemplar
    assert peak > 0.01
    # with the exemplar's start velocity the plan is the exemplar; from rest it lags by about the peak
    m = len(exemplar)
    with_v0 = np.linalg.norm(a.poses[:m, :3] - exemplar, axis=1).max()
    from_rest = np.linalg.norm(b.poses[:m, :3] - exemplar, axis=1).max()
    extent = float(np.linalg.norm(exemplar.max(0) - exemplar.min(0)))
    assert with_v0 <= 0.01 * extent, (with_v0, extent)    # the project's reproduction bound (test_dmp)
    assert from_rest >= 0.7 * peak and from_rest >= 4 * with_v0, (from_rest, peak, with_v0)


def test_an_unknown_start_velocity_policy_is_refused(model):
    from lfd_executive.replay import TaskReplayer

    with pytest.raises(DataError, match="start velocity"):
        TaskReplayer(model, RecordingRobot(), start_velocity="measured")



def test_the_gripper_is_planned_with_its_exemplars_start_rate(model):
    """The exemplar's gripper rate at its start (``demo_start_gripper_velocity``) goes to the planner
    with the arm's start velocity, and the plan's gripper starts at that rate; "rest" plans it at 0."""
    from dataclasses import replace

    key = "syn_01:left:10-19"
    model = replace(model, dmps={**model.dmps, key: {**model.dmps[key], "demo_start_gripper_velocity": -0.056}})
    planner = RecordingPlanner()
    moving, plans, _ = replay(model, "exemplar", planner)
    rates = dict(zip((r.exemplar for r in moving.executed), planner.gripper_velocities))
    assert rates == {k: (-0.056 if k == key else 0.0) for k in rates} and key in rates
    planner = RecordingPlanner()
    still, plans_rest, _ = replay(model, "rest", planner)
    assert planner.gripper_velocities == [0.0] * len(still.executed)
    # the known answer (test_dmp): the two plans' grippers differ by y0' t exp(-sqrt(K) t / tau)
    i = [r.exemplar for r in moving.executed].index(key)
    a, b = plans[i], plans_rest[i]
    n = min(len(a.times), len(b.times))
    omega = math.sqrt(model.dmps[key]["k_gain"]) / model.dmps[key]["tau"]
    transient = -0.056 * a.times[:n] * np.exp(-omega * a.times[:n])
    assert np.abs(a.grippers[:n] - b.grippers[:n] - transient).max() <= 1e-4
    assert transient.min() < -0.002 and a.gripper_velocities[0] == pytest.approx(-0.056)


def test_a_segments_dmp_starts_at_the_previous_segments_last_sample_and_the_primitives_chain(model):
    """Under the VAR(1) model the label of step t explains y_{t-1} -> y_t, so segment [a, b] is learned
    on y_{a-1} .. y_b: its DMP starts where the previous segment's DMP ends (no one-step jump between
    consecutive primitives), and in the replay each plan starts at its own exemplar's start."""
    segs = sorted((s for s in model.segmentation.segments() if s.demo_id == "syn_01"), key=lambda s: s.start)
    demo = model.demonstration("syn_01")
    assert [(s.start, s.end) for s in segs] == [(0, 9), (10, 19), (20, 29)]
    dmps = [model.dmps[f"syn_01:left:{s.start}-{s.end}"] for s in segs]
    for s, d in zip(segs, dmps):
        first = max(s.start - 1, 0)
        assert np.allclose(d["start_pose"], demo.left_pose[first])
        assert np.allclose(d["goal_pose"], demo.left_pose[s.end])
        assert d["demo_duration"] == pytest.approx(demo.times[s.end] - demo.times[first])
    for a, b in zip(dmps, dmps[1:]):
        assert np.allclose(a["goal_pose"], b["start_pose"])        # the exemplars chain
    assert np.linalg.norm(demo.left_pose[10, :3] - demo.left_pose[9, :3]) > 0.009   # the step they used to skip
    result, plans, _ = replay(model, "exemplar")
    keys = [r.exemplar for r in result.executed]
    assert len({k.split(":")[0] for k in keys}) == 1        # fixed-order: one demonstration's sequence
    for plan, key in zip(plans[1:], keys[1:]):  # the robot stands at the previous plan's end (within its goal threshold)
        assert np.linalg.norm(plan.poses[0, :3] - model.dmps[key]["start_pose"][:3]) <= 0.003   # not a step away
