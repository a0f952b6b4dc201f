"""``lfd bag``: inspect, check and repair demonstration bags (rosbag2, MCAP storage).

- ``lfd bag info BAG``: topics, message counts, time span, recording state and the
  demonstrations it holds.
- ``lfd bag check BAG...``: every bag (or folder of bags) opens with rosbags, every message
  decodes, it is complete (not a crashed recording) and holds a valid demonstration long enough
  to be segmented (:data:`lfd_data.SEGMENTATION_MIN_STEPS` steps, what the BP-AR-HMM requires);
  demo ids are unique across all bags given. Exit status 1 if any check fails.
- ``lfd bag repair BAG``: for a bag whose recorder died (``lfd.state: recording``) or whose
  .mcap was cut short: rebuild ``metadata.yaml`` from the .mcap (recovering the readable prefix
  of a damaged file), re-derive the processed demonstration from the raw topics if it is missing
  (:func:`lfd_sim_bridge.recording.derive_demonstration`), and rewrite the bag indexed and
  compressed. A complete bag is left alone.
"""
from __future__ import annotations

import argparse
import pathlib
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    p = sub.add_parser("info", help="show what a bag holds")
    p.add_argument("bag", type=pathlib.Path)
    p = sub.add_parser("check", help="check bags are complete, readable and hold valid demonstrations")
    p.add_argument("bags", type=pathlib.Path, nargs="+", help="bag folders, or folders of bag folders")
    p = sub.add_parser("repair", help="make a crashed recording a complete bag again")
    p.add_argument("bag", type=pathlib.Path)
    p.add_argument("--no-compress", action="store_true", help="leave the chunks uncompressed")


def _bag_folders(paths) -> list[pathlib.Path]:
    out = []
    for p in paths:
        p = pathlib.Path(p)
        if p.is_dir() and not (p / "metadata.yaml").exists() and not list(p.glob("*.mcap")):
            subs = sorted(x for x in p.iterdir() if x.is_dir() and not x.name.startswith("."))
            out.extend(subs if subs else [p])
        else:
            out.append(p)
    return out


def info(path: pathlib.Path) -> int:
    from lfd_data import DataError, bags

    try:
        if not path.exists():
            raise DataError(f"bag {path} does not exist")
        custom = bags.bag_custom_data(path)
        reader = bags._open_reader(path)
    except DataError as exc:
        print(f"lfd bag info: {exc}", file=sys.stderr)
        return 1
    try:
        size = sum(f.stat().st_size for f in path.iterdir() if f.is_file())
        print(f"bag:       {path}")
        print(f"size:      {size / 1024:.1f} KiB")
        print(f"state:     {custom.get(bags.STATE_KEY, 'complete (no lfd state recorded)')}")
        print(f"messages:  {reader.message_count}")
        if reader.message_count:
            print(f"time:      {reader.start_time / 1e9:.3f} .. {reader.end_time / 1e9:.3f} s ({reader.duration / 1e9:.3f} s)")
        print("topics:")
        for c in sorted(reader.connections, key=lambda c: c.topic):
            print(f"  {c.topic:28s} {c.msgtype:36s} {c.msgcount:7d}")
        for k, v in sorted(custom.items()):
            if k != bags.STATE_KEY:
                print(f"  {k} = {v}")
    finally:
        reader.close()
    try:
        demos = bags.read_demonstrations(path)
    except DataError as exc:
        print(f"demonstrations: none ({exc})")
        return 0
    for d in demos:
        switches = ", ".join(f"{s.step_index}:{'LR'[s.from_arm]}->{'LR'[s.to_arm]}" for s in d.arm_switches) or "none"
        print(f"demonstration {d.demo_id!r}: task {d.task_name!r}, {d.num_steps} steps at {d.rate_hz:g} Hz "
              f"({d.duration:.1f} s), objects {d.object_ids}, arm switches {switches}"
              f"{', correction' if d.is_correction else ''}")
    from lfd_data.phases import load_phases

    try:
        ph = load_phases(path)
    except DataError as exc:
        print(f"teacher phases: unreadable ({exc})")
        return 0
    if ph is not None:   # the scripted teacher's steps, for scoring only (lfd_data.phases)
        print(f"teacher phases ({('left', 'right')[ph.arm]} arm, seed {ph.teacher_seed}): "
              + ", ".join(f"{n} {a:.1f}-{b:.1f} s" for n, a, b in ph.phases))
    return 0


