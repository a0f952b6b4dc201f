"""lfd_data.dds: the Fast DDS profiles every lfd process runs with (service responses wait up to
5 s for the client's response reader to be matched, not Fast DDS' 100 ms)."""
from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from lfd_data.dds import PROFILES_FILE, PROFILES_VARIABLE, use_lfd_profiles

NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}

_SERVE = """
import rclpy
from std_srvs.srv import Trigger
rclpy.init()
node = rclpy.create_node("lfd_dds_profile_check")
node.create_service(Trigger, "/lfd_dds_profile_check", lambda request, response: response)
node.destroy_node()
rclpy.shutdown()
print("ok", flush=True)
"""


def test_the_profiles_file_is_set_unless_one_is_set_already():
    env = {"RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}
    assert use_lfd_profiles(env) == str(PROFILES_FILE) and env[PROFILES_VARIABLE] == str(PROFILES_FILE)
    env = {}
    assert use_lfd_profiles(env) == str(PROFILES_FILE)          # Fast DDS is Jazzy's default middleware
    mine = {PROFILES_VARIABLE: "/etc/my_profiles.xml"}
    assert use_lfd_profiles(mine) == "/etc/my_profiles.xml" and mine[PROFILES_VARIABLE] == "/etc/my_profiles.xml"
    other = {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}
    assert use_lfd_profiles(other) is None and PROFILES_VARIABLE not in other


def test_the_service_profile_raises_the_response_writers_blocking_time():
    root = ET.parse(PROFILES_FILE).getroot()
    writers = {w.get("profile_name"): w for w in root.iterfind("f:profiles/f:data_writer", NS)}
    assert set(writers) == {"service"}   # only what rmw_fastrtps applies to service / action servers' writers
    blocking = writers["service"].find("f:qos/f:reliability/f:max_blocking_time", NS)
    seconds = int(blocking.find("f:sec", NS).text) + int(blocking.find("f:nanosec", NS).text) * 1e-9
    assert seconds >= 1.0, seconds


def _serve_with(profiles: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, **{PROFILES_VARIABLE: profiles})
    return subprocess.run([sys.executable, "-c", _SERVE], capture_output=True, text=True, timeout=120, env=env)


def test_fast_dds_reads_the_profiles_without_an_error(tmp_path):
    out = _serve_with(str(PROFILES_FILE))
    said = out.stdout + out.stderr   # (Fast DDS logs on stdout)
    assert out.returncode == 0 and out.stdout.strip() == "ok", said
    assert "XMLPARSER" not in said and "Error" not in said, said
    # the check sees a broken file (Fast DDS carries on with its defaults, printing why)
    broken = tmp_path / "broken.xml"
    broken.write_text(PROFILES_FILE.read_text().replace("<sec>5</sec>", "<sec>five</sec>"))
    out = _serve_with(str(broken))
    said = out.stdout + out.stderr
    assert "XMLPARSER" in said and "max_blocking_time" in said, said


_SPIN = """
import os
from rclpy.node import Node
from lfd_data.node_runner import spin_node


class Once(Node):
    def __init__(self):
        super().__init__("lfd_dds_spin_check")
        print(os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE", "unset"), flush=True)


raise SystemExit(spin_node(Once, executor="single", until=lambda node: True))
"""


def test_spin_node_sets_the_profiles_before_rclpy_starts():
    """Every node's main() (spin_node) sets the variable itself: also under `ros2 run` from a shell
    that never heard of it."""
    env = {k: v for k, v in os.environ.items() if k != PROFILES_VARIABLE}
    out = subprocess.run([sys.executable, "-c", _SPIN], capture_output=True, text=True, timeout=120, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == str(PROFILES_FILE), out.stdout
    assert os.environ.get(PROFILES_VARIABLE) == str(PROFILES_FILE)   # the test session's own (conftest)
