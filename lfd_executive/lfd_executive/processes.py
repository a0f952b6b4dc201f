"""Start node executables as separate processes, exactly what ``ros2 run <pkg> <exe>`` starts.

Used by the main job (``lfd demo``) to bring the graph up and by the test harness. The executable
is looked up like ``ros2 run`` does: ``<prefix>/lib/<package>/<executable>`` for each prefix of
AMENT_PREFIX_PATH. Each process runs in its own process group (``ros2 run`` forwards no signals,
so we signal the group) and logs to a file.

Every :class:`NodeProcess` of this process is registered until it is stopped, so whatever ends the
caller (Ctrl-C, SIGTERM, an error while the graph is still coming up) :func:`stop_all` can stop
the nodes it left running: ``lfd`` (:func:`lfd_executive.cli.main`) calls it on its way out. The
nodes run in sessions of their own, so a signal to the caller's process group does not reach them.
"""
from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import tempfile
import threading
import time

_LIVE: list["NodeProcess"] = []   # started and not stopped yet, in start order
_LIVE_LOCK = threading.Lock()
# An interrupt (Ctrl-C, SIGTERM) that lands while a node process is being started, between its
# fork and its registration, would leave it running unknown to stop_all: lfd's signal handlers
# ask defer_interrupt() first, and the start raises it as soon as the process is registered.
_STARTING = 0
_PENDING: list[type[BaseException]] = []


def defer_interrupt(exc_type: type[BaseException]) -> bool:
    """For a signal handler: True (and ``exc_type`` raised later) while a node process is starting."""
    if _STARTING:
        _PENDING.append(exc_type)
        return True
    return False


def find_executable(package: str, executable: str) -> pathlib.Path:
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        path = pathlib.Path(prefix) / "lib" / package / executable
        if prefix and path.is_file() and os.access(path, os.X_OK):
            return path
    raise FileNotFoundError(f"no executable {executable!r} of package {package!r} on AMENT_PREFIX_PATH "
                            "(is the workspace built and its overlay applied?)")


