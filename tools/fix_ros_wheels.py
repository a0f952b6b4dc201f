"""Point the ROS 2 wheels' exported CMake include paths at this environment.

The ``ros-jazzy-*`` wheels are built under a manylinux prefix (``/opt/python/cp311-cp311``) and
their ``export_*__rosidl_generator_pyExport.cmake`` files name Python's and NumPy's include
directories under it. CMake refuses non-existent include paths, so custom interfaces would not
build. This rewrites those paths to the ones of the given virtual environment. Idempotent.
"""
from __future__ import annotations

import pathlib
import re
import sys
import sysconfig


def main(venv: str) -> int:
    venv_path = pathlib.Path(venv).resolve()
    python_include = sysconfig.get_paths()["include"]
    import numpy

    numpy_include = numpy.get_include()
    pattern = re.compile(r"/opt/python/cp311-cp311/(include/python3\.11|lib/python3\.11/site-packages/numpy/_core/include)")

    def replace(match: re.Match) -> str:
        return python_include if match.group(1).startswith("include") else numpy_include

    changed = 0
    for path in (venv_path / "share").glob("*/cmake/*.cmake"):
        text = path.read_text()
        if "/opt/python/cp311-cp311/" not in text:
            continue
        path.write_text(pattern.sub(replace, text))
        changed += 1
    leftover = [p for p in (venv_path / "share").glob("*/cmake/*.cmake") if "/opt/python/cp311" in p.read_text()]
    if leftover:
        print(f"unhandled manylinux paths remain in {leftover[0]}", file=sys.stderr)
        return 1
    print(f"[lfd setup] rewrote include paths in {changed} CMake export files", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
