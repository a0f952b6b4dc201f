"""`lfd score` (lfd_executive.evaluation) on segmentations of the shipped bags whose answers are known:
the teacher's own phases as a segmentation, the same with every demonstration in categories of
its own, and how the coordinate frames of a model were decided."""
import json
import pathlib

import numpy as np
import pytest

from lfd_data import DemoLabels, Segmentation, segments_from_labels
from lfd_data.bags import read_demonstration
from lfd_data.phases import load_phases

from lfd_executive import evaluation

BAGS = pathlib.Path(__file__).resolve().parents[2] / "bags" / "pick_and_place"


def _teacher_segmentation(own_categories: bool = False) -> tuple[Segmentation, list]:
    demos, entries, skills = [], [], {}
    for i, bag in enumerate(sorted(p for p in BAGS.iterdir() if p.is_dir())):
        demo = read_demonstration(bag)
        names = load_phases(bag).labels(demo.times)
        lab = np.array([skills.setdefault(n, len(skills)) for n in names]) + (100 * i if own_categories else 0)
        entries.append(DemoLabels(demo.demo_id, 0, lab, segments_from_labels(lab, demo.demo_id, 0)))
        demos.append(demo)
    return Segmentation(entries, len({x for e in entries for x in e.labels.tolist()}), 0.0, 0), demos


def test_the_teachers_own_phases_score_perfectly(tmp_path, capsys):
    seg, _ = _teacher_segmentation()
    seg.save(str(tmp_path / "seg.json"))
    s = evaluation.evaluate(tmp_path / "seg.json", [BAGS])
    assert s["hamming_to_teacher"] == 0.0 and s["shared_fraction"] == 1.0
    assert s["teacher_skills"] == ["grasp_lift", "place", "reach_red", "rest", "return_home"]
    assert s["hamming_demos"] == ["pp_01", "pp_02", "pp_03", "pp_04", "pp_05"]
    assert all(d["own"] == [] and d["hamming_to_teacher"] == 0.0 for d in s["per_demo"])
    assert {sk: len(c) for sk, c in s["skill_categories"].items()} == {sk: 1 for sk in s["teacher_skills"]}
    # the command prints it and writes the JSON
    args = evaluation.argparse.Namespace(target=str(tmp_path / "seg.json"), bags=[str(BAGS)], json=str(tmp_path / "s.json"))
    assert evaluation.run(args) == 0
    out = capsys.readouterr().out
    assert "shared by >= 2 other demonstrations: 1.00" in out and "Hamming distance to the teacher's phases" in out
    assert json.loads((tmp_path / "s.json").read_text())["hamming_to_teacher"] == 0.0


def test_per_demonstration_categories_share_nothing_and_match_one_demonstration_only(tmp_path):
    seg, demos = _teacher_segmentation(own_categories=True)
    seg.save(str(tmp_path / "seg.json"))
    s = evaluation.evaluate(tmp_path / "seg.json", [BAGS])
    assert s["shared_fraction"] == 0.0 and len(s["single_demo_categories"]) == 25
    # 5 skills can be matched to 5 categories only: at best the longest demonstration's steps are right
    n = np.array([d.num_steps for d in demos])
    assert s["hamming_to_teacher"] == pytest.approx(1 - n.max() / n.sum(), abs=0.02)
    assert s["hamming_to_teacher"] > 0.7


def test_model_frames_decided_by_clusters_and_ties(tmp_path):
    """A model directory: bags found from model.json; the teacher segmentation's frames (thesis
    4.4.3) are decided by clusters across configurations; a segmentation of the two identical
    configurations only (pp_01, pp_05) by tie-breaks between equally large clusters."""
    from lfd_frames import detect_frames

    seg, demos = _teacher_segmentation()
    for name, keep in (("all", None), ("same_configuration", ["pp_01", "pp_05"])):
        s0 = seg if keep is None else Segmentation([d for d in seg.demos if d.demo_id in keep], seg.num_motion_categories, 0.0, 0)
        ds = demos if keep is None else [d for d in demos if d.demo_id in keep]
        out, decisions = detect_frames(ds, s0)
        model = tmp_path / name
        model.mkdir()
        out.save(str(model / "segmentation.json"))
        (model / "frames.json").write_text(json.dumps({"decisions": [evaluation_dict(d) for d in decisions]}))
        (model / "model.json").write_text(json.dumps({"demonstrations": [
            {"demo_id": d.demo_id, "source_bag": str(BAGS / d.demo_id)} for d in ds]}))
        s = evaluation.evaluate(model)
        f = s["frames"]
        kinds = [d.decided_by for d in decisions]     # lfd_frames' own account, as frames.json gives it back
        assert [kinds.count(k) for k in ("cluster", "tie", "none")] == [f["cluster"], f["tie"], f["none"]]
        assert f["cluster"] + f["tie"] + f["none"] == f["segments"] == sum(len(d.segments) for d in out.demos)
        if keep is None:
            assert s["hamming_to_teacher"] == 0.0 and f["fraction_from_cluster"] >= 0.9
        else:
            assert f["tie"] >= 4 and f["fraction_from_cluster"] < 0.6
        _, by_key = evaluation.frame_scores(model, out)
        trials = [{"primitives": [{"exemplar": k} for k in list(by_key)[:3]] + [{"exemplar": "nope"}]}]
        counts = evaluation.replayed_frames(trials, by_key)
        assert counts["unknown"] == 1 and sum(counts[k] for k in ("cluster", "tie", "none")) == 3
        assert all("frame_decided_by" in p for p in trials[0]["primitives"])
        scores, lines = evaluation.demo_scores(model, trials)      # lfd demo's report section
        assert scores["replayed_frames"]["unknown"] == 1 and scores["shared_fraction"] == 1.0
        assert any("Hamming distance to the teacher's phases" in x and "0.000" in x for x in lines)
        assert sum(x.startswith("| pp_0") for x in lines) == len(ds)


def evaluation_dict(decision) -> dict:
    import dataclasses

    return dataclasses.asdict(decision)
