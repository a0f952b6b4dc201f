"""``lfd fsa``: build the task FSA before and after semantic splitting, and draw both (thesis Ch. 5.3.2, Fig. 5.3).

    lfd fsa bags/pick_place_* --segmentation seg_frames.json [--output-dir fsa/] [--format png|svg]
            [--alpha 0.05] [--max-bipartitions 4096] [--task-name NAME]

Reads the demonstrations from rosbag2 bags (``lfd_data.bags.load_demonstrations``) and a
segmentation JSON with coordinate frames (``lfd frames`` writes one); writes into the output
folder ``fsa_basic.json`` and ``fsa.json`` (the FSA before / after splitting, versioned JSON),
``fsa_basic.dot``/``fsa.dot`` and the pictures ``fsa_basic.png``/``fsa.png`` (or .svg); prints
both FSAs and every split with the criterion that caused it.
"""
from __future__ import annotations

import argparse
import pathlib
import sys

from lfd_data.model import DataError, Segmentation

from lfd_fsa.fsa import build_fsa
from lfd_fsa.splitting import DEFAULT_ALPHA, DEFAULT_MAX_BIPARTITIONS, semantic_split


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bags", nargs="+", help="demonstration bags (rosbag2 folders, or folders of them)")
    parser.add_argument("--segmentation", "-s", required=True, help="segmentation JSON with coordinate frames (lfd frames)")
    parser.add_argument("--output-dir", "-o", default="fsa", help="folder for the FSA files and pictures (default ./fsa)")
    parser.add_argument("--format", choices=("png", "svg"), default="png", help="picture format (default png)")
    parser.add_argument("--alpha", type=float, default=DEFAULT_ALPHA,
                        help=f"significance level of the length test (default {DEFAULT_ALPHA})")
    parser.add_argument("--max-bipartitions", type=int, default=DEFAULT_MAX_BIPARTITIONS,
                        help=f"parent bipartitions examined per node visit (default {DEFAULT_MAX_BIPARTITIONS})")
    parser.add_argument("--task-name", default=None, help="task name (default: the demonstrations')")
    parser.add_argument("--overwrite", action="store_true", help="replace FSA files already in the output folder")


def run(args: argparse.Namespace) -> int:
    from lfd_data.bags import load_demonstrations

    if not 0.0 < args.alpha < 1.0:
        print(f"lfd fsa: --alpha must lie in (0, 1), got {args.alpha}", file=sys.stderr)
        return 2
    from lfd_data.atomic import check_output_dir, check_output_file

    out = pathlib.Path(args.output_dir)
    try:
        if args.max_bipartitions < 1:
            raise DataError(f"--max-bipartitions must be >= 1 (got {args.max_bipartitions})")
        # outputs first: the folder can be written, existing FSA files only with --overwrite
        check_output_dir(out, overwrite=True, what="output folder")
        if out.is_dir():
            for stem in ("fsa_basic", "fsa"):
                for ext in ("json", "dot", args.format):
                    check_output_file(out / f"{stem}.{ext}", overwrite=args.overwrite, what="FSA file")
        demos = load_demonstrations(args.bags)
        seg = Segmentation.load(args.segmentation)
        basic = build_fsa(demos, seg, task_name=args.task_name)
        split = semantic_split(basic, alpha=args.alpha, max_bipartitions=max(1, args.max_bipartitions))
    except DataError as exc:
        print(f"lfd fsa: {exc}", file=sys.stderr)
        return 1
    try:
        out.mkdir(parents=True, exist_ok=True)
        written = []
        for fsa, stem in ((basic, "fsa_basic"), (split, "fsa")):
            fsa.save(out / f"{stem}.json")
            how = fsa.render(out / f"{stem}.{args.format}")
            written += [f"{stem}.json", f"{stem}.dot", f"{stem}.{args.format} ({how})"]
    except (OSError, DataError) as exc:
        print(f"lfd fsa: cannot write results to {out}: {exc}", file=sys.stderr)
        return 1
    print(basic.summary())
    print(split.summary())
    for note in split.notes:
        print(f"note: {note}")
    print(f"wrote to {out}: {', '.join(written)}")
    return 0
