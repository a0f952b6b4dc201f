"""Thesis Exp. 2 (Ch. 4.5.2) on the robot's data: learning a task from one new demonstration and a
skill library.

"We simulate a previously existing library of skills by providing the robot with a pre-segmented
demonstration of the previous experiment. We then give it a single demonstration of the task to
see if it can segment it using the 'library' of skills. The BP-AR-HMM correctly recognized each
of the skills in the task as being a skill from the pre-existing library." Here:

1. the library: one demonstration with its segmentation from an earlier run (``lfd learn`` /
   ``lfd demo`` / ``lfd segment`` of the previous experiment), each of its motion categories a
   frozen VAR mode fitted to the steps it labels
   (:meth:`lfd_segmentation.library.SkillLibrary.from_labelled`);
2. the new demonstration (another configuration) segmented with that library
   (the library's modes enter the beta process as features owned by the library's sequence;
   new categories can still be born): recognition = the fraction of its steps, and of its
   segments, in library categories;
3. the task model from the library's demonstration and the new one, with their segmentations
   (the library's skills are the library's exemplars): coordinate frames (clustered across the
   two configurations), DMPs, FSA (:func:`lfd_executive.learning.model_from_segmentation`).

``lfd demo --library SEG_OR_MODEL --library-demo ID --bags NEW_BAG`` runs it and replays the model
in the novel configurations.
"""
from __future__ import annotations

import numpy as np

from lfd_data import DataError, Demonstration, Segmentation


def library_segmentation(source, demo_id: str | None) -> tuple[Segmentation, str]:
    """The pre-segmentation of one demonstration from a segmentation JSON or a model directory."""
    from lfd_executive.evaluation import load_target

    seg, _ = load_target(source)
    ids = [d.demo_id for d in seg.demos]
    demo_id = demo_id or ids[0]
    if demo_id not in ids:
        raise DataError(f"{source} has no segmentation of demonstration {demo_id!r}; it has {sorted(set(ids))}")
    entries = [d for d in seg.demos if d.demo_id == demo_id]
    cats = {int(x) for d in entries for x in np.unique(d.labels) if x >= 0}
    return Segmentation(entries, len(cats), 0.0, seg.seed), demo_id


def learn_with_library(library_demo: Demonstration, pre_segmentation: Segmentation, new_demos: list[Demonstration],
                       seg_config, learning_config=None, progress=None) -> tuple:
    """(task model, recognition report) of steps 1-3 of the module docstring."""
    from lfd_segmentation import segment_demonstrations
    from lfd_segmentation.library import SkillLibrary

    from lfd_executive.learning import LearningConfig, model_from_segmentation

    if not new_demos:
        raise DataError("no new demonstration to segment with the library")
    clash = [d.demo_id for d in new_demos if d.demo_id == library_demo.demo_id]
    if clash:
        raise DataError(f"the new demonstration {clash[0]!r} is the library's own demonstration")
    library = SkillLibrary.from_labelled([library_demo], pre_segmentation, seg_config)
    lib_labels = set(library.labels())
    seg_new = segment_demonstrations(new_demos, seg_config, library=library, progress=progress)
    recognition = []
    for dl in seg_new.demos:
        lab = np.asarray(dl.labels)
        recognition.append({
            "demo_id": dl.demo_id, "segments": len(dl.segments),
            "segments_from_library": sum(int(s.label) in lib_labels for s in dl.segments),
            "steps_from_library": float(np.mean(np.isin(lab[lab >= 0], sorted(lib_labels)))) if np.any(lab >= 0) else 0.0,
            "labels": [int(s.label) for s in dl.segments],
            "new_categories": sorted({int(s.label) for s in dl.segments} - lib_labels)})
    combined = Segmentation(list(pre_segmentation.demos) + list(seg_new.demos),
                            len(lib_labels | {int(s.label) for dl in seg_new.demos for s in dl.segments}),
                            seg_new.log_likelihood, seg_new.seed, seg_new.best_chain, seg_new.chains, seg_new.model)
    config = learning_config or LearningConfig(seed=seg_config.seed)
    model = model_from_segmentation([library_demo] + list(new_demos), combined, config,
                                    task_name=library_demo.task_name)
    report = {"library_demo": library_demo.demo_id, "library_categories": sorted(lib_labels),
              "new_demos": recognition,
              "all_segments_recognised": all(r["segments_from_library"] == r["segments"] for r in recognition)}
    return model, report


