"""Semantic splitting (thesis Ch. 5.3.2) on synthetic segment sequences with known answers."""
import pytest
from scipy import stats

from lfd_fsa import END, START, build_fsa, semantic_split
from lfd_fsa.splitting import bipartitions, ks_length_test, num_bipartitions
from lfd_fsa.synthetic import synthetic_task


def split_of(specs, **kw):
    demos, seg = synthetic_task(specs, seed=kw.pop("seed", 0))
    basic = build_fsa(demos, seg)
    return basic, semantic_split(basic, **kw)


def test_bipartitions_each_once_in_order():
    parts = list(bipartitions(["a", "b", "c", "d"]))
    assert len(parts) == num_bipartitions(4) == 7
    assert parts[:4] == [(("a",), ("b", "c", "d")), (("b",), ("a", "c", "d")), (("c",), ("a", "b", "d")),
                         (("d",), ("a", "b", "c"))]
    assert parts[4:] == [(("a", "b"), ("c", "d")), (("a", "c"), ("b", "d")), (("a", "d"), ("b", "c"))]
    keys = {frozenset([frozenset(p), frozenset(q)]) for p, q in parts}
    assert len(keys) == 7
    assert len(list(bipartitions(list("abcdefg")))) == 63
    assert len(list(bipartitions(list("abcdefg"), limit=10))) == 10


def test_ks_direction_and_small_samples():
    z, p = ks_length_test([10, 11, 10, 12, 11], [30, 31, 29, 30, 32])
    assert p < 0.05 and z == pytest.approx(1.0 * (25 / 10) ** 0.5)
    assert p == pytest.approx(stats.ks_2samp([10, 11, 10, 12, 11], [30, 31, 29, 30, 32]).pvalue)
    assert ks_length_test([10, 11, 12, 10, 11], [11, 10, 12, 11, 10])[1] > 0.5
    assert ks_length_test([5], [50])[1] == 1.0            # one exemplar a side is no evidence


def test_frame_criterion_splits_a_category_used_in_two_phases():
    # L2 is used after L1 in the leg's frame and after L3 in the table's frame.
    specs = [["L1/leg/8", "L2/leg/6", "L3/torso/7", "L2/table/6", "R4/table/9"]] * 3
    basic, split = split_of(specs)
    assert basic.parents("L2") == ["L1", "L3"]
    assert [(s.node, s.node_a, s.node_b, s.criterion, s.parents_in, s.parents_out) for s in split.splits] == [
        ("L2", "L2-A", "L2-B", "frame", ("L1",), ("L3",))]
    assert list(split.edges()) == [(START, "L1"), ("L1", "L2-A"), ("L2-A", "L3"), ("L2-B", "R4"),
                                   ("L3", "L2-B"), ("R4", END)]
    assert split.coordinate_frames("L2-A") == ["leg"] and split.coordinate_frames("L2-B") == ["table"]
    # neighbours' exemplars see the new names
    assert {e.next_node for e in split.exemplars_of("L1")} == {"L2-A"}
    assert {e.previous_node for e in split.exemplars_of("R4")} == {"L2-B"}
    assert basic.node_names == [START, "L1", "L2", "L3", "R4", END]      # the input is unchanged


def test_successor_criterion():
    # L2 in the same frame at both phases, but after L1 it leads to L3, after L4 to R5.
    specs = [["L1/leg/8", "L2/torso/6", "L3/leg/7", "L4/leg/5", "L2/torso/6", "R5/table/9"]] * 2
    basic, split = split_of(specs)
    assert [(s.node, s.criterion, s.parents_in, s.parents_out) for s in split.splits] == [
        ("L2", "successor", ("L1",), ("L4",))]
    assert split.successors("L2-A") == ["L3"] and split.successors("L2-B") == ["R5"]


def _lengths_demo(first_len, second_len):
    return ["L1/torso/6", f"L2/torso/{first_len}", "L3/torso/6", f"L2/torso/{second_len}", "L3/torso/6", "R4/torso/5"]


def test_length_criterion_splits_clearly_different_lengths():
    # L2 after L1 lasts ~10 steps, after L3 ~25; same frame and same successor (L3).
    specs = [_lengths_demo(a, b) for a, b in [(10, 25), (11, 24), (9, 26), (10, 27), (12, 25)]]
    basic, split = split_of(specs)
    assert basic.successors("L2") == ["L3"]
    s = split.splits[0]
    assert (s.node, s.criterion, s.parents_in, s.parents_out) == ("L2", "length", ("L1",), ("L3",))
    assert s.p_value < 0.05 and s.ks_statistic == pytest.approx(1.0 * (25 / 10) ** 0.5)
    # After the split the L3 node's exemplars come from L2-A and L2-B, whose successors (L2-B vs R4) differ.
    assert [x.criterion for x in split.splits[1:]] == ["successor"]
    assert list(split.edges()) == [(START, "L1"), ("L1", "L2-A"), ("L2-A", "L3-A"), ("L2-B", "L3-B"),
                                   ("L3-A", "L2-B"), ("L3-B", "R4"), ("R4", END)]


