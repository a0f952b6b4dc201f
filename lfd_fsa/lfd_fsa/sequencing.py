"""Sequencing skills at replay time (thesis Ch. 5.3.3) and the baselines of thesis Table 5.1.

Every sequencer has the same interface:

- ``start(observation) -> node``: the first node after START;
- ``next_node(current_node, observation) -> node`` or "END";
- ``choose_exemplar(node, observation) -> Exemplar`` (``nearest_exemplar`` also gives the distance).

Methods (:func:`make_sequencer`):

- "fsa-split" (default), "fsa-basic": :class:`FsaSequencer` on the FSA after / before semantic
  splitting. At a node with one successor that is the next node; with several, the node's
  transition classifier C_k (trained on its exemplars' final observations, labelled with the
  exemplar's next node) decides; START's classifier is trained on the first observation of each
  demonstration's first segment. The exemplar is the one whose first observation is nearest.
- "asm": :class:`AssociativeSkillMemory`, every primitive (motion category of the FSA-basic)
  available at every step: nearest neighbour over the first observations of all exemplars, the
  class being the exemplar's node. To be able to stop, "END" is a class too, trained on the final
  observation of each demonstration's last segment (``start`` never answers END).
- "fixed-order": :class:`FixedOrderSequencer`, thesis Algorithm 4: the segment sequence of the
  demonstration whose first observation is nearest the current one, among the demonstrations with
  a coordinate frame (not "none") for every segment; its exemplars are replayed in order. This
  one keeps state (the chosen demonstration and the position in it); ``start`` resets it.

All distances are scaled Euclidean distances (see :mod:`lfd_fsa.classifiers`).
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Sequence

import numpy as np

from lfd_data.model import DataError, Demonstration, Observation
from lfd_fsa.classifiers import ClassifierFactory, NearestNeighborClassifier, default_classifier_factory
from lfd_fsa.fsa import END, NO_FRAME, START, Exemplar, Fsa

METHODS = ("fsa-split", "fsa-basic", "asm", "fixed-order")


#: Exemplars shorter than this (steps) are too short to learn a DMP from: no DMP is learned for them
#: (lfd_executive.learning), and replay skips one when it is the nearest exemplar of its node
#: (the demonstrations did next to nothing there); it is never replaced by a longer one further off.
MIN_EXEMPLAR_LENGTH = 3


class Sequencer(ABC):
    """Chooses the next node and its exemplar from the current observation."""

    method: str = ""

    def __init__(self, fsa: Fsa, min_exemplar_length: int = MIN_EXEMPLAR_LENGTH) -> None:
        self.fsa = fsa
        self.min_exemplar_length = int(min_exemplar_length)
        self._choosers: dict[str, tuple[list[Exemplar], NearestNeighborClassifier]] = {}

    def features(self, observation: Observation) -> np.ndarray:
        if not isinstance(observation, Observation):
            raise DataError(f"expected an lfd_data.Observation, got {type(observation).__name__}")
        missing = [o for o in self.fsa.object_ids if o not in observation.object_ids]
        if missing:
            raise DataError(f"the observation lacks task objects {missing} (it has {observation.object_ids})")
        x = observation.feature_vector(self.fsa.object_ids)
        if not np.all(np.isfinite(x)):
            raise DataError("the observation holds NaN or inf")
        return x

    @abstractmethod
    def start(self, observation: Observation) -> str: ...

    @abstractmethod
    def next_node(self, current_node: str, observation: Observation) -> str: ...

    def nearest_exemplar(self, node: str, observation: Observation) -> tuple[Exemplar, float]:
        """The exemplar of ``node`` whose first observation is nearest ``observation`` (thesis Ch. 5.3.3:
        "a single exemplar is chosen by examining the first observations associated with each
        exemplar and choosing the nearest candidate to the current observation").

        The candidates are the exemplars with an identified coordinate frame, unless none of those
        long enough for a DMP has one. Short exemplars (under ``min_exemplar_length`` steps, no
        DMP) are candidates too: where the nearest is one, the demonstrations nearest the current
        situation did next to nothing at this node and the replay skips it. Leaving them out would replay the nearest *long*
        exemplar instead, however far off, e.g. at a node whose demonstrations' exemplars are
        1-step blips where the leg is held, a correction's exemplar that opens the hand (issue 13).
        Returns the exemplar and its scaled distance.
        """
        if node in (START, END):
            raise DataError(f"{node} has no exemplars")
        if node not in self._choosers:
            members = self.fsa.exemplars_of(node)
            if not members:
                raise DataError(f"node {node} has no exemplars")
            long_enough = [m for m in members if m.length >= self.min_exemplar_length]
            short = [m for m in members if m.length < self.min_exemplar_length] if long_enough else []
            base = long_enough or members
            # Thesis 4.4.4 replays only demonstrations with an identified frame for every segment
            # "so that the task will generalize properly": an exemplar whose frame is 'none'
            # cannot be shifted to a new configuration, so it is chosen only if none has a frame.
            framed = [m for m in base if m.coordinate_frame not in NO_FRAME]
            if framed:
                base, short = framed, [m for m in short if m.coordinate_frame not in NO_FRAME]
            # The feature scaling is fitted to the exemplars long enough for a DMP (``base``), the
            # candidates of old, which come first: wherever the nearest exemplar is one of them,
            # the distances and the choice (ties included) are what they were before short
            # exemplars became candidates.
            cands = base + short
            X = np.array([m.first_observation.feature_vector(self.fsa.object_ids) for m in cands])
            X_base = X[:len(base)]
            self._choosers[node] = (cands, NearestNeighborClassifier().fit(X, [str(i) for i in range(len(cands))],
                                                                           scale_with=X_base))
        members, nn = self._choosers[node]
        i, d = nn.kneighbor(self.features(observation))
        return members[i], d

    def choose_exemplar(self, node: str, observation: Observation) -> Exemplar:
        return self.nearest_exemplar(node, observation)[0]

    def reset(self) -> None:
        """Forget any per-run state (only the fixed-order sequencer has some)."""


class FsaSequencer(Sequencer):
    """Replay with an FSA (thesis Ch. 5.3.3): transition classifiers at nodes with several successors."""

    def __init__(self, fsa: Fsa, classifier_factory: ClassifierFactory | None = None, method: str | None = None) -> None:
        super().__init__(fsa)
        self.method = method or ("fsa-split" if fsa.is_split else "fsa-basic")
        self.classifier_factory = classifier_factory or default_classifier_factory
        self._successors = {n: fsa.successors(n) for n in fsa.nodes}
        self._classifiers: dict[str, object] = {}

    def has_classifier(self, node: str) -> bool:
        return len(self._successors.get(node, [])) > 1

    def classifier(self, node: str):
        """C_k for ``node`` (trained on first use); None where the node has a single successor."""
        self.fsa.node(node)
        if not self.has_classifier(node):
            return None
        if node not in self._classifiers:
            ids = self.fsa.object_ids
            if node == START:
                data = [(ex.first_observation, n) for ex, n in self.fsa.start_examples()]
            else:
                data = [(ex.final_observation, ex.next_node) for ex in self.fsa.exemplars_of(node)]
            X = np.array([o.feature_vector(ids) for o, _ in data])
            self._classifiers[node] = self.classifier_factory().fit(X, [lab for _, lab in data])
        return self._classifiers[node]

    def _decide(self, node: str, observation: Observation) -> str:
        x = self.features(observation)
        succ = self._successors[node]
        if not succ:
            return END
        if len(succ) == 1:
            return succ[0]
        label = str(list(self.classifier(node).predict(x.reshape(1, -1)))[0])
        if label not in succ:
            raise DataError(f"the classifier of {node} answered {label!r}, which is not a successor ({succ})")
        return label

    def start(self, observation: Observation) -> str:
        return self._decide(START, observation)

    def next_node(self, current_node: str, observation: Observation) -> str:
        if current_node == END:
            return END
        self.fsa.node(current_node)
        return self._decide(current_node, observation)


class AssociativeSkillMemory(Sequencer):
    """Baseline "ASM" (thesis Ch. 5.4, after Pastor et al.): every primitive available at every step."""

    method = "asm"

    def __init__(self, fsa_basic: Fsa, classifier_factory: ClassifierFactory | None = None) -> None:
        super().__init__(fsa_basic)
        factory = classifier_factory or default_classifier_factory
        ids = fsa_basic.object_ids
        data = [(ex.first_observation, fsa_basic.node_of(i)) for i, ex in enumerate(fsa_basic.exemplars)]
        X = np.array([o.feature_vector(ids) for o, _ in data])
        self._start = factory().fit(X, [lab for _, lab in data])
        ends = [(fsa_basic.exemplars[s.exemplars[-1]].final_observation, END) for s in fsa_basic.sequences if s.exemplars]
        X_end = np.array([o.feature_vector(ids) for o, _ in ends])
        self._step = factory().fit(np.vstack([X, X_end]), [lab for _, lab in data] + [END] * len(ends))

    def start(self, observation: Observation) -> str:
        return str(list(self._start.predict(self.features(observation).reshape(1, -1)))[0])

    def next_node(self, current_node: str, observation: Observation) -> str:
        if current_node == END:
            return END
        if current_node != START:
            self.fsa.node(current_node)
        return str(list(self._step.predict(self.features(observation).reshape(1, -1)))[0])


class FixedOrderSequencer(Sequencer):
    """Thesis Algorithm 4: replay the segment order of the demonstration with the nearest first observation."""

    method = "fixed-order"

    def __init__(self, fsa: Fsa, demos: Sequence[Demonstration] | None = None) -> None:
        super().__init__(fsa)
        by_id = {d.demo_id: d for d in (demos or [])}
        self.eligible = [s for s in fsa.sequences
                         if s.exemplars and all(fsa.exemplars[i].coordinate_frame not in NO_FRAME for i in s.exemplars)]
        if not self.eligible:
            raise DataError("fixed-order replay needs a demonstration with a coordinate frame for every segment; "
                            f"none of {[s.demo_id for s in fsa.sequences]} has one")
        firsts = []
        for s in self.eligible:
            d = by_id.get(s.demo_id)
            obs = d.observation(0) if d is not None else fsa.exemplars[s.exemplars[0]].first_observation
            firsts.append(obs.feature_vector(fsa.object_ids))
        self._nn = NearestNeighborClassifier().fit(np.array(firsts), [s.demo_id for s in self.eligible])
        self.chosen = None
        self.cursor = -1

    def reset(self) -> None:
        self.chosen, self.cursor = None, -1

    def start(self, observation: Observation) -> str:
        i, _ = self._nn.kneighbor(self.features(observation))
        self.chosen, self.cursor = self.eligible[i], 0
        return self.fsa.node_of(self.chosen.exemplars[0])

    @property
    def chosen_demo(self) -> str | None:
        return self.chosen.demo_id if self.chosen is not None else None

    def _names(self) -> list[str]:
        return [self.fsa.node_of(i) for i in self.chosen.exemplars]

    def next_node(self, current_node: str, observation: Observation) -> str:
        if current_node == START:
            return self.start(observation)
        if current_node == END:
            return END
        if self.chosen is None:
            raise DataError("fixed-order replay: call start() first")
        names = self._names()
        pos = next((k for k in range(max(self.cursor, 0), len(names)) if names[k] == current_node), None)
        if pos is None:
            raise DataError(f"fixed-order replay of {self.chosen.demo_id!r}: {current_node} is not ahead in its "
                            f"sequence {names[max(self.cursor, 0):]}")
        self.cursor = pos + 1
        return names[pos + 1] if pos + 1 < len(names) else END

    def nearest_exemplar(self, node: str, observation: Observation) -> tuple[Exemplar, float]:
        """The chosen demonstration's own exemplar at this point of its sequence (Algorithm 4)."""
        if self.chosen is None:
            raise DataError("fixed-order replay: call start() first")
        names = self._names()
        pos = next((k for k in range(max(self.cursor, 0), len(names)) if names[k] == node), None)
        if pos is None:
            raise DataError(f"fixed-order replay of {self.chosen.demo_id!r}: {node} is not ahead in its sequence")
        ex = self.fsa.exemplars[self.chosen.exemplars[pos]]
        x = self.features(observation)
        d = float(np.linalg.norm(self._nn.scaler.transform(x) - self._nn.scaler.transform(
            ex.first_observation.feature_vector(self.fsa.object_ids))))
        return ex, d


def make_sequencer(method: str = "fsa-split", fsa_basic: Fsa | None = None, fsa_split: Fsa | None = None,
                   demos: Sequence[Demonstration] | None = None,
                   classifier_factory: ClassifierFactory | None = None) -> Sequencer:
    """A sequencer for ``method`` in :data:`METHODS` ("" means "fsa-split").

    Give the FSA-basic, the FSA-split, or both: a missing one is derived (``semantic_split`` /
    ``Fsa.unsplit``). ``demos`` (optional) gives fixed-order replay each demonstration's step 0 as
    its first observation (else the first segment's first observation, the same step when the
    segmentation covers the demonstration from its start).
    """
    method = (method or "fsa-split").strip().lower()
    if method not in METHODS:
        raise DataError(f"unknown sequencing method {method!r}; known: {list(METHODS)}")
    if fsa_basic is None and fsa_split is None:
        raise DataError("make_sequencer needs an FSA (fsa_basic or fsa_split)")
    if fsa_basic is not None and fsa_basic.is_split:
        fsa_basic = fsa_basic.unsplit()
    if method == "fsa-split":
        if fsa_split is None:
            from lfd_fsa.splitting import semantic_split

            fsa_split = semantic_split(fsa_basic)
        return FsaSequencer(fsa_split, classifier_factory, method)
    basic = fsa_basic if fsa_basic is not None else fsa_split.unsplit()
    if method == "fsa-basic":
        return FsaSequencer(basic, classifier_factory, method)
    if method == "asm":
        return AssociativeSkillMemory(basic, classifier_factory)
    return FixedOrderSequencer(basic, demos)
