"""TaskReplayer's stop conditions (thesis Algorithm 5 step 5): cancel, time-out, loop guard.

A pure-core test: a small synthetic task (three skills A -> B -> C by the left arm, two
demonstrations) learned with ``model_from_segmentation`` on a known segmentation, replayed against
a fake robot that moves its end effector to each plan's last pose and a fake planner that returns
a straight-line plan. Time is a fake clock that the robot advances by each plan's duration, so the
time-out is checked on simulated time, not on how loaded the machine is.
"""
from __future__ import annotations

import threading
from types import SimpleNamespace

import numpy as np
import pytest

from lfd_data import DemoLabels, Demonstration, Observation, Segmentation, segments_from_labels

REST = np.array([0.3, 0.5, 0.9, 0, 0, 0, 1.0])
WAYPOINTS = [REST, np.array([0.6, 0.2, 0.9, 0, 0, 0, 1.0]), np.array([0.6, 0.2, 0.8, 0, 0, 0, 1.0]),
             np.array([0.4, 0.4, 0.95, 0, 0, 0, 1.0])]
BOX = np.array([0.6, 0.0, 0.75, 0, 0, 0, 1.0])
STEPS = 10   # per skill, at 10 Hz
PLAN_SECONDS = 0.6


def synthetic_demo(demo_id: str, offset: float) -> tuple[Demonstration, np.ndarray]:
    left, labels = [], []
    for k in range(3):
        a, b = WAYPOINTS[k].copy(), WAYPOINTS[k + 1].copy()
        a[1] += offset
        b[1] += offset
        s = np.linspace(0, 1, STEPS, endpoint=False)[:, None]
        left.append(a + s * (b - a))
        labels += [k] * STEPS
    left = np.vstack(left)
    T = len(left)
    demo = Demonstration(demo_id=demo_id, task_name="synthetic", times=np.arange(T) * 0.1, left_pose=left,
                         right_pose=np.tile([0.3, -0.5, 0.9, 0, 0, 0, 1.0], (T, 1)),
                         left_gripper=np.full(T, 0.08), right_gripper=np.full(T, 0.08), active_arm=np.zeros(T, int),
                         object_ids=["box"], object_poses=np.tile(BOX, (T, 1, 1)))
    return demo, np.array(labels)


@pytest.fixture(scope="module")
def model():
    from lfd_executive.learning import model_from_segmentation

    demos, entries = [], []
    for i, offset in enumerate((0.0, 0.03)):
        demo, labels = synthetic_demo(f"syn_{i + 1:02d}", offset)
        demos.append(demo)
        entries.append(DemoLabels(demo.demo_id, 0, labels, segments_from_labels(labels, demo.demo_id, 0)))
    return model_from_segmentation(demos, Segmentation(entries, 3, 0.0, 0))


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def monotonic(self) -> float:
        return self.now


class FakeRobot:
    """Executes a plan by jumping to its last pose; each plan takes PLAN_SECONDS of fake time."""

    def __init__(self, clock: FakeClock) -> None:
        self.clock, self.pose, self.stops, self.plans = clock, REST.copy(), 0, 0

    def observe(self) -> Observation:
        return Observation(left_pose=self.pose.copy(), right_pose=np.array([0.3, -0.5, 0.9, 0, 0, 0, 1.0]),
                           left_gripper=0.08, right_gripper=0.08, object_ids=["box"], object_poses=BOX[None].copy())

    def execute_plan(self, arm, plan, cancel):
        assert arm == 0
        self.plans += 1
        self.pose = np.asarray(plan.poses[-1], float).copy()
        self.clock.now += PLAN_SECONDS
        return True, ""

    def stop(self) -> None:
        self.stops += 1


class LinePlanner:
    """A straight line from the start pose to the goal, always at the goal."""

    def plan(self, dmp, arm, start_pose, start_gripper, goal_pose, goal_gripper, dt, goal_threshold, max_time,
             start_velocity=None, start_gripper_velocity=0.0):
        s = np.linspace(0, 1, 5)[:, None]
        poses = np.asarray(start_pose) + s * (np.asarray(goal_pose) - np.asarray(start_pose))
        return SimpleNamespace(times=dt * np.arange(5), poses=poses, grippers=np.full(5, goal_gripper), at_goal=True)


