"""pickcell: ROS 2 nodes and the command line; an ament_python package that also installs with pip."""

import glob

from setuptools import find_packages, setup

PACKAGE = "pickcell"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob.glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/params", glob.glob("params/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="pickcell maintainers",
    maintainer_email="maintainers@pickcell.dev",
    description="ROS 2 nodes and command line of the parcel-picking cell.",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={
        "console_scripts": [
            "pickcell = pickcell.cli.app:main",
            "camera = pickcell.camera_node:main",
            "executor = pickcell.executor_node:main",
            "expert = pickcell.expert_node:main",
            "policy = pickcell.policy_node:main",
            "discriminator = pickcell.discriminator_node:main",
            "trainer = pickcell.trainer_node:main",
            "reward = pickcell.reward_node:main",
            "recorder = pickcell.recorder_node:main",
            "play = pickcell.play_node:main",
            "view = pickcell.view_node:main",
        ]
    },
)
