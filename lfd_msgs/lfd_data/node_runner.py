"""The shared shell of every lfd node: ``main()`` (init, spin, clean SIGINT) and one-job-at-a-time front ends.

Used only by the node modules (``*_node.py`` / ``node.py`` of lfd_segmentation, lfd_frames,
lfd_fsa, lfd_executive, lfd_sim_bridge); no pure core imports it, and ``import lfd_data`` does not
import it.

Why here: lfd_msgs (which installs the ``lfd_data`` Python package) is the one package every
node package already depends on (``<exec_depend>lfd_msgs</exec_depend>`` in each package.xml),
so nothing new is needed. lfd_data itself stays the rclpy-free data model: this module imports
rclpy only inside its functions, so importing it costs nothing and needs no ROS; the packages
that call it all declare ``<exec_depend>rclpy</exec_depend>``.

- :func:`spin_node`: what each node's ``main()`` did by hand: ``rclpy.init``, build the node,
  spin a (Multi|Single)ThreadedExecutor, treat Ctrl-C / an external shutdown as a normal end,
  then clean up, destroy the node and shut rclpy down; no traceback on SIGINT.
- :class:`ExclusiveJob`: one long-running job (segmentation, learning, replay) at a time behind
  a service and an action; a second request while one runs is refused with a message.
- :func:`watch_cancel`: the action cancel watcher, a thread that polls
  ``goal_handle.is_cancel_requested`` while the job runs and calls ``on_cancel`` once.
- :func:`finish_goal`: the goal's terminal state (canceled / succeeded / aborted), skipped
  quietly when the node is shutting down.
- :func:`answer_errors`: a failed request answered ``success=False, message=...`` (bad input:
  its own message; anything else: traceback logged), never a dead node.
- :func:`action_client`: rclpy's ActionClient for a node whose executor spins in other threads
  than the one that sends goals (ros2/rclpy#1123 mended).
"""
from __future__ import annotations

import contextlib
import faulthandler
import signal
import sys
import threading
import traceback
from typing import Callable, Iterator, TypeVar

from lfd_data.dds import use_lfd_profiles
from lfd_data.model import DataError

R = TypeVar("R")

#: What a node's constructor raises for bad parameters or unreadable scene/bag files: the
#: ``startup_errors`` of the sim bridge and the recorder (message on stderr, exit code 1).
PARAMETER_ERRORS: tuple[type[BaseException], ...] = (DataError, ValueError, RuntimeError, OSError)


def _interrupt_once(stop: threading.Event) -> None:
    """The first SIGINT sets ``stop``, which ends the polling spin; later ones are ignored while
    the node cleans up.

    Ctrl-C in a terminal running ``ros2 launch`` delivers SIGINT twice (the terminal's, to the
    whole process group, then launch's own): the second must not interrupt the clean-up. Also
    installed when SIGINT was inherited as ignored (a background job of a script), so that
    Ctrl-C / ``kill -INT`` stops every node alike. rclpy's handler, installed after, chains to it.

    It never raises: a KeyboardInterrupt raised at an arbitrary bytecode of the spin can land
    inside ``threading``'s own locks (the executor's thread pool takes its idle semaphore's lock
    in ``submit``) and leave one held for good; the clean-up's next ``spin_once`` then deadlocks
    (seen: 1 in 10-20 Ctrl-C's of a node spun without rclpy's handler).
    """
    def on_sigint(signum, frame):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        stop.set()

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, on_sigint)
        with contextlib.suppress(AttributeError, RuntimeError, ValueError):   # stacks on demand: kill -USR1 <pid>
            faulthandler.register(signal.SIGUSR1, all_threads=True)


def _flush(runner, times: int = 10, period: float = 0.05) -> None:
    """Spin a little after the clean-up, while the context is still valid: what it finished
    (an action goal's result, sent by an executor task) then reaches the client."""
    import rclpy

    for _ in range(times):
        if not rclpy.ok():
            return
        try:
            runner.spin_once(timeout_sec=period)
        except Exception:  # the context went away meanwhile
            return


