"""learning_node: learn a task (segment -> frames -> DMPs -> FSA) as a ROS service and action.

- service ``/lfd/learn_task`` (lfd_msgs/srv/LearnTask), what users call with ``ros2 service call``;
- action ``/lfd/learn_task`` (lfd_msgs/action/LearnTask) with progress feedback and cancel;
- progress on ``/lfd/learning/progress`` (lfd_msgs/msg/Progress) while it works.

The node orchestrates; the stage nodes do the work, over DDS (as Nav2's bt_navigator drives
planner_server and controller_server; :mod:`lfd_executive.stage_clients`): segmentation_node
(action ``/lfd/segment``: its feedback is relayed as learning progress, a cancel is passed on),
frame_detection_node (``/lfd/detect_frames``), dmp_planner_node (``/lfd/learn_dmp``), fsa_node
(``/lfd/build_fsa``). This node writes the model directory (aside, swapped in when complete: a
failed job leaves nothing half-written). A stage node that is missing (looked for up to
``stage_wait_timeout`` s before any work), goes away, refuses or fails ends the job with a
message naming the stage. The job's BP-AR-HMM model settings are this node's parameters, sent
with the segment goal (so the model does not depend on segmentation_node's parameters; its
``jobs`` says how many chain processes it uses). ``lfd learn`` runs the same composition in
one process (:mod:`lfd_executive.stages`): same inputs and seed, same model.

One learning job at a time: a request while busy is rejected with the reason.
"""
from __future__ import annotations

import threading
import time

from lfd_msgs.action import LearnTask as LearnTaskAction
from lfd_msgs.msg import Progress
from lfd_msgs.srv import LearnTask
from rclpy.action import ActionServer, CancelResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node

from lfd_data import DataError
from lfd_data.bags import load_demonstrations
from lfd_data.conversions import demonstration_from_msg, segmentation_to_msg
from lfd_data.node_runner import ExclusiveJob, answer_errors, finish_goal, spin_node, watch_cancel

from lfd_segmentation.config import MODEL_PARAMETERS, config_from_parameters, parameter_defaults

from lfd_executive.learning import LearningCancelled, LearningConfig, LearningProgress, learn_task, write_model
from lfd_executive.stage_clients import GraphStages


