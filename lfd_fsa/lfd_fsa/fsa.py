"""The finite-state task representation (thesis Ch. 5.2, 5.3.2): nodes, exemplars, transitions.

``build_fsa(demos, segmentation)`` makes the baseline FSA ("FSA-basic"): one node per motion
category and arm, plus START and END; every segment of every demonstration becomes an exemplar
of its node, with its previous and next node (``prev(s)``, ``next(s)``), coordinate frame, length
and first and final observations. The transition matrix follows from the observed sequences:
``T[a, b] = 1  <=>  exists i, j: l_{i,j} = L*_a and l_{i,j+1} = L*_b``.

A demonstration's segment sequence interleaves both arms' segments in time order (by start index,
left before right on a tie), so an arm switch is a transition between a left and a right node.

The FSA keeps, besides its nodes, the demonstrations' exemplar sequences; an exemplar's previous
and next node are always derived from those sequences and the current node membership, so they
stay right when semantic splitting renames a neighbour (see :mod:`lfd_fsa.splitting`).
"""
from __future__ import annotations

import dataclasses
import json
from collections import Counter
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from lfd_data.model import (
    ARM_LEFT,
    ARM_NAMES,
    ARM_RIGHT,
    DataError,
    Demonstration,
    Observation,
    Segment,
    Segmentation,
)

START = "START"
END = "END"
FSA_FORMAT = "lfd.fsa"
FSA_VERSION = 1
ARM_LETTERS = ("L", "R")
#: Coordinate frames that do not count as "a frame for the segment" (Algorithm 4's filter).
NO_FRAME = ("", "none")


def node_name(arm: int, motion_category: int, split_tag: str = "") -> str:
    """Thesis Figure 5.3 style: arm letter, motion category, split tags: "L3", "L3-A", "L3-AB"."""
    base = f"{ARM_LETTERS[arm]}{int(motion_category)}"
    return f"{base}-{split_tag}" if split_tag else base


@dataclass(frozen=True, eq=False)
class Exemplar:
    """One demonstration segment stored at an FSA node (thesis Ch. 5.3.2).

    ``segment`` identifies the data (demo_id, arm, steps ``start..end`` inclusive, motion category,
    coordinate frame); ``previous_node``/``next_node`` are the FSA nodes of the neighbouring
    segments in the demonstration ("START"/"END" at the ends).
    """

    segment: Segment
    previous_node: str
    next_node: str
    first_observation: Observation
    final_observation: Observation

    @property
    def length(self) -> int:
        return self.segment.length

    @property
    def demo_id(self) -> str:
        return self.segment.demo_id

    @property
    def arm(self) -> int:
        return self.segment.arm

    @property
    def start(self) -> int:
        return self.segment.start

    @property
    def end(self) -> int:
        return self.segment.end

    @property
    def motion_category(self) -> int:
        return self.segment.label

    @property
    def coordinate_frame(self) -> str:
        return self.segment.coordinate_frame

    @property
    def key(self) -> tuple:
        """(demo_id, arm, start, end): which demonstration steps this exemplar is."""
        s = self.segment
        return (s.demo_id, s.arm, s.start, s.end)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Exemplar):
            return NotImplemented
        return (self.key, self.motion_category, self.coordinate_frame, self.previous_node, self.next_node) == (
            other.key, other.motion_category, other.coordinate_frame, other.previous_node, other.next_node)

    def __hash__(self) -> int:
        return hash((self.key, self.previous_node, self.next_node))

    def __repr__(self) -> str:
        s = self.segment
        return (f"Exemplar({s.demo_id}:{ARM_LETTERS[s.arm]}{s.label} steps {s.start}-{s.end}, "
                f"frame {s.coordinate_frame!r}, {self.previous_node} -> . -> {self.next_node})")


@dataclass(frozen=True)
class FsaNode:
    """A node: a (possibly split) motion category of one arm; ``members`` index ``Fsa.exemplars``."""

    name: str
    arm: int
    motion_category: int          # -1 for START and END
    split_tag: str = ""
    members: tuple[int, ...] = ()

    @property
    def is_terminal(self) -> bool:
        return self.name in (START, END)


