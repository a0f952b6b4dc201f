"""Segment the robot's bags with given settings and score the result (thesis Fig. 4.4 / issue 11).

For every task folder and seed: the fraction of time steps in categories shared by at least half of
the other demonstrations (lfd_segmentation.metrics.sharing, as shared/tools/sharing_score.py), the
number of segments per demonstration, and, where the bags carry the teacher's phases
(lfd_data.phases, for scoring only), the normalised Hamming distance to them (one-to-one matching over
all demonstrations jointly, metrics.matched_hamming). Scored on the arm the teacher moved.

Usage: tools/with-overlay python benchmarks/eval_robot_segmentation.py bags/pick_and_place bags/whiteboard
       [--seeds 0 1 2] [--chains 10] [--iterations 1000] [--set NAME=VALUE ...]
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tasks", nargs="+")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--chains", type=int, default=10)
    ap.add_argument("--iterations", type=int, default=1000)
    ap.add_argument("--set", nargs="*", default=[])
    args = ap.parse_args()

    import pathlib

    from lfd_data.bags import load_demonstrations
    from lfd_data.phases import load_phases
    from lfd_segmentation import SegmentationConfig, segment_demonstrations
    from lfd_segmentation.config import parse_settings
    from lfd_segmentation.metrics import matched_hamming, sharing

    extra = parse_settings(args.set) if args.set else {}
    print(f"settings {extra or 'defaults'}; {args.chains} chains x {args.iterations} sweeps; "
          f"load average {os.getloadavg()[0]:.1f}")
    for task in args.tasks:
        bags = sorted(p for p in pathlib.Path(task).iterdir() if (p / "metadata.yaml").is_file())
        demos = load_demonstrations([str(b) for b in bags])
        phases = [load_phases(b) for b in bags]
        for seed in args.seeds:
            cfg = SegmentationConfig(chains=args.chains, iterations=args.iterations, seed=seed, **extra)
            t0 = time.time()
            seg = segment_demonstrations(demos, cfg)
            wall = time.time() - t0
            est, truth, nseg = [], [], []
            for demo, ph in zip(demos, phases):
                arm = ph.arm if ph is not None else int(np.bincount(demo.active_arm).argmax())
                lab = seg.for_demo(demo.demo_id, arm).labels
                keep = lab >= 0
                est.append(lab[keep])
                nseg.append(int(np.sum(np.diff(lab[keep]) != 0) + 1))
                if ph is not None:
                    truth.append(ph.labels(demo.times - demo.times[0])[keep])
            sh = sharing(est)
            ham = matched_hamming(truth, est)["distance"] if len(truth) == len(est) else float("nan")
            arms = seg.model["arms"]
            hyp = [{k: round(v, 3) for k, v in a["hyperparameters"].items()} for a in arms]
            print(f"{task} seed {seed}: shared {sh['shared_fraction']:.2f}, {sh['num_categories']} categories "
                  f"({len(sh['single_demo_categories'])} single-demo), segments {nseg}, Hamming to teacher {ham:.3f}, "
                  f"{wall:.0f} s; kept-chain hyperparameters {hyp}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
