"""``lfd learn BAG... --out MODEL_DIR``: learn a task from demonstration bags (Algorithm 5 steps 1-4)."""
from __future__ import annotations

import argparse
import sys
import time

from lfd_data import DataError
from lfd_data.bags import load_demonstrations
from lfd_segmentation.cli import add_executor_arguments, executor_fields
from lfd_segmentation.config import parse_settings

from lfd_executive.learning import LearningCancelled, LearningConfig, LearningProgress, learn_task, write_model


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bags", nargs="+", metavar="BAG", help="bag folders, or folders of bag folders")
    p.add_argument("--out", required=True, metavar="MODEL_DIR", help="directory to write the model into")
    p.add_argument("--overwrite", action="store_true", help="replace a model already in MODEL_DIR")
    p.add_argument("--chains", type=int, default=10, help="BP-AR-HMM chains (default 10, as in the thesis)")
    p.add_argument("--iterations", type=int, default=1000, help="sweeps per chain (default 1000)")
    p.add_argument("--seed", type=int, default=0, help="master seed (reported; same seed, same model)")
    p.add_argument("--jobs", type=int, default=0, help="parallel chain processes (default: all cores)")
    add_executor_arguments(p)
    p.add_argument("--frame-threshold", type=float, default=0.0, help="frame clustering distance in metres (default: lfd_frames')")
    p.add_argument("--segmentation", action="append", default=[], metavar="NAME=VALUE",
                   help="a BP-AR-HMM model setting, repeatable (lfd_segmentation.config.MODEL_PARAMETERS), e.g. "
                        "sigma_scale=5 k_precision=100 (default: the BP-AR-HMM defaults of lfd_segmentation.config)")


class ProgressBar:
    """A one-line progress bar on stderr."""

    def __init__(self, stream=None) -> None:
        self.stream, self.start, self.last = stream or sys.stderr, time.monotonic(), ""

    def __call__(self, p: LearningProgress) -> None:
        width = 30
        filled = int(round(width * p.fraction))
        line = f"\r[{'#' * filled}{'.' * (width - filled)}] {100 * p.fraction:5.1f}% {time.monotonic() - self.start:6.1f}s {p.message}"
        if p.stage == "segment" and p.total_iterations:
            line += f"  logL {p.log_likelihood:.1f}  modes {p.num_modes}"
        line = line[:160]
        self.stream.write(line + " " * max(0, len(self.last) - len(line)))
        self.stream.flush()
        self.last = line
        if p.stage == "done":
            self.stream.write("\n")


def run(args: argparse.Namespace) -> int:
    try:
        from lfd_data.checks import check_number
        from lfd_segmentation.config import SegmentationConfig

        from lfd_executive.learning import check_model_dir

        settings = parse_settings(args.segmentation)
        where = executor_fields(args)
        # everything checked before learning: the settings, the budget, and that the model can be written
        SegmentationConfig(**{**settings, "chains": args.chains, "iterations": args.iterations, "seed": args.seed,
                              "jobs": args.jobs, **where}).check()
        check_number(args.frame_threshold, "--frame-threshold (m)", minimum=0.0)
        check_model_dir(args.out, overwrite=args.overwrite)
        demos = load_demonstrations(args.bags)
        config = LearningConfig(chains=args.chains, iterations=args.iterations, seed=args.seed, jobs=args.jobs,
                                frame_threshold=args.frame_threshold,
                                segmentation={**settings, **(where if where["executor"] != "local" else {})})
        print(f"learning from {len(demos)} demonstrations ({', '.join(d.demo_id for d in demos)}); "
              f"{config.chains} chains x {config.iterations} iterations, seed {config.seed}"
              + "".join(f", {k}={v}" for k, v in settings.items())
              + (f"; chains on Dask ({where['cluster'] or 'a local cluster'})" if where["executor"] == "dask" else ""),
              file=sys.stderr)
        bar = ProgressBar()
        model = learn_task(demos, config, progress=bar)
        root = write_model(model, args.out, overwrite=args.overwrite, progress=bar)
    except (DataError, LearningCancelled) as exc:
        print(f"\nlfd learn: {exc}", file=sys.stderr)
        return 1
    seg = model.segmentation
    print(f"motion categories: {seg.num_motion_categories}; log likelihood {seg.log_likelihood:.1f} (chain {seg.best_chain}, seed {seg.seed})")
    print(f"FSA: {len(model.fsa_basic.nodes)} nodes before splitting, {len(model.fsa_split.nodes)} after "
          f"({len(model.fsa_split.splits)} semantic splits)")
    print(f"model: {root}")
    return 0
