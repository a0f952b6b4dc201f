#!/usr/bin/env python3
"""Issue 11's figures for the robot's own demonstrations, per demonstration set and seed: learn a
model (BP-AR-HMM segmentation -> frames -> DMPs -> FSA, ``lfd learn``'s pipeline, in-process) and
score it (``lfd score``): the sharing figure (thesis Fig. 4.4), the Hamming distance to the
teacher's phases, how the coordinate frames were decided, the FSA's size.

    tools/with-overlay nice .venv/bin/python benchmarks/score_robot_segmentations.py \\
        [--sets pick_and_place pick_and_place_b whiteboard] [--seeds 0 1 2] [--chains 10 --iterations 1000] \\
        [--segmentation NAME=VALUE ...] [--out DIR]

Models go to ``DIR/<set>_s<seed>`` (default a temporary folder); one line per model, then a
table; ``DIR/scores.json`` holds everything. Takes minutes per model on 2 cores.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main() -> int:
    from lfd_data.bags import load_demonstrations
    from lfd_segmentation.config import parse_settings

    from lfd_executive.evaluation import evaluate
    from lfd_executive.learning import LearningConfig, learn_task, write_model

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sets", nargs="+", default=["pick_and_place", "pick_and_place_b", "whiteboard"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--chains", type=int, default=10)
    ap.add_argument("--iterations", type=int, default=1000)
    ap.add_argument("--segmentation", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--out", type=pathlib.Path)
    a = ap.parse_args()
    out = a.out or pathlib.Path(tempfile.mkdtemp(prefix="lfd-scores-"))
    out.mkdir(parents=True, exist_ok=True)
    settings = parse_settings(a.segmentation)
    rows = []
    for name in a.sets:
        demos = load_demonstrations([ROOT / "bags" / name])
        for seed in a.seeds:
            t0 = time.time()
            model = learn_task(demos, LearningConfig(chains=a.chains, iterations=a.iterations, seed=seed,
                                                     segmentation=dict(settings)))
            wall = time.time() - t0
            mdir = out / f"{name}_s{seed}"
            write_model(model, mdir, overwrite=True)
            s = evaluate(mdir)
            row = {"set": name, "seed": seed, "learn_wall_s": round(wall, 1), "categories": s["num_motion_categories"],
                   "single_demo_categories": len(s["single_demo_categories"]), "shared": round(s["shared_fraction"], 3),
                   "hamming": None if s["hamming_to_teacher"] is None else round(s["hamming_to_teacher"], 3),
                   "segments_per_demo": [d["segments"] for d in s["per_demo"]],
                   "frames_from_cluster": round(s["frames"]["fraction_from_cluster"], 3),
                   "frames": {k: s["frames"][k] for k in ("cluster", "tie", "none")},
                   "fsa_nodes": len(model.fsa_split.nodes), "fsa_basic_nodes": len(model.fsa_basic.nodes),
                   "settings": settings, "model": str(mdir)}
            rows.append(row)
            print(json.dumps(row), flush=True)
    (out / "scores.json").write_text(json.dumps(rows, indent=1))
    print("\n| set | seed | categories (single-demo) | shared | Hamming | segments per demo | frames from clusters "
          "(cluster/tie/none) | FSA nodes basic -> split | learn s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        f = r["frames"]
        print(f"| {r['set']} | {r['seed']} | {r['categories']} ({r['single_demo_categories']}) | {r['shared']:.2f} | "
              f"{r['hamming']:.3f} | {r['segments_per_demo']} | {r['frames_from_cluster']:.2f} ({f['cluster']}/{f['tie']}/"
              f"{f['none']}) | {r['fsa_basic_nodes']} -> {r['fsa_nodes']} | {r['learn_wall_s']:.0f} |")
    print(f"\nmodels and scores.json in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
