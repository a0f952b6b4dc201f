"""Does the split-merge move (Hughes, Fox, Sudderth 2012) make the BP-AR-HMM sampler mix better?

Runs chains with and without split-merge on the same problems and prints, against sweeps, the mean
(over chains) log likelihood and number of motion categories, the spread of the final values over
chains, and the cost per sweep. Problems: the benchmark's synthetic pick-and-place workload (with its
scripted skills as ground truth) and the robot's bags (default: bags/pick_and_place, the arm that moves).

Usage: tools/with-overlay python benchmarks/bench_split_merge.py [--chains 4] [--iterations 300]
       [--bags bags/pick_and_place] [--jobs 2] [--set NAME=VALUE ...]
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time

import numpy as np


def _problems(bags, n_synth):
    from lfd_segmentation import SegmentationConfig
    from lfd_segmentation.core import arm_chunks, prepare
    from lfd_segmentation.synthetic import smooth_pick_and_place

    cfg = SegmentationConfig()
    out = []
    data = [smooth_pick_and_place(seed=i, steps_per_skill=(48, 52)) for i in range(n_synth)]
    p = prepare([[y] for y, _ in data], [f"synthetic {i}" for i in range(n_synth)], cfg)
    out.append(("synthetic pick-and-place", p, [lab[1:] for _, lab in data]))
    for bag in bags:
        from lfd_data.bags import load_demonstrations
        demos = load_demonstrations([bag])
        best = None
        for arm in (0, 1):
            members = [(d, *arm_chunks(d, arm)) for d in demos]
            members = [m for m in members if m[1]]
            steps = sum(len(c) for m in members for c in m[1])
            if members and (best is None or steps > best[0]):
                best = (steps, arm, members)
        _, arm, members = best
        p = prepare([m[1] for m in members], [m[0].demo_id for m in members], cfg, arm=arm, min_steps=1)
        out.append((f"{bag} (arm {arm})", p, None))
    return out


def _run(task):
    from lfd_segmentation.sampler import Chain
    seqs, d, cfg_dict, seed, S0_diag, every = task
    from lfd_segmentation import SegmentationConfig
    cfg = SegmentationConfig.from_dict(cfg_dict)
    ch = Chain(seqs, d, cfg, seed, S0_diag)
    ll, k = [], []
    t0 = time.process_time()
    for it in range(cfg.iterations):
        v = ch.sweep()
        if (it + 1) % every == 0:
            ll.append(v)
            k.append(int(np.sum(ch.counts > 0)))
    return ll, k, (time.process_time() - t0) / cfg.iterations, [z.copy() for z in ch.z], ch.accept


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--bags", nargs="*", default=["bags/pick_and_place"])
    ap.add_argument("--synthetic", type=int, default=7, help="synthetic demonstrations (0: none)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--every", type=int, default=25)
    ap.add_argument("--set", nargs="*", default=[], help="further SegmentationConfig NAME=VALUE for both arms")
    args = ap.parse_args()

    from lfd_segmentation import SegmentationConfig, hamming_distance
    from lfd_segmentation.config import parse_settings

    extra = parse_settings(args.set) if args.set else {}
    print(f"load average {os.getloadavg()[0]:.2f}; {args.chains} chains x {args.iterations} sweeps per setting; "
          f"extra settings {extra}")
    problems = _problems(args.bags, args.synthetic)
    ctx = mp.get_context("spawn")
    seeds = [1000 + c for c in range(args.chains)]
    with ctx.Pool(args.jobs) as pool:
        for name, p, truth in problems:
            print(f"\n== {name}: {len(p.seqs)} sequences, {sum(s.length for s in p.seqs)} steps, d = {p.d}")
            for sm in (False, True):
                cfg = SegmentationConfig(iterations=args.iterations, split_merge=sm, **extra)
                tasks = [(p.seqs, p.d, cfg.to_dict(), s, p.S0_diag, args.every) for s in seeds]
                res = pool.map(_run, tasks)
                ll = np.array([r[0] for r in res])
                k = np.array([r[1] for r in res])
                ms = 1000 * np.mean([r[2] for r in res])
                acc = {m: [sum(r[4][m][0] for r in res), sum(r[4][m][1] for r in res)] for m in ("split", "merge", "birth", "death")}
                print(f"split_merge={sm}: {ms:.2f} ms CPU per sweep; accepted/proposed {acc}")
                print("  sweep      " + " ".join(f"{(i + 1) * args.every:>8d}" for i in range(ll.shape[1])))
                print("  mean LL    " + " ".join(f"{v:8.0f}" for v in ll.mean(0)))
                print("  mean K+    " + " ".join(f"{v:8.1f}" for v in k.mean(0)))
                print(f"  final LL over chains: {np.round(ll[:, -1], 0).tolist()}  K+: {k[:, -1].tolist()}")
                if truth is not None:
                    print(f"  Hamming vs the scripted skills per chain: {[round(hamming_distance(truth, r[3]), 3) for r in res]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
