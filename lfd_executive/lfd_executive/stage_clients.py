"""The learning stages served by the stage nodes over DDS (the graph path of learning_node).

:class:`GraphStages` has the interface of :class:`lfd_executive.stages.InProcessStages` and
composes the nodes as Nav2's bt_navigator composes its servers, through their interfaces only:

- segmentation: a goal on segmentation_node's action ``/lfd/segment`` (inline demonstrations,
  chains / iterations / seed and the BP-AR-HMM model settings of the learning job); its feedback
  comes back as learning progress, a cancel of the learning job cancels the goal;
- coordinate frames: ``/lfd/detect_frames`` on frame_detection_node;
- one DMP per segment: ``/lfd/learn_dmp`` on dmp_planner_node (requests pipelined, at most
  ``dmp_window`` = 4 in flight: a service's request queue keeps the last 10 (the default services
  QoS), so more in flight from one or several clients would be dropped, measured: 10 of 16 answered);
- FSA and semantic splitting: ``/lfd/build_fsa`` on fsa_node (which then publishes it on ``/lfd/fsa``).

Every stage node is looked for before the work starts (``check``); a stage that is missing,
refuses, answers an error, goes away while working (its interface disappears from the graph) or
does not answer in time raises :class:`lfd_executive.stages.StageError` naming the stage, node
and interface. The services (frames, DMP, FSA) are pure functions of their request, so a request
left unanswered for ``retry_after`` s while its node is still there is sent again (a warning
says so) and the first answer to either copy is taken: a request or response lost on the way
(seen once on a machine at load 13: a relearn waited the whole 600 s for one) costs
``retry_after``, not the job. A node that exits (Ctrl-C, crash with a clean DDS exit) is noticed within about a
second; one killed outright only when DDS drops it (Fast DDS: its participant lease).

The client node's callbacks must run on other executor threads than the one that calls these
methods (learning_node: a MultiThreadedExecutor, the clients in their own reentrant group).
"""
from __future__ import annotations

import threading
import time
from dataclasses import asdict, fields
from typing import Callable, Sequence

from lfd_data import Demonstration, Segmentation

from lfd_executive.stages import StageError, stage_label


class _NoAnswer(StageError):
    """No answer within the wait's timeout (the node still there)."""


