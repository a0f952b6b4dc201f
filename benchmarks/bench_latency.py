"""Latencies and speeds that tests used to bound with absolute wall-clock limits (which flake on a
loaded 2-core machine); the tests now assert the behaviour, these figures are measured here.

- BP-AR-HMM cancel latency: seconds from setting the cancel event to ``fit`` raising
  SegmentationCancelled, with 1 and 2 worker processes (was ``< 1.0 s`` in test_seg_api);
- simulated PR2 position control: wall time of a 3 s (720 physics steps) arm trajectory, i.e. how
  much faster than real time it runs (was ``< 3.0 s`` in test_sim_physics).

    tools/with-overlay python benchmarks/bench_latency.py
"""
from __future__ import annotations

import os
import threading
import time

import numpy as np


def cancel_latency(jobs: int, after: float) -> float:
    from lfd_segmentation import SegmentationCancelled, SegmentationConfig, fit
    from lfd_segmentation.synthetic import generate_bp_ar_hmm

    seqs, _, _ = generate_bp_ar_hmm(seed=0, T=200, d=2)
    cancel, set_at = threading.Event(), []
    timer = threading.Timer(after, lambda: (set_at.append(time.monotonic()), cancel.set()))
    timer.start()
    try:
        fit(seqs, SegmentationConfig(chains=2, iterations=100000, seed=0, jobs=jobs), cancel=cancel)
    except SegmentationCancelled:
        pass
    return time.monotonic() - set_at[0]


def trajectory_wall_time() -> float:
    from lfd_sim_bridge.scene import load_scene
    from lfd_sim_bridge.sim import Pr2Sim

    sim = Pr2Sim(load_scene("pick_and_place"), seed=0)
    try:
        sim.reset()
        q0 = sim.home_configuration(0)
        q1 = np.array([0.5, 0.2, 0.6, -1.5, 0.3, -1.0, 0.5])
        t = np.linspace(0, 3.0, 151)[1:]
        s = t / 3.0
        q = q0 + (q1 - q0) * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)[:, None]
        t0 = time.perf_counter()
        sim.execute(0, t, q, gripper=np.full(len(t), 0.05))
        return time.perf_counter() - t0
    finally:
        sim.close()


def main() -> None:
    print(f"load average {os.getloadavg()[0]:.2f}")
    for jobs, after in ((1, 0.3), (2, 1.5)):
        print(f"segmentation cancel latency, {jobs} job(s): {cancel_latency(jobs, after):.2f} s")
    wall = trajectory_wall_time()
    print(f"3 s arm trajectory (720 physics steps at 240 Hz): {wall:.2f} s wall, {3.0 / wall:.1f}x real time")


if __name__ == "__main__":
    main()
