"""FSA files (versioned JSON), diagrams (DOT, PNG/SVG) and the ``lfd fsa`` command line."""
import argparse
import json

import numpy as np
import pytest

from lfd_data.bags import write_demonstration_bag
from lfd_data.model import DataError
from lfd_fsa import END, START, Fsa, build_fsa, semantic_split
from lfd_fsa import cli
from lfd_fsa.diagram import layered_layout, render_fsa
from lfd_fsa.synthetic import synthetic_task

MAIN = ["L1/leg/10", "L2/leg/8", "L3/leg/6", "L4/torso/9", "L2/table/8", "L3/table/6", "R5/table/12"]
SPECS = [MAIN, MAIN, ["L6/torso/7"] + MAIN, MAIN, ["L6/torso/8"] + MAIN]


@pytest.fixture(scope="module")
def fsas():
    demos, seg = synthetic_task(SPECS, noise=0.002, seed=5)
    basic = build_fsa(demos, seg)
    return demos, seg, basic, semantic_split(basic)


def test_save_load_round_trip(tmp_path, fsas):
    _, _, basic, split = fsas
    for fsa in (basic, split):
        path = tmp_path / "fsa.json"
        fsa.save(path)
        data = json.loads(path.read_text())
        assert data["format"] == "lfd.fsa" and data["version"] == 1
        back = Fsa.load(path)
        assert back.to_json() == fsa.to_json()
        assert back.node_names == fsa.node_names and back.edges() == fsa.edges()
        assert back.splits == fsa.splits and back.is_split == fsa.is_split
        for a, b in zip(back.exemplars, fsa.exemplars):
            assert a.segment == b.segment and (a.previous_node, a.next_node) == (b.previous_node, b.next_node)
            assert np.array_equal(a.first_observation.feature_vector(), b.first_observation.feature_vector())
            assert np.array_equal(a.final_observation.object_poses, b.final_observation.object_poses)
    # the split file also gives back its FSA-basic
    assert Fsa.load(tmp_path / "fsa.json").unsplit().to_json() == basic.to_json()


def test_load_errors_name_the_file(tmp_path, fsas):
    with pytest.raises(DataError, match="cannot read FSA file .*missing.json"):
        Fsa.load(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(DataError, match="bad.json is not valid JSON"):
        Fsa.load(bad)
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"format": "lfd.segmentation", "version": 1}))
    with pytest.raises(DataError, match="not an lfd FSA file"):
        Fsa.load(other)
    newer = json.loads(fsas[3].to_json())
    newer["version"] = 99
    (tmp_path / "newer.json").write_text(json.dumps(newer))
    with pytest.raises(DataError, match="version 99"):
        Fsa.load(tmp_path / "newer.json")
    broken = json.loads(fsas[3].to_json())
    broken["nodes"][1]["exemplars"] = [10_000]
    (tmp_path / "broken.json").write_text(json.dumps(broken))
    with pytest.raises(DataError, match="broken.json"):
        Fsa.load(tmp_path / "broken.json")


def test_dot_labels_arm_category_and_split_tags(fsas):
    _, _, basic, split = fsas
    dot = split.to_dot()
    assert dot.startswith("digraph") and dot.rstrip().endswith("}")
    assert '"L2-A" [label="L2-A\\nleft arm, category 2\\n5 ex. | leg"' in dot
    assert '"L3-B" -> "R5" [label="5"];' in dot
    assert '"START" -> "L6" [label="2"];' in dot
    assert "after semantic splitting" in dot and "before semantic splitting" in basic.to_dot()
    assert dot.count(" -> ") == len(split.edges())


def test_layout_layers(fsas):
    _, _, basic, split = fsas
    pos, routes, reversed_edges = layered_layout(split)
    assert pos[START][1] == 0 and pos[END][1] == max(p[1] for p in pos.values())
    chain = ["L1", "L2-A", "L3-A", "L4", "L2-B", "L3-B", "R5"]
    assert [pos[n][1] for n in chain] == sorted(pos[n][1] for n in chain)
    assert reversed_edges == set()
    _, routes_b, reversed_b = layered_layout(basic)
    assert reversed_b == {("L4", "L2")}           # the loop L2 -> L3 -> L4 -> L2 is drawn upwards
    assert len(routes_b[(START, "L1")]) == 3      # a long edge is routed through a virtual point


