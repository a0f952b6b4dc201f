"""lfd_data.node_runner: the shared node shell (spin_node), the one-job-at-a-time front end
(ExclusiveJob) and the action cancel watcher. spin_node runs in subprocesses: it owns rclpy's
init and shutdown, which the test process's own rclpy context must not share."""
from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import threading
import time

import pytest

from lfd_data import DataError
from lfd_data.node_runner import ExclusiveJob, answer_errors, watch_cancel


class _Response:
    success = True
    message = ""


def test_importing_node_runner_does_not_import_rclpy():
    out = subprocess.run([sys.executable, "-c", "import sys, lfd_data, lfd_data.node_runner; print('rclpy' in sys.modules)"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_exclusive_job_refuses_a_second_job_and_is_free_again_after_a_failure():
    job = ExclusiveJob()
    inner = []

    def work():
        inner.append(job.run(_Response(), "busy: one runs", lambda: "ran"))   # a second request while busy
        assert job.running
        return "first"

    assert job.run(_Response(), "busy: one runs", work) == "first"
    refused = inner[0]
    assert refused.success is False and refused.message == "busy: one runs"
    assert not job.running

    def fail():
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        job.run(_Response(), "busy", fail)
    assert not job.running                 # released after the exception
    assert job.try_start() and not job.try_start()
    assert not job.wait_idle(timeout=0.05)
    job.finish()
    assert job.wait_idle(timeout=0.05)


def test_goal_response_rejects_while_busy_and_says_why():
    from rclpy.action import GoalResponse

    job = ExclusiveJob()
    said = []
    assert job.goal_response(None, log=said.append, message="busy") == GoalResponse.ACCEPT
    assert job.try_start()
    assert job.goal_response(None, log=said.append, message="busy") == GoalResponse.REJECT
    assert job.goal_response() == GoalResponse.REJECT
    assert said == ["busy"]
    job.finish()


class _Log:
    def __init__(self):
        self.errors = []

    def error(self, text):
        self.errors.append(text)


class _Cancelled(Exception):
    pass


@pytest.mark.parametrize("exc, message, logged", [
    (DataError("demo_03 has NaN at step 7"), "demo_03 has NaN at step 7", False),
    (_Cancelled("learning cancelled"), "learning cancelled", False),
    (KeyError("pose"), "learning failed: KeyError: 'pose'", True),
])
def test_answer_errors_turns_an_exception_into_a_refusal(ros_context, exc, message, logged):
    response, log = _Response(), _Log()
    with answer_errors(response, log, failed="learning failed: ", expected=(_Cancelled,)):
        raise exc
    assert response.success is False and response.message == message
    assert bool(log.errors) == logged and (not logged or "Traceback" in log.errors[0])


def test_answer_errors_while_shutting_down_says_so_and_logs_nothing():
    script = textwrap.dedent("""
        from lfd_data.node_runner import answer_errors
        class R: success, message = True, ""
        class Log:
            def error(self, text): print("LOGGED", text)
        r = R()
        with answer_errors(r, Log(), failed="learning failed: "):   # rclpy not initialised: no context
            raise RuntimeError("cannot use Destroyable because destruction was requested")
        print(r.success, r.message)
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False shutting down"


def test_answer_errors_leaves_a_success_alone_and_lets_interrupts_through():
    response, log = _Response(), _Log()
    with answer_errors(response, log):
        response.message = "done"
    assert response.success and response.message == "done" and not log.errors
    with pytest.raises(KeyboardInterrupt):
        with answer_errors(response, log):
            raise KeyboardInterrupt


class _GoalHandle:
    is_cancel_requested = False


def test_watch_cancel_calls_on_cancel_once_when_cancel_is_requested():
    handle, calls = _GoalHandle(), []
    with watch_cancel(handle, lambda: calls.append(time.monotonic()), period=0.01) as watch:
        time.sleep(0.05)
        assert calls == [] and not watch.fired
        handle.is_cancel_requested = True
        t0 = time.monotonic()
        while not calls and time.monotonic() - t0 < 2.0:
            time.sleep(0.005)
        time.sleep(0.05)
    assert len(calls) == 1 and watch.fired
    assert calls[0] - t0 < 0.5


def test_watch_cancel_stops_watching_when_the_job_ends():
    handle, calls = _GoalHandle(), []
    before = threading.active_count()
    with watch_cancel(handle, lambda: calls.append(1), period=0.01) as watch:
        pass
    time.sleep(0.05)
    handle.is_cancel_requested = True     # after the job: nobody is cancelled any more
    time.sleep(0.05)
    assert calls == [] and not watch.fired
    assert threading.active_count() <= before


_NODE = textwrap.dedent("""
    import sys, time
    from rclpy.node import Node
    from lfd_data import DataError
    from lfd_data.node_runner import spin_node

    class Ticker(Node):
        def __init__(self):
            if "--bad" in sys.argv:
                raise DataError("parameter scene is broken")
            super().__init__("ticker")
            self.ticks = 0
            self.create_timer(0.01, self._tick)
            print("ready", flush=True)

        def _tick(self):
            self.ticks += 1

    class Idle(Ticker):
        # No timer, nothing to wake the executor; 0.5 s after start the rcl context is shut down
        # the way rclpy's signal thread does it (rcl_shutdown: no on-shutdown callbacks, so no
        # executor is woken).
        def __init__(self):
            Node.__init__(self, "idle")
            self.ticks = 0
            import threading, rclpy.utilities
            context = rclpy.utilities.get_default_context()
            threading.Timer(0.5, lambda: context._Context__context.shutdown()).start()
            print("ready", flush=True)

    mode = sys.argv[1]
    kwargs = dict(program="ticker_node", startup_errors=(DataError,),
                  before_destroy=lambda node: print(f"cleanup after {node.ticks} ticks", flush=True))
    if mode.startswith("rcl_shutdown"):
        code = spin_node(Idle, executor=mode.split("-")[1], num_threads=2, **kwargs)
    elif mode == "until":
        code = spin_node(Ticker, executor="single", until=lambda n: n.ticks >= 20, exit_code=lambda n: 7, **kwargs)
    elif mode == "nosignals":
        code = spin_node(Ticker, executor="multi", num_threads=2, handle_signals=False, poll=0.05, **kwargs)
    else:
        code = spin_node(Ticker, executor=mode, num_threads=2, **kwargs)
    import rclpy
    print(f"code {code} ok {rclpy.ok()}", flush=True)
    sys.exit(code)
""")


def _run(*argv, interrupt=False, dump=False, timeout=60):
    proc = subprocess.Popen([sys.executable, "-c", _NODE, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if interrupt:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(0.5)
        if dump:
            proc.send_signal(signal.SIGUSR1)   # every thread's stack on stderr; the node keeps running
            time.sleep(0.3)
        proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"the node did not end within {timeout} s:\n{out}\n{err}")
    return proc.returncode, out, err


def test_spin_node_reports_a_startup_error_and_exits_1():
    code, out, err = _run("single", "--bad")
    assert code == 1, err
    assert "ticker_node: parameter scene is broken" in err and "Traceback" not in err
    assert "code 1 ok False" in out and "cleanup" not in out     # no node: nothing to clean up


def test_spin_node_until_done_returns_the_exit_code_after_cleanup():
    code, out, err = _run("until")
    assert code == 7, err
    lines = out.split()
    assert "cleanup" in out and int(lines[lines.index("after") + 1]) >= 20
    assert "code 7 ok False" in out


@pytest.mark.parametrize("mode", ["multi", "single", "nosignals"])
def test_spin_node_ends_cleanly_on_sigint(mode):
    code, out, err = _run(mode, interrupt=True)
    assert code == 0, err
    assert "Traceback" not in err, err
    assert "cleanup after" in out and "code 0 ok False" in out


def test_the_sigint_handler_of_a_polling_spin_never_raises_and_ignores_the_second():
    """handle_signals=False: Ctrl-C only sets the spin's flag. A handler that raised
    KeyboardInterrupt could land inside threading's own locks (the executor's thread pool takes
    its idle semaphore's lock in ``submit``) and leave one held for good: the clean-up's spin then
    hung (1 in 10-20 Ctrl-C's of a test node under load)."""
    script = textwrap.dedent("""
        import os, signal, threading
        from lfd_data.node_runner import _interrupt_once
        stop = threading.Event()
        _interrupt_once(stop)
        os.kill(os.getpid(), signal.SIGINT)      # delivered at the next bytecode: must not raise
        for _ in range(1000):
            pass
        print("set", stop.is_set(), "ignored", signal.getsignal(signal.SIGINT) is signal.SIG_IGN)
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "set True ignored True"


@pytest.mark.parametrize("executor", ["multi", "single"])
def test_spin_node_ends_when_the_context_is_shut_down_without_waking_the_executor(executor):
    """rclpy's SIGINT handler (its signal thread) triggers the executors' guard conditions first
    and shuts the contexts down after (rcl_shutdown, no on-shutdown callbacks): an executor woken
    in between saw a valid context and waited again with no time-out, for good (CI: a
    dmp_planner_node that ignored its Ctrl-C). The spin polls, so it sees the shut-down context."""
    code, out, err = _run(f"rcl_shutdown-{executor}", timeout=20)
    assert code == 0, err
    assert "cleanup after" in out and "code 0 ok False" in out, (out, err)


def test_kill_usr1_prints_every_threads_stack_and_the_node_goes_on():
    code, out, err = _run("multi", interrupt=True, dump=True)
    assert code == 0 and "cleanup after" in out, err
    assert "most recent call first" in err and "spin_node" in err, err


def test_spin_node_refuses_an_unknown_executor():
    out = subprocess.run([sys.executable, "-c", "from lfd_data.node_runner import spin_node; spin_node(object, executor='many')"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode != 0 and "executor must be 'multi' or 'single'" in out.stderr
