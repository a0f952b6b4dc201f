"""Transition classifiers, exemplar choice and the sequencing baselines (thesis Ch. 5.3.2-5.3.3, Table 5.1)."""
import dataclasses

import numpy as np
import pytest

from lfd_data.model import DataError
from lfd_fsa import END, START, build_fsa, make_sequencer, semantic_split
from lfd_fsa.classifiers import FeatureScaler, NearestNeighborClassifier, feature_floors
from lfd_fsa.synthetic import synthetic_task
from lfd_fsa.sequencing import MIN_EXEMPLAR_LENGTH

MAIN = ["L1/leg/10", "L2/leg/8", "L3/leg/6", "L4/torso/9", "L2/table/8", "L3/table/6", "R5/table/12"]


def leg_at(y):
    return {"leg": [0.7, y, 0.7], "table": [0.8, 0.0, 0.7]}


@pytest.fixture(scope="module")
def task():
    # Demonstrations that begin with L6 have the leg on the right (y < 0), the others on the left.
    specs = [MAIN, MAIN, ["L6/torso/7"] + MAIN, MAIN, ["L6/torso/8"] + MAIN]
    positions = [leg_at(0.20), leg_at(0.28), leg_at(-0.22), leg_at(0.24), leg_at(-0.27)]
    demos, seg = synthetic_task(specs, object_positions=positions, noise=0.003, seed=7)
    basic = build_fsa(demos, seg)
    return demos, basic, semantic_split(basic)


def moved(obs, leg_y=None, dx_left=0.0):
    o = dataclasses.replace(obs, object_poses=obs.object_poses.copy(), left_pose=obs.left_pose.copy())
    if leg_y is not None:
        o.object_poses[o.object_ids.index("leg"), 1] = leg_y
    o.left_pose[0] += dx_left
    return o


def test_scaler_standardises_with_a_floor():
    X = np.zeros((4, 16))
    X[:, 0] = [0.0, 0.1, 0.2, 0.3]           # left x varies: std 0.112
    X[:, 1] = [0.0, 0.001, 0.0, 0.001]       # left y: noise below the 2 cm floor
    s = FeatureScaler().fit(X)
    assert s.scale[0] == pytest.approx(np.std([0, .1, .2, .3]))
    assert s.scale[1] == pytest.approx(0.02)
    assert s.scale[3] == pytest.approx(0.05) and s.scale[14] == pytest.approx(0.01)
    assert feature_floors(23).shape == (23,)
    with pytest.raises(DataError, match="a feature vector has 20 numbers; expected 16 \\+ 7 per task object"):
        feature_floors(20)


def test_nearest_neighbour_classifier():
    X = np.zeros((3, 16))
    X[:, 0] = [0.0, 0.5, 1.0]
    nn = NearestNeighborClassifier().fit(X, ["a", "b", "c"])
    q = np.zeros((2, 16))
    q[:, 0] = [0.45, 0.9]
    assert nn.predict(q) == ["b", "c"]
    i, d = nn.kneighbor(q[0])
    assert i == 1 and d == pytest.approx(0.05 / np.std([0, .5, 1.0]))


def test_start_classifier_picks_by_object_configuration(task):
    demos, basic, split = task
    seq = make_sequencer("fsa-split", fsa_basic=basic, fsa_split=split)
    assert split.successors(START) == ["L1", "L6"]
    # The robot's home pose differs between demonstrations only by millimetres of noise: take the
    # robot exactly as in an L1-demonstration, the leg where the L6-demonstrations had it.
    home_l1 = demos[0].observation(0)
    assert seq.start(moved(home_l1, leg_y=-0.25)) == "L6"
    assert seq.start(moved(demos[2].observation(0), leg_y=0.22)) == "L1"
    assert seq.start(home_l1) == "L1"


def test_transition_classifier_on_final_observations(task):
    demos, basic, split = task
    seq = make_sequencer("fsa-basic", fsa_basic=basic)
    assert basic.successors("L3") == ["L4", "R5"]
    ex = basic.exemplars_of("L3")
    leg_phase = [e for e in ex if e.coordinate_frame == "leg"][0]
    table_phase = [e for e in ex if e.coordinate_frame == "table"][0]
    assert seq.next_node("L3", moved(leg_phase.final_observation, dx_left=0.01)) == "L4"
    assert seq.next_node("L3", moved(table_phase.final_observation, dx_left=0.01)) == "R5"
    assert seq.classifier("L3") is not None and seq.classifier("L1") is None
    # after splitting, L3-A and L3-B have a single successor each: no classifier needed
    sseq = make_sequencer("fsa-split", fsa_split=split)
    assert sseq.next_node("L3-A", table_phase.final_observation) == "L4"
    assert sseq.classifier("L3-A") is None


