"""Coordinate frame detection for demonstration segments (thesis Ch. 4.4.3, Figure 4.2).

For every motion category (per arm), the final end-effector point of each of its segments is
expressed in every candidate coordinate frame; in each frame the points are clustered; singleton
clusters are dropped; a segment whose point lies in (non-singleton) clusters of one frame only
gets that frame, one in clusters of several frames gets the frame of the largest of those
clusters, and one in no cluster gets ``"none"``.

Clustering
    The thesis finds clusters "by identifying points within a Euclidean distance threshold of
    each other". We implement exactly that reading: **complete-linkage** agglomerative
    clustering cut at ``distance_threshold``, so that every pair of points in a cluster is at most
    the threshold apart (cluster diameter <= threshold). Unlike connected components of the
    threshold graph (single linkage), this cannot chain scattered points into one large
    cluster across metres. The cut uses scipy's complete linkage on the points in a fixed order
    (demonstrations as given, then segment order), so the result is deterministic.

Candidate frames (in this order, which is also the last tie-break)
    one per task object, then ``"torso"`` (the identity:
    poses are recorded in the torso frame); optionally ``"gripper"`` (the end-effector pose at
    the segment's start, i.e. a motion relative to where the hand was) and ``"world"`` (the
    demonstration's torso pose at its first step: the data model records no base odometry, so
    for the stationary PR2 it coincides with the torso frame and is listed after it).

Which recorded pose defines an object frame (``object_pose_at``)
    ``"start"`` (default): the object's recorded pose at the segment's first step, i.e. where the
    object was when the skill began: what a robot observes before executing the skill, and what
    the executive shifts goals with. ``"end"``: its pose at the segment's last step
    (``demo.object_poses[seg.end, j]``). The two agree for objects that stay still during the
    segment; they differ for the object the robot carries. On the shipped PR2 recordings
    ("end"), the red block sits under the gripper both at the end of grasp/lift and at the end
    of place (once set on the green block), so the place end points join the grasp/lift ones in
    one large red-block cluster and the place segments are wrongly given the red block; with
    "start" every segment of all five recordings gets the thesis' frame (red, red, torso,
    green, torso). Hence the default.

Ties
    When several frames hold equally large clusters for a segment, the tie is broken, and
    reported (``FrameDecision.tie``, ``reason``), by preferring (1) the frame that moved least
    during the segment (translation of the frame origin from the segment's start to its end;
    equal within 1 mm), then (2) the frame whose origin is nearest the segment's end point
    (equal within 1 cm), then (3) candidate order. Rationale: (1) a frame that moves during the
    segment is typically an object the robot carries (after placing the red block on the green
    one, the two block frames are rigidly related and hold equally large clusters); its pose
    when the skill starts does not predict where the goal is, the still frame's does. (2) Frames
    of parts of one rigid body (the checkboxes of a whiteboard) always tie; the skill is about
    the part it ends at (drawing in the "robot" checkbox). Any of the tied frames shifts the
    goal identically when they are rigidly related, so (2) and (3) only choose the name.

Parts of one rigid body (:func:`rigid_bodies`)
    Object frames whose relative pose stays the same (within ``RIGID_TOLERANCE`` /
    ``RIGID_ANGLE_TOLERANCE``) at every step of every demonstration, while the demonstrations
    move them by more than the clustering threshold, are parts of one rigid body: their
    clusters hold the same end points, so the data cannot, and need not, choose between them.
    When the largest clusters are those of the parts of one body only, the frame is decided by
    the cluster (``tie`` false) and the part is named by rules (1)-(3), said in ``reason``. A
    body that the demonstrations never moved gives no such evidence (two objects that merely
    stood still would look rigid), and a tie between a body and any other frame stays a tie.

Default threshold: 5 cm. The task objects are blocks of a few centimetres; a teacher's
end points relative to the relevant object repeat to about 1-2 cm, while configurations move
objects by 10 cm or more, so 5 cm joins repeated end points and keeps different objects'
end points apart. (The thesis does not print its value.)
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from lfd_data.geometry import IDENTITY_POSE, point_in_frame, pose_compose, pose_inverse
from lfd_data.model import (
    ARM_NAMES,
    FRAME_GRIPPER,
    FRAME_NONE,
    FRAME_TORSO,
    FRAME_WORLD,
    DataError,
    Demonstration,
    Segmentation,
)
from scipy.cluster.hierarchy import fcluster, linkage

DEFAULT_DISTANCE_THRESHOLD = 0.05
"""Clustering threshold in metres (see the module docstring for the reasoning)."""

STILL_TOLERANCE = 1e-3
"""Frames whose origins moved by amounts within this many metres count as moving equally (ties)."""

NEAR_TOLERANCE = 1e-2
"""Frame origins whose distances to a segment's end point differ by less than this are equally near (ties)."""


