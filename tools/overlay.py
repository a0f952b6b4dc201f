"""The workspace overlay: the environment a sourced ``install/setup.bash`` would give.

Stdlib only; used by ``.venv/bin/lfd`` and by the test harness, so neither needs the user to
source anything.
"""
from __future__ import annotations

import os
import pathlib
import sys

PYTHON_SITE = f"lib/python{sys.version_info.major}.{sys.version_info.minor}/site-packages"


def _prepend(env: dict, key: str, *paths: str) -> None:
    old = [p for p in env.get(key, "").split(os.pathsep) if p]
    new = [p for p in paths if p not in old]
    env[key] = os.pathsep.join(new + old)


def _colcon_hooks(install: pathlib.Path) -> list[tuple[str, str]]:
    """The ``prepend-non-duplicate`` entries of colcon's package hooks (``share/*/package.dsv``).

    These are what ``source install/setup.bash`` applies; with ``--symlink-install`` they add the
    ament_python packages' build folders (which link to the sources) to PYTHONPATH.
    """
    entries: list[tuple[str, str]] = []

    def read(dsv: pathlib.Path) -> None:
        if not dsv.is_file():
            return
        for line in dsv.read_text().splitlines():
            kind, _, rest = line.partition(";")
            if kind == "source" and rest.endswith(".dsv"):
                read((install / rest).resolve())
            elif kind in ("prepend-non-duplicate", "prepend-non-duplicate-if-exists"):
                key, _, value = rest.partition(";")
                path = value if os.path.isabs(value) else str(install / value) if value else str(install)
                entries.append((key, path))

    for package_dsv in sorted(install.glob("share/*/package.dsv")):
        read(package_dsv)
    return entries


def overlay_environment(root: str | os.PathLike, base: dict | None = None) -> dict:
    """Return ``base`` (default: os.environ) with the venv and the colcon install space applied."""
    root = pathlib.Path(root).resolve()
    env = dict(os.environ if base is None else base)
    venv, install = root / ".venv", root / "install"
    _prepend(env, "PATH", str(venv / "bin"))
    _prepend(env, "AMENT_PREFIX_PATH", str(install), str(venv))
    _prepend(env, "CMAKE_PREFIX_PATH", str(install), str(venv))
    _prepend(env, "PYTHONPATH", str(install / PYTHON_SITE))
    _prepend(env, "LD_LIBRARY_PATH", str(install / "lib"))
    for key, value in _colcon_hooks(install):
        _prepend(env, key, value)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["LFD_ROOT"] = str(root)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def shell_exports(root: str | os.PathLike, base: dict | None = None) -> str:
    """``export NAME=value`` lines (POSIX shell) for every variable the overlay sets or changes.

    What ``source tools/env.bash`` evaluates, so that a shell gets the environment of
    ``.venv/bin/lfd`` and the tests: the venv first on PATH and in AMENT_PREFIX_PATH (where the
    ROS packages of the wheels, geometry_msgs and the rest, are found by the ament index), the
    install space for lfd's own packages. Run it with ``python -S`` (no site hooks: the ROS
    wheels' bootstrapper would re-execute it with its own LD_LIBRARY_PATH).
    """
    import shlex

    base = dict(os.environ if base is None else base)
    env = overlay_environment(root, base)
    return "".join(f"export {k}={shlex.quote(v)}\n" for k, v in sorted(env.items()) if base.get(k) != v)


def exec_lfd(root: str, argv: list[str]) -> None:
    """Replace this process by ``python -m lfd_executive.cli argv...`` inside the overlay."""
    env = overlay_environment(root)
    python = str(pathlib.Path(root) / ".venv" / "bin" / "python")
    os.execve(python, [python, "-m", "lfd_executive.cli", *argv], env)


if __name__ == "__main__":   # python -S tools/overlay.py [ROOT]: the export lines of shell_exports
    sys.stdout.write(shell_exports(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).resolve().parent.parent))
