"""Test harness: run package executables as separate processes, exactly as ``ros2 run`` would.

``NodeProcess`` starts ``install/lib/<package>/<executable>`` (the file ``ros2 run`` executes)
in the workspace overlay, with the test session's ROS_DOMAIN_ID, waits until the node's
services/actions are visible over DDS, stops it with SIGINT (to the process group) and keeps
its log, which is printed when a test fails.
"""
from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
from overlay import overlay_environment  # noqa: E402

INSTALL = ROOT / "install"


def executable_path(package: str, executable: str) -> pathlib.Path:
    path = INSTALL / "lib" / package / executable
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: run the set-up (./lfd test) first")
    return path


class NodeProcess:
    """One node executable running in its own process group."""

    started: list["NodeProcess"] = []

    def __init__(self, package: str, executable: str, *ros_args: str, parameters: dict | None = None,
                 env: dict | None = None) -> None:
        self.package, self.executable = package, executable
        self.path = executable_path(package, executable)
        args = [str(self.path)]
        if parameters or ros_args:
            args += ["--ros-args", *ros_args]
            for k, v in (parameters or {}).items():
                args += ["-p", f"{k}:={_param_literal(v)}"]
        self.args = args
        self.log = tempfile.NamedTemporaryFile(prefix=f"{executable}-", suffix=".log", delete=False)
        self.env = overlay_environment(ROOT, env or os.environ)
        self.proc = subprocess.Popen(args, stdout=self.log, stderr=subprocess.STDOUT, env=self.env,
                                     start_new_session=True, cwd=str(ROOT))
        NodeProcess.started.append(self)

    def output(self) -> str:
        self.log.flush()
        return pathlib.Path(self.log.name).read_text(errors="replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait_for(self, node, services=(), actions=(), topics=(), timeout: float = 30.0) -> None:
        """Block until all named services/actions/topics are discoverable from ``node`` (an rclpy Node)."""
        import rclpy

        deadline = time.monotonic() + timeout
        missing: list[str] = []
        while time.monotonic() < deadline:
            if not self.alive():
                raise RuntimeError(f"{self.executable} exited with {self.proc.returncode}:\n{self.output()}")
            names = {n for n, _ in node.get_service_names_and_types()}
            topic_names = {n for n, _ in node.get_topic_names_and_types()}
            missing = [s for s in services if s not in names]
            missing += [a for a in actions if f"{a}/_action/send_goal" not in names]
            missing += [t for t in topics if t not in topic_names]
            if not missing:
                return
            rclpy.spin_once(node, timeout_sec=0.1)
        raise TimeoutError(f"{self.executable}: {missing} did not appear in {timeout:.0f} s:\n{self.output()}")

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT to the process group (``ros2 run`` forwards no signals), then SIGKILL if needed."""
        if self.alive():
            try:
                os.killpg(self.proc.pid, signal.SIGINT)
                self.proc.wait(timeout=timeout)
            except (subprocess.TimeoutExpired, ProcessLookupError):
                try:
                    os.killpg(self.proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.proc.wait()
        return self.proc.returncode


def _param_literal(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_param_literal(x) for x in v) + "]"
    if isinstance(v, str):
        return v if v else "''"
    return repr(v)


def call_service(node, client, request, timeout: float = 60.0):
    """Call a service from a test and wait for the answer (spinning ``node``)."""
    import rclpy

    if not client.wait_for_service(timeout_sec=timeout):
        raise TimeoutError(f"service {client.srv_name} not available")
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    if not future.done():
        raise TimeoutError(f"service {client.srv_name} did not answer in {timeout} s")
    return future.result()
