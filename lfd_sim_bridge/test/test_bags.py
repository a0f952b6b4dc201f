"""Crash-safe bags: a journal bag is readable after every message and after a SIGKILL of its
writer, ``lfd bag repair`` completes it (re-deriving the demonstration from the raw topics),
finalised bags are readable by rosbags and by mcap + mcap-ros2-support, nothing is overwritten."""
from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from lfd_data import DataError, bags

ROOT = pathlib.Path(__file__).resolve().parents[2]
S = 1_000_000_000


def _joint_state(i: int, names):
    from sensor_msgs.msg import JointState

    js = JointState(name=list(names), position=[0.01 * i + 0.001 * k for k in range(len(names))])
    js.header.stamp.sec, js.header.stamp.nanosec = divmod(10 * S + i * 20_000_000, S)
    return js


def _mcap_count(file: pathlib.Path) -> int:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(file, "rb") as f:
        return sum(1 for _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())


def test_journal_is_readable_after_every_message_and_finalises(tmp_path):
    from rosbags.rosbag2 import Reader

    path = tmp_path / "j"
    w = bags.JournalBagWriter(path, custom_data={"lfd.task_name": "t"}).open()
    for i in range(30):
        w.write("/joint_states", _joint_state(i, ["a", "b"]), 10 * S + i * 20_000_000)
        if i in (0, 7, 29):  # readable at any moment by all three readers
            assert len(list(bags.iter_messages(path))) == i + 1
            assert _mcap_count(w.mcap_path) == i + 1
            with Reader(path) as r:
                assert sum(1 for _ in r.messages()) == i + 1
    with pytest.raises(DataError, match="before the previous"):
        w.write("/joint_states", _joint_state(0, ["a", "b"]), 10 * S)
    assert bags.bag_custom_data(path)[bags.STATE_KEY] == bags.STATE_RECORDING
    w.close()
    assert bags.bag_custom_data(path) == {bags.STATE_KEY: bags.STATE_COMPLETE, "lfd.task_name": "t"}
    with Reader(path) as r:  # indexed now: chunk indexes present, zstd chunks
        assert r.message_count == 30 and r.storage.storages[0].chunks
    msgs = list(bags.iter_messages(path))
    assert [m[1] for m in msgs] == [10 * S + i * 20_000_000 for i in range(30)]
    assert list(msgs[5][2].position) == pytest.approx([0.05, 0.051])
    assert _mcap_count(w.mcap_path) == 30
    assert sorted(os.listdir(path)) == ["j.mcap", "metadata.yaml"]


def test_existing_bags_are_never_overwritten(tmp_path):
    (tmp_path / "b").mkdir()
    with pytest.raises(DataError, match="exists already"):
        bags.JournalBagWriter(tmp_path / "b").open()
    with pytest.raises(DataError, match="exists already"):
        bags.BagWriter(tmp_path / "b")


def test_damaged_mcap_is_recovered_to_its_readable_prefix(tmp_path):
    path = tmp_path / "cut"
    w = bags.JournalBagWriter(path).open()
    for i in range(20):
        w.write("/joint_states", _joint_state(i, ["a"]), 10 * S + i * S)
    w._fd and os.close(w._fd)  # simulate a power loss: no close, then cut the file mid-record
    data = w.mcap_path.read_bytes()
    w.mcap_path.write_bytes(data[: len(data) - 60])
    with pytest.raises(DataError, match="cannot read bag"):
        list(bags.iter_messages(path))
    msgs, complete = bags.scan_mcap(w.mcap_path)
    assert not complete and 15 <= len(msgs) < 20
    summary = bags.rebuild_metadata(path)
    assert summary["recovered"] and summary["topics"] == {"/joint_states": len(msgs)}
    assert (path / "cut.mcap.damaged").exists()
    assert len(list(bags.iter_messages(path))) == len(msgs)


WRITER = textwrap.dedent("""
    import sys, time
    import numpy as np
    from sensor_msgs.msg import JointState
    from std_msgs.msg import UInt8
    from lfd_msgs.msg import ObjectPose, ObjectPoseArray
    from lfd_data import bags
    from lfd_sim_bridge.recording import pr2_recorder_kinematics, GRIPPER_JOINTS
    kin = pr2_recorder_kinematics()
    names = list(kin.arm_joint_names[0]) + list(kin.arm_joint_names[1]) + list(GRIPPER_JOINTS)
    S = 10**9
    w = bags.JournalBagWriter(sys.argv[1], refresh_s=0.05, custom_data={
        "lfd.demo_id": "killed_01", "lfd.task_name": "pick_and_place", "lfd.rate_hz": "10",
        "lfd.smoothing": "savgol", "lfd.initial_arm": "1", "lfd.start_ns": str(5 * S),
        "lfd.is_correction": "false", "lfd.object_ids": "red_block"}).open()
    i = 0
    while True:
        t = 5 * S + i * 20_000_000
        q = [0.2 + 0.002 * i * (k % 3) for k in range(14)] + [0.04, 0.02]
        js = JointState(name=names, position=q)
        js.header.stamp.sec, js.header.stamp.nanosec = divmod(t, S)
        w.write("/joint_states", js, t)
        if i % 10 == 0:
            fa = ObjectPoseArray()
            fa.header.stamp = js.header.stamp
            o = ObjectPose(object_id="red_block", marker_id=4)
            o.pose.pose.position.x, o.pose.pose.orientation.w = 0.6 + 0.001 * i, 1.0
            fa.objects = [o]
            w.write("/fiducials", fa, t)
        if i == 60:
            w.write("/lfd/active_arm", UInt8(data=0), t)
        if i == 150:
            print("READY", flush=True)
        i += 1
        time.sleep(0.002)
""")


