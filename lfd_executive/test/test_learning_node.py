"""learning_node as a separate process over DDS: bad requests answered without the node dying,
the action's feedback and progress topic, busy rejection of service and action while a job runs,
cancel within about a second, and a clean SIGINT."""
from __future__ import annotations

import pathlib
import time

import pytest

from harness import cancel_and_wait, send_goal, spin_until

pytestmark = pytest.mark.integration
BAGS = pathlib.Path(__file__).resolve().parents[2] / "bags" / "pick_and_place"


def test_learning_node_refusals_feedback_busy_and_cancel(ros_node, start_node, tmp_path):
    import rclpy
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient

    from harness import call_service
    from lfd_msgs.action import LearnTask as LearnTaskAction
    from lfd_msgs.msg import Progress
    from lfd_msgs.srv import LearnTask

    node = start_node("lfd_executive", "learning_node", parameters={"jobs": 1})
    node.wait_for(ros_node, services=["/lfd/learn_task"], actions=["/lfd/learn_task"])
    client = ros_node.create_client(LearnTask, "/lfd/learn_task")
    progress = []
    ros_node.create_subscription(Progress, "/lfd/learning/progress", progress.append, 100)
    bags = sorted(str(p) for p in BAGS.iterdir() if p.is_dir())

    # 1. bad requests: clear refusals naming the problem, the node lives on
    res = call_service(ros_node, client, LearnTask.Request(bag_paths=bags, seed=-1), 30)
    assert not res.success and "model_dir is empty" in res.message
    res = call_service(ros_node, client, LearnTask.Request(bag_paths=[str(tmp_path / "no_such_bag")],
                                                           model_dir=str(tmp_path / "m"), seed=-1), 30)
    assert not res.success and "no_such_bag" in res.message
    assert node.alive()

    # 2. action: feedback and progress while it runs; service and a second goal refused as busy
    ac = ActionClient(ros_node, LearnTaskAction, "/lfd/learn_task")
    assert ac.wait_for_server(timeout_sec=10)
    feedback = []
    goal = LearnTaskAction.Goal(bag_paths=bags, model_dir=str(tmp_path / "model"), chains=1, iterations=100000, seed=0)
    fut = ac.send_goal_async(goal, feedback_callback=lambda f: feedback.append(f.feedback.progress))
    rclpy.spin_until_future_complete(ros_node, fut, timeout_sec=10)
    handle = fut.result()
    assert handle.accepted
    assert spin_until(ros_node, lambda: any(f.iteration > 0 for f in feedback), 60), [f.message for f in feedback]
    assert spin_until(ros_node, lambda: any(p.task == "learn" and p.iteration > 0 for p in progress), 10)
    busy = call_service(ros_node, client, LearnTask.Request(bag_paths=bags, model_dir=str(tmp_path / "other"), seed=-1), 10)
    assert not busy.success and busy.message == "busy: a learning job is running; try again when it is done"
    assert not send_goal(ros_node, ac, goal).accepted

    # 3. cancel: the goal ends canceled within about a second, no model written
    result, seconds = cancel_and_wait(ros_node, handle, 15)
    assert result is not None, "no result after the cancel"
    assert seconds < 3.0
    assert result.status == GoalStatus.STATUS_CANCELED
    assert not result.result.success and "cancel" in result.result.message
    assert not (tmp_path / "model" / "model.json").exists()

    # 4. free again after the cancel: the next request is not refused as busy
    res = call_service(ros_node, client, LearnTask.Request(bag_paths=bags, seed=-1), 30)
    assert not res.success and "model_dir is empty" in res.message

    # 5. SIGINT while learning: exit within a few seconds, no traceback
    feedback.clear()
    fut = ac.send_goal_async(goal, feedback_callback=lambda f: feedback.append(f.feedback.progress))
    rclpy.spin_until_future_complete(ros_node, fut, timeout_sec=10)
    assert fut.result().accepted
    assert spin_until(ros_node, lambda: any(f.iteration > 0 for f in feedback), 60)
    t0 = time.monotonic()
    code = node.stop()
    assert time.monotonic() - t0 < 5.0
    assert code in (0, -2, 130), code
    log = node.output()
    assert "Traceback" not in log and "[ERROR]" not in log, log
