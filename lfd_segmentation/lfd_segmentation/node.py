"""``segmentation_node``: the BP-AR-HMM as a ROS 2 service and action (thesis Ch. 4.4.2, 5.3.1).

- service ``/lfd/segment`` (lfd_msgs/srv/SegmentDemonstrations): inline demonstrations and/or bag paths in,
  a SegmentationResult out (``ros2 service call``);
- action ``/lfd/segment`` (lfd_msgs/action/Segment): the same, with progress feedback every few
  sweeps (chain, iteration, log likelihood, number of modes) and cancel honoured within a second;
- topic ``/lfd/segmentation/progress`` (lfd_msgs/msg/Progress) while any segmentation runs.

One segmentation at a time: a second request while busy is rejected (service: ``success=False``
with the reason; action: the goal is rejected and the reason logged). Request fields equal to 0
(chains, iterations) or -1 (seed) take the node's parameters; ``settings`` (NAME=VALUE, names of
lfd_segmentation.config.MODEL_PARAMETERS) override the node's model parameters for that request
(learning_node sends its own this way, so a learned model does not depend on this node's).
"""
from __future__ import annotations

import threading
import time

import rclpy
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from lfd_msgs.action import Segment
from lfd_msgs.msg import Progress
from lfd_msgs.srv import SegmentDemonstrations

from lfd_data import DataError
from lfd_data.node_runner import ExclusiveJob, finish_goal, spin_node
from lfd_segmentation.config import (MODEL_PARAMETERS, SegmentationConfig, config_from_parameters, parameter_defaults,
                                     parse_settings)
from lfd_segmentation.core import SegmentationProgress, segment_demonstrations
from lfd_segmentation.sampler import SegmentationCancelled

_DEFAULTS = SegmentationConfig()
_PARAMS = {"chains": _DEFAULTS.chains, "iterations": _DEFAULTS.iterations, "jobs": _DEFAULTS.jobs, "seed": _DEFAULTS.seed,
           "executor": _DEFAULTS.executor, "cluster": _DEFAULTS.cluster,   # where the chains run (executors.py)
           **parameter_defaults(), "progress_every": _DEFAULTS.progress_every}


