"""Finite-state task representation with semantic splitting, transition classifiers and exemplar choice (Niekum 2013 Ch. 5.2-5.3).

Core API (pure NumPy/SciPy, no rclpy)::

    from lfd_fsa import build_fsa, semantic_split, Fsa, make_sequencer
    fsa_basic = build_fsa(demos, segmentation_with_frames)      # FSA-basic
    fsa_split = semantic_split(fsa_basic)                        # new Fsa, .splits records each split
    fsa_split.save("fsa.json"); Fsa.load("fsa.json"); fsa_split.render("fsa.png")
    seq = make_sequencer("fsa-split", fsa_basic=fsa_basic, fsa_split=fsa_split)
    node = seq.start(observation); ex = seq.choose_exemplar(node, observation)
    node = seq.next_node(node, observation)                      # ... until "END"
"""
from lfd_fsa.classifiers import Classifier, FeatureScaler, NearestNeighborClassifier  # noqa: F401
from lfd_fsa.fsa import END, START, DemoSequence, Exemplar, Fsa, FsaNode, SemanticSplit, build_fsa, node_name  # noqa: F401
from lfd_fsa.sequencing import (  # noqa: F401
    METHODS,
    AssociativeSkillMemory,
    FixedOrderSequencer,
    FsaSequencer,
    Sequencer,
    make_sequencer,
)
from lfd_fsa.splitting import semantic_split  # noqa: F401

__all__ = ["build_fsa", "semantic_split", "Fsa", "make_sequencer", "Exemplar", "FsaNode", "SemanticSplit",
           "DemoSequence", "Sequencer", "FsaSequencer", "AssociativeSkillMemory", "FixedOrderSequencer",
           "NearestNeighborClassifier", "FeatureScaler", "Classifier", "START", "END", "METHODS", "node_name"]
