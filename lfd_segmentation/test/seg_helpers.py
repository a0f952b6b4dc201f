"""Shared helpers of the lfd_segmentation tests: synthetic demonstrations with ground truth."""
from __future__ import annotations

import numpy as np

from lfd_data import Demonstration
from lfd_segmentation.synthetic import smooth_pick_and_place

REST = np.array([0.3, -0.4, 0.9, 0.0, 0.0, 0.0, 1.0])


def demo_from_arm_states(demo_id: str, left: np.ndarray, right: np.ndarray | None = None,
                         active: np.ndarray | None = None) -> Demonstration:
    """A Demonstration whose arms follow the given (T, 8) states (pose + gripper)."""
    T = len(left)
    if right is None:
        right = np.tile(np.r_[REST, 0.0], (T, 1))
    if active is None:
        active = np.zeros(T, int)
    lq = left[:, 3:7] / np.linalg.norm(left[:, 3:7], axis=1, keepdims=True)
    rq = right[:, 3:7] / np.linalg.norm(right[:, 3:7], axis=1, keepdims=True)
    return Demonstration(demo_id=demo_id, task_name="test", times=np.arange(T) * 0.1,
                         left_pose=np.hstack([left[:, :3], lq]), right_pose=np.hstack([right[:, :3], rq]),
                         left_gripper=left[:, 7], right_gripper=right[:, 7], active_arm=active,
                         object_ids=["red"], object_poses=np.tile([0.6, 0.0, 0.75, 0, 0, 0, 1.0], (T, 1, 1)))


def pick_and_place_demos(n: int = 3, seed: int = 0):
    demos, truth = [], []
    for i in range(n):
        Y, lab = smooth_pick_and_place(seed=seed + i, steps_per_skill=(45, 55))
        demos.append(demo_from_arm_states(f"demo{i}", Y))
        truth.append(lab)
    return demos, truth