def param_literal(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(param_literal(x) for x in v) + "]"
    if isinstance(v, str):
        return v if v else "''"
    return repr(v)


class NodeProcess:
    """One node executable running in its own process group, logging to a file."""

    def __init__(self, package: str, executable: str, *ros_args: str, parameters: dict | None = None,
                 env: dict | None = None, log_dir: str | os.PathLike | None = None, cwd: str | None = None) -> None:
        self.package, self.executable = package, executable
        self.path = find_executable(package, executable)
        args = [str(self.path)]
        if parameters or ros_args:
            args += ["--ros-args", *ros_args]
            for k, v in (parameters or {}).items():
                args += ["-p", f"{k}:={param_literal(v)}"]
        self.args = args
        if log_dir is not None:
            pathlib.Path(log_dir).mkdir(parents=True, exist_ok=True)
            self.log_path = pathlib.Path(log_dir) / f"{executable}.log"
            self.log = open(self.log_path, "w")
        else:
            self.log = tempfile.NamedTemporaryFile(prefix=f"{executable}-", suffix=".log", delete=False, mode="w")
            self.log_path = pathlib.Path(self.log.name)
        global _STARTING
        guarded = threading.current_thread() is threading.main_thread()   # (where signal handlers run)
        _STARTING += guarded
        try:
            self.proc = subprocess.Popen(args, stdout=self.log, stderr=subprocess.STDOUT, env=dict(env or os.environ),
                                         start_new_session=True, cwd=cwd)
            with _LIVE_LOCK:
                _LIVE.append(self)
        finally:
            _STARTING -= guarded
            if guarded and _PENDING and not _STARTING:   # the interrupt that landed meanwhile, now (even
                exc_type = _PENDING[0]                   # over an error of the start itself)
                _PENDING.clear()
                raise exc_type()  # noqa: B012

    def output(self) -> str:
        if not self.log.closed:
            self.log.flush()
        return self.log_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def dump_stacks(self, wait: float = 1.0) -> None:
        """Ask a running node for every thread's stack (``kill -USR1``: lfd_data.node_runner's
        ``spin_node`` registers it with faulthandler); it lands in the node's log."""
        if self.alive():
            try:
                self.proc.send_signal(signal.SIGUSR1)
            except ProcessLookupError:
                return
            try:
                self.proc.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                pass

    def kill_hung(self) -> None:
        """A node that did not end after its SIGINT: its stacks into the log (why it hangs), then SIGKILL."""
        self.dump_stacks()
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait()

    def wait_for(self, node, services=(), actions=(), topics=(), timeout: float = 30.0) -> None:
        """Block until the named services/actions/topics are discoverable from ``node`` (an rclpy Node)."""
        import rclpy

        deadline = time.monotonic() + timeout
        missing: list[str] = []
        while time.monotonic() < deadline:
            if not self.alive():
                raise RuntimeError(f"{self.executable} exited with {self.proc.returncode}:\n{self.output()[-4000:]}")
            names = {n for n, _ in node.get_service_names_and_types()}
            topic_names = {n for n, _ in node.get_topic_names_and_types()}
            missing = [s for s in services if s not in names]
            missing += [a for a in actions if f"{a}/_action/send_goal" not in names]
            missing += [t for t in topics if t not in topic_names]
            if not missing:
                return
            rclpy.spin_once(node, timeout_sec=0.1)
        raise TimeoutError(f"{self.executable}: {missing} did not appear in {timeout:.0f} s:\n{self.output()[-4000:]}")

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT to the process group, then SIGKILL if it does not end within ``timeout``."""
        if self.alive():
            try:
                os.killpg(self.proc.pid, signal.SIGINT)
                self.proc.wait(timeout=timeout)
            except (subprocess.TimeoutExpired, ProcessLookupError):
                self.kill_hung()
        with _LIVE_LOCK:
            if self in _LIVE:
                _LIVE.remove(self)
        if not self.log.closed:
            self.log.close()
        return self.proc.returncode


def live_processes() -> list[NodeProcess]:
    """The node processes this process started and has not stopped yet (alive or not)."""
    with _LIVE_LOCK:
        return list(_LIVE)


def stop_all(timeout: float = 10.0, only=None) -> list[str]:
    """Stop every node process still registered (those ``only(p)`` accepts, if given), the last
    started first: SIGINT to every group at once, then wait; SIGKILL to those still running after
    ``timeout``. Returns their executables."""
    procs = [p for p in reversed(live_processes()) if only is None or only(p)]
    for p in procs:
        if p.alive():
            try:
                os.killpg(p.proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + timeout
    for p in procs:
        try:
            p.proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill_hung()
        p.stop()   # (ended: only unregisters it and closes its log)
    return [p.executable for p in procs]


def call_service(node, client, request, timeout: float = 60.0, resend_after: float | None = None):
    """Call a service and wait for the answer, spinning ``node`` (a single-threaded caller).

    ``resend_after`` (s, for idempotent requests only): send the request again after that long
    without an answer, and take the first answer to any copy. Fast DDS drops a response when the
    server has not matched the client's response reader within its writer's max_blocking_time
    (the server logs "failed to send response (timeout)"; lfd's profile raises Fast DDS' 100 ms to
    5 s, lfd_data.dds), and a fresh client's first request has gone unanswered on the loaded CI
    machine even so; learning_node's stage clients resend the same way.
    """
    import rclpy

    if not client.wait_for_service(timeout_sec=min(timeout, 30.0)):
        raise TimeoutError(f"service {client.srv_name} not available")
    deadline = time.monotonic() + timeout
    futures, sent_at = [client.call_async(request)], time.monotonic()
    while True:
        done = [f for f in futures if f.done()]
        if done:
            return done[0].result()
        now = time.monotonic()
        if now >= deadline:
            copies = f" ({len(futures)} copies sent)" if len(futures) > 1 else ""
            raise TimeoutError(f"service {client.srv_name} did not answer in {timeout:.0f} s{copies}")
        if resend_after is not None and now - sent_at >= resend_after:
            futures.append(client.call_async(request))
            sent_at = now
        rclpy.spin_once(node, timeout_sec=min(0.05, deadline - now))
