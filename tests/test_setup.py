"""The set-up gives what a user and `ros2 run` expect."""
from __future__ import annotations

import subprocess

from harness import INSTALL, ROOT

EXECUTABLES = {
    "lfd_segmentation": ["segmentation_node"],
    "lfd_frames": ["frame_detection_node"],
    "lfd_fsa": ["fsa_node"],
    "lfd_executive": ["dmp_planner_node", "executive_node", "learning_node"],
    "lfd_sim_bridge": ["sim_bridge_node", "demo_recorder_node", "bag_player_node"],
}


def test_executables_sit_where_ros2_run_looks():
    for package, exes in EXECUTABLES.items():
        for exe in exes:
            path = INSTALL / "lib" / package / exe
            assert path.is_file(), path
            assert path.stat().st_mode & 0o111, f"{path} is not executable"
            assert path.read_text().startswith(f"#!{ROOT / '.venv' / 'bin'}/python"), "must run with the venv's interpreter"
        marker = INSTALL / "share" / "ament_index" / "resource_index" / "packages" / package
        assert marker.is_file(), f"{package} is not registered in the ament index"
    assert (INSTALL / "share" / "lfd_msgs" / "msg" / "Demonstration.msg").is_file()


def test_lfd_command_lists_its_subcommands_without_sourcing_anything():
    out = subprocess.run([str(ROOT / ".venv" / "bin" / "lfd"), "--help"], capture_output=True, text=True,
                         env={"PATH": "/usr/bin:/bin", "HOME": "/tmp"}, timeout=60)
    assert out.returncode == 0, out.stderr
    for sub in ("demo", "test", "learn", "segment", "frames", "fsa", "record", "bag"):
        assert f"    {sub}" in out.stdout


def test_second_setup_is_quick():
    out = subprocess.run([str(ROOT / "tools" / "setup.sh")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    # quick because it rebuilds and installs nothing (the wall time depends on the machine's load)
    assert "colcon build" not in out.stderr and "install pinned" not in out.stderr, out.stderr
