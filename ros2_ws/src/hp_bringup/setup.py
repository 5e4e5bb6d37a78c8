"""ament_python packaging of hp_bringup (built by colcon; the tests import the source tree)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "hp_bringup"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        # ROS 2 YAML launch files (ros2 launch; hp-twin launch: hp_bringup/launch.py)
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.launch.yaml"))),
        # diagnostic_aggregator analyzers (config/diagnostics_analyzers.yaml)
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hp-twin maintainers",
    maintainer_email="maintainers@users.noreply.hptwin.example",
    description="Bring-up of hp-twin: launch descriptions, hp-launch, the main job and its report.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            # the launcher (no ros2 launch here), the main job (`hp-twin main`) and the report
            "hp-launch = hp_bringup.launch:main",
            "hp-main-job = hp_bringup.main_job:main",
            "hp-report = hp_bringup.analysis:main",
        ],
    },
)