class SegmentationNode(Node):
    def __init__(self) -> None:
        super().__init__("segmentation_node")
        for name, value in _PARAMS.items():
            self.declare_parameter(name, value)
        self._job = ExclusiveJob()
        self._group = ReentrantCallbackGroup()
        self._progress_pub = self.create_publisher(Progress, "/lfd/segmentation/progress", 10)
        self._srv = self.create_service(SegmentDemonstrations, "/lfd/segment", self._on_service,
                                        callback_group=self._group)
        self._action = ActionServer(self, Segment, "/lfd/segment", execute_callback=self._on_execute,
                                    goal_callback=self._on_goal, cancel_callback=self._on_cancel,
                                    callback_group=self._group)
        self._cancel = threading.Event()
        self.get_logger().info("segmentation_node ready: service and action /lfd/segment")

    # -- configuration -----------------------------------------------------------------------------
    def _config(self, request) -> SegmentationConfig:
        from lfd_data.checks import check_mcmc_budget, check_path, check_request_numbers

        check_mcmc_budget(request)   # e.g. seed -12345 (no uint64 result seed) is refused here
        check_request_numbers(request)
        for what, value in (("library_path", request.library_path), ("save_library_path", request.save_library_path)):
            if value:
                check_path(value, what)
        if request.save_library_path:   # writable, checked before sampling
            from lfd_data.atomic import check_output_file

            check_output_file(request.save_library_path, overwrite=True, what="skill library")
        p = {n: self.get_parameter(n).value for n in _PARAMS}
        # the request's own model settings (NAME=VALUE, e.g. learning_node's) override the parameters
        return config_from_parameters(
            {**{n: p[n] for n in MODEL_PARAMETERS}, **parse_settings(getattr(request, "settings", []))},
            chains=int(request.chains or p["chains"]), iterations=int(request.iterations or p["iterations"]),
            seed=int(p["seed"] if request.seed == -1 else request.seed), jobs=int(p["jobs"]),
            executor=str(p["executor"]), cluster=str(p["cluster"]),
            progress_every=max(1, int(p["progress_every"])))

    def _demos(self, request):
        from lfd_data.conversions import demonstration_from_msg
        demos = []
        for i, m in enumerate(request.demonstrations):
            try:
                demos.append(demonstration_from_msg(m))
            except DataError:
                raise
            except Exception as exc:  # malformed message contents
                raise DataError(f"inline demonstration {i} ({m.demo_id!r}) is malformed: {exc}") from exc
        if request.bag_paths:
            from lfd_data.bags import load_demonstrations
            demos.extend(load_demonstrations(list(request.bag_paths)))
        if not demos:
            raise DataError("no demonstrations given (neither inline demonstrations nor bag paths)")
        return demos

    # -- the work ----------------------------------------------------------------------------------
    def _segment(self, request, feedback=None):
        """Run a segmentation; returns (success, message, SegmentationResult msg or None)."""
        from lfd_data.conversions import segmentation_to_msg
        from lfd_segmentation.library import SkillLibrary
        last = [0.0]

        def progress(p: SegmentationProgress) -> None:
            now = time.monotonic()
            if now - last[0] < 0.1 and p.fraction < 1.0:
                return
            last[0] = now
            msg = Progress(task="segment", stage="sampling", chain=int(p.chain), iteration=int(p.iteration),
                           total_iterations=int(p.total_iterations), log_likelihood=float(p.log_likelihood),
                           num_motion_categories=int(p.num_modes), fraction=float(p.fraction),
                           message=f"chain {p.chain + 1}/{p.total_chains}, sweep {p.iteration}/{p.total_iterations}")
            if not rclpy.ok():      # shutting down (Ctrl-C): stop the work, publish nothing
                self._cancel.set()
                return
            try:
                msg.header.stamp = self.get_clock().now().to_msg()
                self._progress_pub.publish(msg)
                if feedback is not None:
                    feedback(msg)
            except Exception:      # the context went away between the check and the publish
                self._cancel.set()

        try:
            cfg = self._config(request)
            demos = self._demos(request)
            library = SkillLibrary.load(request.library_path) if request.library_path else None
            t0 = time.monotonic()
            seg = segment_demonstrations(demos, cfg, library=library, progress=progress, cancel=self._cancel)
            if request.save_library_path:
                try:
                    SkillLibrary.from_segmentation(seg).merged_with(library).save(request.save_library_path)
                except OSError as exc:
                    raise DataError(f"cannot write skill library {request.save_library_path}: {exc}") from exc
            dt = time.monotonic() - t0
            done = Progress(task="segment", stage="done", fraction=1.0, num_motion_categories=seg.num_motion_categories,
                            log_likelihood=float(seg.log_likelihood), message=f"done in {dt:.1f} s")
            if rclpy.ok():
                done.header.stamp = self.get_clock().now().to_msg()
                self._progress_pub.publish(done)
            msg = (f"segmented {len(demos)} demonstration(s): {seg.num_motion_categories} motion categories, "
                   f"{len(seg.segments())} segments, log likelihood {seg.log_likelihood:.2f}, seed {seg.seed}, "
                   f"{cfg.chains} chains x {cfg.iterations} sweeps in {dt:.1f} s")
            self.get_logger().info(msg)
            return True, msg, segmentation_to_msg(seg)
        except SegmentationCancelled:
            return False, "segmentation cancelled", None
        except DataError as exc:
            if not rclpy.ok():
                return False, str(exc), None
            self.get_logger().warning(f"segmentation refused: {exc}")
            return False, str(exc), None
        except Exception as exc:  # never let the node die on a request
            if not rclpy.ok():
                return False, "shutting down", None
            self.get_logger().error(f"segmentation failed: {exc!r}")
            return False, f"segmentation failed: {exc!r}", None

    # -- service -----------------------------------------------------------------------------------
    def _on_service(self, request, response):
        def work():
            self._cancel.clear()
            ok, message, result = self._segment(request)
            response.success = ok
            response.message = message
            if result is not None:
                response.result = result
            return response

        return self._job.run(response, "busy: a segmentation is already running; try again when it has finished", work)

    # -- action ------------------------------------------------------------------------------------
    def _on_goal(self, goal_request):
        if not self._job.try_start():   # held until the goal's execution ends
            self.get_logger().warning("segment goal rejected: busy, a segmentation is already running")
            return GoalResponse.REJECT
        self._cancel.clear()
        return GoalResponse.ACCEPT

    def _on_cancel(self, goal_handle):
        self._cancel.set()
        return CancelResponse.ACCEPT

    def _on_execute(self, goal_handle):
        try:
            def feedback(msg):
                goal_handle.publish_feedback(Segment.Feedback(progress=msg))
            ok, message, result = self._segment(goal_handle.request, feedback=feedback)
        finally:
            self._job.finish()
        if not ok and message == "segmentation cancelled" and not goal_handle.is_cancel_requested:
            message = "segmentation stopped: the node is shutting down"
        out = Segment.Result(success=ok, message=message)
        if result is not None:
            out.result = result
        finish_goal(goal_handle, canceled=goal_handle.is_cancel_requested, succeeded=ok, logger=self.get_logger())
        return out

    def stop(self) -> None:
        """On shutdown: cancel a running segmentation and let it return before the node goes away."""
        self._cancel.set()
        self._job.wait_idle(timeout=3.0)


def main(args=None) -> int:
    # Ctrl-C arrives as KeyboardInterrupt while the context is still valid (no rclpy signal
    # handler), so a running segmentation is cancelled and its goal finished (canceled) before
    # the node goes away; the spin returns to Python every 0.2 s so that Ctrl-C is seen.
    return spin_node(SegmentationNode, args, executor="multi", num_threads=4, handle_signals=False, poll=0.2,
              before_destroy=SegmentationNode.stop)


if __name__ == "__main__":
    main()
