"""``lfd subgoals --out DIR``: the Light-Chain portable subgoal discovery experiment (thesis Ch. 3).

Writes DIR/fig3_2_igmm_clusters.png, fig3_3a_agents.png, fig3_3b_em_k.png, table.md,
results.json and steps.npz. ``--scale default`` (100 novel tasks x 10 episodes x 5 repeats, IGMM
4 chains x (250 + 250) sweeps; 1271 s wall measured for seed 0 with ``--jobs 1`` at load 2-7 on 2
shared cores before E-M ran single-threaded, an estimated 10 min unloaded, 5-6 min with
``--jobs 2``) or ``--scale thesis`` (1,000 x 10 x 10, one IGMM chain of 10,000 + 10,000: an
estimated 7-8 min per repeat, 70-83 min with ``--jobs 1``, about 40 with ``--jobs 2``); every
setting can be overridden. ``--jobs N`` runs the repeats in N worker processes with the same
results as one process. ``--em-init kmeans`` gives the E-M restarts' old k-means starts (em.py). ``--igmm-all-clusters`` makes every IGMM cluster
an option, as the thesis does (``options.option_sets_from_clusters``).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time

from lfd_segmentation.subgoals.em import EM_INITS
from lfd_segmentation.subgoals.experiment import (DEFAULT_SCALE, THESIS_SCALE, _progress_total, agent_names,
                                                  run_experiment)

_OVERRIDES = ("subgoal_samples", "collect_episodes_per_task", "igmm_burn_in", "igmm_samples", "igmm_prior_scale",
              "igmm_chains",
              "em_restarts", "gestation_episodes", "novel_tasks", "episodes", "repeats", "max_steps",
              "max_option_steps", "option_check_trials", "seed")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (figures, table.md, results.json)")
    p.add_argument("--scale", choices=("default", "thesis"), default="default",
                   help="default: 100 novel tasks x 5 repeats, IGMM 4 chains x (250 + 250) sweeps; thesis: 1,000 x 10, "
                        "one chain of 10,000 + 10,000")
    for name in _OVERRIDES:
        typ = float if name == "igmm_prior_scale" else int
        p.add_argument("--" + name.replace("_", "-"), type=typ, default=None, metavar="N",
                       help=f"override (default scale {getattr(DEFAULT_SCALE, name)}, thesis {getattr(THESIS_SCALE, name)})")
    p.add_argument("--em-k", type=int, nargs="+", default=None, metavar="K", help="E-M cluster counts (default 2 3 4 5 6)")
    p.add_argument("--em-init", choices=EM_INITS, default=None,
                   help="how the E-M restarts start (default random_from_data: K random data points as means; kmeans: "
                        "a converged k-means partition, scikit-learn's default, the old behaviour)")
    p.add_argument("--igmm-all-clusters", action="store_true",
                   help="make every IGMM cluster an option, as the thesis does (default: degenerate clusters, fewer "
                        "than d + 1 samples, and redundant ones, all samples inside other options' sets, are not)")
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="run the repeats in N worker processes (same results as 1; default 1)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


class _Bar:
    def __init__(self, total: int, stream=sys.stderr, width: int = 30):
        self.total, self.stream, self.width = max(total, 1), stream, width
        self.done = 0
        self.t0 = time.time()
        self.last = 0.0

    def __call__(self, repeat: int, text: str) -> None:
        self.done += 1
        now = time.time()
        if now - self.last < 0.5 and self.done < self.total:
            return
        self.last = now
        f = min(1.0, self.done / self.total)
        n = int(round(self.width * f))
        el = now - self.t0
        eta = el / f - el if f > 0 else 0.0
        self.stream.write(f"\r[{'#' * n}{'.' * (self.width - n)}] {100 * f:5.1f}%  repeat {repeat + 1}  {text:<24.24s}"
                          f"  {el:6.0f}s elapsed, ~{eta:5.0f}s left ")
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")
        self.stream.flush()


def run(args: argparse.Namespace) -> int:
    cfg = THESIS_SCALE if args.scale == "thesis" else DEFAULT_SCALE
    changes = {n: getattr(args, n) for n in _OVERRIDES if getattr(args, n) is not None}
    if getattr(args, "igmm_all_clusters", False):
        changes["igmm_option_rule"] = False
    if getattr(args, "em_init", None) is not None:
        changes["em_init"] = args.em_init
    if args.em_k is not None:
        changes["em_k"] = tuple(args.em_k)
    cfg = dataclasses.replace(cfg, **changes)
    try:
        cfg.validate()
        if args.jobs < 1:
            raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    except ValueError as exc:
        print(f"lfd subgoals: {exc}", file=sys.stderr)
        return 2
    print(f"lfd subgoals: scale {args.scale}, seed {cfg.seed}; {cfg.repeats} repeats x {cfg.novel_tasks} novel tasks x "
          f"{cfg.episodes} episodes; {cfg.subgoal_samples} subgoal samples ({cfg.collect_episodes_per_task} episode(s) "
          f"per task); IGMM {cfg.igmm_chains} chain(s) x "
          f"({cfg.igmm_burn_in} + {cfg.igmm_samples}) sweeps; "
          f"E-M K = {list(cfg.em_k)} ({cfg.em_restarts} restarts, init {cfg.em_init}); gestation {cfg.gestation_episodes} episodes; "
          f"{args.jobs} worker process{'es' if args.jobs > 1 else ''}",
          file=sys.stderr)
    bar = None if args.quiet else _Bar(_progress_total(cfg))
    t0 = time.time()
    summary = run_experiment(cfg, args.out, bar, jobs=args.jobs)
    if bar:
        bar.close()
    print(summary["table"])
    print(f"lfd subgoals: wrote {args.out}/ (fig3_2_igmm_clusters.png, fig3_3a_agents.png, fig3_3b_em_k.png, table.md, "
          f"results.json, steps.npz) in {time.time() - t0:.0f} s")
    return 0
