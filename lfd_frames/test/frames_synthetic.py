"""Synthetic pick-and-place demonstrations with known segments and known coordinate frames.

Thesis Ch. 4.5.1: reach above the red block, grasp and lift it, go home, place it on the green
block (same motion category as grasp/lift), go home. The red block is carried by the gripper
between grasp and release (its recorded pose follows the gripper), then rests on the green block.
"""
from __future__ import annotations

import numpy as np
from lfd_data.geometry import quat_multiply
from lfd_data.model import ARM_LEFT, ARM_RIGHT, DemoLabels, Demonstration, Segment, Segmentation

HOME = np.array([0.35, 0.45, 0.05])
DOWN = np.array([0.0, 0.7071067811865476, 0.0, 0.7071067811865476])  # gripper pointing down
GRASP_OFFSET = 0.02       # gripper above the red block's centre when holding it
ABOVE = 0.10              # "above the block" height
STACK = 0.045             # red block centre above green block centre when stacked

# Block configurations (red xy, green xy, red yaw, green yaw), chosen so that every pair of
# demonstrations differs by more than 10 cm in red, green and red-minus-green positions.
CONFIGS = [
    ((0.60, 0.20), (0.55, -0.20), 0.0, 0.3),
    ((0.70, 0.05), (0.50, -0.05), 0.4, -0.2),
    ((0.50, 0.35), (0.75, -0.10), -0.3, 0.1),
    ((0.80, 0.25), (0.65, 0.10), 0.2, 0.5),
    ((0.45, 0.05), (0.85, -0.30), -0.5, -0.4),
]
EXPECTED_FRAMES = ["red_block", "red_block", "torso", "green_block", "torso"]
LABELS = [0, 1, 2, 1, 2]


def yaw_quat(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])