RIGID_TOLERANCE = 0.02
"""m: two object frames whose relative position varies by no more than this at every step of every
demonstration are parts of one rigid body (the whiteboard's checkboxes, fiducials on one board:
measured within 1.1 cm and 1.3 deg with the head camera's ArUco poses; separate objects vary by
19 cm or more)."""

RIGID_ANGLE_TOLERANCE = np.radians(5.0)
"""rad: the same for their relative orientation."""

RESERVED_FRAMES = (FRAME_TORSO, FRAME_NONE, FRAME_GRIPPER, FRAME_WORLD)


@dataclass
class FrameDecision:
    """Why one segment got its coordinate frame (mirrors lfd_msgs/msg/FrameDecision)."""

    demo_id: str
    arm: int
    segment_index: int              # index into the demo's DemoLabels.segments
    motion_category: int
    coordinate_frame: str           # the decision: object id, "torso", "gripper", "world" or "none"
    candidate_frames: list[str] = field(default_factory=list)
    cluster_sizes: list[int] = field(default_factory=list)   # per candidate; 0 = in no non-singleton cluster
    tie: bool = False               # several frames had the same largest cluster
    reason: str = ""

    @property
    def decided_by(self) -> str:
        """How the frame was decided: ``"cluster"`` (its cluster in that frame is larger than those
        of every other candidate frame), ``"tie"`` (equally large clusters, broken by the rules
        of the module docstring) or ``"none"`` (in no cluster of two or more end points)."""
        return decided_by(self.tie, self.coordinate_frame, self.cluster_sizes)


def decided_by(tie: bool, coordinate_frame: str, cluster_sizes) -> str:
    """:attr:`FrameDecision.decided_by` from its fields (e.g. of a decision read back from JSON)."""
    if tie:
        return "tie"
    return "none" if coordinate_frame in (FRAME_NONE, "") or max(cluster_sizes or [0]) == 0 else "cluster"


@dataclass
class _SegmentRef:
    demo: Demonstration
    demo_index: int
    segment_index: int
    segment: object


def candidate_frames(demos: Sequence[Demonstration], include_gripper: bool = False,
                     include_world: bool = False) -> list[str]:
    """Object ids (in order of first appearance), then torso, then gripper / world if asked."""
    frames: list[str] = []
    for d in demos:
        for o in d.object_ids:
            if o in RESERVED_FRAMES:
                raise DataError(f"demonstration {d.demo_id!r}: object id {o!r} clashes with a reserved frame name")
            if o not in frames:
                frames.append(o)
    frames.append(FRAME_TORSO)
    if include_gripper:
        frames.append(FRAME_GRIPPER)
    if include_world:
        frames.append(FRAME_WORLD)
    return frames


def frame_pose(demo: Demonstration, segment, frame: str, object_pose_at: str = "start") -> np.ndarray | None:
    """Pose (torso frame) of candidate ``frame`` for ``segment`` of ``demo``; None if the demo lacks that object."""
    if frame in (FRAME_TORSO,):
        return IDENTITY_POSE.copy()
    if frame == FRAME_WORLD:
        return IDENTITY_POSE.copy()  # torso pose at step 0 in the torso frame: no base odometry is recorded
    if frame == FRAME_GRIPPER:
        return np.asarray(demo.ee_pose(segment.arm)[segment.start], float).copy()
    if frame not in demo.object_ids:
        return None
    t = segment.end if object_pose_at == "end" else segment.start
    return np.asarray(demo.object_poses[t, demo.object_ids.index(frame)], float).copy()


def _frame_motion(demo: Demonstration, segment, frame: str) -> float:
    """Translation of the frame's origin from the segment's start to its end (m); 0 for fixed frames."""
    if frame in (FRAME_TORSO, FRAME_WORLD, FRAME_GRIPPER) or frame not in demo.object_ids:
        return 0.0
    j = demo.object_ids.index(frame)
    return float(np.linalg.norm(demo.object_poses[segment.end, j, :3] - demo.object_poses[segment.start, j, :3]))


