"""``fsa_node``: builds the task FSA and answers "which node next, with which exemplar" (thesis Ch. 5.3.2-5.3.3).

Services
- ``/lfd/build_fsa`` (lfd_msgs/srv/BuildFsa): demonstrations + segmentation (with coordinate
  frames) -> FSA before and after semantic splitting; saved to ``output_path`` (the split FSA) and
  ``<stem>_basic<suffix>`` beside it (the FSA-basic) when a path is given. The result becomes the
  node's current FSA and is published on ``/lfd/fsa``.
- ``/lfd/classify_next_node`` (lfd_msgs/srv/ClassifyNextNode): for the current node and
  observation, the next node (transition classifier) and its exemplar (nearest first observation),
  with method "fsa-split" (default), "fsa-basic", "asm" or "fixed-order".

Topic: ``/lfd/fsa`` (lfd_msgs/msg/Fsa, transient local): the current FSA after splitting.

Parameters: ``fsa_path`` (FSA JSON loaded at start, "" = none), ``alpha`` (0.05, the
Kolmogorov-Smirnov significance level), ``max_bipartitions`` (4096).

A build runs in its own callback group; a second build while one runs is refused with a message.
Classification runs in another group, so it answers while a build is under way.
"""
from __future__ import annotations

import os
import pathlib
import threading

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from lfd_data.conversions import demonstration_from_msg, observation_from_msg, segmentation_from_msg
from lfd_data.model import DataError
from lfd_data.node_runner import answer_errors, spin_node
from lfd_msgs.msg import Fsa as FsaMsg
from lfd_msgs.srv import BuildFsa, ClassifyNextNode

from lfd_fsa.conversions import exemplar_to_msg, fsa_to_msg
from lfd_fsa.fsa import END, START, Fsa, build_fsa
from lfd_fsa.sequencing import METHODS, make_sequencer
from lfd_fsa.splitting import semantic_split


def _count(fsa: Fsa) -> str:
    """Its node count as the executive, ``lfd learn`` and the Fsa message give it: START and END included."""
    return f"{len(fsa.nodes)} nodes ({len(fsa.nodes) - 2} skills, START, END)"


def basic_path(output_path: str) -> pathlib.Path:
    p = pathlib.Path(output_path)
    return p.with_name(f"{p.stem}_basic{p.suffix or '.json'}")