def test_exemplar_choice_nearest_first_observation(task):
    demos, basic, split = task
    seq = make_sequencer("fsa-split", fsa_split=split)
    for d in demos:
        ex = [e for e in split.exemplars_of("L1") if e.demo_id == d.demo_id][0]
        query = moved(ex.first_observation, leg_y=ex.first_observation.object_pose("leg")[1] + 0.005)
        chosen, dist = seq.nearest_exemplar("L1", query)
        assert chosen.demo_id == d.demo_id and chosen.start == ex.start
        assert dist < 1.0
        assert seq.choose_exemplar("L1", query) == chosen
    with pytest.raises(DataError, match="no node 'L9'"):
        seq.choose_exemplar("L9", demos[0].observation(0))
    with pytest.raises(DataError, match="START has no exemplars"):
        seq.choose_exemplar(START, demos[0].observation(0))


def test_the_nearest_exemplar_is_chosen_even_when_it_is_too_short_for_a_dmp():
    """Thesis Ch. 5.3.3: the exemplar whose first observation is nearest. One too short for a DMP
    (the replay then skips the node: the demonstration nearest the situation did next to nothing
    there) is not replaced by a longer exemplar further off (issue 13: at a node whose nominal
    exemplars were 1-step blips, a correction's exemplar that opened the hand dropped the leg)."""
    demos, seg = synthetic_task([["L1/torso/2", "R2/torso/5"], ["L1/torso/6", "R2/torso/5"]],
                                object_positions=[leg_at(0.2), leg_at(-0.2)], seed=1)
    seq = make_sequencer("fsa-basic", fsa_basic=build_fsa(demos, seg))
    short = seq.choose_exemplar("L1", demos[0].observation(0))
    assert short.demo_id == demos[0].demo_id and short.length < MIN_EXEMPLAR_LENGTH
    assert seq.choose_exemplar("L1", demos[1].observation(0)).demo_id == demos[1].demo_id



def test_short_exemplars_leave_the_choice_among_the_others_as_it_was():
    """The nearest-exemplar distances keep the scaling of the exemplars long enough for a DMP, so
    wherever the nearest is one of them, distance and choice are those of a chooser without the
    short ones (pick-and-place and whiteboard replays, whose chosen exemplars are all long, are
    unchanged by short exemplars becoming candidates)."""
    demos, seg = synthetic_task([["L1/torso/2", "R2/torso/5"], ["L1/torso/6", "R2/torso/5"], ["L1/torso/7", "R2/torso/5"]],
                                object_positions=[leg_at(0.3), leg_at(-0.2), leg_at(0.0)], seed=1)
    fsa = build_fsa(demos, seg)
    seq = make_sequencer("fsa-basic", fsa_basic=fsa)
    longs = [e for e in fsa.exemplars_of("L1") if e.length >= MIN_EXEMPLAR_LENGTH]
    only_long = NearestNeighborClassifier().fit(
        np.array([e.first_observation.feature_vector(fsa.object_ids) for e in longs]), [e.demo_id for e in longs])
    for d in demos[1:]:
        obs = d.observation(0)
        ex, dist = seq.nearest_exemplar("L1", obs)
        i, d_long = only_long.kneighbor(obs.feature_vector(fsa.object_ids))
        assert ex.demo_id == d.demo_id == longs[i].demo_id
        assert dist == pytest.approx(d_long, abs=1e-12)

def walk(seq, demo, fsa):
    """Replay as if each primitive ended exactly where the demonstration's own exemplar did."""
    own = [fsa.exemplars[i] for s in fsa.sequences if s.demo_id == demo.demo_id for i in s.exemplars]
    obs = demo.observation(0)
    node = seq.start(obs)
    visited = []
    while node != END and len(visited) < 20:
        visited.append(node)
        ex = seq.choose_exemplar(node, obs)
        k = len(visited) - 1
        obs = own[k].final_observation if k < len(own) else ex.final_observation
        node = seq.next_node(node, obs)
    return visited


