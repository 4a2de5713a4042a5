"""ament_python package: one ROS package `seeknet` holding three Python packages."""

from glob import glob

from setuptools import find_packages, setup

package_name = "seeknet"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=["seeknet_core*", "sim_bridge*", "seeknet_ros*"]),
    package_data={"seeknet_core": ["checkpoints/*"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/config/launch", glob("config/launch/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="SeekNet developers",
    maintainer_email="seeknet@example.org",
    description="Amodal human perception and embodied recognition for mobile robots (ROS 2).",
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "seeknet = seeknet_ros.cli:main",
            "seeknet_sim = sim_bridge.sim_node:main",
            "seeknet_segmentation = seeknet_ros.segmentation_node:main",
            "seeknet_tracking = seeknet_ros.tracking_node:main",
            "seeknet_policy = seeknet_ros.policy_node:main",
            "seeknet_record = seeknet_ros.record:main",
        ],
    },
)