def test_similar_lengths_do_not_split():
    specs = [_lengths_demo(a, b) for a, b in [(10, 11), (12, 10), (11, 12), (10, 10), (12, 11)]]
    basic, split = split_of(specs)
    # L2's parents L1 and L3 give the same frame, successor and (statistically) length: no split of L2.
    assert "L2" in split.nodes and not any(s.node == "L2" for s in split.splits)
    # ...but L3 (parents L2 only) stays whole too, and so the FSA keeps its loop.
    assert split.node_names == basic.node_names and split.splits == []


def test_alpha_is_honoured():
    specs = [_lengths_demo(a, b) for a, b in [(10, 14), (11, 15), (10, 13), (12, 14)]]
    demos, seg = synthetic_task(specs)
    basic = build_fsa(demos, seg)
    p = ks_length_test([10, 11, 10, 12], [14, 15, 13, 14])[1]
    assert 0.01 < p < 0.05
    assert semantic_split(basic, alpha=0.05).splits[0].criterion == "length"
    assert semantic_split(basic, alpha=0.01).splits == []


def test_node_whose_parents_give_no_evidence_stays_whole():
    # L3 has two parents (L1, L2), same frame, same successor, similar lengths.
    specs = [["L1/leg/6", "L3/table/8", "R4/torso/5"], ["L2/leg/6", "L3/table/9", "R4/torso/5"],
             ["L1/leg/6", "L3/table/9", "R4/torso/5"], ["L2/leg/6", "L3/table/8", "R4/torso/5"]]
    basic, split = split_of(specs)
    assert basic.parents("L3") == ["L1", "L2"]
    assert split.splits == [] and split.node_names == basic.node_names
    assert split.is_split and split.edges() == basic.edges()


def test_figure_5_3_structure_branching_start_then_linear_flow():
    """Like thesis Fig. 5.3/5.4: a branch near START (some demonstrations begin with an extra
    motion), then one motion category pair (L2, L3) used in two task phases and frames.

    Before: START->{L1, L6}, L6->L1, L1->L2->L3->{L4, R5}, L4->L2, R5->END.
    After: L2 splits by frame (parents L1 | L4); that gives L3 the parents L2-A | L2-B whose frames
    differ, so L3 splits too; L1 (parents START | L6, same frame, successor, lengths) stays whole.
    """
    main = ["L1/leg/10", "L2/leg/8", "L3/leg/6", "L4/torso/9", "L2/table/8", "L3/table/6", "R5/table/12"]
    specs = [main, main, main, ["L6/torso/7"] + main, ["L6/torso/8"] + main]
    basic, split = split_of(specs)
    assert list(basic.edges()) == [(START, "L1"), (START, "L6"), ("L1", "L2"), ("L2", "L3"), ("L3", "L4"),
                                   ("L3", "R5"), ("L4", "L2"), ("L6", "L1"), ("R5", END)]
    assert split.edges() == {(START, "L1"): 3, (START, "L6"): 2, ("L1", "L2-A"): 5, ("L2-A", "L3-A"): 5,
                             ("L2-B", "L3-B"): 5, ("L3-A", "L4"): 5, ("L3-B", "R5"): 5, ("L4", "L2-B"): 5,
                             ("L6", "L1"): 2, ("R5", END): 5}
    assert [(s.node, s.node_a, s.node_b, s.criterion, s.parents_in, s.parents_out) for s in split.splits] == [
        ("L2", "L2-A", "L2-B", "frame", ("L1",), ("L4",)),
        ("L3", "L3-A", "L3-B", "frame", ("L2-A",), ("L2-B",))]
    assert split.node_names == [START, "L1", "L2-A", "L2-B", "L3-A", "L3-B", "L4", "L6", "R5", END]
    # Only START branches after splitting; every other node has one successor.
    assert [n for n in split.node_names if len(split.successors(n)) > 1] == [START]
    assert [n for n in basic.node_names if len(basic.successors(n)) > 1] == [START, "L3"]


def test_repeated_splits_chain_tags():
    # L2 appears in three phases: frames leg, table, leg-again-after-L5 with different successor.
    specs = [["L1/leg/6", "L2/leg/6", "L3/torso/6", "L2/table/6", "L4/torso/6", "L2/table/6", "R5/torso/6"]] * 2
    basic, split = split_of(specs)
    # first split: parents L1 | {L3, L4} by frame; then L2-B (parents L3 | L4) by successor (L4 vs R5)
    assert [(s.node, s.criterion, s.parents_in, s.parents_out) for s in split.splits] == [
        ("L2", "frame", ("L1",), ("L3", "L4")), ("L2-B", "successor", ("L3",), ("L4",))]
    assert {"L2-A", "L2-BA", "L2-BB"} <= set(split.nodes)
    assert list(split.edges())[:3] == [(START, "L1"), ("L1", "L2-A"), ("L2-A", "L3")]


