"""``lfd score TARGET``: how a segmentation of the robot's own demonstrations compares with the thesis.

TARGET is a model directory (``lfd learn`` / ``lfd demo``) or a segmentation JSON (``lfd segment``).
Printed (and with ``--json FILE`` written):

- **sharing** (thesis Fig. 4.4: "consistently recognizes repeated skills across demonstrations"):
  the fraction of time steps whose motion category also occurs in at least half of the other
  demonstrations, and per demonstration which categories it shares and which it alone uses
  (:func:`lfd_segmentation.metrics.sharing`; the definition of ``shared/tools/sharing_score.py``);
- **Hamming distance to the teacher's phases**: the normalised Hamming distance of the motion
  categories to the scripted teacher's own skills (``teacher_phases.yaml`` beside each bag,
  :mod:`lfd_data.phases`; scoring only, learning never reads them), with one one-to-one
  matching of categories to skills for all demonstrations jointly
  (:func:`lfd_segmentation.metrics.matched_hamming`, as the thesis scores its synthetic data);
- for a model, **how each segment's coordinate frame was decided** (thesis Ch. 4.4.3,
  ``frames.json``): by a cluster larger than those of the other candidate frames, by a tie-break
  between equally large clusters (``lfd_frames`` rules), or ``none`` (in no cluster).

The bags are found from the model's ``model.json`` (each demonstration's source bag), or given
with ``--bags`` (bag folders or folders of bag folders, matched by demonstration id). A
demonstration whose bag has no teacher phases is left out of the Hamming distance (and said so).
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys

import numpy as np

from lfd_data import ARM_NAMES, DataError, Segmentation


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("target", metavar="TARGET", help="model directory or segmentation JSON")
    p.add_argument("--bags", nargs="+", default=[], metavar="BAG",
                   help="the demonstrations' bags (bag folders or folders of them); default: the model's source bags")
    p.add_argument("--json", metavar="FILE", help="also write the scores as JSON")


def _root() -> pathlib.Path:
    return pathlib.Path(os.environ.get("LFD_ROOT") or pathlib.Path(__file__).resolve().parents[2])


def _bag_folders(paths) -> dict[str, pathlib.Path]:
    """demo id (folder name) -> bag folder, for bag folders and folders of bag folders."""
    out: dict[str, pathlib.Path] = {}
    for p in map(pathlib.Path, paths):
        if not p.is_dir():
            raise DataError(f"{p} is not a folder")
        if (p / "metadata.yaml").is_file():
            out[p.name] = p
        else:
            for q in sorted(p.iterdir()):
                if q.is_dir() and (q / "metadata.yaml").is_file():
                    out[q.name] = q
    return out


def load_target(target) -> tuple[Segmentation, pathlib.Path | None]:
    """(segmentation, model dir or None) of a model directory or a segmentation JSON."""
    p = pathlib.Path(target)
    if p.is_dir():
        if not (p / "segmentation.json").is_file():
            raise DataError(f"{p} holds no segmentation.json (not a model directory)")
        return Segmentation.load(str(p / "segmentation.json")), p
    if not p.is_file():
        raise DataError(f"{p} does not exist")
    return Segmentation.load(str(p)), None


def source_bags(model_dir: pathlib.Path) -> dict[str, pathlib.Path]:
    """demo id -> its source bag folder, from ``model.json`` (relative paths tried from the
    current folder, the model's parent and the repository root)."""
    try:
        manifest = json.loads((model_dir / "model.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DataError(f"cannot read {model_dir / 'model.json'}: {exc}") from exc
    out = {}
    for d in manifest.get("demonstrations", []):
        src = pathlib.Path(d.get("source_bag") or "")
        for base in (pathlib.Path.cwd(), model_dir.parent, _root()):
            cand = src if src.is_absolute() else base / src
            if str(src) and (cand / "metadata.yaml").is_file():
                out[d["demo_id"]] = cand
                break
    return out


def score_segmentation(seg: Segmentation, bags_by_id: dict[str, pathlib.Path]) -> dict:
    """Sharing and Hamming-to-teacher scores of ``seg`` (see the module docstring)."""
    from lfd_data.bags import read_demonstration
    from lfd_data.phases import load_phases
    from lfd_segmentation.metrics import matched_hamming, sharing

    share = sharing([d.labels for d in seg.demos], demo_ids=[d.demo_id for d in seg.demos])   # (two arms: per demonstration)
    truth, est, scored, missing = [], [], [], []
    for i, d in enumerate(seg.demos):
        bag = bags_by_id.get(d.demo_id)
        ph = load_phases(bag) if bag is not None else None
        if ph is None or ph.arm != d.arm:
            if ph is None and d.demo_id not in missing:
                missing.append(d.demo_id)
            continue
        demo = read_demonstration(bag)
        if demo.num_steps != len(d.labels):
            raise DataError(f"{bag} has {demo.num_steps} steps but the segmentation of {d.demo_id!r} {len(d.labels)}")
        truth.append(ph.labels(demo.times))
        est.append(d.labels)
        scored.append(i)
    ham = matched_hamming(truth, est) if truth else None
    per_demo = []
    for i, d in enumerate(seg.demos):
        entry = {"demo_id": d.demo_id, "arm": ARM_NAMES[d.arm], "steps": int(len(d.labels)),
                 "segments": len(d.segments), **{k: _plain(v) for k, v in share["per_demo"][i].items()}}
        if i in scored:
            entry["hamming_to_teacher"] = ham["per_demo"][scored.index(i)]
            entry["teacher_skills"] = sorted(set(truth[scored.index(i)].tolist()))
        per_demo.append(entry)
    out = {"demonstrations": len({d.demo_id for d in seg.demos}), "label_sequences": len(seg.demos),
           "num_motion_categories": share["num_categories"],
           "shared_fraction": share["shared_fraction"], "shared_needs_other_demos": share["need"],
           "single_demo_categories": _plain(share["single_demo_categories"]), "per_demo": per_demo,
           "hamming_to_teacher": None if ham is None else ham["distance"],
           "hamming_demos": [seg.demos[i].demo_id for i in scored], "demos_without_teacher_phases": missing}
    if ham is not None:
        out["category_to_skill"] = {str(k): v for k, v in sorted(ham["mapping"].items())}
        out["teacher_skills"] = sorted(set(np.concatenate(truth).tolist()))
        t_all, e_all = np.concatenate(truth), np.concatenate(est)
        out["skill_categories"] = {   # per teacher skill: how many of its steps each category has
            sk: {str(c): int(n) for c, n in zip(*np.unique(e_all[t_all == sk], return_counts=True))}
            for sk in out["teacher_skills"]}
    return out


def frame_decision_kind(decision: dict) -> str:
    """``"cluster"`` (a cluster larger than the other frames'), ``"tie"`` (a tie-break) or ``"none"``
    (:attr:`lfd_frames.detection.FrameDecision.decided_by` of a decision in ``frames.json``)."""
    from lfd_frames.detection import decided_by

    return decided_by(bool(decision.get("tie")), decision.get("coordinate_frame", ""), decision.get("cluster_sizes"))


def frame_scores(model_dir: pathlib.Path, seg: Segmentation) -> tuple[dict, dict]:
    """(summary over all segments, exemplar key -> decision) from the model's ``frames.json``."""
    from lfd_executive.task_model import exemplar_key

    try:
        decisions = json.loads((model_dir / "frames.json").read_text()).get("decisions", [])
    except (OSError, json.JSONDecodeError) as exc:
        raise DataError(f"cannot read {model_dir / 'frames.json'}: {exc}") from exc
    by_key = {}
    for d in decisions:
        for dl in seg.demos:
            if dl.demo_id == d["demo_id"] and int(dl.arm) == int(d["arm"]) and d["segment_index"] < len(dl.segments):
                by_key[exemplar_key(dl.segments[d["segment_index"]])] = d
    kinds = [frame_decision_kind(d) for d in decisions]
    n = max(1, len(kinds))
    summary = {"segments": len(kinds), **{k: kinds.count(k) for k in ("cluster", "tie", "none")},
               "fraction_from_cluster": kinds.count("cluster") / n}
    return summary, by_key


def replayed_frames(trials: list[dict], by_key: dict) -> dict:
    """For every replayed primitive of ``trials`` (lfd demo), how its exemplar's frame was decided;
    adds ``frame_decided_by`` to each primitive and returns the counts."""
    counts = {"cluster": 0, "tie": 0, "none": 0, "unknown": 0}
    for t in trials:
        for p in t.get("primitives", []):
            d = by_key.get(p.get("exemplar"))
            kind = frame_decision_kind(d) if d is not None else "unknown"
            p["frame_decided_by"] = kind
            counts[kind] += 1
    total = sum(counts.values())
    counts["fraction_from_cluster"] = counts["cluster"] / total if total else None
    return counts


def evaluate(target, bags=()) -> dict:
    """All scores of a model directory or segmentation JSON (see the module docstring)."""
    seg, model_dir = load_target(target)
    found = source_bags(model_dir) if model_dir is not None else {}
    found.update(_bag_folders(bags))
    scores = score_segmentation(seg, found)
    if model_dir is not None and (model_dir / "frames.json").is_file():
        scores["frames"], _ = frame_scores(model_dir, seg)
    return scores


def _plain(v):
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def format_scores(s: dict) -> list[str]:
    arms = (f" ({s['label_sequences']} arm sequences)" if s.get("label_sequences", s["demonstrations"]) != s["demonstrations"]
            else "")
    lines = [f"{s['demonstrations']} demonstrations{arms}, {s['num_motion_categories']} motion categories "
             f"({len(s['single_demo_categories'])} used by one demonstration only); time steps in categories shared by "
             f">= {s['shared_needs_other_demos']} other demonstrations: {s['shared_fraction']:.2f}"]
    if s["hamming_to_teacher"] is not None:
        lines.append(f"Hamming distance to the teacher's phases ({len(s['hamming_demos'])} demonstrations, skills "
                     f"{', '.join(s['teacher_skills'])}; one matching for all): {s['hamming_to_teacher']:.3f}; "
                     "categories -> skills " + ", ".join(f"{k}->{v}" for k, v in s["category_to_skill"].items()))
    if s.get("skill_categories"):
        lines.append("steps of each teacher skill by category: " + "; ".join(
            f"{sk} " + " ".join(f"{c}:{n}" for c, n in sorted(cs.items(), key=lambda kv: -kv[1]))
            for sk, cs in s["skill_categories"].items()))
    if s["demos_without_teacher_phases"]:
        lines.append(f"no teacher phases for {', '.join(s['demos_without_teacher_phases'])} (not in the Hamming distance)")
    for d in s["per_demo"]:
        ham = f", Hamming {d['hamming_to_teacher']:.3f}" if "hamming_to_teacher" in d else ""
        lines.append(f"  {d['demo_id']} ({d['arm']}): {d['segments']} segments, categories {d['categories']}; shares "
                     f"{d['shares']}, own {d['own']}; shared {d['shared_fraction']:.2f}{ham}")
    if "frames" in s:
        f = s["frames"]
        lines.append(f"coordinate frames of {f['segments']} segments: {f['cluster']} by a larger cluster, {f['tie']} by a "
                     f"tie-break, {f['none']} none ({f['fraction_from_cluster']:.2f} from clusters)")
    return lines


def run(args: argparse.Namespace) -> int:
    try:
        scores = evaluate(args.target, args.bags)
    except DataError as exc:
        print(f"lfd score: {exc}", file=sys.stderr)
        return 2
    print("\n".join(format_scores(scores)))
    if args.json:
        from lfd_data.atomic import write_json

        try:
            write_json(args.json, scores, indent=1)   # atomic (lfd_data.atomic)
        except DataError as exc:
            print(f"lfd score: {exc}", file=sys.stderr)
            return 2
    return 0


def demo_scores(model_dir, trials: list[dict]) -> tuple[dict, list[str]]:
    """The scores for ``lfd demo``'s report: (JSON part, markdown lines). Marks every replayed
    primitive of ``trials`` with ``frame_decided_by`` (cluster / tie / none)."""
    model_dir = pathlib.Path(model_dir)
    lines = ["## Segmentation and frames against the thesis (Fig. 4.4, Ch. 4.4.3)", ""]
    try:
        seg, _ = load_target(model_dir)
        scores = score_segmentation(seg, source_bags(model_dir))
        frames, by_key = frame_scores(model_dir, seg)
    except DataError as exc:
        return {"error": str(exc)}, lines + [f"scores not available: {exc}", ""]
    scores["frames"] = frames
    scores["replayed_frames"] = replayed_frames(trials, by_key)
    ham = scores["hamming_to_teacher"]
    lines += [f"- sharing: **{scores['shared_fraction']:.2f}** of the time steps are in motion categories used by at least "
              f"{scores['shared_needs_other_demos']} of the other demonstrations ({scores['num_motion_categories']} categories, "
              f"{len(scores['single_demo_categories'])} used by one demonstration only)",
              "- Hamming distance to the teacher's phases (one matching of categories to skills for all demonstrations): "
              + (f"**{ham:.3f}**; " + ", ".join(f"{k} -> {v}" for k, v in scores["category_to_skill"].items())
                 if ham is not None else "not available (no teacher_phases.yaml beside the bags)")]
    rf = scores["replayed_frames"]
    if rf["fraction_from_cluster"] is not None:
        lines.append(f"- frames of the replayed primitives: {rf['cluster']} from a cluster larger than the others', {rf['tie']} "
                     f"from a tie-break, {rf['none']} none, {rf['unknown']} unknown (**{rf['fraction_from_cluster']:.2f}** "
                     f"from clusters); of all {frames['segments']} segments: {frames['fraction_from_cluster']:.2f}")
    lines += ["", "| demonstration | segments | categories | shares (with >= "
              f"{scores['shared_needs_other_demos']} others) | its own | shared steps | Hamming to teacher |", "|---|---|---|---|---|---|---|"]
    for d in scores["per_demo"]:
        h = f"{d['hamming_to_teacher']:.3f}" if "hamming_to_teacher" in d else "-"
        lines.append(f"| {d['demo_id']} | {d['segments']} | {d['categories']} | {d['shares']} | {d['own']} | "
                     f"{d['shared_fraction']:.2f} | {h} |")
    return scores, lines + [""]
