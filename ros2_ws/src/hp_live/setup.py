"""ament_python packaging of hp_live (built by colcon; the tests import the source tree)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "hp_live"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        # Foxglove / Lichtblick layouts and the strut-health page (static files, no build step)
        (f"share/{PACKAGE}/layouts", sorted(glob("layouts/*.json"))),
        (f"share/{PACKAGE}/web", sorted(glob("web/*"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hp-twin maintainers",
    maintainer_email="maintainers@users.noreply.hptwin.example",
    description="Live view of hp-twin: Foxglove WebSocket bridge, layouts, strut-health page, terminal tools.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            # `ros2 run hp_live foxglove_bridge`: the foxglove_bridge stand-in
            "foxglove_bridge = hp_live.bridge_node:main",
            # ros2cli stand-ins (`hp-twin topic / service / param / node ...`)
            "hp-ros2 = hp_live.ros2cli:main",
            # the strut-health page (HTTP + its data over a Foxglove WebSocket, JSON)
            "strut_health_page = hp_live.page_node:main",
        ],
    },
)