@pytest.fixture
def clock(monkeypatch):
    from lfd_executive import replay

    c = FakeClock()
    monkeypatch.setattr(replay, "time", c)
    return c


def replayer(model, robot, **kw):
    from lfd_executive.replay import TaskReplayer

    return TaskReplayer(model, robot, planner=LinePlanner(), **kw)


def test_the_synthetic_task_replays_to_end_without_a_guard_firing(model, clock):
    robot = FakeRobot(clock)
    result = replayer(model, robot).run(timeout=100)
    assert result.success, result.message
    assert result.message == "reached END after 3 primitives"
    assert len(result.executed) == 3 and robot.plans == 3 and robot.stops == 0
    assert len({r.node for r in result.executed}) == 3, [r.node for r in result.executed]
    assert result.duration == pytest.approx(3 * PLAN_SECONDS)
    np.testing.assert_allclose(robot.pose[:3], [0.4, 0.415, 0.95], atol=0.03)   # C's goal, between the two demos


def test_cancel_stops_the_robot_before_the_next_primitive(model, clock):
    robot = FakeRobot(clock)
    cancel = threading.Event()
    seen = []

    def progress(record, n):
        seen.append(record.node)
        if n == 1:
            cancel.set()

    result = replayer(model, robot).run(timeout=100, progress=progress, cancel=cancel)
    assert not result.success
    assert len(result.executed) == 1 and robot.plans == 1 and robot.stops == 1
    assert result.message.startswith("stopped before ") and result.message != f"stopped before {seen[0]}", result.message

    # cancelled before it starts: nothing moves
    robot = FakeRobot(clock)
    result = replayer(model, robot).run(timeout=100, cancel=cancel)
    assert not result.success and result.executed == [] and robot.plans == 0 and robot.stops == 1
    assert result.message.startswith("stopped before "), result.message


def test_time_out_is_checked_between_primitives_and_stops_the_robot(model, clock):
    robot = FakeRobot(clock)
    result = replayer(model, robot).run(timeout=1.0)   # 0.6 s per primitive: over after the second
    assert not result.success
    assert len(result.executed) == 2 and robot.plans == 2 and robot.stops == 1
    third = result.message.rsplit(" ", 1)[-1]
    assert result.message == f"time-out after 1 s, before {third}", result.message
    assert third not in [r.node for r in result.executed]


def test_loop_guard_gives_up_after_max_primitives(model, clock):
    from lfd_executive.replay import TaskReplayer

    robot = FakeRobot(clock)
    result = replayer(model, robot, max_primitives=2).run(timeout=100)
    assert not result.success
    assert result.message == "gave up after 2 primitives without reaching END (a loop?)"
    assert len(result.executed) == 2 and robot.plans == 2
    # the default guard: three times the longest demonstration's number of segments
    assert TaskReplayer(model, robot).max_primitives == 9


def test_a_plan_that_misses_its_goal_and_a_failed_execution_end_the_replay_with_the_reason(model, clock):
    class ShortPlanner(LinePlanner):
        def plan(self, *a, **kw):
            return SimpleNamespace(**{**vars(super().plan(*a, **kw)), "at_goal": False})

    class FailingRobot(FakeRobot):
        def execute_plan(self, arm, plan, cancel):
            return False, "the left arm collided"

    from lfd_executive.replay import TaskReplayer

    result = TaskReplayer(model, FakeRobot(clock), planner=ShortPlanner()).run(timeout=100)
    assert not result.success and len(result.executed) == 1
    assert result.message.startswith("primitive ") and "the DMP plan did not reach the goal within" in result.message
    result = replayer(model, FailingRobot(clock)).run(timeout=100)
    assert not result.success and len(result.executed) == 1
    assert result.message.endswith("failed: the left arm collided"), result.message