def test_fsa_split_replays_every_demonstration(task):
    demos, basic, split = task
    seq = make_sequencer("fsa-split", fsa_basic=basic, fsa_split=split)
    for d in demos:
        expected = [split.node_of(i) for s in split.sequences if s.demo_id == d.demo_id for i in s.exemplars]
        assert walk(seq, d, split) == expected


def test_asm_baseline(task):
    demos, basic, split = task
    asm = make_sequencer("asm", fsa_basic=basic)
    assert asm.fsa.is_split is False
    d = demos[2]
    own = [basic.exemplars[i] for i in basic.sequences[2].exemplars]
    assert asm.start(d.observation(0)) == "L6"
    # every primitive is available at every step: from the first observation of any exemplar it
    # picks that exemplar's motion category, whatever the current node
    for e, name in zip(own, [basic.node_of(i) for i in basic.sequences[2].exemplars]):
        assert asm.next_node("R5", e.first_observation) == name
    assert asm.next_node("R5", own[-1].final_observation) == END
    assert asm.next_node(END, d.observation(0)) == END


def test_fixed_order_baseline_algorithm_4():
    specs = [["L1/leg/6", "L2/table/6"], ["L1/leg/6", "L3/none/4", "L2/table/6"], ["L1/leg/6", "L2/table/7"]]
    positions = [leg_at(0.2), leg_at(-0.2), leg_at(-0.1)]
    demos, seg = synthetic_task(specs, object_positions=positions, seed=2)
    basic = build_fsa(demos, seg)
    seq = make_sequencer("fixed-order", fsa_basic=basic, demos=demos)
    # demo_01 has a segment without a frame: never chosen, although its objects are nearest
    assert [s.demo_id for s in seq.eligible] == ["demo_00", "demo_02"]
    obs = demos[1].observation(0)
    assert seq.start(obs) == "L1" and seq.chosen_demo == "demo_02"
    ex = seq.choose_exemplar("L1", obs)
    assert (ex.demo_id, ex.start) == ("demo_02", 0)
    assert seq.next_node("L1", obs) == "L2"
    assert seq.choose_exemplar("L2", obs).demo_id == "demo_02"
    assert seq.next_node("L2", obs) == END
    seq.start(demos[0].observation(0))
    assert seq.chosen_demo == "demo_00"
    with pytest.raises(DataError, match="coordinate frame for every segment"):
        only_none = synthetic_task([["L1/none/5"]], seed=0)
        make_sequencer("fixed-order", fsa_basic=build_fsa(*only_none))


def test_any_classifier_can_be_plugged_in(task):
    demos, basic, split = task

    class Constant:
        def fit(self, X, labels):
            self.label = sorted(labels)[-1]
            return self

        def predict(self, X):
            return [self.label] * len(X)

    seq = make_sequencer("fsa-split", fsa_split=split, classifier_factory=Constant)
    assert seq.start(demos[0].observation(0)) == "L6"     # the constant classifier, not nearest neighbour


def test_bad_method_and_observations(task):
    demos, basic, split = task
    with pytest.raises(DataError, match="unknown sequencing method"):
        make_sequencer("random", fsa_basic=basic)
    with pytest.raises(DataError, match="needs an FSA"):
        make_sequencer("fsa-split")
    seq = make_sequencer("fsa-split", fsa_basic=basic)
    assert seq.fsa.is_split and len(seq.fsa.splits) == 2
    obs = demos[0].observation(0)
    nan = dataclasses.replace(obs, left_pose=np.full(7, np.nan))
    with pytest.raises(DataError, match="NaN"):
        seq.start(nan)
    no_leg = dataclasses.replace(obs, object_ids=["table"], object_poses=obs.object_poses[1:])
    with pytest.raises(DataError, match="lacks task objects"):
        seq.start(no_leg)
    with pytest.raises(DataError, match="no node"):
        seq.next_node("R99", obs)
    assert seq.next_node(END, obs) == END


def test_object_order_of_the_observation_does_not_matter(task):
    demos, basic, split = task
    seq = make_sequencer("fsa-split", fsa_split=split)
    obs = moved(demos[0].observation(0), leg_y=-0.25)
    flipped = dataclasses.replace(obs, object_ids=obs.object_ids[::-1], object_poses=obs.object_poses[::-1].copy())
    assert seq.start(flipped) == seq.start(obs) == "L6"
    assert seq.nearest_exemplar("L6", flipped) == seq.nearest_exemplar("L6", obs)