class LearningNode(Node):
    def __init__(self) -> None:
        super().__init__("learning_node")
        self.declare_parameter("chains", 10)
        self.declare_parameter("iterations", 1000)
        self.declare_parameter("seed", 0)
        self.declare_parameter("frame_threshold", 0.0)     # m; <= 0: frame_detection_node's distance_threshold
        self.declare_parameter("dmp_basis", "fourier")
        # s to find every stage node before a job: discovery between processes that have just started
        # took over 10 s on a loaded 2-core machine (lfd demo beside a 10-chain lfd learn)
        self.declare_parameter("stage_wait_timeout", 60.0)
        self.declare_parameter("stage_timeout", 600.0)      # s for a stage service to answer (the segment goal: no limit)
        self.declare_parameter("pictures", True)            # render the model's pictures (segmentation, FSAs)
        # the BP-AR-HMM's model settings (lfd_segmentation.config.MODEL_PARAMETERS, e.g. the MNIW
        # prior that the thesis adjusted for simulated data), the same as segmentation_node's
        for name, value in parameter_defaults().items():
            self.declare_parameter(name, value)
        self._job = ExclusiveJob()
        self._stop = threading.Event()
        self._stages = GraphStages(self, callback_group=ReentrantCallbackGroup(), stop=self._stop,
                                   wait_timeout=float(self.get_parameter("stage_wait_timeout").value),
                                   call_timeout=float(self.get_parameter("stage_timeout").value))
        self._progress_pub = self.create_publisher(Progress, "/lfd/learning/progress", 10)
        work = ReentrantCallbackGroup()
        self.create_service(LearnTask, "/lfd/learn_task", self._on_service, callback_group=work)
        self._action = ActionServer(self, LearnTaskAction, "/lfd/learn_task", execute_callback=self._on_action,
                                    goal_callback=self._on_goal, cancel_callback=lambda _: CancelResponse.ACCEPT,
                                    callback_group=MutuallyExclusiveCallbackGroup())
        self.get_logger().info("ready: service and action /lfd/learn_task")

    # -- the job ----------------------------------------------------------------------------
    def _config(self, request) -> LearningConfig:
        p = lambda name: self.get_parameter(name).value  # noqa: E731
        model = config_from_parameters({n: p(n) for n in MODEL_PARAMETERS})       # checked: a clear error if bad
        return LearningConfig(chains=int(request.chains or p("chains")), iterations=int(request.iterations or p("iterations")),
                              seed=int(request.seed if request.seed >= 0 else p("seed")),
                              frame_threshold=float(p("frame_threshold")), dmp_basis=str(p("dmp_basis")),
                              segmentation={n: getattr(model, n) for n in MODEL_PARAMETERS})

    def _learn(self, request, response, feedback=None, cancel: threading.Event | None = None):
        started = {"load": time.monotonic()}     # stage -> when it started (the log says how long each took)

        def progress(p: LearningProgress) -> None:
            started.setdefault(p.stage, time.monotonic())
            msg = Progress(task="learn", stage=p.stage, chain=p.chain, iteration=p.iteration, total_iterations=p.total_iterations,
                           log_likelihood=float(p.log_likelihood), num_motion_categories=p.num_modes, fraction=float(p.fraction),
                           message=p.message)
            try:
                msg.header.stamp = self.get_clock().now().to_msg()
                self._progress_pub.publish(msg)
                if feedback is not None:
                    feedback(msg)
            except Exception:       # the context went away (shutting down): the job stops
                self._stop.set()

        with answer_errors(response, self.get_logger(), failed="learning failed: ", expected=(LearningCancelled,)):
            if not request.model_dir:
                raise DataError("model_dir is empty: say where to write the model")
            from lfd_data.checks import check_mcmc_budget, check_path, check_request_numbers

            from lfd_executive.learning import check_model_dir

            check_path(request.model_dir, "model_dir")
            check_mcmc_budget(request)       # before anything is used: e.g. a seed below -1 is refused
            check_request_numbers(request)
            check_model_dir(request.model_dir, overwrite=request.overwrite)   # writable; an old model only with overwrite
            demos = [demonstration_from_msg(m) for m in request.demonstrations]
            demos += load_demonstrations(list(request.bag_paths)) if request.bag_paths else []
            config = self._config(request)
            self._stages.wait_timeout = float(self.get_parameter("stage_wait_timeout").value)   # (may be set at run time)
            self._stages.call_timeout = float(self.get_parameter("stage_timeout").value)
            self.get_logger().info(f"learning from {len(demos)} demonstrations, {config.chains} chains x "
                                   f"{config.iterations} iterations, seed {config.seed}")
            model = learn_task(demos, config, progress=progress, cancel=cancel, stages=self._stages)
            if self._stop.is_set():
                raise LearningCancelled("shutting down")
            root = write_model(model, request.model_dir, overwrite=request.overwrite, progress=progress,
                               pictures=bool(self.get_parameter("pictures").value))
            response.success, response.message, response.model_dir = True, f"model written to {root}", str(root)
            times = sorted(started.items(), key=lambda kv: kv[1])
            self.get_logger().info(f"model written to {root} in {time.monotonic() - times[0][1]:.1f} s: " + ", ".join(
                f"{stage} {t1 - t0:.2f} s" for (stage, t0), (_, t1) in zip(times, times[1:])))
            response.segmentation = segmentation_to_msg(model.segmentation)
            from lfd_fsa.conversions import fsa_to_msg

            response.fsa = fsa_to_msg(model.fsa_split)
        return response

    # -- front ends -------------------------------------------------------------------------
    def _on_service(self, request, response):
        return self._job.run(response, "busy: a learning job is running; try again when it is done",
                             lambda: self._learn(request, response))

    def _on_goal(self, goal_request):
        return self._job.goal_response(log=self.get_logger().warning, message="rejecting a learn goal: busy")

    def _on_action(self, goal_handle):
        result = LearnTaskAction.Result()
        if not self._job.try_start():
            goal_handle.abort()
            result.success, result.message = False, "busy: a learning job is running"
            return result
        cancel = threading.Event()
        try:
            with watch_cancel(goal_handle, cancel.set, period=0.1):
                self._learn(goal_handle.request, result, cancel=cancel,
                            feedback=lambda m: goal_handle.publish_feedback(LearnTaskAction.Feedback(progress=m)))
        finally:
            self._job.finish()
        finish_goal(goal_handle, canceled=cancel.is_set(), succeeded=result.success, logger=self.get_logger())
        return result

    def stop(self) -> None:
        """On shutdown: end a running job (its segment goal is cancelled) before the node goes away."""
        self._stop.set()
        self._job.wait_idle(timeout=4.0)


def main(args=None) -> int:
    # Ctrl-C arrives as KeyboardInterrupt while the context is still valid (no rclpy signal
    # handler), so a running job can still cancel its segment goal on segmentation_node.
    return spin_node(LearningNode, args, executor="multi", num_threads=4, handle_signals=False, poll=0.2,
                     before_destroy=LearningNode.stop)


if __name__ == "__main__":
    main()
