"""ament_python package tv_common (see package.xml for its description)."""

from setuptools import find_packages, setup

PACKAGE = "tv_common"
DESCRIPTION = (
    "Shared plumbing of the tv node graph: topic names, types and QoS, ROS parameter "
    "declaration, node runtime, diagnostics and units."
)

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", ["config/fastdds.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="tv developers",
    maintainer_email="tv-dev@example.com",
    description=DESCRIPTION,
    license="Apache-2.0",
    entry_points={"console_scripts": []},
)
