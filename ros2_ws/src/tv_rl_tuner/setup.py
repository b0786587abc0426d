"""ament_python package tv_rl_tuner (see package.xml for its description)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "tv_rl_tuner"
DESCRIPTION = (
    "DDPG tuner of the control weights W_df (learner, environment, training), the GA "
    "baseline, the paper's evaluation and the tuner node."
)

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["policies/*.pt", "policies/*.json", "policies/*.md"]},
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
    entry_points={
        "console_scripts": [
            "tv_tuner = tv_rl_tuner.tuner_main:main",
        ]
    },
)