@dataclass(frozen=True)
class SemanticSplit:
    """One semantic split (thesis Ch. 5.3.2): ``node`` -> ``node_a`` (parents_in), ``node_b`` (parents_out)."""

    node: str
    node_a: str
    node_b: str
    criterion: str                # "frame" (a), "successor" (b) or "length" (c)
    parents_in: tuple[str, ...]
    parents_out: tuple[str, ...]
    ks_statistic: float = 0.0     # z = G sqrt(n m / (n + m)) when the criterion is "length"
    p_value: float = 1.0          # its p-value (scipy.stats.ks_2samp), else 1

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["parents_in"], d["parents_out"] = list(self.parents_in), list(self.parents_out)
        return d


@dataclass(frozen=True)
class DemoSequence:
    """The exemplars (indices into ``Fsa.exemplars``) of one demonstration, in time order."""

    demo_id: str
    exemplars: tuple[int, ...]


def node_sort_key(name: str, nodes: dict[str, FsaNode] | None = None) -> tuple:
    """Deterministic node order: START, then by (arm, motion category, split tag), then END."""
    if name == START:
        return (0, 0, 0, "")
    if name == END:
        return (2, 0, 0, "")
    if nodes is not None and name in nodes:
        n = nodes[name]
        return (1, n.arm, n.motion_category, n.split_tag)
    arm = ARM_LETTERS.index(name[0]) if name[:1] in ARM_LETTERS else 9
    body, _, tag = name[1:].partition("-")
    try:
        cat = int(body)
    except ValueError:
        cat = 1 << 30
    return (1, arm, cat, tag)


