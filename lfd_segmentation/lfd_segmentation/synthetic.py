"""Synthetic data with ground truth, for tests and the benchmark.

- :func:`generate_bp_ar_hmm`: sequences drawn from the model's own generative process (fixed
  feature sets, sticky transitions over each sequence's own modes, VAR(1) emissions);
- :func:`smooth_pick_and_place`: smooth robot-like 8-D trajectories (position, quaternion,
  gripper at 10 Hz) made of minimum-jerk reaches between waypoints, shaped like the thesis'
  pick-and-place demonstrations, with the skill of every step.
"""
from __future__ import annotations

import numpy as np

from lfd_data.geometry import quat_multiply


def random_ar_modes(rng: np.random.Generator, K: int, d: int, noise: float = 0.5):
    """K clearly distinct stable VAR(1) modes: 0.95 x a rotation by well-separated angles
    (evenly spaced in [-1.2, 1.2] rad, shuffled) in a random basis."""
    angles = rng.permutation(np.linspace(-1.2, 1.2, K))
    A, Sig = [], []
    for k in range(K):
        Q, _ = np.linalg.qr(rng.standard_normal((d, d)))
        R = np.eye(d)
        for p in range(d // 2):
            a = angles[k] * (1.0 - 0.3 * p)
            i, j = 2 * p, 2 * p + 1
            R[i, i], R[i, j], R[j, i], R[j, j] = np.cos(a), -np.sin(a), np.sin(a), np.cos(a)
        if d % 2:
            R[d - 1, d - 1] = 0.5 + 0.4 * np.cos(angles[k])
        A.append(0.95 * Q @ R @ Q.T)
        Sig.append(noise ** 2 * np.eye(d))
    return np.array(A), np.array(Sig)


def generate_bp_ar_hmm(seed: int = 0, T: int = 300, d: int = 2, features=None, p_stay: float = 0.98,
                       noise: float = 0.5, A=None):
    """Sequences from the BP-AR-HMM generative process with given feature sets.

    Default: 5 sequences sharing 4 modes in overlapping subsets, plus mode 4 used by sequence 0 only.
    Returns ``(sequences, labels, (A, Sigma))``.
    """
    rng = np.random.default_rng(seed)
    if features is None:
        features = [[0, 1, 2, 4], [0, 1, 3], [1, 2, 3], [0, 2, 3], [0, 1, 2, 3]]
    K = 1 + max(max(f) for f in features)
    if A is None:
        A, Sig = random_ar_modes(rng, K, d, noise)
    else:
        A = np.asarray(A)
        Sig = np.tile(noise ** 2 * np.eye(d), (len(A), 1, 1))
    seqs, labs = [], []
    for f in features:
        f = list(f)
        n = len(f)
        z = np.empty(T, int)
        # visit every mode of the sequence at least once: a random order of its modes, then sticky switching
        order = list(rng.permutation(f))
        cur = order.pop(0)
        y = np.zeros((T, d))
        y[0] = rng.standard_normal(d)
        for t in range(T):
            if t > 0 and rng.random() > p_stay:
                if order:
                    cur = order.pop(0)
                else:
                    cur = f[rng.integers(n)] if n == 1 else rng.choice([k for k in f if k != cur])
            z[t] = cur
            if t > 0:
                y[t] = A[cur] @ y[t - 1] + rng.multivariate_normal(np.zeros(d), Sig[cur])
        seqs.append(y)
        labs.append(z)
    return seqs, labs, (A, Sig)


def _min_jerk(p0, p1, n):
    s = np.linspace(0.0, 1.0, n)
    w = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    return p0[None] + (p1 - p0)[None] * w[:, None]


def smooth_pick_and_place(seed: int = 0, steps_per_skill=(40, 60), noise: float = 0.001,
                          n_skills: int = 5, jitter: float = 0.03, wrist_turn: float = 0.15):
    """One smooth 8-D demonstration: reach above red block, grasp/lift, go home, reach to green and
    place/release, go home (the thesis' pick-and-place). The gripper also turns about the vertical
    by up to ``wrist_turn`` rad per skill (so every dimension moves). Returns ``(Y (T, 8), skill (T,))``."""
    rng = np.random.default_rng(seed)
    home = np.array([0.45, 0.25, 0.95])
    red = np.array([0.65, 0.05, 0.75]) + rng.uniform(-jitter, jitter, 3) * [1, 1, 0]
    green = np.array([0.60, 0.40, 0.75]) + rng.uniform(-jitter, jitter, 3) * [1, 1, 0]
    # (goal, gripper at the goal, motion category): reach above red, descend and grasp, go home,
    # reach to green and release, go home (both "go home" skills are one category)
    plan = [(red + [0, 0, 0.10], 0.08, 0), (red, 0.0, 1), (home, 0.0, 2), (green, 0.08, 3), (home, 0.08, 2)][:n_skills]
    down = np.array([0.0, 0.7071, 0.0, 0.7071])   # gripper pointing down
    Ys, skill = [], []
    pos, grip, yaw = home, 0.08, 0.0
    for goal, g_goal, cat in plan:
        n = int(rng.integers(steps_per_skill[0], steps_per_skill[1] + 1))
        p = _min_jerk(pos, goal, n)
        # the gripper moves over about 1 s at the end of a skill that changes it
        g = np.interp(np.arange(n), [0, n - 11, n - 1], [grip, grip, g_goal])
        yaw_goal = rng.uniform(-wrist_turn, wrist_turn)
        yaws = _min_jerk(np.array([yaw]), np.array([yaw_goal]), n)[:, 0]
        q = np.array([quat_multiply(np.array([0.0, 0.0, np.sin(a / 2), np.cos(a / 2)]), down) for a in yaws])
        yaw = yaw_goal
        Ys.append(np.hstack([p, q, g[:, None]]))
        skill.append(np.full(n, cat))
        pos, grip = goal, g_goal
    Y = np.vstack(Ys)
    Y[:, :3] += noise * rng.standard_normal((len(Y), 3))
    return Y, np.concatenate(skill)
