"""The DDS settings every lfd process runs with: Fast DDS (rmw_fastrtps_cpp) XML profiles.

:func:`use_lfd_profiles` points ``FASTRTPS_DEFAULT_PROFILES_FILE`` at ``fastdds_profiles.xml``
(next to this module) unless the environment names a profiles file already; it must run before
``rclpy.init`` of the process (Fast DDS reads the file when the first participant is made), and
child processes inherit it. :func:`lfd_data.node_runner.spin_node` calls it for every node, the
``lfd`` commands and the test sessions call it for their own processes.

Why: rmw_fastrtps_cpp waits for a service's response writer to match the client's response
reader for at most that writer's ``reliability.max_blocking_time`` before it sends a response
(``rmw_send_response``), and drops the response when the time runs out. Fast DDS' default,
100 ms, is shorter than discovery can take on a loaded machine, so a client made just before its
first request could wait for an answer that was never sent. The profile named ``service``, which
rmw_fastrtps_cpp applies to every service (and action) server's response writer, raises it to
5 s. Pure Python, no rclpy: importing it costs nothing.
"""
from __future__ import annotations

import os
import pathlib
from typing import MutableMapping

#: lfd's Fast DDS profiles file.
PROFILES_FILE = pathlib.Path(__file__).resolve().with_name("fastdds_profiles.xml")
#: The variable Fast DDS 2.x (ROS 2 Jazzy) reads its profiles file from.
PROFILES_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"


def use_lfd_profiles(environ: MutableMapping[str, str] | None = None) -> str | None:
    """Set ``FASTRTPS_DEFAULT_PROFILES_FILE`` to lfd's profiles unless one is set (yours is kept:
    add lfd's ``service`` profile to it) or the middleware is not Fast DDS. Returns the profiles
    file in use, None for another middleware."""
    env = os.environ if environ is None else environ
    if env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") not in ("", "rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp"):
        return None
    if env.get(PROFILES_VARIABLE):
        return env[PROFILES_VARIABLE]
    env[PROFILES_VARIABLE] = str(PROFILES_FILE)
    return env[PROFILES_VARIABLE]
