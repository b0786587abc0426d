"""ament_python package tv_foxglove (see package.xml for its description)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "tv_foxglove"
DESCRIPTION = (
    "Live view of the tv graph in Foxglove: a bridge node that serves every /tv topic, /clock "
    "and /diagnostics as raw CDR over the Foxglove WebSocket protocol (foxglove-sdk), and the "
    "shipped layout."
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
        "tv_foxglove = tv_foxglove.node:main",
    ]},
)
