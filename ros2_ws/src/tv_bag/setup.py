"""ament_python package tv_bag (see package.xml for its description)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "tv_bag"
DESCRIPTION = (
    "MCAP recordings of the tv graph (rosbag2 conventions): recorder and player nodes, "
    "writer, reader, recover, info and run evaluation."
)

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="tv developers",
    maintainer_email="tv-dev@example.com",
    description=DESCRIPTION,
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "tv_recorder = tv_bag.recorder_node:main",
        "tv_player = tv_bag.player_node:main",
    ]},
)
