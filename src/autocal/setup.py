"""Installs the autocal package the ament_python way."""

import pathlib

from setuptools import find_packages, setup

PACKAGE = "autocal"


def data_tree(folder):
    """Every file below a folder, installed under share/<package>/ at the same place."""
    here = pathlib.Path(__file__).parent
    files = {}
    for path in sorted((here / folder).rglob("*")):
        if path.is_file():
            rel = path.relative_to(here)
            files.setdefault(str(pathlib.Path("share", PACKAGE, rel.parent)), []).append(str(rel))
    return list(files.items())


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        *data_tree("config"),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="autocal developers",
    maintainer_email="autocal@example.invalid",
    description="The autocal command line and the whole-graph runner.",
    license="MIT",
    # A plain script, not a console_scripts entry point: setuptools' wrapper of one imports importlib.metadata
    # to find it, 20 ms of CPU at every start (README, "Where a run's wall time goes").
    scripts=[f"scripts/{PACKAGE}"],
)
