from glob import glob

from setuptools import find_packages, setup

package_name = 'lfd_sim_bridge'

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["data/*.urdf", "data/*.obj", "data/*.py", "data/scenes/*.yaml",
                                 "data/markers/*.png"]},
    include_package_data=True,
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="lfd maintainers",
    maintainer_email="maintainers@lfd.dev",
    description='PyBullet PR2 bridge publishing joint states and fiducial poses, demo recorder writing MCAP bags, bag player, scripted teacher.',
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            'sim_bridge_node = lfd_sim_bridge.bridge_node:main',
            'demo_recorder_node = lfd_sim_bridge.recorder_node:main',
            'bag_player_node = lfd_sim_bridge.player_node:main',
        ],
    },
)
