"""ament_python packaging of hp_optimizer (built by colcon; the tests import the source tree)."""

from setuptools import find_packages, setup

PACKAGE = "hp_optimizer"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hp-twin maintainers",
    maintainer_email="maintainers@users.noreply.hptwin.example",
    description="KOA, GA, PSO and GWO optimisers for the hp-twin suspension study.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            # `ros2 run hp_optimizer optimizer`: the thin rclpy adapter over the optimisers.
            "optimizer = hp_optimizer.nodes.optimizer_node:main",
            # the main job (`hp-twin main`) and the report over any log of the twin's topics
            "hp-main-job = hp_optimizer.main_job:main",
            "hp-report = hp_optimizer.analysis:main",
            "hp-study = hp_optimizer.study:main",
        ],
    },
)
