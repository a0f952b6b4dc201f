"""Synthetic 10 Hz exemplars with known shape, for the DMP tests and the benchmark."""
from __future__ import annotations

import numpy as np
from lfd_data.geometry import quat_exp, quat_multiply

DOWN = np.array([0.0, 0.7071067811865476, 0.0, 0.7071067811865476])


def exemplar(n: int = 30, rate: float = 10.0, rotation: float = 1.2, noise: float = 0.0, seed: int = 0,
             start=(0.5, 0.2, 0.1), goal=(0.7, -0.1, 0.25), q0=DOWN):
    """A reach with a bump (up and sideways), a rotation of ``rotation`` rad about a tilted axis
    with a wobble, and a closing gripper; starts and ends at rest. Returns (times, poses, grippers)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    u = t / t[-1]
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    bump = np.sin(np.pi * mj)
    x0, g = np.asarray(start, float), np.asarray(goal, float)
    pos = x0 + mj[:, None] * (g - x0) + 0.08 * bump[:, None] * [0, 0, 1.0] + 0.03 * np.sin(2 * np.pi * mj)[:, None] * [1.0, 0, 0]
    axis = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
    r = (rotation * mj)[:, None] * axis / 2 + 0.1 * bump[:, None] * np.array([1.0, 0, 0]) / 2
    q = quat_multiply(quat_exp(r), np.asarray(q0, float))
    grip = 0.08 - 0.04 * mj
    pos = pos + rng.normal(0.0, noise, pos.shape)
    return t, np.hstack([pos, q]), grip


def extent(poses: np.ndarray) -> float:
    """Diagonal of the bounding box of the positions: the motion's extent."""
    p = np.asarray(poses)[:, :3]
    return float(np.linalg.norm(p.max(0) - p.min(0)))
