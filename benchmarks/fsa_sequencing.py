"""lfd_fsa benchmark: sequencing accuracy of ASM / FSA-basic / FSA-split / fixed order (in the spirit
of thesis Table 5.1) on a synthetic task with perceptual aliasing, and the cost of building,
splitting and classifying.

    tools/with-overlay python benchmarks/fsa_sequencing.py [--train 8] [--trials 100] [--seed 0]

The task: reach the leg (L1, leg frame), lift it (L2), go home (L4), reach the table (L1 again,
table frame), place (L3), go home (L4 again), END. When the leg lies on the right (y < 0) the
teacher first makes an extra move (L6). Going home happens twice and ends in the same place, so
the observation after L4 does not tell whether to continue or stop (perceptual aliasing); L1 is
one motion category used in two frames. A trial is a new random configuration; its ground truth
is the task's own demonstration of that configuration; at each decision the sequencer sees the
observation the correct execution would give, and the trial succeeds when the whole node sequence
(and END) is right. The number printed per method is the share of such trials.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from lfd_fsa import END, build_fsa, make_sequencer, semantic_split
from lfd_fsa.synthetic import synthetic_task


def specs_for(leg_y: float) -> list[str]:
    main = ["L1/leg/10", "L2/leg/8", "L4/torso/9", "L1/table/11", "L3/table/8", "L4/torso/9"]
    return (["L6/torso/7"] if leg_y < 0 else []) + main


def configuration(rng) -> dict:
    return {"leg": rng.uniform([0.5, -0.3, 0.7], [0.7, 0.3, 0.7]), "table": rng.uniform([0.75, -0.3, 0.7], [0.9, 0.3, 0.7])}


def trial(seq, truth_segments, demo, segments_truth) -> int:
    """Replay against the ground-truth demonstration ``demo`` (true (arm, motion category) per step in
    ``segments_truth``); returns -1 on success, else the index of the first wrong decision (0 = at START)."""
    seq.reset()
    obs = demo.observation(0)
    node = seq.start(obs)
    for k, true_cat in enumerate(segments_truth):
        if node == END or seq.fsa.node(node).motion_category != true_cat[1] or seq.fsa.node(node).arm != true_cat[0]:
            return k
        seq.choose_exemplar(node, obs)
        obs = demo.observation(truth_segments[k].end)
        node = seq.next_node(node, obs)
    return -1 if node == END else len(segments_truth)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train", type=int, default=8, help="training demonstrations")
    ap.add_argument("--trials", type=int, default=100, help="test configurations")
    ap.add_argument("--noise", type=float, default=0.004, help="teacher noise (m)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"seed {args.seed}, {args.train} training demonstrations, {args.trials} trials, noise {args.noise} m")
    rng = np.random.default_rng(args.seed)
    train_pos = [configuration(rng) for _ in range(args.train)]
    demos, seg = synthetic_task([specs_for(p["leg"][1]) for p in train_pos], object_positions=train_pos,
                                noise=args.noise, seed=args.seed)
    t0 = time.perf_counter()
    basic = build_fsa(demos, seg)
    t1 = time.perf_counter()
    split = semantic_split(basic)
    t2 = time.perf_counter()
    print(f"build_fsa {1e3 * (t1 - t0):.1f} ms, semantic_split {1e3 * (t2 - t1):.1f} ms")
    print(split.summary())
    methods = ["asm", "fsa-basic", "fsa-split", "fixed-order"]
    seqs = {m: make_sequencer(m, fsa_basic=basic, fsa_split=split, demos=demos) for m in methods}
    wins = {m: 0 for m in methods}
    first_wrong: dict[str, dict[str, int]] = {m: {} for m in methods}
    decisions = {m: 0 for m in methods}
    elapsed = {m: 0.0 for m in methods}
    test_rng = np.random.default_rng(args.seed + 1)
    for k in range(args.trials):
        pos = configuration(test_rng)
        tdemos, tseg = synthetic_task([specs_for(pos["leg"][1])], object_positions=[pos], noise=args.noise,
                                      seed=10_000 + k)
        truth = sorted(tseg.segments(), key=lambda s: s.start)
        cats = [(s.arm, s.label) for s in truth]
        for m in methods:
            t = time.perf_counter()
            k_wrong = trial(seqs[m], truth, tdemos[0], cats)
            wins[m] += k_wrong < 0
            if k_wrong >= 0:
                where = "START" if k_wrong == 0 else f"after {cats[k_wrong - 1][1]}"
                first_wrong[m][where] = first_wrong[m].get(where, 0) + 1
            elapsed[m] += time.perf_counter() - t
            decisions[m] += len(truth) + 1
    print(f"{'method':12s} {'success':>8s} {'per decision':>14s}  first wrong decision (after motion category)")
    for m in methods:
        where = ", ".join(f"{k}: {v}" for k, v in sorted(first_wrong[m].items()))
        print(f"{m:12s} {wins[m]:4d}/{args.trials:<4d} {1e6 * elapsed[m] / decisions[m]:10.1f} us  {where}")
    # scale: build and split for many demonstrations
    for n in (20, 80, 320):
        pos = [configuration(rng) for _ in range(n)]
        d, s = synthetic_task([specs_for(p["leg"][1]) for p in pos], object_positions=pos, noise=args.noise, seed=n)
        t0 = time.perf_counter()
        b = build_fsa(d, s)
        t1 = time.perf_counter()
        sp = semantic_split(b)
        t2 = time.perf_counter()
        print(f"{n:4d} demonstrations ({len(b.exemplars)} exemplars): build {1e3 * (t1 - t0):7.1f} ms, "
              f"split {1e3 * (t2 - t1):7.1f} ms -> {len(sp.nodes) - 2} nodes, {len(sp.splits)} splits")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