def spin_node(node_class: Callable[[], object], args=None, *, executor: str = "multi", num_threads: int | None = None,
              program: str = "", startup_errors: tuple[type[BaseException], ...] = (), handle_signals: bool = True,
              poll: float | None = None, until: Callable[[object], bool] | None = None,
              before_destroy: Callable[[object], None] | None = None,
              exit_code: Callable[[object], int] | None = None) -> int:
    """Run one node until Ctrl-C or shutdown; returns the exit code (0 unless said otherwise).

    ``executor``: "multi" (``MultiThreadedExecutor(num_threads)``) or "single"
    (``SingleThreadedExecutor``). ``startup_errors``: exceptions of the node's constructor (bad
    parameters, unreadable files) printed as ``"<program>: <message>"`` on stderr, exit code 1.
    ``handle_signals=False``: rclpy installs no SIGINT handler, so the context is still valid
    after Ctrl-C and ``before_destroy`` can still finish goals. ``poll`` (s, default 0.1): the
    spin is ``spin_once(poll)`` while rclpy is ok, no SIGINT came and ``until(node)`` is not
    true, never one unbounded wait: rclpy's own handler triggers the executors' guard conditions
    *before* it shuts the context down (its signal thread, ``rclpy::shutdown_contexts``), so an
    executor woken in between sees a valid context, waits again with no time-out and is never
    woken (a node that ignored its Ctrl-C). ``before_destroy(node)``: the node's own clean-up
    (stop threads, close files), run before the executor and the node go away, also after
    Ctrl-C. ``exit_code(node)``: the code after a normal end of the spin. In every mode
    ``kill -USR1 <pid>`` prints every thread's stack to stderr (a hung node can say where).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
    from rclpy.exceptions import InvalidParameterTypeException

    if executor not in ("multi", "single"):
        raise ValueError(f"executor must be 'multi' or 'single', got {executor!r}")
    if poll is not None and not 0 < poll <= 10:
        raise ValueError(f"poll must lie in (0, 10] s, got {poll!r}")
    interrupted = threading.Event()
    _interrupt_once(interrupted)
    use_lfd_profiles()   # before rclpy.init: service responses wait for discovery (lfd_data.dds)
    if handle_signals:
        rclpy.init(args=args)
    else:
        from rclpy.signals import SignalHandlerOptions

        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    runner = None
    code = 0
    try:
        try:
            node = node_class()
        except (*startup_errors, InvalidParameterTypeException) as exc:  # bad parameters (-p alpha:=1 for a double): say why, exit 1
            print(f"{program or getattr(node_class, '__name__', 'node')}: {exc}", file=sys.stderr)
            return 1
        runner = MultiThreadedExecutor(num_threads=num_threads) if executor == "multi" else SingleThreadedExecutor()
        runner.add_node(node)
        while rclpy.ok() and not interrupted.is_set() and not (until is not None and until(node)):
            runner.spin_once(timeout_sec=0.1 if poll is None else poll)
        if exit_code is not None and not interrupted.is_set():
            code = int(exit_code(node))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # rclpy's signal handler shuts the context down at any moment of the spin: between the
        # executor's context check and its wait-set it raises RCLError ("the given context is not
        # valid"). With the context gone, that is the shutdown's end, not a failure of the node.
        if rclpy.ok():
            raise
    finally:
        try:
            if node is not None and before_destroy is not None:
                before_destroy(node)
                if runner is not None and not handle_signals:
                    _flush(runner)
        finally:
            if runner is not None:
                runner.shutdown(timeout_sec=1.0)
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
    return code


class ExclusiveJob:
    """One long-running job at a time; a request while one runs is refused with a message.

    The lock is taken without blocking: a callback never waits for another one.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()

    @property
    def running(self) -> bool:
        return self._lock.locked()

    def try_start(self) -> bool:
        """Claim the job slot; False if a job runs. Pair a True with :meth:`finish`."""
        return self._lock.acquire(blocking=False)

    def finish(self) -> None:
        self._lock.release()

    def wait_idle(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for a running job to end (shutdown); True if none runs now."""
        if self._lock.acquire(timeout=timeout):
            self._lock.release()
            return True
        return False

    def run(self, response: R, busy_message: str, work: Callable[[], R]) -> R:
        """``work()`` if no job runs, else ``response`` with ``success=False, message=busy_message``."""
        if not self.try_start():
            response.success, response.message = False, busy_message
            return response
        try:
            return work()
        finally:
            self.finish()

    def goal_response(self, goal_request=None, log: Callable[[str], None] | None = None, message: str = ""):
        """An action server's goal callback: REJECT while a job runs (``log(message)`` says so)."""
        from rclpy.action import GoalResponse

        if self.running:
            if log is not None:
                log(message)
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT


@contextlib.contextmanager
def answer_errors(response, logger, failed: str = "", expected: tuple[type[BaseException], ...] = ()) -> Iterator[None]:
    """Answer an exception of the ``with`` body on ``response`` (``success=False, message=...``).

    A :class:`lfd_data.DataError` (bad input: it names the demonstration / file at fault) or one
    of ``expected`` gives its own message; any other exception is unforeseen: its traceback goes
    to ``logger.error`` and the message is ``"<failed><Type>: <text>"``. The node keeps serving.
    While the node shuts down (Ctrl-C: rclpy's context is gone, so a job's next publish fails)
    the failure is the shutdown's: message "shutting down", nothing logged.
    """
    try:
        yield
    except (DataError, *expected) as exc:
        response.success, response.message = False, str(exc)
    except Exception as exc:  # never let a bad request take the node down
        import rclpy

        if not rclpy.ok():
            response.success, response.message = False, "shutting down"
            return
        logger.error(traceback.format_exc())
        response.success, response.message = False, f"{failed}{type(exc).__name__}: {exc}"


class _CancelWatch:
    fired = False


@contextlib.contextmanager
def watch_cancel(goal_handle, on_cancel: Callable[[], None], period: float = 0.1) -> Iterator[_CancelWatch]:
    """While the ``with`` body runs, a thread checks ``goal_handle.is_cancel_requested`` every
    ``period`` s and calls ``on_cancel()`` once when it is; the yielded object's ``fired`` says so."""
    watch = _CancelWatch()
    done = threading.Event()

    def run() -> None:
        while not done.wait(period):
            if goal_handle.is_cancel_requested:
                watch.fired = True
                on_cancel()
                return

    threading.Thread(target=run, name="cancel-watch", daemon=True).start()
    try:
        yield watch
    finally:
        done.set()


def finish_goal(goal_handle, canceled: bool, succeeded: bool, logger=None) -> None:
    """Put the goal in its terminal state: canceled, else succeeded, else aborted.

    While the node shuts down (rclpy's default context no longer valid: the one every lfd node
    uses) no goal state can be published: then it is skipped, quietly.
    """
    import rclpy

    if not rclpy.ok():
        return
    try:
        if canceled:
            goal_handle.canceled()
        elif succeeded:
            goal_handle.succeed()
        else:
            goal_handle.abort()
    except Exception as exc:  # the context went away while finishing
        if rclpy.ok():
            raise
        if logger is not None:
            logger.debug(f"goal not finished, shutting down: {exc!r}")


def hold_recording(node, token: str, owner: str, demo_id: str):
    """A publisher on the recording's owner topic (:func:`lfd_data.checks.recording_owner_topic`)
    that ``node`` holds while it owns the recording ``token`` (``lfd record``, the executive's
    correction recording): the recorder (``lfd_sim_bridge.recorder_node``) closes a recording,
    marked interrupted, whose owner's publisher is gone (its process died). Transient-local, so
    the announcement ``{"owner", "pid", "demo_id"}`` reaches a recorder that subscribes later.
    Destroy the returned publisher when the recording is stopped."""
    import json
    import os

    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String

    from lfd_data.checks import recording_owner_topic, token_digest

    pub = node.create_publisher(String, recording_owner_topic(token_digest(token)),
                                QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    pub.publish(String(data=json.dumps({"owner": owner, "pid": os.getpid(), "demo_id": demo_id})))
    return pub


def action_client(node, action_type, action_name: str, **kwargs):
    """An ``rclpy.action.ActionClient`` whose answers cannot be lost to the node's own executor.

    rclpy 7.1 (Jazzy) sends a goal, cancel or result request and only then registers the future
    for its answer (``send_goal_async``, ``_cancel_goal_async``, ``_get_result_async``); an
    executor thread that takes the answer in between drops it ("Ignoring unexpected goal
    response"), and the caller waits for good (ros2/rclpy#1123, mended upstream by the same lock
    in PR 1519, not in the 7.1.5 wheels). Seen here: the executive's trajectory goal to the bridge
    unanswered for 30 s at load 6-10. Sending and registering here hold one lock that taking the
    answers also holds. For clients whose requests are sent from another thread than the spinning
    executor's (the executive's replay thread, learning_node's worker); ``kwargs`` as ActionClient's.
    """
    from rclpy.action import ActionClient

    class LockedActionClient(ActionClient):
        def __init__(self, *args, **kw) -> None:
            self._send_lock = threading.Lock()
            super().__init__(*args, **kw)

        def send_goal_async(self, *args, **kw):
            with self._send_lock:
                return super().send_goal_async(*args, **kw)

        def _cancel_goal_async(self, goal_handle):
            with self._send_lock:
                return super()._cancel_goal_async(goal_handle)

        def _get_result_async(self, goal_handle):
            with self._send_lock:
                return super()._get_result_async(goal_handle)

        def take_data(self):
            with self._send_lock:
                return super().take_data()

    return LockedActionClient(node, action_type, action_name, **kwargs)
