"""ament_python package definition for rlga_ros (conventions of ros2/examples, jazzy).

Versions here are ranges only; exact pins live in requirements/constraints.txt, which the
scripts pass to pip with ``-c``. rclpy and the message packages are not install_requires: on
a ROS 2 install they come from apt/rosdep (see package.xml); on a wheel-only machine the
``ros`` extra brings them from PyPI.
"""

import os

from setuptools import find_packages, setup

package_name = "rlga_ros"
here = os.path.dirname(os.path.abspath(__file__))


def tree_data_files(src, dest_root):
    """(install_dir, [files]) pairs for every file under ``src``, keeping the layout.

    ``config/maps/a.yaml`` goes to ``share/rlga_ros/config/maps/a.yaml``; new files and
    sub-folders are picked up without touching this file. Dotfiles (.gitkeep) are skipped.
    """
    pairs = []
    for dirpath, dirnames, filenames in os.walk(os.path.join(here, src)):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith((".", "__")))
        rel = os.path.relpath(dirpath, here)
        files = sorted(
            os.path.join(rel, f) for f in filenames if not f.startswith(".") and not f.endswith((".pyc", "~"))
        )
        if files:
            pairs.append((os.path.join(dest_root, rel), files))
    return pairs


setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        *tree_data_files("config", "share/" + package_name),
        *tree_data_files("launch", "share/" + package_name),  # ros2 launch rlga_ros learn.launch.py
    ],
    python_requires=">=3.10",
    install_requires=[
        "setuptools",
        "numpy>=1.24",
        "pymunk>=7.4,<8",
        "minisom>=2.3.6,<3",
        "pyyaml>=6",
        "rosbags>=0.11.9,<0.12",
        # compiled judging rollouts (convergence.rollouts: compiled; core/compiled.py): pure pip wheels,
        # no compiler. A requirement, not an extra, so a config means the same run on every machine the
        # README's commands set up; core still imports without it (compiled then refuses in one line).
        "numba>=0.60,<0.69",
    ],
    extras_require={
        # ROS 2 Jazzy from PyPI wheels, for machines without a ROS install (like CI here).
        "ros": [
            "ros-jazzy-rclpy>=7.1,<8",
            "ros-jazzy-common-interfaces>=5.3,<6",
            "ros-jazzy-rmw-fastrtps-cpp>=8.4,<9",
        ],
        "plots": ["matplotlib>=3.6", "pillow>=9"],
        # gymnasium is pure Python + numpy (cloudpickle, typing_extensions, farama-notifications): light
        # enough for CI, so the Gymnasium env test runs there; SB3/torch/optuna/ray tests skip without them.
        # colcon (core, ros, bash): test_colcon_build builds the package as `colcon build` does on ROS 2.
        "test": [
            "pytest>=7",
            "pytest-timeout>=2.1",
            "gymnasium>=1.0",
            "ruff>=0.17,<0.18",
            "colcon-core>=0.15",
            "colcon-ros>=0.4",
            "colcon-bash>=0.5",
        ],
        "experiments": [
            "matplotlib>=3.6",
            "scipy>=1.10",
            "optuna>=4",
            "ray>=2.9",
            "gymnasium>=1.0",
            "stable-baselines3>=2.3",
            # The CPU build 2.13.0 is on disk here; anything newer would pull a CUDA build.
            "torch>=2.3,<=2.13.0",
        ],
    },
    zip_safe=True,
    maintainer="rlga_ros maintainers",
    maintainer_email="rlga_ros@example.com",
    description="RL-GA sonar robot learning: pure Python core with thin rclpy nodes.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim = rlga_ros.nodes.sim_node:main",
            "encoder = rlga_ros.nodes.encoder_node:main",
            "learner = rlga_ros.nodes.learner_node:main",
            "executor = rlga_ros.nodes.executor_node:main",
            "offline_learner = rlga_ros.nodes.offline_learner_node:main",
            "recorder = rlga_ros.nodes.recorder_node:main",
            "rlga = rlga_ros.cli:main",
        ],
    },
)
