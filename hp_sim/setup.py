"""ament_python packaging of hp_sim (built by colcon; the tests import the source tree)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "hp_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        # Launch descriptions of hp-launch (hp_sim/launch.py).
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.yaml"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hp-twin maintainers",
    maintainer_email="maintainers@users.noreply.hptwin.example",
    description="Hydro-pneumatic suspension truck simulator and its ROS 2 nodes.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            # `ros2 run hp_sim <name>`; each is a thin rclpy adapter.
            "heartbeat = hp_sim.nodes.heartbeat:main",
            "road = hp_sim.nodes.road_node:main",
            "simulator = hp_sim.nodes.simulator_node:main",
            # Command-line tools (no ROS needed).
            "hp-sim-run = hp_sim.cli:main",
            "hp-launch = hp_sim.launch:main",
            # MCAP logging (hp_sim.bag): recorder and player nodes, offline recover and score.
            "hp-record = hp_sim.bag.recorder:main",
            "hp-play = hp_sim.bag.player:main",
            "hp-recover = hp_sim.bag.recover:main",
            "hp-score = hp_sim.bag.score:main",
        ],
    },
)