def test_deterministic():
    main = ["L1/leg/10", "L2/leg/8", "L3/leg/6", "L4/torso/9", "L2/table/8", "L3/table/6", "R5/table/12"]
    specs = [main, ["L6/torso/7"] + main, main]
    a = split_of(specs, seed=4)[1]
    b = split_of(specs, seed=4)[1]
    assert a.to_json() == b.to_json()


def test_bipartition_cap_is_noted():
    # 7 different parents of R9 -> 63 bipartitions; with a cap of 5 a note says so.
    specs = [[f"L{k}/torso/5", "R9/torso/5"] for k in range(1, 8)]
    demos, seg = synthetic_task(specs)
    split = semantic_split(build_fsa(demos, seg), max_bipartitions=5)
    assert any("R9" in n and "63 bipartitions" in n for n in split.notes)


def test_frame_and_successor_evidence_win_over_length():
    # L1 after START (10 steps, leg), after L6 (10 steps, leg), after L4 (12 steps, table).
    # The length test would already split {START} | {L4, L6} (the smallest P_in comes first),
    # but disjoint frames ({L4} | {START, L6}) are examined first, criterion-major.
    main = ["L1/leg/10", "L2/leg/8", "L4/torso/9", "L1/table/12", "L3/table/8", "L4/torso/9"]
    specs = [main] * 6 + [["L6/torso/7"] + main] * 6
    demos, seg = synthetic_task(specs)
    basic = build_fsa(demos, seg)
    from lfd_fsa.splitting import split_criterion
    ex = basic.exemplars
    after_start = [i for i in basic.node("L1").members if ex[i].previous_node == START]
    rest = [i for i in basic.node("L1").members if ex[i].previous_node != START]
    assert split_criterion(basic, after_start, rest)[0] == "length"
    split = semantic_split(basic)
    assert [(s.node, s.criterion, s.parents_in, s.parents_out) for s in split.splits] == [
        ("L1", "frame", ("L4",), ("START", "L6")), ("L4", "successor", ("L2",), ("L3",))]
    # with the successor test only (an ablation), (b) splits L1 by the same parents
    only_successor = semantic_split(basic, criteria=("successor",))
    assert [(s.node, s.criterion, s.parents_in) for s in only_successor.splits][0] == ("L1", "successor", ("L4",))
    # with the length test only, L1 splits {START} | {L4, L6} first
    only_length = semantic_split(basic, criteria=("length",))
    assert (only_length.splits[0].node, only_length.splits[0].criterion, only_length.splits[0].parents_in) == (
        "L1", "length", ("START",))
    with pytest.raises(ValueError, match="unknown splitting criteria"):
        semantic_split(basic, criteria=("colour",))


@pytest.mark.parametrize("seed", range(6))
def test_invariants_on_random_sequences(seed, tmp_path):
    """Random segment sequences (self-loops, both arms, many parents): splitting keeps every exemplar
    in exactly one node, only refines the basic nodes, and every edge count matches the sequences."""
    import numpy as np

    from lfd_fsa import Fsa

    rng = np.random.default_rng(seed)
    frames = ["leg", "table", "torso", "none"]
    specs = []
    for _ in range(int(rng.integers(3, 8))):
        specs.append([f"{'LR'[int(rng.integers(0, 2))]}{int(rng.integers(1, 6))}/{frames[int(rng.integers(0, 4))]}/"
                      f"{int(rng.integers(3, 15))}" for _ in range(int(rng.integers(1, 9)))])
    demos, seg = synthetic_task(specs, seed=seed)
    basic = build_fsa(demos, seg)
    split = semantic_split(basic)
    members = sorted(i for n in split.nodes.values() for i in n.members)
    assert members == list(range(len(basic.exemplars)))
    for n in split.nodes.values():
        if not n.is_terminal:
            assert {basic.node_of(i) for i in n.members} == {f"{'LR'[n.arm]}{n.motion_category}"}
    assert sum(split.edges().values()) == sum(len(s.exemplars) + 1 for s in split.sequences)
    for ex_i, ex in enumerate(split.exemplars):
        assert ex.previous_node in split.nodes and ex.next_node in split.nodes
    # no split criterion holds any more for a node with several parents
    from lfd_fsa.splitting import bipartitions, split_criterion
    for name, n in split.nodes.items():
        if n.is_terminal:
            continue
        prev = {i: split.exemplars[i].previous_node for i in n.members}
        for p_in, _ in bipartitions(sorted(set(prev.values()))):
            e_in = [i for i in n.members if prev[i] in p_in]
            e_out = [i for i in n.members if prev[i] not in p_in]
            assert split_criterion(split, e_in, e_out) is None
    assert semantic_split(split).splits == split.splits          # idempotent
    split.save(tmp_path / "f.json")
    assert Fsa.load(tmp_path / "f.json").to_json() == split.to_json()
    split.render(tmp_path / "f.png")
