"""``source tools/env.bash``: one shell recipe for lfd and every ``ros2`` command.

What the ros2 command line looks up, checked from a clean shell (``env -i``) that sourced it:
the ament index finds every package an lfd interface uses (``ros2 interface show`` reads their
``rosidl_interfaces`` resources: geometry_msgs & co. live in the venv, lfd_msgs in install/),
``ros2 run``'s executables under ``<prefix>/lib/<package>``, the venv's Python with the
generated lfd_msgs modules, and Fast DDS as middleware. And the control: the README's old recipe
(``source install/setup.bash`` with .venv/bin first on PATH) misses geometry_msgs, as the real
``ros2 interface show`` did ("Unknown package 'geometry_msgs'").
"""
from __future__ import annotations

import json
import pathlib
import subprocess

ROOT = pathlib.Path(__file__).resolve().parent.parent

PROBE = r"""
import json, os
from ament_index_python.packages import get_package_prefix
from ament_index_python.resources import get_resource
out = {"python": os.path.realpath(__import__("sys").executable), "rmw": os.environ.get("RMW_IMPLEMENTATION", ""),
       "ament": os.environ.get("AMENT_PREFIX_PATH", "")}
found = {}
for pkg in ("lfd_msgs", "geometry_msgs", "std_msgs", "sensor_msgs", "builtin_interfaces", "action_msgs", "trajectory_msgs"):
    try:
        text, _ = get_resource("rosidl_interfaces", pkg)
        found[pkg] = len(text.split())
    except LookupError:
        found[pkg] = 0
out["interfaces"] = found
try:
    prefix = get_package_prefix("lfd_executive")
    out["learning_node"] = os.access(os.path.join(prefix, "lib", "lfd_executive", "learning_node"), os.X_OK)
except Exception:
    out["learning_node"] = False
try:
    from lfd_msgs.msg import Demonstration  # noqa: F401
    from geometry_msgs.msg import Pose  # noqa: F401
    out["imports"] = True
except ImportError:
    out["imports"] = False
print(json.dumps(out))
"""


def _probe(recipe: str) -> dict:
    cmd = f"cd {ROOT} && {recipe} && python -c '{PROBE}'"
    proc = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, timeout=60,
                          env={"PATH": "/usr/local/bin:/usr/bin:/bin", "HOME": str(pathlib.Path.home())})
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_sourced_env_serves_every_ros2_lookup():
    out = _probe("source tools/env.bash")
    assert out["python"] == str((ROOT / ".venv" / "bin" / "python").resolve()) or out["python"].startswith(str(ROOT / ".venv"))
    assert out["ament"].split(":")[:2] == [str(ROOT / "install"), str(ROOT / ".venv")]
    assert all(n > 0 for n in out["interfaces"].values()), out["interfaces"]
    assert out["interfaces"]["lfd_msgs"] >= 40          # 23 msg, 13 srv, 4 action (and more later)
    assert out["learning_node"] and out["imports"], out
    assert out["rmw"] == "rmw_fastrtps_cpp"


def test_old_recipe_misses_the_venv_packages():
    """The control: without the venv on AMENT_PREFIX_PATH the wheels' packages are not found."""
    out = _probe("export PATH=$PWD/.venv/bin:$PATH && source install/setup.bash")
    assert out["interfaces"]["lfd_msgs"] > 0
    assert out["interfaces"]["geometry_msgs"] == 0


def test_env_script_refuses_an_unset_up_tree(tmp_path):
    (tmp_path / "tools").mkdir()
    (tmp_path / "tools" / "env.bash").write_text((ROOT / "tools" / "env.bash").read_text())
    proc = subprocess.run(["bash", "-c", f"source {tmp_path}/tools/env.bash"], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 1 and "run " in proc.stderr and "tools/setup.sh first" in proc.stderr
