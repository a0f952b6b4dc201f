#!/usr/bin/env python
"""Benchmark: lfd's Cartesian DMP against dfki-ric/movement_primitives on the same demonstrations.

For every demonstration (synthetic 10 Hz exemplars of 15-60 samples; the synthetic
pick-and-place segments of lfd_frames' tests; and segments of the shipped bags under bags/ if
there are any), each DMP learns from the demonstration and plans from its own start to its own
goal at dt = 0.1 s (lfd from the start velocity it estimated, ``demo_start_velocity``;
movement_primitives from the first finite difference). Reported: position RMSE as a percentage of the motion's extent, worst
orientation error (degrees), both at the demonstration's sample times, and the median wall time
to learn and to plan (ms). movement_primitives (PyPI ``movement-primitives``, pure Python here:
no Cython) uses its own defaults (alpha_y=25, beta_y=6.25, RBF forcing term, RK4, int_dt 1 ms)
with the same number of weights per dimension as lfd, execution time = demonstration duration.

Run: ``tools/with-overlay python benchmarks/bench_dmp.py [--repeats 5] [--bases 30]``
"""
from __future__ import annotations

import argparse
import pathlib
import statistics
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "lfd_executive" / "test"))
sys.path.insert(0, str(ROOT / "lfd_frames" / "test"))

from lfd_data.geometry import quat_angle, quat_make_continuous  # noqa: E402
from lfd_executive.dmp import CartesianDmp  # noqa: E402
from test_dmp_synthetic import exemplar, extent  # noqa: E402


def demonstrations():
    """(name, times, poses, grippers, lfd fit options) of every benchmark demonstration."""
    out = []
    for n in (15, 30, 60):
        for rot in (0.5, 2.0):
            t, p, g = exemplar(n, rotation=rot)
            out.append((f"synthetic n={n} rot={rot}", t, p, g, {}))
        t, p, g = exemplar(n, noise=0.001, seed=n)  # raw (unsmoothed) data: lfd's own smoothing on
        out.append((f"synthetic n={n} noise=1mm raw", t, p, g, {"smoothing_window": 5}))
    from frames_synthetic import pick_and_place_set

    demos, seg = pick_and_place_set(n=2)
    for d in demos:
        for k, s in enumerate(seg.for_demo(d.demo_id, 0).segments):
            if s.length >= 5:
                sl = slice(s.start, s.end + 1)
                out.append((f"{d.demo_id} seg {k}", d.times[sl] - d.times[s.start], d.left_pose[sl], d.left_gripper[sl], {}))
    # Every 2.5 s window (25 samples, a typical segment) of the shipped recordings.
    sys.path.insert(0, str(ROOT / "lfd_executive" / "test"))
    from test_dmp_pr2 import _complete_bags

    bags = _complete_bags()
    if bags:
        from lfd_data.bags import load_demonstrations

        for d in load_demonstrations(bags):
            for arm in (0, 1):
                for a, b in d.active_runs(arm):
                    for start in range(a, b - 24 + 1, 25):
                        sl = slice(start, start + 25)
                        out.append((f"bag {d.demo_id} {'LR'[arm]} {start}-{start + 24}", d.times[sl] - d.times[start],
                                    d.ee_pose(arm)[sl], d.gripper(arm)[sl], {}))
    else:
        print("(no complete recordings under bags/: synthetic demonstrations only)")
    return out


def errors(plan_poses, poses):
    n = min(len(plan_poses), len(poses))
    rmse = np.sqrt(np.mean(np.sum((plan_poses[:n, :3] - poses[:n, :3]) ** 2, axis=1)))
    ang = np.degrees(quat_angle(plan_poses[:n, 3:], poses[:n, 3:]).max())
    return 100.0 * rmse / max(extent(poses), 1e-9), float(ang)


def timed(fn, repeats):
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(1000.0 * (time.perf_counter() - t0))
    return result, statistics.median(times)


