"""ament_python packaging of hp_ros (built by colcon; the tests import the source tree)."""

from setuptools import find_packages, setup

PACKAGE = "hp_ros"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hp-twin maintainers",
    maintainer_email="maintainers@users.noreply.hptwin.example",
    description="ROS 2 adapters of hp-twin: road, simulator and optimiser nodes; the twin telemetry in logs.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            # `ros2 run hp_ros <name>`: thin rclpy adapters over hp_sim and hp_optimizer
            "road = hp_ros.nodes.road_node:main",
            "simulator = hp_ros.nodes.simulator_node:main",
            "optimizer = hp_ros.nodes.optimizer_node:main",
            "virtual_truck = hp_ros.nodes.virtual_truck_node:main",
            "strut_monitor = hp_ros.nodes.strut_monitor_node:main",
            "can_bridge = hp_ros.nodes.can_bridge_node:main",
            # offline scoring of a recorded run (no ROS needed)
            "hp-score = hp_ros.telemetry.score:main",
        ],
    },
)
