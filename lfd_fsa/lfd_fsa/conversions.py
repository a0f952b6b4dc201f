"""lfd_fsa types <-> lfd_msgs messages (Fsa, FsaNode, FsaEdge, SemanticSplit, Exemplar).

Shared types (Segment, DemonstrationStep / Observation) go through :mod:`lfd_data.conversions`.
``Fsa.model_json`` carries the whole FSA file, so ``fsa_from_msg(fsa_to_msg(f))`` is exact.
"""
from __future__ import annotations

from lfd_data.conversions import observation_from_msg, observation_to_msg, segment_from_msg, segment_to_msg, time_to_msg
from lfd_data.model import DataError
from lfd_msgs import msg as lm

from lfd_fsa.fsa import Exemplar, Fsa


def exemplar_to_msg(ex: Exemplar) -> lm.Exemplar:
    return lm.Exemplar(segment=segment_to_msg(ex.segment), previous_node=ex.previous_node, next_node=ex.next_node,
                       length=int(ex.length), first_observation=observation_to_msg(ex.first_observation),
                       final_observation=observation_to_msg(ex.final_observation))


def exemplar_from_msg(m: lm.Exemplar, object_ids: list[str]) -> Exemplar:
    return Exemplar(segment_from_msg(m.segment), m.previous_node, m.next_node,
                    observation_from_msg(m.first_observation, object_ids),
                    observation_from_msg(m.final_observation, object_ids))


def fsa_to_msg(fsa: Fsa, stamp_ns: int = 0, include_exemplars: bool = True) -> lm.Fsa:
    """The FSA as an lfd_msgs/Fsa (nodes with exemplars, edges, splits, and the full file in model_json)."""
    msg = lm.Fsa()
    msg.header.stamp = time_to_msg(stamp_ns)
    msg.header.frame_id = "torso"
    msg.task_name = fsa.task_name
    msg.split = bool(fsa.is_split)
    nodes = []
    for name, n in fsa.nodes.items():
        succ = fsa.successors(name)
        nodes.append(lm.FsaNode(
            name=name, arm=int(n.arm), motion_category=int(n.motion_category), split_tag=n.split_tag,
            coordinate_frames=[] if n.is_terminal else fsa.coordinate_frames(name),
            exemplars=[exemplar_to_msg(e) for e in fsa.exemplars_of(name)] if include_exemplars else [],
            has_classifier=len(succ) > 1, successors=succ))
    msg.nodes = nodes
    msg.edges = [lm.FsaEdge(from_node=a, to_node=b, count=int(c)) for (a, b), c in fsa.edges().items()]
    msg.splits = [lm.SemanticSplit(node=s.node, node_a=s.node_a, node_b=s.node_b, criterion=s.criterion,
                                   parents_in=list(s.parents_in), parents_out=list(s.parents_out),
                                   ks_statistic=float(s.ks_statistic), p_value=float(s.p_value)) for s in fsa.splits]
    msg.model_json = fsa.to_json(indent=None)
    return msg


def fsa_from_msg(msg: lm.Fsa) -> Fsa:
    """The Fsa stored in ``msg.model_json``."""
    if not msg.model_json:
        raise DataError("the Fsa message has an empty model_json: it carries no loadable FSA")
    return Fsa.from_json(msg.model_json, where="Fsa message model_json")