class FsaServer(Node):
    """The FSA builder and transition-classification service."""

    def __init__(self) -> None:
        super().__init__("fsa_node")
        self.declare_parameter("fsa_path", "")
        self.declare_parameter("alpha", 0.05)
        self.declare_parameter("max_bipartitions", 4096)
        self._build_group = MutuallyExclusiveCallbackGroup()
        self._classify_group = MutuallyExclusiveCallbackGroup()
        self._busy = threading.Lock()
        self._state = threading.Lock()
        self._current: tuple[Fsa, Fsa] | None = None     # (basic, split)
        self._generation = 0
        self._files: dict[str, tuple[float, tuple[Fsa, Fsa]]] = {}
        self._sequencers: dict[tuple, object] = {}
        qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)
        self._fsa_pub = self.create_publisher(FsaMsg, "/lfd/fsa", qos)
        self.create_service(BuildFsa, "/lfd/build_fsa", self._on_build, callback_group=self._build_group)
        self.create_service(ClassifyNextNode, "/lfd/classify_next_node", self._on_classify,
                            callback_group=self._classify_group)
        path = self.get_parameter("fsa_path").value
        if path:
            try:
                pair = self._load(path)
                with self._state:
                    self._current, self._generation = pair, self._generation + 1
                self._publish(pair[1])
                self.get_logger().info(f"loaded {path}: {_count(pair[1])}, {len(pair[1].splits)} splits")
            except DataError as exc:
                self.get_logger().error(f"cannot load fsa_path: {exc}")
        self.get_logger().info("ready: /lfd/build_fsa, /lfd/classify_next_node")

    # -- helpers ----------------------------------------------------------------------------------
    def _split(self, fsa: Fsa) -> Fsa:
        return semantic_split(fsa, alpha=float(self.get_parameter("alpha").value),
                              max_bipartitions=int(self.get_parameter("max_bipartitions").value))

    def _load(self, path: str) -> tuple[Fsa, Fsa]:
        """(basic, split) from an FSA file of either kind (cached by path and modification time)."""
        try:
            mtime = os.stat(path).st_mtime
        except OSError as exc:
            raise DataError(f"cannot read FSA file {path}: {exc}") from exc
        cached = self._files.get(path)
        if cached is not None and cached[0] == mtime:
            return cached[1]
        fsa = Fsa.load(path)
        pair = (fsa.unsplit(), fsa) if fsa.is_split else (fsa, self._split(fsa))
        self._files[path] = (mtime, pair)
        return pair

    def _publish(self, fsa: Fsa) -> None:
        self._fsa_pub.publish(fsa_to_msg(fsa, self.get_clock().now().nanoseconds))

    # -- services ---------------------------------------------------------------------------------
    def _on_build(self, request, response):
        if not self._busy.acquire(blocking=False):
            response.success, response.message = False, "busy: an FSA build is running; try again when it is done"
            return response
        try:
            with answer_errors(response, self.get_logger(), failed="building the FSA failed: "):
                self._build(request, response)
        finally:
            self._busy.release()
        return response

    def _build(self, request, response) -> None:
        from lfd_data.atomic import check_output_file
        from lfd_data.checks import check_path, check_request_numbers

        check_request_numbers(request)
        if request.output_path:   # checked before building: a path, writable (an old file is replaced)
            check_path(request.output_path, "output_path")
            check_output_file(request.output_path, overwrite=True, what="FSA file")
        demos = [demonstration_from_msg(m) for m in request.demonstrations]
        segmentation = segmentation_from_msg(request.segmentation)
        basic = build_fsa(demos, segmentation)
        split = self._split(basic)
        saved = ""
        if request.output_path:
            out = pathlib.Path(request.output_path)
            if not out.parent.is_dir():
                raise DataError(f"cannot save the FSA to {out}: folder {out.parent} does not exist")
            split.save(out)
            basic.save(basic_path(str(out)))
            saved = f"; saved to {out} and {basic_path(str(out))}"
        stamp = self.get_clock().now().nanoseconds
        response.fsa_basic = fsa_to_msg(basic, stamp)
        response.fsa = fsa_to_msg(split, stamp)
        with self._state:
            self._current, self._generation = (basic, split), self._generation + 1
        self._fsa_pub.publish(response.fsa)
        crit = ", ".join(f"{s.node}->{s.node_a}/{s.node_b} by {s.criterion}" for s in split.splits) or "none"
        response.success = True
        response.message = (f"FSA of {len(demos)} demonstrations: {_count(basic)} before splitting, "
                            f"{_count(split)} after; splits: {crit}{saved}")
        self.get_logger().info(response.message)

    def _on_classify(self, request, response):
        with answer_errors(response, self.get_logger(), failed="classification failed: "):
            from lfd_data.checks import check_request_numbers

            check_request_numbers(request)
            method = (request.method or "fsa-split").strip().lower()
            if method not in METHODS:
                raise DataError(f"unknown method {request.method!r}; known: {list(METHODS)}")
            if request.fsa_path:
                basic, split = self._load(request.fsa_path)
                key = ("file", request.fsa_path, self._files[request.fsa_path][0], method)
            else:
                with self._state:
                    if self._current is None:
                        raise DataError("no FSA yet: call /lfd/build_fsa, set fsa_path, or give fsa_path in the request")
                    (basic, split), gen = self._current, self._generation
                key = ("current", gen, method)
            seq = self._sequencers.get(key)
            if seq is None:
                if key[0] == "current":   # forget sequencers of FSAs that were replaced
                    for old in [k for k in self._sequencers if k[0] == "current" and k[1] != key[1]]:
                        del self._sequencers[old]
                seq = make_sequencer(method, fsa_basic=basic, fsa_split=split)
                self._sequencers[key] = seq
            fsa = seq.fsa
            object_ids = list(request.object_ids) or list(fsa.object_ids)
            observation = observation_from_msg(request.observation, object_ids)
            current = request.current_node or START
            nxt = seq.start(observation) if current == START else seq.next_node(current, observation)
            response.next_node = nxt
            response.distance = 0.0
            if nxt != END:
                exemplar, distance = seq.nearest_exemplar(nxt, observation)
                response.exemplar = exemplar_to_msg(exemplar)
                response.distance = float(distance)
            response.success = True
            response.message = f"{method}: {current} -> {nxt}"
        return response


def main(args=None) -> int:
    return spin_node(FsaServer, args, executor="multi", num_threads=4)


if __name__ == "__main__":
    main()
