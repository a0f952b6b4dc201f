"""lfd_data.node_runner.action_client: a goal sent from one thread while the node's executor spins
in others keeps its answer (ros2/rclpy#1123: rclpy registers the answer's future only after it
has sent the request, and an executor thread that takes the answer in between drops it)."""
from __future__ import annotations

import threading
import time

import pytest

pytestmark = pytest.mark.integration


class _SlowToRegister:
    """The client's rcl handle, holding a send back from returning (so rclpy has not registered the
    answer's future yet) until the executor has taken the answer, or, where it cannot (lfd's lock),
    for 1 s after the answer was seen ready: the race made certain, at any load (at most 5 s)."""

    def __init__(self, handle) -> None:
        self._handle = handle
        self._ready, self._taken = threading.Event(), threading.Event()

    def __getattr__(self, name):
        attr = getattr(self._handle, name)
        if name in ("send_goal_request", "send_result_request"):
            return self._slow(attr)
        if name in ("take_goal_response", "take_result_response"):
            return self._took(attr)
        return attr

    def __enter__(self):
        return self._handle.__enter__()

    def __exit__(self, *exc):
        return self._handle.__exit__(*exc)

    def is_ready(self, wait_set):
        ready = self._handle.is_ready(wait_set)   # (feedback, status, goal, cancel, result response)
        if ready[2] or ready[4]:
            self._ready.set()
        return ready

    def _took(self, take):
        def taken(*args):
            out = take(*args)
            self._taken.set()
            return out
        return taken

    def _slow(self, send):
        def sent_then_held(request):
            self._ready.clear()
            self._taken.clear()
            sequence_number = send(request)
            if self._ready.wait(5.0):
                self._taken.wait(1.0)
            return sequence_number
        return sent_then_held


def _goal_and_result(ros_context, make_client) -> tuple[bool, bool]:
    """(the goal's answer came, the result came) within 5 s each, for a client made by
    ``make_client(node, Segment, name)`` whose requests are sent from this thread while a
    MultiThreadedExecutor spins the client's and the server's nodes in another."""
    import rclpy
    from rclpy.action import ActionServer
    from rclpy.executors import MultiThreadedExecutor

    from lfd_msgs.action import Segment

    name = f"/lfd_test_locked_client_{id(make_client)}"

    def execute(goal_handle):
        goal_handle.succeed()
        return Segment.Result()

    server_node = rclpy.create_node("lfd_test_action_server")
    client_node = rclpy.create_node("lfd_test_action_client")
    ActionServer(server_node, Segment, name, execute_callback=execute)
    client = make_client(client_node, Segment, name)
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(server_node)
    executor.add_node(client_node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        assert client.wait_for_server(timeout_sec=10)
        client._client_handle = _SlowToRegister(client._client_handle)
        sent = client.send_goal_async(Segment.Goal())
        answered = _wait(sent, 5.0)
        if not answered:
            return False, False
        result = sent.result().get_result_async()
        return True, _wait(result, 5.0)
    finally:
        executor.shutdown(timeout_sec=2)
        spinner.join(timeout=5)
        client_node.destroy_node()
        server_node.destroy_node()


def _wait(future, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.02)
    return future.done()


def test_rclpys_own_client_loses_the_answer_in_that_window(ros_context):
    """The race the helper mends, shown on rclpy's ActionClient (if this starts passing, rclpy
    has been fixed and action_client can go)."""
    from rclpy.action import ActionClient

    assert _goal_and_result(ros_context, lambda node, kind, name: ActionClient(node, kind, name)) == (False, False)


def test_action_client_keeps_the_goals_and_the_results_answer(ros_context):
    from lfd_data.node_runner import action_client

    assert _goal_and_result(ros_context, action_client) == (True, True)