class _FirstAnswer:
    """The first of several futures (copies of one request) to complete, with a future's
    ``add_done_callback`` / ``result`` / ``exception`` (what :meth:`GraphStages._wait` uses)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._done = None
        self._callbacks: list = []

    def add(self, future) -> None:
        future.add_done_callback(self._complete)

    def _complete(self, future) -> None:
        with self._lock:
            if self._done is not None:
                return
            self._done, callbacks = future, list(self._callbacks)
        for cb in callbacks:
            cb(self)

    def add_done_callback(self, cb) -> None:
        with self._lock:
            if self._done is None:
                self._callbacks.append(cb)
                return
        cb(self)

    def exception(self):
        return self._done.exception()

    def result(self):
        return self._done.result()

# SegmentationConfig fields a segment goal carries itself (chains, iterations, seed) or that do
# not change the result (worker processes, reporting): the segmentation node's own for the rest.
_GOAL_FIELDS = {"chains", "iterations", "seed", "jobs", "progress_every", "keep_trace"}


class GraphStages:
    """Learning stages run by the stage nodes; ``node`` is the rclpy node whose clients call them."""

    where = "graph"

    def __init__(self, node, callback_group=None, wait_timeout: float = 60.0, call_timeout: float = 600.0,
                 dmp_window: int = 4, stop: threading.Event | None = None, retry_after: float = 60.0) -> None:
        from lfd_msgs.action import Segment
        from lfd_msgs.srv import BuildFsa, DetectFrames, LearnDmp
        from lfd_data.node_runner import action_client

        self.node = node
        self.wait_timeout, self.call_timeout = float(wait_timeout), float(call_timeout)
        self.retry_after = float(retry_after)
        self.dmp_window = max(1, int(dmp_window))
        self.stop = stop or threading.Event()       # set when the node shuts down: abandon (and cancel) the work
        group = callback_group
        self._segment = action_client(node, Segment, "/lfd/segment", callback_group=group)
        self._frames = node.create_client(DetectFrames, "/lfd/detect_frames", callback_group=group)
        self._dmp = node.create_client(LearnDmp, "/lfd/learn_dmp", callback_group=group)
        self._fsa = node.create_client(BuildFsa, "/lfd/build_fsa", callback_group=group)
        self._ready = {"segment": self._segment.server_is_ready, "frames": self._frames.service_is_ready,
                       "dmp": self._dmp.service_is_ready, "fsa": self._fsa.service_is_ready}
        self._msgs: tuple[list, list] = ([], [])          # (demonstrations, their messages): converted once per job

    # -- plumbing ---------------------------------------------------------------------------
    def check(self) -> None:
        """Wait up to ``wait_timeout`` s for every stage node; StageError naming the missing ones."""
        from lfd_executive.stages import STAGES, stage_label

        start = time.monotonic()
        deadline, told = start + self.wait_timeout, False
        while True:
            missing = [s for s, ready in self._ready.items() if not ready()]
            if not missing or time.monotonic() >= deadline or self.stop.is_set():
                break
            if not told and time.monotonic() - start >= min(5.0, self.wait_timeout / 2):
                told = True   # (a node still starting on a loaded machine, or one never started: say which)
                self.node.get_logger().warning(
                    f"waiting up to {self.wait_timeout:g} s for {', '.join(stage_label(s) for s in missing)}")
            time.sleep(0.05)
        if missing:
            also = f" (nor the {'; '.join(stage_label(s) for s in missing[1:])})" if len(missing) > 1 else ""
            nodes = ", ".join(STAGES[s][1] for s in missing)
            raise StageError(missing[0], f"not reachable within {self.wait_timeout:g} s{also}: start {nodes} "
                             "(ros2 launch lfd_executive lfd.launch.py starts every stage node)")

    def _wait(self, future, stage: str, timeout: float | None = None, cancel: threading.Event | None = None,
              on_cancel: Callable[[], None] | None = None):
        """The future's result; StageError if the stage's node goes away or ``timeout`` passes.

        ``cancel`` set: ``on_cancel()`` once (the stage is told), then wait on for its answer.
        """
        from lfd_executive.learning import LearningCancelled

        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        timeout = self.call_timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        gone_since = None
        cancelled_at = None
        while not done.wait(0.05):
            now = time.monotonic()
            if self.stop.is_set() or (cancel is not None and cancel.is_set()):
                why = "shutting down" if self.stop.is_set() else "learning cancelled"
                if on_cancel is None:
                    raise LearningCancelled(why)
                if cancelled_at is None:       # tell the stage, then wait (a little) for its answer
                    on_cancel()
                    cancelled_at = now
                elif now - cancelled_at > (2.0 if self.stop.is_set() else 5.0):
                    raise LearningCancelled(why)
            if not self._ready[stage]():
                gone_since = gone_since or now
                if now - gone_since > 1.0:
                    raise StageError(stage, "went away while working on the request (did the node stop or crash?)")
            else:
                gone_since = None
            if now > deadline:
                raise _NoAnswer(stage, f"did not answer within {timeout:g} s")
        exc = future.exception()
        if exc is not None:
            raise StageError(stage, f"the call failed: {type(exc).__name__}: {exc}")
        return future.result()

    def _demo_msgs(self, demos: Sequence[Demonstration]) -> list:
        from lfd_data.conversions import demonstration_to_msg

        cached_demos, cached_msgs = self._msgs
        if len(cached_demos) == len(demos) and all(a is b for a, b in zip(cached_demos, demos)):
            return cached_msgs
        msgs = [demonstration_to_msg(d) for d in demos]
        self._msgs = (list(demos), msgs)
        return msgs

    def _answer(self, client, stage: str, request, future=None, cancel: threading.Event | None = None):
        """The answer to a service request (``future``: its copy already sent, if any), sent again
        every ``retry_after`` s without an answer while the node is there; the first answer to any
        copy is taken. StageError after ``call_timeout`` s in all."""
        first = _FirstAnswer()
        first.add(client.call_async(request) if future is None else future)
        deadline = time.monotonic() + self.call_timeout
        sent = 1
        while True:
            left = deadline - time.monotonic()
            try:
                return self._wait(first, stage, timeout=max(0.0, min(self.retry_after, left)), cancel=cancel)
            except _NoAnswer:
                if time.monotonic() >= deadline:
                    raise StageError(stage, f"did not answer within {self.call_timeout:g} s "
                                     f"({sent} cop{'y' if sent == 1 else 'ies'} of the request sent)") from None
            sent += 1
            self.node.get_logger().warning(f"{stage_label(stage)}: no answer in {self.retry_after:g} s with the node "
                                           f"still there; sending the request again (copy {sent})")
            first.add(client.call_async(request))

    def _call(self, client, stage: str, request):
        response = self._answer(client, stage, request)
        if not response.success:
            raise StageError(stage, response.message or "failed (no message)")
        return response

    # -- the stages ---------------------------------------------------------------------------
    def segment(self, demos: Sequence[Demonstration], config, progress: Callable | None = None,
                cancel: threading.Event | None = None) -> Segmentation:
        from action_msgs.msg import GoalStatus
        from lfd_msgs.action import Segment

        from lfd_data.conversions import segmentation_from_msg
        from lfd_segmentation.config import MODEL_PARAMETERS, SegmentationConfig
        from lfd_segmentation.core import SegmentationProgress

        from lfd_executive.learning import LearningCancelled

        defaults = SegmentationConfig()
        other = [f.name for f in fields(config) if f.name not in _GOAL_FIELDS and f.name not in MODEL_PARAMETERS
                 and getattr(config, f.name) != getattr(defaults, f.name)]
        if other:
            raise StageError("segment", f"settings {other} cannot be sent with a segment goal (only "
                             f"{', '.join(MODEL_PARAMETERS)}): set them as segmentation_node parameters")
        goal = Segment.Goal(demonstrations=self._demo_msgs(demos), chains=int(config.chains),
                            iterations=int(config.iterations), seed=int(config.seed),
                            settings=[f"{n}={getattr(config, n)}" for n in MODEL_PARAMETERS])

        def feedback(msg) -> None:
            p = msg.feedback.progress
            if progress is not None and p.total_iterations:
                progress(SegmentationProgress(chain=int(p.chain), iteration=int(p.iteration),
                                              total_iterations=int(p.total_iterations), log_likelihood=float(p.log_likelihood),
                                              num_modes=int(p.num_motion_categories), fraction=float(p.fraction)))

        sent = self._segment.send_goal_async(goal, feedback_callback=feedback)
        try:
            handle = self._wait(sent, "segment", cancel=cancel)
        except LearningCancelled:   # cancelled before the node answered: cancel the goal once it is taken
            sent.add_done_callback(lambda f: f.result() is not None and f.result().accepted and f.result().cancel_goal_async())
            raise
        if not handle.accepted:
            raise StageError("segment", "segmentation_node rejected the goal (busy with another segmentation?)")
        wrapped = self._wait(handle.get_result_async(), "segment", timeout=float("inf"), cancel=cancel,
                             on_cancel=handle.cancel_goal_async)
        result = wrapped.result
        if wrapped.status == GoalStatus.STATUS_CANCELED or (cancel is not None and cancel.is_set()):
            raise LearningCancelled("learning cancelled")
        if wrapped.status != GoalStatus.STATUS_SUCCEEDED or not result.success:
            raise StageError("segment", result.message or f"goal ended with status {wrapped.status}")
        return segmentation_from_msg(result.result)

    def detect_frames(self, demos: Sequence[Demonstration], segmentation: Segmentation,
                      distance_threshold: float = 0.0) -> tuple[Segmentation, list[dict]]:
        from lfd_frames.node import decision_from_msg
        from lfd_msgs.srv import DetectFrames

        from lfd_data.conversions import segmentation_from_msg, segmentation_to_msg

        res = self._call(self._frames, "frames", DetectFrames.Request(
            demonstrations=self._demo_msgs(demos), segmentation=segmentation_to_msg(segmentation),
            distance_threshold=float(distance_threshold) if distance_threshold > 0 else 0.0))
        return segmentation_from_msg(res.segmentation), [asdict(decision_from_msg(m)) for m in res.decisions]

    def learn_dmps(self, trajectories: Sequence[tuple], basis: str = "fourier", num_bases: int = 0,
                   cancel: threading.Event | None = None) -> list[dict]:
        from lfd_msgs.srv import LearnDmp

        from lfd_data.conversions import pose_to_msg

        from lfd_executive.dmp_conversions import dmp_from_msg
        from lfd_executive.learning import LearningCancelled

        def request(times, poses, grippers):
            return LearnDmp.Request(times=[float(t) for t in times], poses=[pose_to_msg(p) for p in poses],
                                    grippers=[] if grippers is None else [float(g) for g in grippers],
                                    basis=basis, num_bases=int(num_bases))

        out: list[dict] = []
        pending: list = []
        queue = list(trajectories)
        while queue or pending:
            while queue and len(pending) < self.dmp_window:
                req = request(*queue.pop(0))
                pending.append((self._dmp.call_async(req), req))
            if cancel is not None and cancel.is_set():
                raise LearningCancelled("learning cancelled")
            future, req = pending.pop(0)
            res = self._answer(self._dmp, "dmp", req, future=future, cancel=cancel)
            if not res.success:
                raise StageError("dmp", f"segment {len(out) + 1} of {len(trajectories)}: {res.message}")
            out.append(dmp_from_msg(res.dmp).to_dict())
        return out

    def build_fsa(self, demos: Sequence[Demonstration], segmentation: Segmentation):
        from lfd_fsa.conversions import fsa_from_msg
        from lfd_msgs.srv import BuildFsa

        from lfd_data.conversions import segmentation_to_msg

        res = self._call(self._fsa, "fsa", BuildFsa.Request(demonstrations=self._demo_msgs(demos),
                                                            segmentation=segmentation_to_msg(segmentation)))
        return fsa_from_msg(res.fsa_basic), fsa_from_msg(res.fsa)
