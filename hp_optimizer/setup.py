"""ament_python packaging of hp_optimizer (built by colcon; the tests import the source tree)."""

from setuptools import find_packages, setup

PACKAGE = "hp_optimizer"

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
    description="Optimiser core of hp-twin: KOA, GA, PSO, GWO behind one ask/tell protocol (no ROS).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            # the library study (every algorithm over several seeds, no ROS)
            "hp-study = hp_optimizer.study:main",
            # re-tuning one truck's charge pressures for its roads and loads
            "hp-retune = hp_optimizer.retune:main",
        ],
    },
)
