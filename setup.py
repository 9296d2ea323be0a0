"""ament_python package definition for dpo_ros (also installable with pip)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "dpo_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={"sim_bridge": ["models/*.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/config/tasks", glob("config/tasks/*.yaml")),
        (f"share/{PACKAGE}/config/interfaces", glob("config/interfaces/*.yaml")),
    ],
    install_requires=["setuptools"],
    # seeds as Ray tasks (--cluster ray); the tested closure is pinned in requirements-cluster.txt
    extras_require={"cluster": ["ray==2.60.0"]},
    zip_safe=True,
    maintainer="dpo_ros maintainers",
    maintainer_email="maintainers@dpo-ros.dev",
    description="Deterministic Policy Optimization for ROS 2: safe online learning without random actions.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "dpo-experiment = dpo_ros.experiments.cli:main",
            "sim_bridge = sim_bridge.node:main",
            "cartpole_sim = sim_bridge.node:cartpole_main",
            "controller = dpo_ros.nodes.controller:main",
            "learner = dpo_ros.nodes.learner:main",
            "recorder = dpo_ros.nodes.recorder:main",
        ],
    },
)
