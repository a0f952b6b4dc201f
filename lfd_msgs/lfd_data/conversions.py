"""Conversions between the :mod:`lfd_data.model` dataclasses and ROS messages (lfd_msgs, geometry_msgs).

Round trips dataclass -> message -> dataclass are exact.
"""
from __future__ import annotations

import json

import numpy as np
from builtin_interfaces.msg import Duration as DurationMsg
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Point, Pose, Quaternion
from lfd_msgs import msg as lm
from sensor_msgs.msg import JointState

from lfd_data.model import (
    ArmSwitch,
    ChainSummary,
    DataError,
    DemoLabels,
    Demonstration,
    Observation,
    Segment,
    Segmentation,
)


# -- primitives -------------------------------------------------------------------------------
def pose_to_msg(p) -> Pose:
    p = np.asarray(p, float)
    if p.shape != (7,):
        raise DataError(f"a pose needs 7 numbers (x y z qx qy qz qw), got shape {p.shape}")
    return Pose(position=Point(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                orientation=Quaternion(x=float(p[3]), y=float(p[4]), z=float(p[5]), w=float(p[6])))


def pose_from_msg(m: Pose) -> np.ndarray:
    return np.array([m.position.x, m.position.y, m.position.z,
                     m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w], dtype=float)


def time_to_msg(ns: int) -> TimeMsg:
    ns = int(ns)
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def time_from_msg(m) -> int:
    return int(m.sec) * 1_000_000_000 + int(m.nanosec)


def duration_to_msg(seconds: float) -> DurationMsg:
    ns = int(round(float(seconds) * 1e9))
    return DurationMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def duration_from_msg(m) -> float:
    return (int(m.sec) * 1_000_000_000 + int(m.nanosec)) / 1e9


# -- observations / steps ---------------------------------------------------------------------
def observation_to_msg(o: Observation) -> lm.DemonstrationStep:
    return lm.DemonstrationStep(
        stamp=time_to_msg(int(round(o.stamp * 1e9))),
        left_ee_pose=pose_to_msg(o.left_pose),
        right_ee_pose=pose_to_msg(o.right_pose),
        left_gripper=float(o.left_gripper),
        right_gripper=float(o.right_gripper),
        joint_state=JointState(name=list(o.joint_names), position=[float(x) for x in o.joint_positions]),
        active_arm=int(o.active_arm),
        object_poses=[pose_to_msg(p) for p in np.asarray(o.object_poses).reshape(-1, 7)],
    )


def observation_from_msg(m: lm.DemonstrationStep, object_ids: list[str]) -> Observation:
    if len(m.object_poses) != len(object_ids):
        raise DataError(f"observation has {len(m.object_poses)} object poses for {len(object_ids)} object ids")
    return Observation(
        left_pose=pose_from_msg(m.left_ee_pose), right_pose=pose_from_msg(m.right_ee_pose),
        left_gripper=float(m.left_gripper), right_gripper=float(m.right_gripper),
        object_ids=list(object_ids),
        object_poses=np.array([pose_from_msg(p) for p in m.object_poses]).reshape(len(object_ids), 7),
        active_arm=int(m.active_arm), joint_names=list(m.joint_state.name),
        joint_positions=np.asarray(m.joint_state.position, float), stamp=time_from_msg(m.stamp) * 1e-9,
    )


# -- demonstrations ---------------------------------------------------------------------------
def demonstration_to_msg(d: Demonstration) -> lm.Demonstration:
    msg = lm.Demonstration()
    msg.header.stamp = time_to_msg(d.start_ns)
    msg.header.frame_id = d.frame_id
    msg.demo_id, msg.task_name, msg.source_bag = d.demo_id, d.task_name, d.source_bag
    msg.rate_hz, msg.is_correction = float(d.rate_hz), bool(d.is_correction)
    msg.object_ids, msg.marker_ids = list(d.object_ids), [int(m) for m in d.marker_ids]
    steps = []
    for t in range(d.num_steps):
        step = lm.DemonstrationStep(
            stamp=time_to_msg(d.start_ns + int(round(d.times[t] * 1e9))),
            left_ee_pose=pose_to_msg(d.left_pose[t]), right_ee_pose=pose_to_msg(d.right_pose[t]),
            left_gripper=float(d.left_gripper[t]), right_gripper=float(d.right_gripper[t]),
            joint_state=JointState(name=list(d.joint_names), position=d.joint_positions[t].tolist()),
            active_arm=int(d.active_arm[t]),
            object_poses=[pose_to_msg(p) for p in d.object_poses[t]],
        )
        step.joint_state.header.stamp = step.stamp
        steps.append(step)
    msg.steps = steps
    msg.arm_switches = [lm.ArmSwitch(step_index=s.step_index, from_arm=s.from_arm, to_arm=s.to_arm) for s in d.arm_switches]
    return msg


def demonstration_from_msg(m) -> Demonstration:
    """lfd_msgs/Demonstration (rclpy message or any object with the same fields) -> Demonstration."""
    name = m.demo_id or "<unnamed>"
    n = len(m.object_ids)
    start_ns = time_from_msg(m.header.stamp)
    steps = list(m.steps)
    joint_names = list(steps[0].joint_state.name) if steps else []
    for t, s in enumerate(steps):
        if len(s.object_poses) != n:
            raise DataError(f"demonstration {name!r} step {t}: {len(s.object_poses)} object poses for {n} objects")
        if list(s.joint_state.name) != joint_names:
            raise DataError(f"demonstration {name!r} step {t}: joint names {list(s.joint_state.name)} differ from "
                            f"step 0's ({len(joint_names)} joints)")
        if len(s.joint_state.position) != len(joint_names):
            raise DataError(f"demonstration {name!r} step {t}: {len(s.joint_state.position)} joint positions "
                            f"for {len(joint_names)} joint names")
    return Demonstration(
        demo_id=m.demo_id,
        task_name=m.task_name,
        times=np.array([(time_from_msg(s.stamp) - start_ns) / 1e9 for s in steps], dtype=float),
        left_pose=np.array([pose_from_msg(s.left_ee_pose) for s in steps]).reshape(-1, 7),
        right_pose=np.array([pose_from_msg(s.right_ee_pose) for s in steps]).reshape(-1, 7),
        left_gripper=np.array([s.left_gripper for s in steps], float),
        right_gripper=np.array([s.right_gripper for s in steps], float),
        active_arm=np.array([s.active_arm for s in steps], dtype=np.int64),
        object_ids=list(m.object_ids),
        object_poses=np.array([[pose_from_msg(p) for p in s.object_poses] for s in steps]).reshape(len(steps), n, 7),
        joint_names=joint_names,
        joint_positions=np.array([list(s.joint_state.position) for s in steps], float).reshape(len(steps), len(joint_names)),
        marker_ids=[int(x) for x in m.marker_ids],
        arm_switches=[ArmSwitch(int(s.step_index), int(s.from_arm), int(s.to_arm)) for s in m.arm_switches],
        rate_hz=float(m.rate_hz),
        start_ns=start_ns,
        source_bag=m.source_bag,
        is_correction=bool(m.is_correction),
        frame_id=m.header.frame_id,
    )


# -- segmentation -----------------------------------------------------------------------------
def segment_to_msg(s: Segment) -> lm.Segment:
    return lm.Segment(demo_id=s.demo_id, arm=int(s.arm), start_index=int(s.start), end_index=int(s.end),
                      motion_category=int(s.label), coordinate_frame=s.coordinate_frame)


def segment_from_msg(m) -> Segment:
    return Segment(m.demo_id, int(m.arm), int(m.start_index), int(m.end_index), int(m.motion_category), m.coordinate_frame)


def segmentation_to_msg(s: Segmentation) -> lm.SegmentationResult:
    msg = lm.SegmentationResult()
    msg.demos = [lm.DemoLabels(demo_id=d.demo_id, arm=int(d.arm), labels=[int(x) for x in d.labels],
                               segments=[segment_to_msg(x) for x in d.segments]) for d in s.demos]
    msg.num_motion_categories = int(s.num_motion_categories)
    msg.log_likelihood = float(s.log_likelihood)
    msg.seed = int(s.seed)
    msg.best_chain = int(s.best_chain)
    msg.chains = [lm.ChainSummary(chain=c.chain, seed=int(c.seed), iterations=c.iterations, log_likelihood=float(c.log_likelihood),
                                  num_motion_categories=c.num_motion_categories,
                                  log_likelihood_trace=[float(x) for x in c.log_likelihood_trace]) for c in s.chains]
    msg.model_json = json.dumps(s.model)
    return msg


def segmentation_from_msg(m) -> Segmentation:
    try:
        model = json.loads(m.model_json) if m.model_json else {}
    except json.JSONDecodeError as exc:
        raise DataError(f"SegmentationResult.model_json is not valid JSON: {exc}") from exc
    return Segmentation(
        demos=[DemoLabels(d.demo_id, int(d.arm), np.asarray(d.labels, dtype=np.int64), [segment_from_msg(x) for x in d.segments])
               for d in m.demos],
        num_motion_categories=int(m.num_motion_categories),
        log_likelihood=float(m.log_likelihood),
        seed=int(m.seed),
        best_chain=int(m.best_chain),
        chains=[ChainSummary(int(c.chain), int(c.seed), int(c.iterations), float(c.log_likelihood), int(c.num_motion_categories),
                             [float(x) for x in c.log_likelihood_trace]) for c in m.chains],
        model=model,
    )