def run_lfd(t, p, g, basis, bases, repeats, fit_kwargs):
    dmp, t_learn = timed(lambda: CartesianDmp.fit(t, p, g, basis=basis, num_bases=bases, **fit_kwargs), repeats)
    # From the demonstration's start state (pose and velocity), until within 1 cm of its goal.
    res, t_plan = timed(lambda: dmp.plan(p[0], g[0], p[-1], g[-1], start_velocity=dmp.demo_start_velocity,
                                         dt=0.1, goal_threshold=0.01), repeats)
    return errors(res.poses, p), t_learn, t_plan


def run_mp(t, p, bases, repeats):
    from movement_primitives.dmp import CartesianDMP

    q = quat_make_continuous(p[:, 3:])
    y = np.hstack([p[:, :3], q[:, [3, 0, 1, 2]]])  # pytransform3d quaternions are (w, x, y, z)
    duration = float(t[-1] - t[0])

    def learn():
        dmp = CartesianDMP(execution_time=duration, dt=0.1, n_weights_per_dim=bases, int_dt=0.001)
        dmp.imitate(t - t[0], y)
        return dmp

    dmp, t_learn = timed(learn, repeats)

    yd0 = np.zeros(6)
    yd0[:3] = (y[1, :3] - y[0, :3]) / (t[1] - t[0])

    def plan():
        dmp.configure(start_y=y[0], start_yd=yd0, goal_y=y[-1])
        return dmp.open_loop()

    (_, yp), t_plan = timed(plan, repeats)
    plan_poses = np.hstack([yp[:, :3], yp[:, [4, 5, 6, 3]]])
    return errors(plan_poses, p), t_learn, t_plan


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--bases", type=int, default=30)
    args = ap.parse_args()
    try:
        import movement_primitives

        mp_version = getattr(movement_primitives, "__version__", "?")
    except ImportError:
        movement_primitives = None
        mp_version = None
        print("movement_primitives is not installed (pip install movement-primitives==0.9.1 pytransform3d): "
              "benchmarking lfd alone")
    # Warm-up (numba compilation or cache load) before timing.
    t, p, g = exemplar(10)
    CartesianDmp.fit(t, p, g).plan(p[0], g[0], p[-1], g[-1])
    demos = demonstrations()
    methods = ["lfd fourier", "lfd rbf"] + ([f"movement_primitives {mp_version}"] if mp_version else [])
    print(f"{len(demos)} demonstrations, {args.bases} weights per dimension, median of {args.repeats} runs\n")
    header = f"{'demonstration':<38s} {'method':<27s} {'pos RMSE %ext':>13s} {'max rot deg':>11s} {'learn ms':>9s} {'plan ms':>8s}"
    print(header)
    print("-" * len(header))
    summary = {m: [] for m in methods}
    for name, t, p, g, kw in demos:
        for m in methods:
            if m.startswith("lfd"):
                (e_pos, e_rot), tl, tp = run_lfd(t, p, g, m.split()[1], args.bases, args.repeats, kw)
            else:
                (e_pos, e_rot), tl, tp = run_mp(t, p, args.bases, max(1, args.repeats // 2))
            summary[m].append((e_pos, e_rot, tl, tp))
            print(f"{name:<38s} {m:<27s} {e_pos:13.3f} {e_rot:11.3f} {tl:9.2f} {tp:8.2f}")
    print("\nsummary (median over demonstrations; worst in brackets)")
    for m in methods:
        a = np.array(summary[m])
        print(f"  {m:<27s} pos RMSE {np.median(a[:, 0]):.3f}% [{a[:, 0].max():.3f}%]  rot {np.median(a[:, 1]):.3f} deg "
              f"[{a[:, 1].max():.3f}]  learn {np.median(a[:, 2]):.2f} ms  plan {np.median(a[:, 3]):.2f} ms")
    if mp_version:
        a, b = np.array(summary["lfd fourier"]), np.array(summary[methods[-1]])
        print(f"\nratios lfd fourier / movement_primitives (median over demonstrations): "
              f"pos error {np.median(a[:, 0] / np.maximum(b[:, 0], 1e-12)):.2f}, "
              f"learn time {np.median(a[:, 2] / b[:, 2]):.2f}, plan time {np.median(a[:, 3] / b[:, 3]):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
