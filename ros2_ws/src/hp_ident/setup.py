"""ament_python packaging of hp_ident (built by colcon; the tests import the source tree)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "hp_ident"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/maps", glob("maps/*.yaml") + glob("maps/*.dbc")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hp-twin maintainers",
    maintainer_email="maintainers@users.noreply.hptwin.example",
    description="Strut identification from vehicle telemetry: bridge, fits, verdicts, report (no ROS needed).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "hp-identify = hp_ident.cli:identify_main",
            "hp-virtual-truck = hp_ident.cli:virtual_truck_main",
        ],
    },
)
