"""Installs the operator_console package the ament_python way (its page and the vendored chart library with it)."""

import pathlib

from setuptools import find_packages, setup

PACKAGE = "operator_console"
HERE = pathlib.Path(__file__).parent
# The API's reference lives with the project's docs (console.md links to docs/console.md); installed
# beside the package so the node serves it at /api.
API_DOC = "console.md"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["static/*", "static/vendor/*/*"]},
    include_package_data=True,
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml", *([API_DOC] if (HERE / API_DOC).is_file() else [])]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="autocal developers",
    maintainer_email="autocal@example.invalid",
    description="The operator console: the rig in a browser, served by the graph.",
    license="MIT",
    # A plain script, not a console_scripts entry point: setuptools' wrapper of one imports importlib.metadata
    # to find it, 20 ms of CPU at every start (README, "Where a run's wall time goes").
    scripts=[f"scripts/{PACKAGE}"],
)
