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
import json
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


def decisions_to_json_dict(decisions, distance_threshold: float, object_pose_at: str) -> dict:
    return {"format": DECISIONS_FORMAT, "version": DECISIONS_VERSION, "distance_threshold": float(distance_threshold),
            "object_pose_at": object_pose_at, "decisions": [dataclasses.asdict(d) for d in decisions]}


def run(args: argparse.Namespace) -> int:
    from lfd_data.bags import load_demonstrations

    try:
        demos = load_demonstrations(args.bags)
        seg = Segmentation.load(args.segmentation)
        out, decisions = detect_frames(demos, seg, distance_threshold=args.distance_threshold,
                                       include_gripper=args.include_gripper, include_world=args.include_world,
                                       object_pose_at=args.object_pose_at)
    except DataError as exc:
        print(f"lfd frames: {exc}", file=sys.stderr)
        return 1
    seg_path = pathlib.Path(args.segmentation)
    output = pathlib.Path(args.output) if args.output else seg_path.with_name(seg_path.stem + "_frames.json")
    dec_path = pathlib.Path(args.decisions) if args.decisions else output.with_name(output.stem + "_decisions.json")
    try:
        out.save(str(output))
        dec_path.write_text(json.dumps(decisions_to_json_dict(decisions, args.distance_threshold, args.object_pose_at),
                                       indent=1))
    except OSError as exc:
        print(f"lfd frames: cannot write results: {exc}", file=sys.stderr)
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
