"""Crash-safe bags: a bag being recorded is on disk up to its last chunk (at most CHUNK_SECONDS
late) and readable after a SIGKILL of its writer; a cut bag keeps every chunk before the cut;
``lfd bag repair`` completes both (re-deriving the demonstration from the raw topics); closed bags
are readable by rosbags and by mcap + mcap-ros2-support; nothing is overwritten."""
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


def _chunk_index(file: pathlib.Path):
    from mcap.reader import make_reader

    with open(file, "rb") as f:
        return make_reader(f).get_summary().chunk_indexes


def test_recording_is_on_disk_at_most_one_chunk_late_and_closes_indexed(tmp_path):
    """At every moment the bag being recorded reads back every message but those of the chunk in
    progress (at most CHUNK_SECONDS of recording); closed, it is indexed and read everywhere."""
    from rosbags.rosbag2 import Reader

    path = tmp_path / "j"
    w = bags.JournalBagWriter(path, custom_data={"lfd.task_name": "t"}).open()
    dt = 50_000_000                     # 20 Hz: 20 messages per second of recording
    per_chunk = int(bags.CHUNK_SECONDS * S // dt)
    for i in range(100):
        w.write("/joint_states", _joint_state(i, ["a", "b"]), 10 * S + i * dt)
        if i in (0, 7, 29, 64, 99):
            readable = len(list(bags.iter_messages(path)))
            assert i + 1 - per_chunk <= readable <= i + 1, (i, readable)
            assert bags.bag_custom_data(path)[bags.STATE_KEY] == bags.STATE_RECORDING
    with pytest.raises(DataError, match="before the previous"):
        w.write("/joint_states", _joint_state(0, ["a", "b"]), 10 * S)
    w.close()
    assert bags.bag_custom_data(path) == {bags.STATE_KEY: bags.STATE_COMPLETE, "lfd.task_name": "t"}
    chunks = _chunk_index(w.mcap_path)
    assert len(chunks) >= 100 // per_chunk and all(c.compression == "zstd" for c in chunks)
    assert max(c.message_end_time - c.message_start_time for c in chunks) < bags.CHUNK_SECONDS * S
    with Reader(path) as r:  # rosbags: indexed
        assert r.message_count == 100 and sum(1 for _ in r.messages()) == 100
    msgs = list(bags.iter_messages(path))
    assert [m[1] for m in msgs] == [10 * S + i * dt for i in range(100)]
    assert list(msgs[5][2].position) == pytest.approx([0.05, 0.051])
    assert _mcap_count(w.mcap_path) == 100
    assert sorted(os.listdir(path)) == ["j.mcap", "metadata.yaml"]


def test_existing_bags_are_never_overwritten(tmp_path):
    (tmp_path / "b").mkdir()
    with pytest.raises(DataError, match="exists already"):
        bags.JournalBagWriter(tmp_path / "b").open()
    with pytest.raises(DataError, match="exists already"):
        bags.BagWriter(tmp_path / "b")


def test_a_cut_bag_loses_at_most_the_chunk_it_was_cut_in(tmp_path, capsys):
    """Cut a shipped bag at several points of its size: `lfd bag repair` keeps every message of
    the chunks before the cut (each spans under CHUNK_SECONDS), re-derives the demonstration when
    the cut took it, and the repaired bag passes `lfd bag check`."""
    import shutil

    from lfd_sim_bridge import bag_cli

    src = ROOT / "bags" / "pick_and_place" / "pp_01"
    original, complete = bags.scan_mcap(src / "pp_01.mcap")
    assert complete and len(original) == 410
    chunks = _chunk_index(src / "pp_01.mcap")
    assert max(c.message_end_time - c.message_start_time for c in chunks) < bags.CHUNK_SECONDS * S
    size = (src / "pp_01.mcap").stat().st_size
    for fraction in (0.03, 0.25, 0.5, 0.73, 0.97):
        cut = int(size * fraction)
        bag = tmp_path / f"cut{int(100 * fraction)}" / "pp_01"
        shutil.copytree(src, bag)
        (bag / "pp_01.mcap").write_bytes((src / "pp_01.mcap").read_bytes()[:cut])
        with pytest.raises(DataError, match="cannot read bag"):
            list(bags.iter_messages(bag))
        # what must survive: every message of the chunks that end before the cut
        whole = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
        kept_until = max((c.message_end_time for c in whole), default=-1)
        expected = [m for m in original if m[2] <= kept_until]
        msgs, complete = bags.scan_mcap(bag / "pp_01.mcap")
        assert not complete and msgs == expected, (fraction, len(msgs), len(expected))
        raw_kept = [m for m in expected if m[0] != bags.DEMONSTRATION_TOPIC]
        if not raw_kept:   # cut inside the first chunk: nothing to make a demonstration of, said so
            assert bag_cli.repair(bag) == 1
            assert "no /joint_states messages" in capsys.readouterr().err
            continue
        assert bag_cli.repair(bag) == 0
        assert (bag / "pp_01.mcap.damaged").exists()
        assert bag_cli.check([bag]) == 0
        repaired = list(bags.iter_messages(bag))
        assert len(repaired) == len(raw_kept) + 1   # + the (kept or re-derived) demonstration
        assert bags.read_demonstration(bag).demo_id == "pp_01"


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
    # Readable as it is (lfd_data reads it record by record up to the last complete chunk: at most
    # CHUNK_SECONDS = 50 joint states of the 150+ written are not yet on disk); still recording.
    msgs = list(bags.iter_messages(path))
    n_js = sum(1 for m in msgs if m[0] == "/joint_states")
    assert n_js > 150 - 50 and any(m[0] == "/lfd/active_arm" for m in msgs)
    assert len(bags.scan_mcap(path / "killed.mcap")[0]) == len(msgs)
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