def min_jerk(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """n samples from a to b (inclusive of b, exclusive of a) along a minimum-jerk profile."""
    tau = np.arange(1, n + 1) / n
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    return a + s[:, None] * (b - a)


def pick_and_place_demo(k: int, rng: np.random.Generator, noise: float = 0.003, twitch: bool = False,
                        arm: int = ARM_LEFT, speed: float = 1.0) -> tuple[Demonstration, list[Segment]]:
    """Demonstration ``k`` (configuration CONFIGS[k % 5]) and its ground-truth segments."""
    (rx, ry), (gx, gy), ryaw, gyaw = CONFIGS[k % len(CONFIGS)]
    red0 = np.array([rx, ry, 0.0])
    green = np.array([gx, gy, 0.0])
    waypoints = [HOME.copy()]
    labels: list[int] = []
    if twitch:
        waypoints.append(HOME + np.array([0.0, 0.0, 0.04]))
        labels.append(7)
    j = lambda: rng.normal(0, noise, 3)  # noqa: E731
    waypoints += [red0 + [0, 0, ABOVE] + j(),               # reach above red
                  red0 + [0, 0, ABOVE] + j(),               # grasp and lift (via the block, below)
                  HOME + j(),                               # home
                  green + [0, 0, STACK + ABOVE] + j(),      # place (via the green block, below)
                  HOME + j()]                               # home
    labels += LABELS
    counts = [max(8, int(round(n / speed))) for n in ([6] if twitch else []) + [20, 24, 20, 30, 20]]
    pos = [waypoints[0][None]]
    seg_bounds = []
    t = 0
    for s in range(len(labels)):
        a, b = waypoints[s], waypoints[s + 1]
        n = counts[s]
        if labels[s] == 1:  # down to the object and back up
            via = b - np.array([0, 0, ABOVE - GRASP_OFFSET])
            half = n // 2
            part = np.vstack([min_jerk(a, via, half), min_jerk(via, b, n - half)])
        else:
            part = min_jerk(a, b, n)
        pos.append(part)
        seg_bounds.append((t, t + n))
        t += n
    pos = np.vstack(pos)
    T = len(pos)
    pos += rng.normal(0, 0.0005, pos.shape)
    quat = np.tile(DOWN, (T, 1))
    yaw_wiggle = 0.05 * np.sin(np.linspace(0, 3, T))
    quat = np.array([quat_multiply(yaw_quat(w), q) for w, q in zip(yaw_wiggle, quat)])
    ee = np.hstack([pos, quat])
    grip = np.full(T, 0.08)

    # Object poses: red sits at red0 until grasped (middle of the grasp segment), is carried,
    # and rests on green after release (middle of the place segment).
    s_grasp = labels.index(1)
    s_place = len(labels) - 2
    t_grasp = seg_bounds[s_grasp][0] + counts[s_grasp] // 2
    t_release = seg_bounds[s_place][0] + counts[s_place] // 2
    red = np.tile(np.concatenate([red0, yaw_quat(ryaw)]), (T, 1))
    for tt in range(t_grasp, T):
        if tt < t_release:
            red[tt, :3] = pos[tt] - [0, 0, GRASP_OFFSET]
        else:
            red[tt, :3] = pos[t_release] - [0, 0, GRASP_OFFSET]
    grip[t_grasp:t_release] = 0.04
    green_pose = np.tile(np.concatenate([green, yaw_quat(gyaw)]), (T, 1))
    objects = np.stack([red, green_pose], axis=1)

    other = np.tile(np.concatenate([[0.3, -0.45, 0.05], DOWN]), (T, 1))
    left, right = (ee, other) if arm == ARM_LEFT else (other, ee)
    demo = Demonstration(
        demo_id=f"pick_place_{k:02d}", task_name="pick_and_place", times=np.arange(T) * 0.1,
        left_pose=left, right_pose=right, left_gripper=grip if arm == ARM_LEFT else np.full(T, 0.08),
        right_gripper=grip if arm == ARM_RIGHT else np.full(T, 0.08), active_arm=np.full(T, arm),
        object_ids=["red_block", "green_block"], object_poses=objects, marker_ids=[1, 2])
    # Segment s holds the samples after waypoint s up to and including waypoint s + 1.
    segments = [Segment(demo.demo_id, arm, 0 if s == 0 else a + 1, b, lab)
                for s, ((a, b), lab) in enumerate(zip(seg_bounds, labels))]
    return demo, segments


def segmentation_of(demos: list[Demonstration], segments: list[list[Segment]]) -> Segmentation:
    entries = []
    for d, segs in zip(demos, segments):
        labels = np.full(d.num_steps, -1, dtype=np.int64)
        for s in segs:
            labels[s.start:s.end + 1] = s.label
        entries.append(DemoLabels(d.demo_id, segs[0].arm, labels, segs))
    n = len({s.label for segs in segments for s in segs})
    return Segmentation(entries, n, -1.0, 7)


def pick_and_place_set(n: int = 5, seed: int = 3, twitch_demo: int | None = 1, **kw):
    rng = np.random.default_rng(seed)
    out = [pick_and_place_demo(k, rng, twitch=(k == twitch_demo), **kw) for k in range(n)]
    demos = [d for d, _ in out]
    segs = [s for _, s in out]
    return demos, segmentation_of(demos, segs)


def static_demo(demo_id: str, ee_end: np.ndarray, objects: dict[str, np.ndarray], label: int = 0,
                arm: int = ARM_LEFT) -> tuple[Demonstration, Segment]:
    """A two-step demonstration (one segment of category ``label``) ending at ``ee_end`` with static objects."""
    T = 2
    start = np.concatenate([HOME, DOWN])
    end = np.concatenate([ee_end, DOWN])
    ee = np.vstack([start, end])
    ids = list(objects)
    poses = np.stack([np.tile(objects[o], (T, 1)) for o in ids], axis=1)
    other = np.tile(np.concatenate([[0.3, -0.45, 0.05], DOWN]), (T, 1))
    left, right = (ee, other) if arm == ARM_LEFT else (other, ee)
    demo = Demonstration(demo_id=demo_id, task_name="synthetic", times=np.arange(T) * 0.1, left_pose=left,
                         right_pose=right, left_gripper=np.full(T, 0.08), right_gripper=np.full(T, 0.08),
                         active_arm=np.full(T, arm), object_ids=ids, object_poses=poses)
    return demo, Segment(demo_id, arm, 0, 1, label)
