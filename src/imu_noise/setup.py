"""Installs the imu_noise package the ament_python way."""

from setuptools import find_packages, setup

PACKAGE = "imu_noise"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="autocal developers",
    maintainer_email="autocal@example.invalid",
    description="Noise characterisation (Allan deviation, IEEE Std 952), static detection and table-free calibration, free of ROS.",
    license="MIT",
)