def test_sigkilled_writer_leaves_a_readable_bag_that_repair_completes(tmp_path):
    from lfd_sim_bridge import bag_cli
    from lfd_sim_bridge.recording import pr2_recorder_kinematics

    sys.path.insert(0, str(ROOT / "tools"))
    from overlay import overlay_environment

    path = tmp_path / "killed"
    script = tmp_path / "writer.py"
    script.write_text(WRITER)
    proc = subprocess.Popen([sys.executable, str(script), str(path)], stdout=subprocess.PIPE, text=True,
                            env=overlay_environment(ROOT), start_new_session=True)
    try:
        line = proc.stdout.readline()
        assert line.strip() == "READY", line
        time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    # Readable as it is, by rosbags (through lfd_data) and by mcap; still marked as recording.
    msgs = list(bags.iter_messages(path))
    n_js = sum(1 for m in msgs if m[0] == "/joint_states")
    assert n_js > 150 and any(m[0] == "/lfd/active_arm" for m in msgs)
    assert _mcap_count(path / "killed.mcap") == len(msgs)
    assert bags.bag_custom_data(path)[bags.STATE_KEY] == bags.STATE_RECORDING
    with pytest.raises(DataError, match="no demonstration"):
        bags.read_demonstrations(path)
    assert bag_cli.check([path]) == 1
    # Repair: metadata from the .mcap, demonstration re-derived from the raw topics, finalised.
    assert bag_cli.repair(path) == 0
    assert bag_cli.check([path]) == 0
    assert bags.bag_custom_data(path)[bags.STATE_KEY] == bags.STATE_COMPLETE
    d = bags.read_demonstration(path)
    assert d.demo_id == "killed_01" and d.task_name == "pick_and_place" and d.object_ids == ["red_block"]
    assert d.marker_ids == [4]
    last_t = max(m[1] for m in msgs if m[0] == "/joint_states")
    assert d.num_steps == int((last_t - 5 * S) // 100_000_000) + 1
    # Active arm: right at start, left from 1.2 s (joint state 60).
    assert d.active_arm[0] == 1 and d.active_arm[12] == 0 and d.arm_switches[0].step_index == 12
    # Poses: FK of the raw joints (the motion is linear, Savitzky-Golay keeps it up to FK curvature).
    kin = pr2_recorder_kinematics()
    q_raw = np.array([[0.2 + 0.002 * (5 * k) * (j % 3) for j in range(14)] for k in range(d.num_steps)])
    fk = kin.fk(0, q_raw[:, :7])
    np.testing.assert_allclose(d.left_pose[:, :3], fk[:, :3], atol=2e-3)
    np.testing.assert_allclose(d.left_gripper, 0.04, atol=1e-12)
    assert len(list(bags.iter_messages(path))) == len(msgs) + 1
    assert bag_cli.repair(path) == 0  # a complete bag is left alone


def test_info_and_check_report_on_bags(tmp_path, capsys):
    from lfd_sim_bridge import bag_cli

    from lfd_data import Demonstration

    def make_demo():
        T = 20
        pose = np.tile([0.5, 0.1, 0.2, 0.0, 0.0, 0.0, 1.0], (T, 1))
        return Demonstration("demo_01", "pick_and_place", np.arange(T) * 0.1, pose, pose, np.zeros(T), np.zeros(T),
                             np.zeros(T, int), ["cup"], pose[:, None, :], start_ns=3 * S)

    bags.write_demonstration_bag(tmp_path / "a" / "d1", make_demo())
    assert bag_cli.info(tmp_path / "a" / "d1") == 0
    out = capsys.readouterr().out
    assert "/lfd/demonstration" in out and "demonstration 'demo_01'" in out
    bags.write_demonstration_bag(tmp_path / "a" / "d2", make_demo())  # same demo id twice
    assert bag_cli.check([tmp_path / "a"]) == 1
    assert "also in" in capsys.readouterr().out
    assert bag_cli.info(tmp_path / "missing") == 1


def test_shipped_bags_are_complete_small_and_readable_everywhere():
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.rosbag2 import Reader

    from lfd_sim_bridge import bag_cli

    expected = [f"pick_and_place/pp_{k:02d}" for k in range(1, 6)] + [f"whiteboard/wb_{k:02d}" for k in range(1, 8)]
    paths = [ROOT / "bags" / e for e in expected]
    assert all(p.is_dir() for p in paths), [str(p) for p in paths if not p.is_dir()]
    assert bag_cli.check([ROOT / "bags" / "pick_and_place", ROOT / "bags" / "whiteboard"]) == 0
    store = bags.typestore()
    for p in paths:
        assert sum(f.stat().st_size for f in p.iterdir()) < 2_000_000
        with Reader(p) as reader:   # rosbags' own reader and deserializer
            topics = {c.topic for c in reader.connections}
            assert {"/joint_states", "/fiducials", bags.DEMONSTRATION_TOPIC} <= topics
            for conn, _, raw in reader.messages():
                store.deserialize_cdr(raw, conn.msgtype)
        with open(p / f"{p.name}.mcap", "rb") as f:   # mcap + mcap-ros2-support
            demo = [m.decoded_message for m in make_reader(f, decoder_factories=[DecoderFactory()])
                    .iter_decoded_messages(topics=[bags.DEMONSTRATION_TOPIC])]
        assert len(demo) == 1 and demo[0].demo_id == p.name and demo[0].rate_hz == 10.0
    demos = bags.load_demonstrations([ROOT / "bags" / "pick_and_place", ROOT / "bags" / "whiteboard"])
    assert [d.demo_id for d in demos] == [pathlib.Path(e).name for e in expected]
    assert [d.task_name for d in demos] == ["pick_and_place"] * 5 + ["whiteboard"] * 7
