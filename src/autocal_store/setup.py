"""Installs the autocal_store package the ament_python way."""

from setuptools import find_packages, setup

PACKAGE = "autocal_store"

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
    description="The calibration store: every calibration, verification and noise result of every unit.",
    license="MIT",
)
