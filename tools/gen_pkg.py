import pathlib, sys
PKGS = {
 "lfd_segmentation": ("BP-AR-HMM segmentation of demonstrations into motion categories (Niekum 2013 Ch. 4.4.2, 5.3.1): core library, ROS service/action node and command line.",
    ["segmentation_node = lfd_segmentation.node:main"], ["python3-scipy", "python3-numba"]),
 "lfd_frames": ("Coordinate frame detection for demonstration segments (Niekum 2013 Ch. 4.4.3): core library and ROS service node.",
    ["frame_detection_node = lfd_frames.node:main"], []),
 "lfd_fsa": ("Finite-state task representation with semantic splitting, transition classifiers and exemplar choice (Niekum 2013 Ch. 5.2-5.3).",
    ["fsa_node = lfd_fsa.node:main"], ["python3-scipy"]),
 "lfd_executive": ("DMP planner, learning pipeline, FSA executive and the lfd command line (Niekum 2013 Algorithms 4 and 5).",
    ["dmp_planner_node = lfd_executive.dmp_node:main", "executive_node = lfd_executive.executive_node:main", "learning_node = lfd_executive.learning_node:main"],
    ["lfd_segmentation", "lfd_frames", "lfd_fsa", "python3-matplotlib"]),
 "lfd_sim_bridge": ("PyBullet PR2 bridge publishing joint states and fiducial poses, demo recorder writing MCAP bags, bag player, scripted teacher.",
    ["sim_bridge_node = lfd_sim_bridge.bridge_node:main", "demo_recorder_node = lfd_sim_bridge.recorder_node:main", "bag_player_node = lfd_sim_bridge.player_node:main"],
    ["python3-opencv", "python3-yaml"]),
}
for name, (desc, eps, deps) in PKGS.items():
    d = pathlib.Path(name)
    deps_xml = "\n".join(f"  <exec_depend>{x}</exec_depend>" for x in ["rclpy", "lfd_msgs", "std_msgs", "std_srvs", "geometry_msgs", "sensor_msgs", "trajectory_msgs", "visualization_msgs", "python3-numpy"] + deps)
    (d / "package.xml").write_text(f'''<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>{name}</name>
  <version>0.1.0</version>
  <description>{desc}</description>
  <maintainer email="maintainers@lfd.dev">lfd maintainers</maintainer>
  <license>Apache-2.0</license>

{deps_xml}

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
''')
    (d / "setup.cfg").write_text(f"[develop]\nscript_dir=$base/lib/{name}\n[install]\ninstall_scripts=$base/lib/{name}\n")
    eps_txt = ",\n            ".join(repr(e) for e in eps)
    (d / "setup.py").write_text(f'''from glob import glob

from setuptools import find_packages, setup

package_name = {name!r}

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="lfd maintainers",
    maintainer_email="maintainers@lfd.dev",
    description={desc!r},
    license="Apache-2.0",
    entry_points={{
        "console_scripts": [
            {eps_txt},
        ],
    }},
)
''')
    init = d / name / "__init__.py"
    if not init.exists():
        init.write_text(f'"""{desc}"""\n')
