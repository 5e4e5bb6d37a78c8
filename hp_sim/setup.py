"""ament_python packaging of hp_sim (built by colcon; the tests import the source tree)."""

from setuptools import find_packages, setup

PACKAGE = "hp_sim"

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
    description="Physics core of hp-twin: hydro-pneumatic strut, 7-DOF truck, ISO 8608 road, metrics (no ROS).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            # `hp-sim-run`: one design on one road, metrics printed or written as JSON (no ROS).
            "hp-sim-run = hp_sim.cli:main",
        ],
    },
)
