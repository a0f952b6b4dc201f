"""The data model's round trips (dataclass -> message -> dataclass, dataclass -> bag -> dataclass)
are exact, bags are readable by rosbags and by mcap + mcap-ros2-support, and bad input is refused
with a message naming the demonstration."""
from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

from lfd_data import ARM_LEFT, ARM_RIGHT, DataError, DemoLabels, Demonstration, Segmentation, ChainSummary, segments_from_labels
from lfd_data import bags, conversions
from lfd_data.geometry import quat_normalize


def make_demo(demo_id="demo_01", T=40, seed=0, n_objects=2) -> Demonstration:
    rng = np.random.default_rng(seed)

    def poses(shape):
        p = rng.normal(size=shape + (7,))
        p[..., 3:] = quat_normalize(p[..., 3:])
        return p

    active = np.zeros(T, dtype=int)
    active[T // 2:] = ARM_RIGHT
    return Demonstration(
        demo_id=demo_id, task_name="pick_and_place", times=np.arange(T) * 0.1 + 0.1 / 3,
        left_pose=poses((T,)), right_pose=poses((T,)),
        left_gripper=rng.random(T) * 0.08, right_gripper=rng.random(T) * 0.08, active_arm=active,
        object_ids=[f"obj_{i}" for i in range(n_objects)], object_poses=poses((T, n_objects)),
        joint_names=[f"j{i}" for i in range(15)], joint_positions=rng.normal(size=(T, 15)),
        marker_ids=list(range(3, 3 + n_objects)), start_ns=1_765_000_000_123_456_789, source_bag="",
    )


def make_segmentation(demo: Demonstration) -> Segmentation:
    labels = np.repeat([0, 1, 2, 1], demo.num_steps // 4)
    return Segmentation(
        demos=[DemoLabels(demo.demo_id, ARM_LEFT, labels, segments_from_labels(labels, demo.demo_id, ARM_LEFT))],
        num_motion_categories=3, log_likelihood=-1234.5678, seed=42, best_chain=1,
        chains=[ChainSummary(0, 11, 100, -1300.25, 3, [-2000.0, -1300.25]), ChainSummary(1, 12, 100, -1234.5678, 3, [-1234.5678])],
        model={"modes": [{"A": [[1.0, 0.5]], "sigma": [[0.1]]}], "ar_order": 1},
    )


def test_arm_switches_are_derived_and_checked():
    d = make_demo()
    assert [(s.step_index, s.from_arm, s.to_arm) for s in d.arm_switches] == [(20, ARM_LEFT, ARM_RIGHT)]
    assert d.active_runs(ARM_LEFT) == [(0, 19)] and d.active_runs(ARM_RIGHT) == [(20, 39)]
    assert d.arm_state(ARM_RIGHT).shape == (40, 8)


def test_demonstration_message_round_trip_is_exact():
    d = make_demo()
    back = conversions.demonstration_from_msg(conversions.demonstration_to_msg(d))
    assert d.equals(back)


def test_segmentation_message_and_json_round_trips_are_exact():
    s = make_segmentation(make_demo())
    assert_segmentations_equal(s, conversions.segmentation_from_msg(conversions.segmentation_to_msg(s)))
    data = json.loads(s.to_json())
    for key in ("demos", "num_modes", "log_likelihood", "seed", "chains"):
        assert key in data
    assert data["demos"][0]["segments"][1] == {"start": 10, "end": 19, "label": 1, "frame": ""}
    assert_segmentations_equal(s, Segmentation.from_json(s.to_json()))


def assert_segmentations_equal(a: Segmentation, b: Segmentation) -> None:
    """Every field equal (label arrays by value)."""
    assert a.num_motion_categories == b.num_motion_categories and a.log_likelihood == b.log_likelihood
    assert a.seed == b.seed and a.best_chain == b.best_chain and a.chains == b.chains and a.model == b.model
    assert len(a.demos) == len(b.demos)
    for x, y in zip(a.demos, b.demos):
        assert (x.demo_id, x.arm, x.segments) == (y.demo_id, y.arm, y.segments)
        assert np.array_equal(x.labels, y.labels)


def test_bag_round_trip_is_exact_and_never_overwrites(tmp_path: pathlib.Path):
    d = make_demo()
    path = tmp_path / "demo_01"
    bags.write_demonstration_bag(path, d)
    assert (path / "metadata.yaml").is_file() and list(path.glob("*.mcap"))
    back = bags.read_demonstration(path)
    assert back.source_bag == str(path)
    back.source_bag = ""
    assert d.equals(back)
    with pytest.raises(DataError, match="never overwrites"):
        bags.write_demonstration_bag(path, d)


def test_bag_is_readable_by_rosbags_and_mcap(tmp_path: pathlib.Path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.rosbag2 import Reader
    from sensor_msgs.msg import JointState

    d = make_demo()
    path = tmp_path / "bag"
    js = JointState(name=["a", "b"], position=[0.1, 0.2])  # empty velocity/effort: the padding case
    js.header.stamp.sec = 5
    bags.write_demonstration_bag(path, d, raw=[("/joint_states", js, 5_000_000_000)])

    with Reader(path) as reader:  # rosbags, with its own metadata parsing
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics == {"/joint_states": "sensor_msgs/msg/JointState", bags.DEMONSTRATION_TOPIC: bags.DEMONSTRATION_TYPE}
        assert reader.message_count == 2
    msgs = list(bags.iter_messages(path, ["/joint_states"]))
    assert list(msgs[0][2].position) == [0.1, 0.2] and msgs[0][1] == 5_000_000_000

    mcap_file = next(path.glob("*.mcap"))
    with open(mcap_file, "rb") as f:  # mcap + mcap-ros2-support
        decoded = {channel.topic: msg for _, channel, _, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()}
    assert decoded[bags.DEMONSTRATION_TOPIC].demo_id == "demo_01"
    assert len(decoded[bags.DEMONSTRATION_TOPIC].steps) == d.num_steps


def test_rclpy_can_deserialize_what_the_bag_holds(tmp_path: pathlib.Path):
    from lfd_msgs.msg import Demonstration as DemonstrationMsg
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader

    d = make_demo()
    bags.write_demonstration_bag(tmp_path / "b", d)
    with Reader(tmp_path / "b") as reader:
        raw = [r for _, _, r in reader.messages()][0]
    msg = deserialize_message(bytes(raw), DemonstrationMsg)
    assert conversions.demonstration_from_msg(msg).equals(d)


@pytest.mark.parametrize("corrupt, match", [
    (lambda d: d.left_pose.__setitem__((3, 0), np.nan), "NaN"),
    (lambda d: d.object_poses.__setitem__((5, 0, 1), np.inf), "NaN or inf"),
    (lambda d: d.left_pose.__setitem__((2, slice(3, 7)), [0, 0, 0, 2.0]), "non-unit quaternion"),
])
def test_bad_demonstrations_are_refused_naming_them(corrupt, match):
    d = make_demo("bad_demo")
    corrupt(d)
    with pytest.raises(DataError, match=match) as info:
        d.validate()
    assert "bad_demo" in str(info.value)


def test_too_short_and_malformed_inputs(tmp_path: pathlib.Path):
    with pytest.raises(DataError, match="1 steps"):
        make_demo("short", T=1).validate()
    with pytest.raises(DataError, match="does not exist"):
        bags.read_demonstrations(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match="no metadata.yaml"):
        bags.read_demonstrations(tmp_path / "empty")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9}\n")
    with pytest.raises(DataError, match="cannot read bag"):
        bags.read_demonstrations(broken)
    with pytest.raises(DataError, match="not valid JSON"):
        Segmentation.from_json("{nope")


def test_segmentation_must_match_demonstrations():
    d = make_demo()
    s = make_segmentation(d)
    s.check_matches([d])
    with pytest.raises(DataError, match="not among"):
        s.check_matches([make_demo("other")])
    with pytest.raises(DataError, match="labels for"):
        s.check_matches([make_demo(T=30)])


def test_segments_from_labels_honours_breaks_and_inactive_steps():
    segs = segments_from_labels([-1, -1, 3, 3, 3, 3, 5, 5, -1], "d", ARM_LEFT, breaks=[4])
    assert [(s.start, s.end, s.label) for s in segs] == [(2, 3, 3), (4, 5, 3), (6, 7, 5)]
