"""E-M options before / after the change of E-M starts (issue #16), agents at a reduced cost.

For each repeat r of ``lfd subgoals`` (seed sequence (seed, r)), the subgoal samples are those the
experiment collects (cached by ``benchmarks/subgoals_em_clusters.py --cache``), and the gestation
tasks, novel tasks and their seeds are drawn from the same stream as ``experiment.run_repeat``
draws them, so "none" and "hand-coded" are the experiment's own numbers for that repeat. The
IGMM and its agent are skipped (the E-M starts do not touch them: test_subgoals_em). E-M is fitted
for K in ``--k`` with k-means starts (before) and random data-point starts (after), each fit's K
clusters become options, which gestate and are evaluated exactly as in the experiment.

Usage: nice -n 10 tools/with-overlay python benchmarks/subgoals_em_agents.py --cache /tmp/s6_16 --repeats 0 2 1
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from lfd_segmentation.subgoals import lightchain  # noqa: E402
from lfd_segmentation.subgoals.em import fit_em  # noqa: E402
from lfd_segmentation.subgoals.experiment import DEFAULT_SCALE, evaluate, train_options  # noqa: E402
from lfd_segmentation.subgoals.options import hand_coded_light_chain, termination_sets_from_clusters  # noqa: E402
from subgoals_em_clusters import repeat_data, score  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cache", required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--repeats", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--k", type=int, nargs="+", default=[3, 4])
    p.add_argument("--json", default=None)
    a = p.parse_args()
    cfg = DEFAULT_SCALE.__class__(**{**DEFAULT_SCALE.__dict__, "seed": a.seed})
    out = []
    for r in a.repeats:
        t0 = time.time()
        samples, em_seeds, rng = repeat_data(cfg, r, a.cache, return_rng=True)
        X, z = samples[:, :6], samples[:, 6].astype(int)
        gest_tasks = [lightchain.random_task(rng) for _ in range(cfg.gestation_episodes)]
        gest_seeds = rng.integers(2 ** 31, size=cfg.gestation_episodes)
        tasks = [lightchain.random_task(rng) for _ in range(cfg.novel_tasks)]
        seeds = rng.integers(2 ** 31, size=cfg.novel_tasks)
        sets = {"hand-coded": hand_coded_light_chain()}
        clus = {}
        for k in a.k:
            for init, tag in (("kmeans", "before"), ("random_from_data", "after")):
                em = fit_em(X, k, cfg.em_restarts, seed=em_seeds[k], init=init)
                s = termination_sets_from_clusters(X, em.labels, em.means, em.covariances)
                name = f"E-M ({k}) {tag}"
                sets[name] = s
                clus[name] = dict(score(X, z, em.labels, s), ll=em.log_likelihood)
        row = {"repeat": r, "clustering": clus, "final_mean": {}}
        steps = evaluate(cfg, tasks, seeds, None, None)
        row["final_mean"]["none"] = float(np.cumsum(steps, axis=1)[:, -1].mean())
        row["steps_none"] = steps.tolist()
        for name, s in sets.items():
            w_opt = train_options(s, cfg, gest_tasks, gest_seeds)
            st = evaluate(cfg, tasks, seeds, s, w_opt)
            row["final_mean"][name] = float(np.cumsum(st, axis=1)[:, -1].mean())
            row[f"steps_{name}"] = st.tolist()
        row["seconds"] = time.time() - t0
        out.append(row)
        print(f"repeat {r + 1} ({row['seconds']:.0f} s): " + ", ".join(f"{n} {v:.0f}" for n, v in row["final_mean"].items())
              + " | " + ", ".join(f"{n}: ll {c['ll']:.0f} max_cov {c['max_cov']:.2f}" for n, c in clus.items()),
              flush=True)
        if a.json:
            with open(a.json, "w") as f:
                json.dump(out, f)
    names = list(out[0]["final_mean"])
    print("\n| agent | cumulative steps over 10 episodes, mean over repeats "
          f"{', '.join(str(r + 1) for r in a.repeats)} x {cfg.novel_tasks} tasks (95 % CI) | per repeat |")
    print("|---|---|---|")
    for n in names:
        allst = np.concatenate([np.cumsum(np.array(row[f"steps_{n}"]), axis=1)[:, -1] for row in out])
        half = 1.96 * allst.std(ddof=1) / np.sqrt(len(allst))
        print(f"| {n} | {allst.mean():.0f} ± {half:.0f} | {' '.join('%.0f' % row['final_mean'][n] for row in out)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
