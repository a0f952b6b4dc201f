from glob import glob

from setuptools import find_packages, setup

package_name = 'lfd_fsa'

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
    description='Finite-state task representation with semantic splitting, transition classifiers and exemplar choice (Niekum 2013 Ch. 5.2-5.3).',
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            'fsa_node = lfd_fsa.node:main',
        ],
    },
)
