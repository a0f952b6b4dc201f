"""segmentation_node as a separate process over DDS: service (inline and bags), action feedback and
cancel, progress topic, busy rejection, bad input answered without the node dying."""
import time

import numpy as np
import pytest

from harness import cancel_and_wait, send_goal, spin_until
from seg_helpers import pick_and_place_demos

pytestmark = pytest.mark.integration


def test_service_action_progress_cancel_and_busy(ros_node, start_node, tmp_path):
    import rclpy
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient

    from harness import call_service
    from lfd_data.bags import write_demonstration_bag
    from lfd_data.conversions import demonstration_to_msg, segmentation_from_msg
    from lfd_msgs.action import Segment
    from lfd_msgs.msg import Progress
    from lfd_msgs.srv import SegmentDemonstrations

    node = start_node("lfd_segmentation", "segmentation_node", parameters={"chains": 2, "iterations": 40, "jobs": 2})
    node.wait_for(ros_node, services=["/lfd/segment"], actions=["/lfd/segment"])
    progress = []
    ros_node.create_subscription(Progress, "/lfd/segmentation/progress", progress.append, 100)
    client = ros_node.create_client(SegmentDemonstrations, "/lfd/segment")
    demos, _ = pick_and_place_demos(2)

    # 1. inline demonstrations
    req = SegmentDemonstrations.Request(demonstrations=[demonstration_to_msg(d) for d in demos], seed=-1)
    res = call_service(ros_node, client, req, 120)
    assert res.success, res.message
    seg = segmentation_from_msg(res.result)
    seg.check_matches(demos)
    assert len(seg.chains) == 2 and seg.seed == 0 and seg.num_motion_categories >= 1
    assert all(len(d.segments) >= 1 for d in seg.demos)
    assert spin_until(ros_node, lambda: any(p.stage == "done" for p in progress), 5)
    assert any(p.stage == "sampling" and p.total_iterations == 40 for p in progress)

    # 2. bag paths (inline ones come first; the same data and seed give the same labels), a library saved on the way
    bag = tmp_path / "bag0"
    write_demonstration_bag(str(bag), demos[1])
    lib = tmp_path / "lib.json"
    req = SegmentDemonstrations.Request(bag_paths=[str(bag)], demonstrations=[demonstration_to_msg(demos[0])],
                                        seed=0, save_library_path=str(lib))
    res2 = call_service(ros_node, client, req, 120)
    assert res2.success, res2.message
    seg2 = segmentation_from_msg(res2.result)
    for d in seg.demos:
        np.testing.assert_array_equal(seg2.for_demo(d.demo_id, d.arm).labels, d.labels)
    assert lib.is_file()

    # 3. bad input: a clear refusal, the node lives on
    bad = demonstration_to_msg(demos[1])
    bad.demo_id = "broken_demo"
    bad.steps[7].left_ee_pose.position.x = float("nan")
    res3 = call_service(ros_node, client, SegmentDemonstrations.Request(demonstrations=[bad], seed=-1), 60)
    assert not res3.success and "broken_demo" in res3.message
    res4 = call_service(ros_node, client, SegmentDemonstrations.Request(bag_paths=[str(tmp_path / "nope")], seed=-1), 60)
    assert not res4.success and "nope" in res4.message
    assert node.alive()

    # 4. action: feedback, busy rejection of service and action, cancel within a second
    ac = ActionClient(ros_node, Segment, "/lfd/segment")
    assert ac.wait_for_server(timeout_sec=10)
    feedback = []
    goal = Segment.Goal(demonstrations=[demonstration_to_msg(d) for d in demos], chains=2, iterations=100000, seed=3)
    handle = send_goal(ros_node, ac, goal, timeout=20, resend_after=5,
                       feedback_callback=lambda f: feedback.append(f.feedback.progress))
    assert handle is not None and handle.accepted
    assert spin_until(ros_node, lambda: len(feedback) >= 2, 30)
    assert feedback[-1].iteration > 0 and feedback[-1].num_motion_categories > 0 and feedback[-1].log_likelihood != 0
    busy = call_service(ros_node, client, SegmentDemonstrations.Request(demonstrations=[demonstration_to_msg(demos[0])],
                                                                          seed=-1), 10)
    assert not busy.success and "busy" in busy.message
    assert not send_goal(ros_node, ac, goal).accepted
    result, seconds = cancel_and_wait(ros_node, handle, 10)
    assert result is not None and seconds < 1.5
    assert result.status == GoalStatus.STATUS_CANCELED
    assert not result.result.success and "cancel" in result.result.message

    # 5. after the cancel the node serves again, as an action too
    goal = Segment.Goal(demonstrations=[demonstration_to_msg(d) for d in demos], chains=1, iterations=30, seed=0)
    fut = ac.send_goal_async(goal)
    rclpy.spin_until_future_complete(ros_node, fut, timeout_sec=10)
    rfut = fut.result().get_result_async()
    rclpy.spin_until_future_complete(ros_node, rfut, timeout_sec=60)
    assert rfut.result().status == GoalStatus.STATUS_SUCCEEDED and rfut.result().result.success
    assert node.alive()


def test_ctrl_c_while_segmenting_stops_cleanly(ros_node, start_node):
    """SIGINT during a long segmentation with worker processes: exit 0 within a few seconds, no
    traceback or error in the log, and no worker process left behind."""
    import os

    from rclpy.action import ActionClient

    from lfd_data.conversions import demonstration_to_msg
    from lfd_msgs.action import Segment

    node = start_node("lfd_segmentation", "segmentation_node", parameters={"jobs": 2})
    node.wait_for(ros_node, actions=["/lfd/segment"])
    ac = ActionClient(ros_node, Segment, "/lfd/segment")
    assert ac.wait_for_server(timeout_sec=10)
    demos, _ = pick_and_place_demos(2)
    feedback = []
    handle = send_goal(ros_node, ac, Segment.Goal(demonstrations=[demonstration_to_msg(d) for d in demos], chains=4,
                                                  iterations=100000, seed=0),
                       timeout=20, resend_after=5, feedback_callback=feedback.append)
    # under way: accepted, or (its answer lost) sampling: what this test needs is a segmentation running
    assert handle is None or handle.accepted
    assert spin_until(ros_node, lambda: len(feedback) >= 2, 30)
    code = node.stop()   # SIGINT; a node that does not end within stop()'s timeout is killed (code -9)
    assert code in (0, -2, 130), code
    log = node.output()
    assert "Traceback" not in log and "[ERROR]" not in log, log
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        try:
            os.killpg(node.proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    with pytest.raises(ProcessLookupError):
        os.killpg(node.proc.pid, 0)      # nothing of the node's process group is left
