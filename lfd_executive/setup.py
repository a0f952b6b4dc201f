from glob import glob

from setuptools import find_packages, setup

package_name = 'lfd_executive'

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["data/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="lfd maintainers",
    maintainer_email="maintainers@lfd.dev",
    description='DMP planner, learning pipeline, FSA executive and the lfd command line (Niekum 2013 Algorithms 4 and 5).',
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            'dmp_planner_node = lfd_executive.dmp_node:main',
            'executive_node = lfd_executive.executive_node:main',
            'learning_node = lfd_executive.learning_node:main',
        ],
    },
)
