"""``lfd segment INPUT... --out RESULT.json``: BP-AR-HMM segmentation of bags or a .npz file.

INPUT is a bag folder (or a folder of bag folders), or a NumPy ``.npz`` holding one T x D float
array per demonstration (taken in sorted key order; all treated as one arm, 'left').
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

from lfd_data import ARM_LEFT, ARM_NAMES, DataError, DemoLabels, Segmentation, segments_from_labels
from lfd_segmentation.config import SegmentationConfig, parse_settings


def add_arguments(p: argparse.ArgumentParser) -> None:
    d = SegmentationConfig()
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="bag folder(s), or one .npz of T x D arrays")
    p.add_argument("--out", required=True, metavar="RESULT.json", help="where to write the segmentation")
    p.add_argument("--chains", type=int, default=d.chains, help=f"MCMC chains (default {d.chains})")
    p.add_argument("--iterations", type=int, default=d.iterations, help=f"sweeps per chain (default {d.iterations})")
    p.add_argument("--seed", type=int, default=d.seed, help=f"master seed (default {d.seed})")
    p.add_argument("--jobs", type=int, default=d.jobs, help="worker processes (default: one per CPU core)")
    add_executor_arguments(p)
    p.add_argument("--ar-order", type=int, default=d.ar_order, help=f"VAR order r (default {d.ar_order})")
    p.add_argument("--smoothing-radius", type=int, default=d.smoothing_radius,
                   help=f"moving-average radius before segmenting (default {d.smoothing_radius})")
    p.add_argument("--segmentation", action="append", default=[], metavar="NAME=VALUE",
                   help="a model setting, repeatable (config.MODEL_PARAMETERS), e.g. prior_mean=identity k_precision=100")
    p.add_argument("--library", metavar="FILE", help="skill library to recognise (frozen modes)")
    p.add_argument("--save-library", metavar="FILE", help="save the learned modes as a skill library")
    p.add_argument("--plot", metavar="FIG.png", help="write a Figure-4.4-style plot")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--overwrite", action="store_true", help="replace existing output files")


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    """--executor / --cluster: where the MCMC chains run (lfd_segmentation.executors)."""
    p.add_argument("--executor", choices=("local", "dask"), default=None,
                   help="where the chains run: 'local' worker processes (default) or a Dask cluster")
    p.add_argument("--cluster", default="", metavar="ADDRESS",
                   help="Dask scheduler address, e.g. tcp://host:8786 (implies --executor dask); with --executor dask "
                        "and no address: a local Dask cluster of --jobs worker processes")


def executor_fields(args: argparse.Namespace) -> dict:
    """SegmentationConfig fields from --executor / --cluster."""
    return {"executor": args.executor or ("dask" if args.cluster else "local"), "cluster": args.cluster}


class ProgressBar:
    def __init__(self, stream=None, width: int = 30) -> None:
        self.stream, self.width = stream or sys.stderr, width   # sys.stderr as it is now, not at import
        self.t0 = time.time()
        self.last = 0.0

    def __call__(self, p) -> None:
        now = time.time()
        if now - self.last < 0.2 and p.fraction < 1.0:
            return
        self.last = now
        n = int(round(self.width * p.fraction))
        self.stream.write(f"\r[{'#' * n}{'.' * (self.width - n)}] {100 * p.fraction:5.1f}%  chain {p.chain + 1}/{p.total_chains}"
                          f" ({ARM_NAMES[p.arm]})  iter {p.iteration}/{p.total_iterations}  logL {p.log_likelihood:.1f}"
                          f"  modes {p.num_modes}  {now - self.t0:5.1f}s ")
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")
        self.stream.flush()


def _load_npz(path: str) -> tuple[list[str], list[np.ndarray]]:
    import zipfile

    if not zipfile.is_zipfile(path):
        if not pathlib.Path(path).is_file():
            raise DataError(f"cannot read {path}: no such file")
        raise DataError(f"{path} is not a NumPy .npz archive (np.savez writes one)")
    try:
        with np.load(path, allow_pickle=False) as z:
            names = sorted(z.files)
            arrays = [np.asarray(z[k]) for k in names]
    except (OSError, ValueError) as exc:
        raise DataError(f"cannot read {path}: {exc}") from exc
    if not names:
        raise DataError(f"{path} holds no arrays")
    for n, a in zip(names, arrays):
        if a.ndim != 2 or a.dtype.kind not in "fiu":
            raise DataError(f"{path}: demonstration {n!r} is not a T x D numeric array (shape {a.shape}, dtype {a.dtype})")
    return names, [a.astype(float) for a in arrays]


def run(args: argparse.Namespace) -> int:
    from lfd_segmentation.core import fit, segment_demonstrations
    from lfd_segmentation.library import SkillLibrary

    bar = None if args.quiet else ProgressBar()
    try:
        cfg = SegmentationConfig(**{"chains": args.chains, "iterations": args.iterations, "seed": args.seed, "jobs": args.jobs,
                                    "ar_order": args.ar_order, "smoothing_radius": args.smoothing_radius,
                                    **executor_fields(args), **parse_settings(args.segmentation)})
        cfg.check()
        from lfd_data.atomic import check_output_file

        # outputs first: writable, and an existing one only with --overwrite (before any sampling)
        outputs = [(args.out, "result")] + [(f, what) for f, what in ((args.plot, "plot"), (args.save_library, "skill library")) if f]
        for f, what in outputs:
            check_output_file(f, overwrite=args.overwrite, what=what)
        if len({str(pathlib.Path(f).resolve()) for f, _ in outputs}) < len(outputs):
            raise DataError("--out, --plot and --save-library must name different files")
        library = SkillLibrary.load(args.library) if args.library else None
        npz = [p for p in args.inputs if str(p).endswith(".npz")]
        if npz and len(args.inputs) > 1:
            raise DataError("give either one .npz file or bag folders, not both")
        t0 = time.time()
        if npz:
            names, arrays = _load_npz(npz[0])
            res = fit(arrays, cfg, names=[f"demonstration {n!r}" for n in names], library=library, arm=ARM_LEFT,
                      progress=bar)
            demos = []
            for n, lab in zip(names, res.sequence_labels):
                demos.append(DemoLabels(n, ARM_LEFT, lab, segments_from_labels(lab, n, ARM_LEFT)))
            model = {"format": "lfd.segmentation_model", "version": 1, "seed": cfg.seed, "config": cfg.to_dict(),
                     "arms": [res.model], "wall_time_s": time.time() - t0}
            seg = Segmentation(demos, res.num_modes, res.log_likelihood, cfg.seed, res.best_chain, res.chains, model)
            plot_items = [(n, a, lab) for n, a, lab in zip(names, arrays, res.sequence_labels)]
        else:
            from lfd_data.bags import load_demonstrations
            demos_in = load_demonstrations(args.inputs)
            seg = segment_demonstrations(demos_in, cfg, library=library, progress=bar)
            by_id = {d.demo_id: d for d in demos_in}
            plot_items = [(f"{d.demo_id} ({ARM_NAMES[d.arm]})", by_id[d.demo_id].arm_state(d.arm), d.labels)
                          for d in seg.demos]
        if bar is not None:
            bar.close()
        seg.save(args.out)
        if args.save_library:
            SkillLibrary.from_segmentation(seg).merged_with(library).save(args.save_library)
        if args.plot:
            from lfd_segmentation.plot import plot_segmentation
            plot_segmentation(plot_items, args.plot, title=f"BP-AR-HMM segmentation (seed {cfg.seed}, "
                              f"{seg.num_motion_categories} motion categories)")
    except DataError as exc:
        if bar is not None:
            bar.close()
        print(f"lfd segment: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:   # lfd's run_command: 'interrupted' (130), or 'terminated' (143) on SIGTERM
        if bar is not None:
            bar.close()
        raise
    nseg = sum(len(d.segments) for d in seg.demos)
    print(f"segmented {len(seg.demos)} demonstration(s) into {nseg} segments of {seg.num_motion_categories} motion "
          f"categories; log likelihood {seg.log_likelihood:.2f} (best chain {seg.best_chain}, seed {seg.seed}); "
          f"{time.time() - bar.t0 if bar else 0:.1f} s -> {args.out}")
    return 0
