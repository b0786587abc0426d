"""ament_python package tv_rl_tuner (see package.xml for its description)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "tv_rl_tuner"
DESCRIPTION = (
    "DDPG tuner of the control weights W_df, GA and manual baselines, evaluation, "
    "MCAP record/replay and the tv command."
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
            "tv = tv_rl_tuner.cli:main",
            "tv_tuner = tv_rl_tuner.node:main",
            "tv_recorder = tv_rl_tuner.bag.recorder_node:main",
            "tv_player = tv_rl_tuner.bag.player_node:main",
        ]
    },
)
