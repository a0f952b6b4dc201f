"""pytest configuration shared by all lfd tests.

Every test session gets its own ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, set
before rclpy is imported anywhere, so parallel runs never cross-talk and nothing leaves the
machine. Fixtures: ``ros_node`` (an rclpy node of the test process), ``start_node`` (starts a
package executable as a separate process; its log is printed if the test fails).
"""
from __future__ import annotations

import os
import random

import pytest

# Domain ids 1..101 leave 0 (the default) to users; pick a free-looking one per session.
_domain = os.environ.get("LFD_TEST_DOMAIN_ID") or str(1 + (os.getpid() + random.SystemRandom().randrange(101)) % 101)
os.environ["ROS_DOMAIN_ID"] = _domain
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")

from lfd_data.dds import use_lfd_profiles  # noqa: E402

use_lfd_profiles()   # this process and every node it starts: service responses wait for discovery

from harness import NodeProcess  # noqa: E402


def pytest_report_header(config):
    return f"lfd: ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"


@pytest.fixture(scope="session")
def ros_context():
    import rclpy

    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture
def ros_node(ros_context, request):
    import rclpy

    node = rclpy.create_node(f"lfd_test_{request.node.name[:40]}".replace("[", "_").replace("]", "_").replace("-", "_"))
    yield node
    node.destroy_node()


@pytest.fixture
def start_node(request):
    procs: list[NodeProcess] = []

    def start(package: str, executable: str, *ros_args: str, **kwargs) -> NodeProcess:
        p = NodeProcess(package, executable, *ros_args, **kwargs)
        procs.append(p)
        return p

    yield start
    failed = getattr(request.node, "rep_call", None) is not None and request.node.rep_call.failed
    for p in procs:
        if failed:
            p.dump_stacks(wait=0.5)   # (a node that did not answer: where it was, in its log below)
        code = p.stop()
        if failed or code not in (0, -2, 130, None):
            print(f"\n----- log of {p.executable} (exit {code}) -----\n{p.output()}")


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, "rep_" + rep.when, rep)