@pytest.mark.parametrize("suffix,magic", [(".png", b"\x89PNG"), (".svg", b"<?xml")])
def test_render_without_graphviz(tmp_path, fsas, suffix, magic):
    path = tmp_path / f"fsa{suffix}"
    how = render_fsa(fsas[3], path, use_graphviz=False)
    assert how == "matplotlib"
    assert path.read_bytes()[:5].startswith(magic) and path.stat().st_size > 5000
    assert (tmp_path / "fsa.dot").read_text() == fsas[3].to_dot()
    if suffix == ".svg":
        text = path.read_text()
        assert "L2-A" in text or "L2-A" in text.replace("&#45;", "-")
    with pytest.raises(DataError, match="png or .svg"):
        fsas[3].render(tmp_path / "fsa.jpg")


def test_cli_builds_both_fsas_and_pictures(tmp_path, fsas, capsys):
    demos, seg, basic, split = fsas
    bags = []
    for d in demos:
        bags.append(str(write_demonstration_bag(tmp_path / "bags" / d.demo_id, d)))
    seg_path = tmp_path / "seg_frames.json"
    seg.save(str(seg_path))
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    out = tmp_path / "out"
    rc = cli.run(parser.parse_args([str(tmp_path / "bags"), "-s", str(seg_path), "-o", str(out), "--format", "svg"]))
    assert rc == 0
    printed = capsys.readouterr().out
    assert "split L2 -> L2-A ['L1'] | L2-B ['L4'] by frame" in printed
    for name in ("fsa_basic.json", "fsa.json", "fsa_basic.dot", "fsa.dot", "fsa_basic.svg", "fsa.svg"):
        assert (out / name).is_file(), name
    assert Fsa.load(out / "fsa.json").edges() == split.edges()
    assert Fsa.load(out / "fsa_basic.json").edges() == basic.edges()
    # existing FSA files: refused before any work unless --overwrite, nothing changed
    before = {f.name: f.read_bytes() for f in out.iterdir()}
    rc = cli.run(parser.parse_args([bags[0], "-s", str(seg_path), "-o", str(out), "--format", "svg"]))
    assert rc == 1
    assert "exists already (use --overwrite" in capsys.readouterr().err
    assert {f.name: f.read_bytes() for f in out.iterdir()} == before
    # a segmentation that does not match the bags: clear error, exit code 1
    rc = cli.run(parser.parse_args([bags[0], "-s", str(seg_path), "-o", str(out), "--overwrite"]))
    assert rc == 1
    assert "demo_01" in capsys.readouterr().err
    assert {f.name: f.read_bytes() for f in out.iterdir()} == before


def test_layout_with_self_loops_and_two_way_transitions(tmp_path):
    specs = [["L1/leg/5", "L1/leg/6", "R2/table/5", "L3/torso/5", "R2/table/5"],
             ["L1/leg/5", "R2/table/5", "L1/leg/5", "L3/torso/7", "R4/none/5"],
             ["L3/torso/5", "R2/torso/4", "R4/none/5"]]
    demos, seg = synthetic_task(specs, seed=2)
    basic = build_fsa(demos, seg)
    edges = basic.edges()
    assert ("L1", "L1") in edges and ("L1", "R2") in edges and ("R2", "L1") in edges
    pos, routes, reversed_edges = layered_layout(basic)
    assert set(routes) == {e for e in edges if e[0] != e[1]}
    for (a, b), pts in routes.items():
        assert pts[0] == pos[a] and pts[-1] == pos[b]
    assert render_fsa(basic, tmp_path / "loops.png", use_graphviz=False) == "matplotlib"