def check(paths) -> int:
    from lfd_data import SEGMENTATION_MIN_STEPS, DataError, bags

    failures = 0
    ids: dict[str, pathlib.Path] = {}
    for p in _bag_folders(paths):
        try:
            custom = bags.bag_custom_data(p)
            state = custom.get(bags.STATE_KEY, bags.STATE_COMPLETE)
            if custom.get(bags.INTERRUPTED_KEY):
                raise DataError(f"the recording was interrupted: {custom[bags.INTERRUPTED_KEY]} (the demonstration is "
                                f"incomplete; record it again)")
            if state != bags.STATE_COMPLETE:
                raise DataError(f"recording was not closed (state {state!r}); run `lfd bag repair {p}`")
            n = sum(1 for _ in bags.iter_messages(p))  # decodes every message
            demos = bags.read_demonstrations(p)
            for d in demos:
                if d.num_steps < SEGMENTATION_MIN_STEPS:
                    raise DataError(f"demonstration {d.demo_id!r} has {d.num_steps} steps, too short for segmentation "
                                    f"(at least {SEGMENTATION_MIN_STEPS} are needed)")
                if d.demo_id in ids:
                    raise DataError(f"demonstration id {d.demo_id!r} is also in {ids[d.demo_id]}")
                ids[d.demo_id] = p
            print(f"OK    {p}: {n} messages, " + ", ".join(f"{d.demo_id} ({d.num_steps} steps)" for d in demos))
        except DataError as exc:
            failures += 1
            print(f"FAIL  {p}: {exc}")
    return 1 if failures else 0


def repair(path: pathlib.Path, compress: bool = True) -> int:
    from lfd_data import DataError, bags

    try:
        if not path.is_dir():
            raise DataError(f"bag {path} does not exist")
        custom = {}
        try:
            custom = bags.bag_custom_data(path)
        except DataError:
            pass  # no or unreadable metadata.yaml: rebuilt below
        summary = bags.rebuild_metadata(path)
        if summary["recovered"]:
            print(f"{path}: the .mcap was damaged; kept its readable part ({summary['message_count']} messages), "
                  f"the original is beside it as .mcap.damaged")
        state = custom.get(bags.STATE_KEY, bags.STATE_COMPLETE)
        has_demo = summary["topics"].get(bags.DEMONSTRATION_TOPIC, 0) > 0
        if state == bags.STATE_COMPLETE and has_demo and not summary["recovered"]:
            print(f"{path}: complete, nothing to repair (metadata.yaml rebuilt from the .mcap)")
            return 0
        extra = []
        if not has_demo:
            from lfd_sim_bridge.recording import derive_demonstration

            demo = derive_demonstration(path)
            last = max(t for _, t, _ in bags.iter_messages(path))
            stamp = max(last, demo.start_ns + int(round(demo.times[-1] * 1e9)))
            from lfd_data.conversions import demonstration_to_msg

            extra.append((bags.DEMONSTRATION_TOPIC, demonstration_to_msg(demo), stamp))
            print(f"{path}: re-derived demonstration {demo.demo_id!r} ({demo.num_steps} steps) from the raw topics")
        bags.finalize_bag(path, compress=compress, extra=extra,
                          custom_data={bags.STATE_KEY: bags.STATE_COMPLETE, "lfd.repaired": "true"})
        print(f"{path}: repaired")
        return 0
    except DataError as exc:
        print(f"lfd bag repair: {exc}", file=sys.stderr)
        return 1


def run(args: argparse.Namespace) -> int:
    if args.action == "info":
        return info(args.bag)
    if args.action == "check":
        return check(args.bags)
    return repair(args.bag, compress=not args.no_compress)
