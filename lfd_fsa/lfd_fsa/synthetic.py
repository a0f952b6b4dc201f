"""Synthetic segmented demonstrations with known structure (for tests and benchmarks).

A demonstration is written as a list of segment specs ``"L2/leg/8"``: arm letter and motion
category, coordinate frame, length in steps. The generator makes a real
:class:`lfd_data.Demonstration` (10 Hz) in which each segment moves the active arm's end effector
in a straight line from where it is (its first step) to a goal (its last step): ``object position + offset(motion category)`` for an object frame,
``home + offset(motion category)`` for "torso" or "none"; the other arm holds still. Object poses
are constant within a demonstration (given, or drawn from a seeded generator), so first and final
observations carry the information a transition classifier and the exemplar choice need. The
matching :class:`lfd_data.Segmentation` (per arm, -1 where the arm is inactive) comes with it.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from lfd_data.model import ARM_LEFT, ARM_RIGHT, DemoLabels, Demonstration, Segment, Segmentation

HOME = {ARM_LEFT: np.array([0.45, 0.25, 0.9]), ARM_RIGHT: np.array([0.45, -0.25, 0.9])}
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


@dataclass(frozen=True)
class SegmentSpec:
    arm: int
    label: int
    frame: str = "torso"
    length: int = 10

    @classmethod
    def parse(cls, text: str) -> "SegmentSpec":
        """"L2/leg/8" -> SegmentSpec(ARM_LEFT, 2, "leg", 8); frame and length may be left out."""
        parts = text.strip().split("/")
        head = parts[0]
        arm = {"L": ARM_LEFT, "R": ARM_RIGHT}[head[0].upper()]
        frame = parts[1] if len(parts) > 1 and parts[1] else "torso"
        length = int(parts[2]) if len(parts) > 2 else 10
        return cls(arm, int(head[1:]), frame, length)


def label_offset(label: int) -> np.ndarray:
    """A fixed, distinct goal offset per motion category (metres)."""
    rng = np.random.default_rng(1000 + int(label))
    return rng.uniform([-0.08, -0.08, 0.02], [0.08, 0.08, 0.12])


def synthetic_demonstration(demo_id: str, specs: Sequence[SegmentSpec | str], object_positions: dict[str, Sequence[float]],
                            noise: float = 0.0, seed: int = 0, task_name: str = "synthetic") -> tuple[Demonstration, list[Segment]]:
    """One demonstration following ``specs`` and its segments (with coordinate frames filled)."""
    specs = [SegmentSpec.parse(s) if isinstance(s, str) else s for s in specs]
    rng = np.random.default_rng(seed)
    object_ids = sorted(object_positions)
    T = sum(s.length for s in specs)
    pos = {ARM_LEFT: np.zeros((T, 3)), ARM_RIGHT: np.zeros((T, 3))}
    current = {a: HOME[a] + rng.normal(0, noise, 3) for a in (ARM_LEFT, ARM_RIGHT)}
    active = np.zeros(T, dtype=np.int64)
    segments: list[Segment] = []
    t = 0
    for s in specs:
        if s.frame in object_positions:
            goal = np.asarray(object_positions[s.frame], float) + label_offset(s.label)
        else:
            goal = HOME[s.arm] + label_offset(s.label)
        goal = goal + rng.normal(0, noise, 3)
        for k in range(s.length):
            frac = k / (s.length - 1) if s.length > 1 else 1.0
            for a in (ARM_LEFT, ARM_RIGHT):
                pos[a][t + k] = current[a] + frac * (goal - current[a]) if a == s.arm else current[a]
            active[t + k] = s.arm
        current[s.arm] = goal
        segments.append(Segment(demo_id, s.arm, t, t + s.length - 1, s.label, s.frame))
        t += s.length
    quats = np.tile(IDENTITY, (T, 1))
    objects = np.zeros((T, len(object_ids), 7))
    for j, o in enumerate(object_ids):
        objects[:, j, :3] = np.asarray(object_positions[o], float)
        objects[:, j, 3:] = IDENTITY
    demo = Demonstration(demo_id=demo_id, task_name=task_name, times=np.arange(T) * 0.1,
                         left_pose=np.hstack([pos[ARM_LEFT], quats]), right_pose=np.hstack([pos[ARM_RIGHT], quats]),
                         left_gripper=np.full(T, 0.08), right_gripper=np.full(T, 0.08), active_arm=active,
                         object_ids=object_ids, object_poses=objects)
    return demo, segments


def synthetic_task(demo_specs: Sequence[Sequence[SegmentSpec | str]], objects: Sequence[str] = ("leg", "table"),
                   object_positions: Sequence[dict[str, Sequence[float]]] | None = None, noise: float = 0.0,
                   seed: int = 0, task_name: str = "synthetic") -> tuple[list[Demonstration], Segmentation]:
    """Demonstrations ``demo_00, demo_01, ...`` following ``demo_specs`` and their segmentation.

    Object positions per demonstration are taken from ``object_positions`` or drawn uniformly on
    a 40 cm x 60 cm table area with ``numpy.random.default_rng(seed)``.
    """
    rng = np.random.default_rng(seed)
    demos, entries = [], []
    for i, specs in enumerate(demo_specs):
        if object_positions is not None:
            op = object_positions[i]
        else:
            op = {o: rng.uniform([0.5, -0.3, 0.7], [0.9, 0.3, 0.7]) for o in objects}
        demo_id = f"demo_{i:02d}"
        demo, segs = synthetic_demonstration(demo_id, specs, op, noise=noise, seed=seed * 1000 + i, task_name=task_name)
        demos.append(demo)
        for arm in (ARM_LEFT, ARM_RIGHT):
            mine = [s for s in segs if s.arm == arm]
            if not mine:
                continue
            labels = np.full(demo.num_steps, -1, dtype=np.int64)
            for s in mine:
                labels[s.start:s.end + 1] = s.label
            entries.append(DemoLabels(demo_id, arm, labels, mine))
    num = len({(s.arm, s.label) for e in entries for s in e.segments})
    return demos, Segmentation(entries, num, 0.0, seed)
