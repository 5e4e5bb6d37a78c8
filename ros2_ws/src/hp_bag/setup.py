"""ament_python packaging of hp_bag (built by colcon; the tests import the source tree)."""

from setuptools import find_packages, setup

PACKAGE = "hp_bag"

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
    description="Generic rosbag2-compatible MCAP logging: writer, reader, recorder and player nodes.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            # `ros2 bag record / play` stand-ins and the repair of an unfinished file
            "hp-record = hp_bag.recorder:main",
            "hp-play = hp_bag.player:main",
            "hp-recover = hp_bag.recover:main",
            # `ros2 bag` (record, play, info, reindex): hp-twin bag
            "hp-bag = hp_bag.cli:main",
        ],
    },
)