def rigid_bodies(demos: Sequence[Demonstration], frames: Sequence[str], moved_at_least: float) -> dict[str, frozenset[str]]:
    """The object frames that are parts of one rigid body with another (module docstring): for
    each such frame, the set of its body's frames (itself included); frames not listed stand alone.

    Frames a and b are one body when every demonstration has both, their relative pose
    ``a^-1 b`` stays within ``RIGID_TOLERANCE`` of its median position and within
    ``RIGID_ANGLE_TOLERANCE`` of one of its orientations over all steps of all demonstrations,
    and both positions at the first step differ between two demonstrations by more than
    ``moved_at_least`` (m): the evidence that they move together.
    Bodies are the connected sets of that relation, and every pair in a body must satisfy it."""
    from lfd_data.geometry import pose_relative, quat_angle

    if len(demos) < 2:
        return {}
    objects = [f for f in frames if f not in RESERVED_FRAMES and all(f in d.object_ids for d in demos)]

    def rigid(a: str, b: str) -> bool:
        rel = np.concatenate([pose_relative(d.object_poses[:, d.object_ids.index(a)], d.object_poses[:, d.object_ids.index(b)])
                              for d in demos])
        ref_p = np.median(rel[:, :3], axis=0)
        if np.max(np.linalg.norm(rel[:, :3] - ref_p, axis=1)) > RIGID_TOLERANCE:
            return False
        return bool(np.max(quat_angle(rel[:, 3:], rel[len(rel) // 2, 3:])) <= RIGID_ANGLE_TOLERANCE)

    starts = {f: np.array([d.object_poses[0, d.object_ids.index(f), :3] for d in demos]) for f in objects}
    moved = {f: float(np.max(np.linalg.norm(starts[f][:, None] - starts[f][None], axis=-1))) > moved_at_least for f in objects}
    pairs = {(a, b) for i, a in enumerate(objects) for b in objects[i + 1:] if moved[a] and moved[b] and rigid(a, b)}
    body_of: dict[str, frozenset[str]] = {}
    for a in objects:                       # connected sets, kept only where every pair is rigid
        if a in body_of:
            continue
        body, todo = {a}, [a]
        while todo:
            x = todo.pop()
            for y in objects:
                if y not in body and ((x, y) in pairs or (y, x) in pairs):
                    body.add(y)
                    todo.append(y)
        members = [f for f in objects if f in body]
        if len(members) > 1 and all((x, y) in pairs for i, x in enumerate(members) for y in members[i + 1:]):
            for f in members:
                body_of[f] = frozenset(members)
    return body_of


def complete_linkage_clusters(points: np.ndarray, threshold: float) -> np.ndarray:
    """Cluster labels (0..k-1) such that all points sharing a label are pairwise within ``threshold``.

    Complete-linkage agglomerative clustering cut at ``threshold`` (thesis Ch. 4.4.3: "points
    within a Euclidean distance threshold of each other").
    """
    points = np.asarray(points, float).reshape(-1, 3)
    n = len(points)
    if n == 0:
        return np.zeros(0, dtype=int)
    if n == 1:
        return np.zeros(1, dtype=int)
    z = linkage(points, method="complete", metric="euclidean")
    labels = fcluster(z, t=threshold, criterion="distance")
    # Renumber in order of first appearance so that labels are deterministic and readable.
    _, first = np.unique(labels, return_index=True)
    order = {lab: i for i, lab in enumerate(labels[np.sort(first)])}
    return np.array([order[lab] for lab in labels], dtype=int)


def _validate(demos: Sequence[Demonstration], segmentation: Segmentation, distance_threshold: float) -> dict:
    if not np.isfinite(distance_threshold) or distance_threshold <= 0:
        raise DataError(f"distance_threshold must be a positive number of metres, got {distance_threshold!r}")
    if not demos:
        raise DataError("no demonstrations given")
    ids = [d.demo_id for d in demos]
    if len(set(ids)) != len(ids):
        raise DataError(f"duplicate demonstration ids: {ids}")
    for d in demos:
        d.validate(min_steps=1)
    segmentation.check_matches(demos)
    return {d.demo_id: i for i, d in enumerate(demos)}


def detect_frames(demos: Sequence[Demonstration], segmentation: Segmentation,
                  distance_threshold: float = DEFAULT_DISTANCE_THRESHOLD, include_gripper: bool = False,
                  include_world: bool = False, object_pose_at: str = "start") -> tuple[Segmentation, list[FrameDecision]]:
    """Assign a coordinate frame to every segment (thesis Ch. 4.4.3).

    Returns a copy of ``segmentation`` with ``Segment.coordinate_frame`` filled and one
    :class:`FrameDecision` per segment (in the order of ``segmentation.demos`` and their
    segments). The decision is made per arm and per motion category. Raises
    :class:`lfd_data.DataError` on bad input (NaNs, unknown demonstrations, bad threshold).
    """
    if object_pose_at not in ("end", "start"):
        raise DataError(f"object_pose_at must be 'end' or 'start', got {object_pose_at!r}")
    index = _validate(demos, segmentation, float(distance_threshold))
    frames = candidate_frames(demos, include_gripper, include_world)
    bodies = rigid_bodies(demos, frames, float(distance_threshold))
    out = copy.deepcopy(segmentation)

    # Group segments by (arm, motion category), in a fixed order.
    groups: dict[tuple[int, int], list[_SegmentRef]] = {}
    for dl in out.demos:
        demo = demos[index[dl.demo_id]]
        for k, seg in enumerate(dl.segments):
            if seg.arm != dl.arm:
                raise DataError(f"segment {k} of {dl.demo_id!r} says arm {seg.arm} inside the entry for arm {dl.arm}")
            groups.setdefault((int(dl.arm), int(seg.label)), []).append(_SegmentRef(demo, index[dl.demo_id], k, seg))

    decision_of: dict[tuple[str, int, int], FrameDecision] = {}
    for (arm, label), refs in groups.items():
        n = len(refs)
        sizes = np.zeros((n, len(frames)), dtype=int)
        for f, frame in enumerate(frames):
            pts, members = [], []
            for i, r in enumerate(refs):
                fp = frame_pose(r.demo, r.segment, frame, object_pose_at)
                if fp is None:
                    continue
                end_point = r.demo.ee_pose(arm)[r.segment.end, :3]
                pts.append(point_in_frame(fp, end_point))
                members.append(i)
            if not pts:
                continue
            labels = complete_linkage_clusters(np.array(pts), float(distance_threshold))
            counts = np.bincount(labels)
            for i, lab in zip(members, labels):
                sizes[i, f] = counts[lab] if counts[lab] >= 2 else 0   # singleton clusters are dropped
        for i, r in enumerate(refs):
            decision_of[(r.demo.demo_id, arm, r.segment_index)] = _decide(r, arm, label, frames, sizes[i], n, object_pose_at, bodies)

    decisions: list[FrameDecision] = []
    for dl in out.demos:
        for k, seg in enumerate(dl.segments):
            d = decision_of[(dl.demo_id, int(dl.arm), k)]
            seg.coordinate_frame = d.coordinate_frame
            decisions.append(d)
    return out, decisions


def _decide(ref: _SegmentRef, arm: int, label: int, frames: list[str], sizes: np.ndarray, group_size: int,
            object_pose_at: str, bodies: dict[str, frozenset[str]]) -> FrameDecision:
    seg = ref.segment
    where = f"segment {ref.segment_index} (steps {seg.start}-{seg.end}) of {ref.demo.demo_id!r}, {ARM_NAMES[arm]} arm, motion category {label}"
    clusters = ", ".join(f"{frames[f]}={int(sizes[f])}" for f in range(len(frames)) if sizes[f] > 0)
    decision = FrameDecision(ref.demo.demo_id, arm, ref.segment_index, label, FRAME_NONE, list(frames),
                             [int(x) for x in sizes], False, "")
    if sizes.max(initial=0) == 0:
        why = "it is the only segment of its motion category" if group_size == 1 else \
            "its end point is in no cluster of two or more end points in any candidate frame"
        decision.reason = f"{where}: none, because {why}"
        return decision
    best = int(sizes.max())
    tied = [f for f in range(len(frames)) if sizes[f] == best]
    held = [f for f in range(len(frames)) if sizes[f] > 0]
    if len(tied) == 1:
        f = tied[0]
        decision.coordinate_frame = frames[f]
        if len(held) == 1:
            decision.reason = f"{where}: {frames[f]}, the only frame with a cluster holding it ({clusters})"
        else:
            decision.reason = f"{where}: {frames[f]}, the frame of the largest cluster holding it ({clusters})"
        return decision
    motion = {f: _frame_motion(ref.demo, seg, frames[f]) for f in tied}
    least = min(motion.values())
    still = [f for f in tied if motion[f] <= least + STILL_TOLERANCE]
    end_point = ref.demo.ee_pose(arm)[seg.end, :3]
    dist = {f: float(np.linalg.norm(point_in_frame(frame_pose(ref.demo, seg, frames[f], object_pose_at), end_point)))
            for f in still}
    nearest = min(dist.values())
    near = [f for f in still if dist[f] <= nearest + NEAR_TOLERANCE]
    f = near[0]  # candidate order among the equally still, equally near frames
    decision.coordinate_frame = frames[f]
    body = bodies.get(frames[tied[0]])
    one_body = body is not None and all(frames[g] in body for g in tied)
    decision.tie = not one_body
    if len(still) < len(tied):
        rule = "it moved least during the segment"
    elif len(near) < len(still):
        rule = "its origin is nearest the segment's end point"
    else:
        rule = "candidate order (the tied frames moved equally and are equally near)"
    facts = ", ".join(f"{frames[g]} moved {motion[g] * 100:.1f} cm" + (f", {dist[g] * 100:.1f} cm away" if g in dist else "")
                      for g in tied)
    if one_body:
        decision.reason = (f"{where}: {frames[f]}, the frame of the largest cluster holding it ({clusters}); "
                           f"{[frames[g] for g in tied]} are parts of one rigid body (the same relative pose in every "
                           f"demonstration), so they hold the same cluster; named {frames[f]} as {rule} ({facts})")
        return decision
    decision.reason = (f"{where}: {frames[f]}; tie between {[frames[g] for g in tied]} with clusters of {best} "
                       f"({clusters}); broken by {rule} ({facts})")
    return decision


def shift_goal(exemplar_goal_pose, frame: str, demo_frame_pose=None, current_frame_pose=None) -> np.ndarray:
    """Goal for executing a skill in a new situation (thesis Ch. 4.4.4 and 5.3.3).

    For an object frame (or ``"gripper"``), the exemplar's goal is expressed in the frame as it
    was in the demonstration (``demo_frame_pose``) and re-expressed at the frame's current pose,
    so that the full 6-DOF offset of the goal from the frame is the exemplar's:
    ``goal = current * demo^-1 * exemplar_goal``. For ``"torso"``, ``"world"`` (the robot base
    does not move) and ``"none"`` the exemplar's own goal is returned unchanged. Poses are
    ``(x, y, z, qx, qy, qz, qw)`` in the torso frame.
    """
    goal = _pose(exemplar_goal_pose, "exemplar goal pose")
    if frame in (FRAME_TORSO, FRAME_WORLD, FRAME_NONE):
        return goal
    if not frame:
        raise DataError("shift_goal: empty frame name (frames not detected yet?)")
    if demo_frame_pose is None or current_frame_pose is None:
        raise DataError(f"shift_goal: frame {frame!r} needs both its pose in the demonstration and its current pose")
    demo_pose = _pose(demo_frame_pose, f"demonstration pose of frame {frame!r}")
    current = _pose(current_frame_pose, f"current pose of frame {frame!r}")
    shifted = pose_compose(current, pose_compose(pose_inverse(demo_pose), goal))
    q = shifted[3:] / np.linalg.norm(shifted[3:])
    if np.dot(q, goal[3:]) < 0:  # keep the exemplar goal's quaternion hemisphere
        q = -q
    return np.concatenate([shifted[:3], q])


def _pose(p, what: str) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    if p.shape != (7,):
        raise DataError(f"{what} must be 7 numbers (x y z qx qy qz qw), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise DataError(f"{what} has NaN or inf: {p.tolist()}")
    n = np.linalg.norm(p[3:])
    if abs(n - 1.0) > 1e-3:
        raise DataError(f"{what} has a non-unit quaternion (norm {n:.4f})")
    return np.concatenate([p[:3], p[3:] / n])


def shift_goal_in_scene(exemplar_goal_pose, frame: str, demo_observation, current_observation, arm: int) -> np.ndarray:
    """:func:`shift_goal` with the frame poses looked up by name in two :class:`lfd_data.Observation`.

    ``demo_observation`` is the exemplar's observation whose object poses define the frame in the
    demonstration (e.g. ``demo.observation(seg.end)``), ``current_observation`` the robot's
    current one. Raises :class:`lfd_data.DataError` naming the object if either scene lacks it.
    """
    if frame in (FRAME_TORSO, FRAME_WORLD, FRAME_NONE):
        return shift_goal(exemplar_goal_pose, frame)
    if frame == FRAME_GRIPPER:
        return shift_goal(exemplar_goal_pose, frame, demo_observation.ee_pose(arm), current_observation.ee_pose(arm))
    if frame not in current_observation.object_ids:
        raise DataError(f"frame {frame!r} names an object the current scene does not have; objects: {current_observation.object_ids}")
    return shift_goal(exemplar_goal_pose, frame, demo_observation.object_pose(frame), current_observation.object_pose(frame))