def run_library_learning(args, out, settings: dict, shipped_bags) -> tuple:
    """``lfd demo --library``: steps 1-3 with the demo's settings; writes ``out/model`` and
    ``out/library.json``. Returns (model dir, one-line summary, recognition report)."""
    import pathlib

    from lfd_data.bags import load_demonstrations, read_demonstration
    from lfd_segmentation.config import SegmentationConfig
    from lfd_segmentation.library import SkillLibrary

    from lfd_executive.evaluation import _bag_folders, load_target, source_bags
    from lfd_executive.learning import LearningConfig, write_model

    if not args.bags:
        raise DataError("--library needs the new demonstration(s) to learn from: --bags BAG")
    pre, lib_id = library_segmentation(args.library, args.library_demo)
    _, model_dir = load_target(args.library)
    found = _bag_folders([shipped_bags])
    if model_dir is not None:
        found.update(source_bags(model_dir))
    if lib_id not in found:
        raise DataError(f"cannot find the bag of the library's demonstration {lib_id!r} (looked in the model's source "
                        f"bags and {shipped_bags})")
    library_demo = read_demonstration(found[lib_id])
    new_demos = load_demonstrations(args.bags)
    seg_config = SegmentationConfig(chains=args.chains, iterations=args.iterations, seed=args.seed, **settings)
    seg_config.check()
    print(f"skill library from {lib_id} as segmented in {args.library} ({len(set(pre.demos[0].labels.tolist()))} "
          f"categories); segmenting {', '.join(d.demo_id for d in new_demos)} with it "
          f"({args.chains} chains x {args.iterations} iterations, seed {args.seed}) ...", flush=True)
    model, report = learn_with_library(library_demo, pre, new_demos, seg_config,
                                       LearningConfig(chains=args.chains, iterations=args.iterations, seed=args.seed,
                                                      segmentation=dict(settings)))
    model_path = pathlib.Path(out) / "model"
    write_model(model, model_path, overwrite=True)
    SkillLibrary.from_labelled([library_demo], pre, seg_config).save(str(pathlib.Path(out) / "library.json"))
    rec = "; ".join(f"{r['demo_id']}: {r['segments_from_library']} / {r['segments']} segments "
                    f"({100 * r['steps_from_library']:.0f} % of the steps) in library categories"
                    + (f", new {r['new_categories']}" if r["new_categories"] else "") for r in report["new_demos"])
    message = (f"learned from {', '.join(d.demo_id for d in new_demos)} with the skill library of {lib_id} "
               f"(categories {report['library_categories']}): {rec}")
    return model_path, message, report


def report_lines(report: dict) -> list[str]:
    """The markdown section of ``lfd demo --library``'s report."""
    lines = ["## Skill library (thesis Exp. 2, Ch. 4.5.2)", "",
             f"- library: the motion categories {report['library_categories']} of the pre-segmented demonstration "
             f"{report['library_demo']}",
             f"- every segment of the new demonstration(s) recognised as a library skill: "
             f"**{'yes' if report['all_segments_recognised'] else 'no'}**", "",
             "| new demonstration | segments | in library categories | steps in library categories | segment labels | new categories |",
             "|---|---|---|---|---|---|"]
    for r in report["new_demos"]:
        lines.append(f"| {r['demo_id']} | {r['segments']} | {r['segments_from_library']} | {100 * r['steps_from_library']:.0f} % "
                     f"| {r['labels']} | {r['new_categories'] or '-'} |")
    return lines + [""]
