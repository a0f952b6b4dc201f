from glob import glob

from setuptools import find_packages, setup

package_name = 'lfd_frames'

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
    description='Coordinate frame detection for demonstration segments (Niekum 2013 Ch. 4.4.3): core library and ROS service node.',
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            'frame_detection_node = lfd_frames.node:main',
        ],
    },
)
