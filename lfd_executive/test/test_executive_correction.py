"""The executive's interactive correction (thesis 5.3.4) asks the recorder and the teacher as the
recording's owner: its /lfd/run_teacher and its /lfd/stop_recording carry the recording token its
/lfd/start_recording got (the recorder refuses a stop without it: test_recorder_node.py).

executive_node runs as its own process; the recorder and the teacher are services of the test's
node that record every request, so the test sees exactly what the executive sent.
"""
from __future__ import annotations

import time

import pytest

from harness import call_service, spin_until

pytestmark = pytest.mark.integration


def test_the_correction_is_taught_and_stopped_with_its_recording_token(ros_node, start_node, tmp_path):
    from lfd_data.checks import recording_owner_topic, token_digest
    from lfd_msgs.srv import Interrupt, RunTeacher, StartRecording, StopRecording

    token = "5e" * 16   # what this recorder's start returns
    calls: list[tuple[str, str]] = []

    def on_start(req, resp):
        calls.append(("start", req.demo_id))
        resp.success, resp.bag_path, resp.recording_token = True, req.bag_path, token
        return resp

    owner_topic = recording_owner_topic(token_digest(token))
    owners_while_taught: list[int] = []

    def on_teacher(req, resp):
        calls.append(("teacher", req.recording_token))
        deadline = time.monotonic() + 10.0     # (the graph cache needs no spinning: DDS discovery fills it)
        while ros_node.count_publishers(owner_topic) < 1 and time.monotonic() < deadline:
            time.sleep(0.05)
        owners_while_taught.append(ros_node.count_publishers(owner_topic))
        resp.success, resp.message = True, "taught"
        return resp

    def on_stop(req, resp):
        calls.append(("stop", req.recording_token))
        resp.success = req.recording_token == token
        resp.message = "recorded" if resp.success else "stop refused: not this recording's token"
        resp.bag_path, resp.demo_id, resp.num_steps = str(tmp_path / "c" / "correction_01"), "correction_01", 42
        return resp

    for srv, name, cb in ((StartRecording, "/lfd/start_recording", on_start), (RunTeacher, "/lfd/run_teacher", on_teacher),
                          (StopRecording, "/lfd/stop_recording", on_stop)):
        ros_node.create_service(srv, name, cb)
    exe = start_node("lfd_executive", "executive_node",
                     parameters={"corrections_dir": str(tmp_path / "c"), "task_name": "pick_and_place"})
    exe.wait_for(ros_node, services=["/lfd/interrupt"])
    # the executive's clients of the three services are matched before it is asked (a request sent
    # before would be lost)
    assert spin_until(ros_node, lambda: all(ros_node.count_clients(n) >= 1 for n in (
        "/lfd/start_recording", "/lfd/run_teacher", "/lfd/stop_recording")), 30)
    spin_until(ros_node, None, 0.5)
    res = call_service(ros_node, ros_node.create_client(Interrupt, "/lfd/interrupt"),
                       Interrupt.Request(reason="test", record_correction=True), 10)
    assert res.success and res.correction_bag.endswith("correction_01"), res.message
    assert spin_until(ros_node, lambda: len(calls) >= 3, 30), (calls, exe.output()[-3000:])
    assert calls == [("start", "correction_01"), ("teacher", token), ("stop", token)], calls
    assert spin_until(ros_node, lambda: "correction recorded" in exe.output(), 10), exe.output()[-3000:]
    # while the teacher corrects, the executive holds the recording's owner topic (the recorder closes a
    # recording whose owner left the graph: test_recorder_node.py); it lets go once it has stopped it
    assert owners_while_taught == [1], owners_while_taught
    assert spin_until(ros_node, lambda: ros_node.count_publishers(owner_topic) == 0, 10)
    assert exe.alive()
