"""The four stages of learning (thesis Algorithm 5 steps 1-4), as one interface with two homes.

:func:`lfd_executive.learning.learn_task` composes the stages; who runs each one is a
``stages`` object:

- :class:`InProcessStages` (this module, pure: no rclpy): the cores in this process,
  ``lfd_segmentation.segment_demonstrations``, ``lfd_frames.detect_frames``,
  ``CartesianDmp.fit``, ``lfd_fsa.build_fsa`` + ``semantic_split``. What ``lfd learn`` uses.
- :class:`lfd_executive.stage_clients.GraphStages` (rclpy): the stage nodes over DDS, as Nav2's
  bt_navigator composes planner_server and controller_server through their interfaces:
  segmentation_node (action ``/lfd/segment``), frame_detection_node (``/lfd/detect_frames``),
  dmp_planner_node (``/lfd/learn_dmp``), fsa_node (``/lfd/build_fsa``). What learning_node uses.

Both get the same inputs and return the same types, and the message conversions are exact, so
the same demonstrations, settings and seed give the same model either way
(``lfd_executive/test/test_learning_node.py`` checks it).

The methods:

- ``check()``: raise :class:`StageError` naming every stage that cannot run (before any work);
- ``segment(demos, config, progress, cancel) -> Segmentation`` (``config``: a
  SegmentationConfig; ``progress`` gets SegmentationProgress; ``cancel`` a threading.Event);
- ``detect_frames(demos, segmentation, distance_threshold) -> (Segmentation, [decision dict])``
  (``distance_threshold <= 0``: the stage's default);
- ``learn_dmps(trajectories, basis, num_bases, cancel) -> [DMP dict]``, one per
  ``(times, poses, grippers)`` (``num_bases`` 0: the DMP's default);
- ``build_fsa(demos, segmentation) -> (fsa_basic, fsa_split)``.
"""
from __future__ import annotations

import threading
from dataclasses import asdict
from typing import Callable, Sequence

from lfd_data import DataError, Demonstration, Segmentation

#: stage -> (what it does, the node that serves it, its interface): the names errors use.
STAGES = {
    "segment": ("segmentation", "segmentation_node", "action /lfd/segment"),
    "frames": ("coordinate frame detection", "frame_detection_node", "service /lfd/detect_frames"),
    "dmp": ("DMP learning", "dmp_planner_node", "service /lfd/learn_dmp"),
    "fsa": ("FSA construction", "fsa_node", "service /lfd/build_fsa"),
}


def stage_label(stage: str) -> str:
    """E.g. ``"segmentation stage (segmentation_node, action /lfd/segment)"``."""
    what, node, interface = STAGES[stage]
    return f"{what} stage ({node}, {interface})"


class StageError(DataError):
    """A stage could not do its part (missing, died, refused, failed); the message names it."""

    def __init__(self, stage: str, problem: str) -> None:
        self.stage = stage
        super().__init__(f"{stage_label(stage)}: {problem}")


class InProcessStages:
    """The stages' pure cores, called in this process (``lfd learn``; no ROS graph needed)."""

    where = "in-process"

    def check(self) -> None:
        return None

    def segment(self, demos: Sequence[Demonstration], config, progress: Callable | None = None,
                cancel: threading.Event | None = None) -> Segmentation:
        from lfd_segmentation import segment_demonstrations

        return segment_demonstrations(list(demos), config, progress=progress, cancel=cancel)

    def detect_frames(self, demos: Sequence[Demonstration], segmentation: Segmentation,
                      distance_threshold: float = 0.0) -> tuple[Segmentation, list[dict]]:
        from lfd_frames import detect_frames

        kwargs = {"distance_threshold": distance_threshold} if distance_threshold > 0 else {}
        out, decisions = detect_frames(list(demos), segmentation, **kwargs)
        return out, [asdict(d) for d in decisions]

    def learn_dmps(self, trajectories: Sequence[tuple], basis: str = "fourier", num_bases: int = 0,
                   cancel: threading.Event | None = None) -> list[dict]:
        from lfd_executive.dmp import CartesianDmp

        kwargs = {"basis": basis, **({"num_bases": int(num_bases)} if num_bases else {})}
        out = []
        for times, poses, grippers in trajectories:
            if cancel is not None and cancel.is_set():
                break
            out.append(CartesianDmp.fit(times, poses, grippers, **kwargs).to_dict())
        return out

    def build_fsa(self, demos: Sequence[Demonstration], segmentation: Segmentation):
        from lfd_fsa import build_fsa, semantic_split

        basic = build_fsa(list(demos), segmentation)
        return basic, semantic_split(basic)
