"""ament_python package tv_bringup (see package.xml for its description)."""

from setuptools import find_packages, setup

PACKAGE = "tv_bringup"
DESCRIPTION = (
    "The tv command and its subcommands (run, launch, train, ga, eval, bag, bench) and the "
    "graph launcher with its monitor."
)

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="tv developers",
    maintainer_email="tv-dev@example.com",
    description=DESCRIPTION,
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "tv = tv_bringup.cli:main",
    ]},
)
