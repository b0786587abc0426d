"""ament_python package tv_sim (see package.xml for its description)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "tv_sim"
DESCRIPTION = (
    "Six-state four-wheel vehicle plant with Magic Formula tyres, manoeuvre library "
    "and the simulator node."
)

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["vehicles/*.yaml"]},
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
    entry_points={"console_scripts": ["tv_sim = tv_sim.node:main"]},
)
