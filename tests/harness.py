"""Test harness: run package executables as separate processes, exactly as ``ros2 run`` would.

``NodeProcess`` (lfd_executive.processes, shared with the main job) starts
``install/lib/<package>/<executable>`` in the workspace overlay with the test session's
ROS_DOMAIN_ID, waits until the node's services/actions are visible over DDS, stops it with
SIGINT to its process group and keeps its log, which the ``start_node`` fixture prints when a
test fails.
"""
from __future__ import annotations

import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
from overlay import overlay_environment  # noqa: E402

INSTALL = ROOT / "install"

from lfd_executive.processes import NodeProcess as _NodeProcess  # noqa: E402
from lfd_executive.processes import call_service  # noqa: E402,F401


class NodeProcess(_NodeProcess):
    """A node process in the overlay (so tests work even when pytest was started outside ``lfd test``)."""

    def __init__(self, package: str, executable: str, *ros_args: str, parameters: dict | None = None,
                 env: dict | None = None) -> None:
        super().__init__(package, executable, *ros_args, parameters=parameters,
                         env=overlay_environment(ROOT, env or os.environ), cwd=str(ROOT))


def spin_until(node, condition=None, timeout: float = 10.0, period: float = 0.05) -> bool:
    """Spin ``node`` until ``condition()`` holds or ``timeout`` s have passed (with no condition:
    for the whole ``timeout``); returns the condition's last value (True without one)."""
    import time

    import rclpy

    deadline = time.monotonic() + timeout
    while not (condition is not None and condition()) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=period)
    return condition() if condition is not None else True


def send_goal(node, action_client, goal, timeout: float = 10.0, resend_after: float | None = None,
              feedback_callback=None):
    """Send an action goal and spin until the server answers; returns the goal handle (``.accepted``
    says whether it was taken) or None if no answer came within ``timeout`` s.

    ``resend_after`` (s): with neither an answer nor feedback after that long, send the goal again
    (a new goal id; the first copy answered "accepted" is returned), for goals whose server refuses
    a second one while one runs. A fresh client's first request has gone unanswered on the loaded
    CI machine (CI, 2026-12-24: the segmentation node never took it), which is not what these tests test.
    Feedback of any copy reaches ``feedback_callback``."""
    import time

    import rclpy

    fed = []

    def on_feedback(msg):
        fed.append(msg)
        if feedback_callback is not None:
            feedback_callback(msg)

    deadline = time.monotonic() + timeout
    futures, sent_at = [action_client.send_goal_async(goal, feedback_callback=on_feedback)], time.monotonic()
    while True:
        answers = [f.result() for f in futures if f.done()]
        if any(a.accepted for a in answers):
            return next(a for a in answers if a.accepted)
        if len(answers) == len(futures):
            return answers[0]
        now = time.monotonic()
        if now >= deadline:
            return None
        if resend_after is not None and not fed and now - sent_at >= resend_after:
            futures.append(action_client.send_goal_async(goal, feedback_callback=on_feedback))
            sent_at = now
        rclpy.spin_once(node, timeout_sec=min(0.05, deadline - now))


def cancel_and_wait(node, handle, timeout: float):
    """Cancel an accepted goal and spin until its result arrives. Returns (the result, or None if
    none came within ``timeout`` s; seconds from the cancel request to the result)."""
    import time

    import rclpy

    t0 = time.monotonic()
    cancel = handle.cancel_goal_async()
    result = handle.get_result_async()
    rclpy.spin_until_future_complete(node, result, timeout_sec=timeout)
    elapsed = time.monotonic() - t0
    rclpy.spin_until_future_complete(node, cancel, timeout_sec=5)
    return (result.result() if result.done() else None), elapsed
