"""ament_python package definition for ocular_skill (also installs with plain ``pip install -e .``)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ocular_skill"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    package_data={PACKAGE: ["py.typed"]},  # PEP 561: the package ships its type hints
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),  # + the Fast DDS profile
        (f"share/{PACKAGE}/trees", glob("trees/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"lib/{PACKAGE}", ["scripts/ocular_node"]),  # where `ros2 run ocular_skill ocular_node` looks
    ],
    python_requires=">=3.11",
    install_requires=[
        "numpy>=1.26",
        "opencv-contrib-python-headless>=4.8",  # the contrib modules: orb.descriptor: teblid (README, cross-session profile)
        "open3d-cpu>=0.18; platform_machine == 'x86_64'",
        "open3d>=0.18; platform_machine != 'x86_64'",
        "py-trees>=2.2,<3",
        "pyyaml>=6",
        "rosbags>=0.10",
        "mcap>=1.1",
        "matplotlib>=3.7",
    ],
    extras_require={
        "ros": [
            "ros-jazzy-rclpy[fastrtps]",
            "ros-jazzy-std-msgs",
            "ros-jazzy-sensor-msgs",
            "ros-jazzy-geometry-msgs",
            "ros-jazzy-visualization-msgs",
            "ros-jazzy-diagnostic-msgs",
            "ros-jazzy-std-srvs",
        ],
        "test": [
            "pytest>=7", "ruff>=0.5", "hypothesis>=6.100", "mypy>=1.10", "types-PyYAML", "pytest-rerunfailures>=14",
        ],
    },
    zip_safe=True,
    maintainer="ocular_skill developers",
    maintainer_email="ocular-skill@example.org",
    description="On-line learning and recognition of hand-held objects as a py_trees skill for ROS 2.",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [f"ocular = {PACKAGE}.cli:main", f"ocular_node = {PACKAGE}.ros.node:main"],
        "pytest11": [f"ocular_skill = {PACKAGE}.testing.plugin"],  # fixtures for testing trees against recordings
    },
)
