"""Regenerate requirements.lock from requirements.in: every package pip would install, pinned by
its PyPI project name (the ROS wheels' installed names, e.g. ``action_msgs``, differ from their
PyPI names, e.g. ``ros-action-msgs``, so ``pip freeze`` cannot be used for the lock).

    .venv/bin/python tools/lock.py
"""
import json
import pathlib
import re
import subprocess
import sys
import tempfile
import urllib.parse

ROOT = pathlib.Path(__file__).resolve().parent.parent
HEADER = """# Fully pinned environment of lfd (CPython 3.11, x86_64), by PyPI project names.
# Top-level choices: requirements.in. Regenerate: .venv/bin/python tools/lock.py
"""


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        report = pathlib.Path(tmp) / "report.json"
        subprocess.run([sys.executable, "-m", "pip", "install", "--dry-run", "--ignore-installed", "--quiet",
                        "--report", str(report), "-r", str(ROOT / "requirements.in")], check=True)
        items = json.loads(report.read_text())["install"]
    pins = set()
    for item in items:
        filename = urllib.parse.unquote(item["download_info"]["url"].rsplit("/", 1)[-1])
        match = re.match(r"^(.+?)-(\d[^-]*?)(?:-|\.tar\.gz$|\.zip$)", filename)
        if not match:
            raise SystemExit(f"cannot parse the distribution file name {filename!r}")
        pins.add(f"{match.group(1).replace('_', '-').lower()}=={item['metadata']['version']}")
    (ROOT / "requirements.lock").write_text(HEADER + "\n".join(sorted(pins)) + "\n")
    print(f"requirements.lock: {len(pins)} pinned packages")
    return 0


if __name__ == "__main__":
    sys.exit(main())