class Fsa:
    """A task FSA (thesis Ch. 5.3.2). Build with :func:`build_fsa`; split with :func:`lfd_fsa.semantic_split`.

    Attributes: ``task_name``, ``object_ids`` (order of object poses in feature vectors),
    ``exemplars`` (all exemplars, in demonstration order), ``sequences`` (per demonstration),
    ``nodes`` (name -> :class:`FsaNode`, START first and END last), ``splits`` (the semantic splits
    that led from FSA-basic to this FSA, in order), ``settings`` (e.g. alpha), ``notes``.
    """

    def __init__(self, task_name: str, object_ids: Sequence[str], exemplars: Sequence[Exemplar],
                 sequences: Sequence[DemoSequence], nodes: dict[str, FsaNode],
                 splits: Sequence[SemanticSplit] = (), is_split: bool = False,
                 settings: dict[str, Any] | None = None, notes: Sequence[str] = (),
                 source: dict[str, Any] | None = None) -> None:
        self.task_name = str(task_name)
        self.object_ids = [str(o) for o in object_ids]
        self.sequences = list(sequences)
        self.nodes = {k: nodes[k] for k in sorted(nodes, key=lambda k: node_sort_key(k, nodes))}
        self.splits = list(splits)
        self.is_split = bool(is_split)
        self.settings = dict(settings or {})
        self.notes = list(notes)
        self.source = dict(source or {})
        self._edges: dict[tuple[str, str], int] | None = None
        self._node_of: list[str] = [""] * len(exemplars)
        for n in self.nodes.values():
            for i in n.members:
                if self._node_of[i]:
                    raise DataError(f"exemplar {i} belongs to two nodes ({self._node_of[i]}, {n.name})")
                self._node_of[i] = n.name
        if any(not x for x in self._node_of):
            raise DataError(f"exemplar {self._node_of.index('')} belongs to no node")
        # Previous / next node of every exemplar, from the sequences and the node membership.
        prev = [START] * len(exemplars)
        nxt = [END] * len(exemplars)
        for seq in self.sequences:
            for a, b in zip(seq.exemplars[:-1], seq.exemplars[1:]):
                nxt[a] = self._node_of[b]
                prev[b] = self._node_of[a]
        self.exemplars = [ex if (ex.previous_node, ex.next_node) == (prev[i], nxt[i])
                          else dataclasses.replace(ex, previous_node=prev[i], next_node=nxt[i])
                          for i, ex in enumerate(exemplars)]

    # -- structure ------------------------------------------------------------------------------
    @property
    def node_names(self) -> list[str]:
        return list(self.nodes)

    def node(self, name: str) -> FsaNode:
        try:
            return self.nodes[name]
        except KeyError:
            raise DataError(f"the FSA has no node {name!r}; nodes: {self.node_names}") from None

    def node_of(self, exemplar_index: int) -> str:
        return self._node_of[exemplar_index]

    def exemplars_of(self, name: str) -> list[Exemplar]:
        return [self.exemplars[i] for i in self.node(name).members]

    def edges(self) -> dict[tuple[str, str], int]:
        """(from, to) -> number of exemplar transitions supporting it, in deterministic order."""
        if self._edges is None:
            c: Counter = Counter()
            for seq in self.sequences:
                names = [START] + [self._node_of[i] for i in seq.exemplars] + [END]
                for a, b in zip(names[:-1], names[1:]):
                    c[(a, b)] += 1
            order = sorted(c, key=lambda e: (node_sort_key(e[0], self.nodes), node_sort_key(e[1], self.nodes)))
            self._edges = {k: c[k] for k in order}
        return dict(self._edges)

    def successors(self, name: str) -> list[str]:
        self.node(name)
        return sorted({b for (a, b) in self.edges() if a == name}, key=lambda k: node_sort_key(k, self.nodes))

    def parents(self, name: str) -> list[str]:
        self.node(name)
        return sorted({a for (a, b) in self.edges() if b == name}, key=lambda k: node_sort_key(k, self.nodes))

    def transition_matrix(self) -> tuple[list[str], np.ndarray]:
        """(node names, T) with T[a, b] = 1 iff a transition a -> b was observed (thesis Ch. 5.3.2)."""
        names = self.node_names
        idx = {n: i for i, n in enumerate(names)}
        T = np.zeros((len(names), len(names)), dtype=np.int64)
        for (a, b) in self.edges():
            T[idx[a], idx[b]] = 1
        return names, T

    def coordinate_frames(self, name: str) -> list[str]:
        return sorted({ex.coordinate_frame for ex in self.exemplars_of(name)})

    def start_examples(self) -> list[tuple[Exemplar, str]]:
        """(first exemplar, its node) of every demonstration: C_START's training data (thesis Ch. 5.3.2)."""
        return [(self.exemplars[s.exemplars[0]], self._node_of[s.exemplars[0]]) for s in self.sequences if s.exemplars]

    def unsplit(self) -> "Fsa":
        """The FSA before semantic splitting (FSA-basic) over the same exemplars."""
        from lfd_fsa.splitting import NOTE_PREFIX, SPLIT_SETTINGS

        settings = {k: v for k, v in self.settings.items() if k not in SPLIT_SETTINGS}
        notes = [n for n in self.notes if not n.startswith(NOTE_PREFIX)]
        return Fsa(self.task_name, self.object_ids, self.exemplars, self.sequences,
                   group_by_motion_category(self.exemplars), (), False, settings, notes, self.source)

    def summary(self) -> str:
        lines = [f"FSA {self.task_name!r} ({'after' if self.is_split else 'before'} semantic splitting): "
                 f"{len(self.nodes) - 2} nodes, {len(self.exemplars)} exemplars, {len(self.sequences)} demonstrations"]
        for name, n in self.nodes.items():
            if n.is_terminal and name == END:
                continue
            succ = self.successors(name)
            frames = "" if n.is_terminal else f" frames {self.coordinate_frames(name)}"
            lines.append(f"  {name:10s} {len(n.members):3d} exemplars{frames} -> {', '.join(succ)}")
        for s in self.splits:
            extra = f" (z={s.ks_statistic:.3f}, p={s.p_value:.4f})" if s.criterion == "length" else ""
            lines.append(f"  split {s.node} -> {s.node_a} {list(s.parents_in)} | {s.node_b} {list(s.parents_out)} "
                         f"by {s.criterion}{extra}")
        return "\n".join(lines)

    # -- files and pictures ---------------------------------------------------------------------
    def to_json_dict(self) -> dict[str, Any]:
        return {
            "format": FSA_FORMAT,
            "version": FSA_VERSION,
            "task_name": self.task_name,
            "split": self.is_split,
            "object_ids": self.object_ids,
            "settings": self.settings,
            "notes": self.notes,
            "source": self.source,
            "nodes": [{"name": n.name, "arm": ARM_NAMES[n.arm], "motion_category": n.motion_category,
                       "split_tag": n.split_tag, "exemplars": list(n.members)}
                      for n in self.nodes.values()],
            "edges": [{"from": a, "to": b, "count": c} for (a, b), c in self.edges().items()],
            "splits": [s.to_dict() for s in self.splits],
            "sequences": [{"demo_id": s.demo_id, "exemplars": list(s.exemplars)} for s in self.sequences],
            "exemplars": [_exemplar_to_dict(e) for e in self.exemplars],
        }

    @classmethod
    def from_json_dict(cls, data: dict[str, Any], where: str = "FSA JSON") -> "Fsa":
        if not isinstance(data, dict) or data.get("format") != FSA_FORMAT:
            raise DataError(f"{where} is not an lfd FSA file (format {data.get('format') if isinstance(data, dict) else None!r})")
        if int(data.get("version", 0)) > FSA_VERSION or int(data.get("version", 0)) < 1:
            raise DataError(f"{where} has FSA file version {data.get('version')}; this lfd_fsa reads version {FSA_VERSION}")
        try:
            object_ids = [str(o) for o in data["object_ids"]]
            exemplars = [_exemplar_from_dict(e, object_ids) for e in data["exemplars"]]
            sequences = [DemoSequence(str(s["demo_id"]), tuple(int(i) for i in s["exemplars"])) for s in data["sequences"]]
            nodes = {}
            for n in data["nodes"]:
                members = tuple(int(i) for i in n["exemplars"])
                if any(not 0 <= i < len(exemplars) for i in members):
                    raise DataError(f"{where}: node {n['name']!r} names an exemplar that does not exist")
                nodes[str(n["name"])] = FsaNode(str(n["name"]), _arm(n["arm"]), int(n["motion_category"]),
                                                str(n.get("split_tag", "")), members)
            splits = [SemanticSplit(str(s["node"]), str(s["node_a"]), str(s["node_b"]), str(s["criterion"]),
                                    tuple(s["parents_in"]), tuple(s["parents_out"]),
                                    float(s.get("ks_statistic", 0.0)), float(s.get("p_value", 1.0)))
                      for s in data.get("splits", [])]
            for s in sequences:
                if any(not 0 <= i < len(exemplars) for i in s.exemplars):
                    raise DataError(f"{where}: sequence of {s.demo_id!r} names an exemplar that does not exist")
            return cls(data.get("task_name", ""), object_ids, exemplars, sequences, nodes, splits,
                       bool(data.get("split", False)), data.get("settings", {}), data.get("notes", []),
                       data.get("source", {}))
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            if isinstance(exc, DataError):
                raise
            raise DataError(f"{where} is malformed: {type(exc).__name__}: {exc}") from exc

    def to_json(self, indent: int | None = 1) -> str:
        return json.dumps(self.to_json_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_json(cls, text: str, where: str = "FSA JSON") -> "Fsa":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise DataError(f"{where} is not valid JSON: {exc}") from exc
        return cls.from_json_dict(data, where)

    def save(self, path) -> None:
        """Write the versioned JSON file (format "lfd.fsa", version 1)."""
        from lfd_data.atomic import write_text

        write_text(path, self.to_json())  # atomic: a failure leaves an old file intact (DataError)

    @classmethod
    def load(cls, path) -> "Fsa":
        try:
            with open(path) as f:
                text = f.read()
        except OSError as exc:
            raise DataError(f"cannot read FSA file {path}: {exc}") from exc
        return cls.from_json(text, where=f"FSA file {path}")

    def to_dot(self) -> str:
        from lfd_fsa.diagram import fsa_to_dot

        return fsa_to_dot(self)

    def render(self, path, title: str | None = None) -> str:
        """Write ``<path stem>.dot`` and draw ``path`` (.png or .svg); returns how it was drawn."""
        from lfd_fsa.diagram import render_fsa

        return render_fsa(self, path, title=title)

    def __repr__(self) -> str:
        return (f"Fsa({self.task_name!r}, split={self.is_split}, nodes={self.node_names}, "
                f"{len(self.exemplars)} exemplars)")


# ---------------------------------------------------------------------------------------------
# Construction
# ---------------------------------------------------------------------------------------------

def group_by_motion_category(exemplars: Sequence[Exemplar]) -> dict[str, FsaNode]:
    """One node per (arm, motion category) with its exemplars, plus START and END (no exemplars)."""
    groups: dict[tuple[int, int], list[int]] = {}
    for i, ex in enumerate(exemplars):
        groups.setdefault((ex.arm, ex.motion_category), []).append(i)
    nodes = {START: FsaNode(START, ARM_LEFT, -1), END: FsaNode(END, ARM_LEFT, -1)}
    for (arm, cat), members in sorted(groups.items()):
        name = node_name(arm, cat)
        nodes[name] = FsaNode(name, arm, cat, "", tuple(members))
    return nodes


def build_fsa(demos: Sequence[Demonstration], segmentation: Segmentation, task_name: str | None = None) -> Fsa:
    """The baseline FSA ("FSA-basic") from demonstrations and their segmentation (with frames).

    Raises :class:`DataError` naming the demonstration at fault for empty or inconsistent input
    (no demonstrations, a demonstration without segments, a segmentation that does not match,
    overlapping segments of one arm, differing task objects).
    """
    demos = list(demos or [])
    if not demos:
        raise DataError("no demonstrations given: the FSA needs at least one segmented demonstration")
    if segmentation is None or not segmentation.demos:
        raise DataError("the segmentation is empty: it has no segments for any demonstration")
    ids = [d.demo_id for d in demos]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise DataError(f"demonstration ids are not unique: {dup}")
    for d in demos:
        d.validate()
    segmentation.check_matches(demos)
    object_ids = list(demos[0].object_ids)
    for d in demos[1:]:
        if sorted(d.object_ids) != sorted(object_ids):
            raise DataError(f"demonstration {d.demo_id!r} has task objects {d.object_ids}, "
                            f"but {demos[0].demo_id!r} has {object_ids}: all demonstrations need the same objects")
    exemplars: list[Exemplar] = []
    sequences: list[DemoSequence] = []
    notes: list[str] = []
    for d in demos:
        segs = [s for dl in segmentation.demos if dl.demo_id == d.demo_id for s in dl.segments]
        if not segs:
            raise DataError(f"demonstration {d.demo_id!r} has no segments in the segmentation")
        for s in segs:
            if s.arm not in (ARM_LEFT, ARM_RIGHT):
                raise DataError(f"segment {s.start}-{s.end} of {d.demo_id!r} has an unknown arm {s.arm}")
            if s.label < 0:
                raise DataError(f"segment {s.start}-{s.end} of {d.demo_id!r} has motion category {s.label} (< 0)")
        segs = sorted(segs, key=lambda s: (s.start, s.arm, s.end))
        for arm in (ARM_LEFT, ARM_RIGHT):
            mine = [s for s in segs if s.arm == arm]
            for a, b in zip(mine[:-1], mine[1:]):
                if b.start <= a.end:
                    raise DataError(f"segments {a.start}-{a.end} and {b.start}-{b.end} of {d.demo_id!r} "
                                    f"({ARM_NAMES[arm]} arm) overlap")
        first = len(exemplars)
        for s in segs:
            seg = Segment(s.demo_id, int(s.arm), int(s.start), int(s.end), int(s.label), s.coordinate_frame)
            exemplars.append(Exemplar(seg, START, END, d.observation(s.start), d.observation(s.end)))
        sequences.append(DemoSequence(d.demo_id, tuple(range(first, len(exemplars)))))
    undetected = sorted({f"{e.demo_id}:{e.start}-{e.end}" for e in exemplars if e.coordinate_frame == ""})
    if undetected:
        notes.append(f"{len(undetected)} segments have no detected coordinate frame (frame ''), e.g. {undetected[:3]}")
    name = task_name if task_name is not None else (demos[0].task_name or "task")
    source = {"demonstrations": ids, "segmentation_seed": int(segmentation.seed),
              "num_motion_categories": int(segmentation.num_motion_categories)}
    return Fsa(name, object_ids, exemplars, sequences, group_by_motion_category(exemplars), notes=notes, source=source)


# ---------------------------------------------------------------------------------------------
# JSON helpers
# ---------------------------------------------------------------------------------------------

def _arm(a) -> int:
    if isinstance(a, str):
        return ARM_NAMES.index(a) if a in ARM_NAMES else int(a)
    return int(a)


def _floats(a) -> list:
    a = np.asarray(a, float)
    if not np.all(np.isfinite(a)):
        raise DataError("an observation holds NaN or inf and cannot be saved")
    return a.tolist()


def _observation_to_dict(o: Observation) -> dict[str, Any]:
    return {"left_pose": _floats(o.left_pose), "right_pose": _floats(o.right_pose),
            "left_gripper": float(o.left_gripper), "right_gripper": float(o.right_gripper),
            "object_poses": _floats(np.asarray(o.object_poses).reshape(-1, 7)), "object_ids": list(o.object_ids),
            "active_arm": int(o.active_arm), "joint_names": list(o.joint_names),
            "joint_positions": _floats(o.joint_positions), "stamp": float(o.stamp)}


def _observation_from_dict(d: dict[str, Any], object_ids: list[str]) -> Observation:
    ids = [str(x) for x in d.get("object_ids", object_ids)]
    return Observation(np.asarray(d["left_pose"], float).reshape(7), np.asarray(d["right_pose"], float).reshape(7),
                       float(d["left_gripper"]), float(d["right_gripper"]), ids,
                       np.asarray(d["object_poses"], float).reshape(len(ids), 7), int(d.get("active_arm", 0)),
                       [str(j) for j in d.get("joint_names", [])], np.asarray(d.get("joint_positions", []), float),
                       float(d.get("stamp", 0.0)))


def _exemplar_to_dict(e: Exemplar) -> dict[str, Any]:
    s = e.segment
    return {"demo_id": s.demo_id, "arm": ARM_NAMES[s.arm], "start": s.start, "end": s.end,
            "motion_category": s.label, "coordinate_frame": s.coordinate_frame, "length": e.length,
            "previous_node": e.previous_node, "next_node": e.next_node,
            "first_observation": _observation_to_dict(e.first_observation),
            "final_observation": _observation_to_dict(e.final_observation)}


def _exemplar_from_dict(d: dict[str, Any], object_ids: list[str]) -> Exemplar:
    seg = Segment(str(d["demo_id"]), _arm(d["arm"]), int(d["start"]), int(d["end"]), int(d["motion_category"]),
                  str(d.get("coordinate_frame", "")))
    if seg.end < seg.start:
        raise DataError(f"exemplar of {seg.demo_id!r} has end {seg.end} before start {seg.start}")
    return Exemplar(seg, str(d.get("previous_node", START)), str(d.get("next_node", END)),
                    _observation_from_dict(d["first_observation"], object_ids),
                    _observation_from_dict(d["final_observation"], object_ids))
