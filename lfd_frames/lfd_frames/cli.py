"""``lfd frames``: detect the coordinate frame of every segment (thesis Ch. 4.4.3) offline.

    lfd frames bags/pick_place_* --segmentation seg.json [--output seg_frames.json]
               [--decisions decisions.json] [--distance-threshold 0.05] [--include-gripper]
               [--include-world] [--object-pose-at start|end]

Reads the demonstrations from rosbag2 bags (``lfd_data.bags.load_demonstrations``) and a
segmentation JSON (``lfd_data.Segmentation.load``); writes the segmentation with every
segment's frame filled, and the decisions (cluster sizes per candidate frame, ties, reasons) as
JSON; prints one line per segment.
"""
from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys

from lfd_data.model import ARM_NAMES, DataError, Segmentation

from lfd_frames.detection import DEFAULT_DISTANCE_THRESHOLD, detect_frames

DECISIONS_FORMAT = "lfd.frame_decisions"
DECISIONS_VERSION = 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bags", nargs="+", help="demonstration bags (rosbag2 folders or .mcap files)")
    parser.add_argument("--segmentation", "-s", required=True, help="segmentation JSON (from lfd segment)")
    parser.add_argument("--output", "-o", help="segmentation JSON with frames (default: <segmentation>_frames.json)")
    parser.add_argument("--decisions", help="decisions JSON (default: <output stem>_decisions.json)")
    parser.add_argument("--distance-threshold", type=float, default=DEFAULT_DISTANCE_THRESHOLD,
                        help=f"clustering threshold in metres (default {DEFAULT_DISTANCE_THRESHOLD})")
    parser.add_argument("--include-gripper", action="store_true", help="add the gripper frame as a candidate")
    parser.add_argument("--include-world", action="store_true", help="add the world frame as a candidate")
    parser.add_argument("--object-pose-at", choices=("start", "end"), default="start",
                        help="object pose that defines an object frame: at the segment's start (default) or end")
    parser.add_argument("--quiet", "-q", action="store_true", help="print only the summary")
    parser.add_argument("--overwrite", action="store_true", help="replace existing output files")


def decisions_to_json_dict(decisions, distance_threshold: float, object_pose_at: str) -> dict:
    return {"format": DECISIONS_FORMAT, "version": DECISIONS_VERSION, "distance_threshold": float(distance_threshold),
            "object_pose_at": object_pose_at, "decisions": [dataclasses.asdict(d) for d in decisions]}


def run(args: argparse.Namespace) -> int:
    from lfd_data.atomic import check_output_file, write_json
    from lfd_data.bags import load_demonstrations
    from lfd_data.checks import check_number

    seg_path = pathlib.Path(args.segmentation)
    output = pathlib.Path(args.output) if args.output else seg_path.with_name(seg_path.stem + "_frames.json")
    dec_path = pathlib.Path(args.decisions) if args.decisions else output.with_name(output.stem + "_decisions.json")
    try:
        check_number(args.distance_threshold, "--distance-threshold (m)", minimum=0.0, strict_minimum=True)
        # outputs first: writable, never the input, an existing one only with --overwrite
        for f, what in ((output, "output"), (dec_path, "decisions file")):
            if f.resolve() == seg_path.resolve():
                raise DataError(f"{what} {f} is the input segmentation; choose another name")
            check_output_file(f, overwrite=args.overwrite, what=what)
        if output.resolve() == dec_path.resolve():
            raise DataError("--output and --decisions name the same file")
        demos = load_demonstrations(args.bags)
        seg = Segmentation.load(args.segmentation)
        out, decisions = detect_frames(demos, seg, distance_threshold=args.distance_threshold,
                                       include_gripper=args.include_gripper, include_world=args.include_world,
                                       object_pose_at=args.object_pose_at)
        out.save(str(output))   # atomic (lfd_data.atomic)
        write_json(dec_path, decisions_to_json_dict(decisions, args.distance_threshold, args.object_pose_at), indent=1)
    except DataError as exc:
        print(f"lfd frames: {exc}", file=sys.stderr)
        return 1
    if not args.quiet:
        for d in decisions:
            sizes = " ".join(f"{f}={n}" for f, n in zip(d.candidate_frames, d.cluster_sizes))
            print(f"{d.demo_id:>20s} {ARM_NAMES[d.arm]:>5s} seg {d.segment_index:2d} cat {d.motion_category:3d} "
                  f"-> {d.coordinate_frame:<14s} [{sizes}]{' tie' if d.tie else ''}")
    counts: dict[str, int] = {}
    for d in decisions:
        counts[d.coordinate_frame] = counts.get(d.coordinate_frame, 0) + 1
    print(f"{len(decisions)} segments of {len(demos)} demonstrations (threshold {args.distance_threshold} m): "
          + ", ".join(f"{k}={v}" for k, v in sorted(counts.items())) + f"; {sum(d.tie for d in decisions)} ties")
    print(f"wrote {output} and {dec_path}")
    return 0
