"""Every package.xml under src/ lists exactly what its package imports (and its interfaces use).

For each package with a package.xml: the top-level modules its Python code imports (found with
ast, so strings and comments never count; the package's own code and test/ apart, setup.py
left out), each mapped to a ROS package or rosdep key, must equal its <depend>/<exec_depend>
(test/ imports: those plus <test_depend>). An interface package's .msg/.srv/.action files count
as imports of the packages whose types they use, and a project package named by a whole string
in the code (a node it starts, as autocal starts rig_sim) or the package of a type it loads by
name (`std_msgs/msg/Header`) may be listed. A dependency missing from package.xml fails,
and so does one listed but never imported, except the allowances in ALLOWED_UNUSED.
Packages are found by globbing, so a new one (autocal_core, ...) is checked without an edit here.
"""

import ast
import pathlib
import re
import sys
import xml.etree.ElementTree as ET

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE_XMLS = sorted(p for p in (ROOT / "src").rglob("package.xml")
                      if not any(part in ("build", "install", "log") for part in p.relative_to(ROOT).parts))

# Python modules that are not ROS packages, to their rosdep keys. mcap, mcap_ros2 and rosbags
# come from pip: their keys follow rosdep's `-pip` naming.
PYTHON_KEYS = {
    "numpy": "python3-numpy",
    "yaml": "python3-yaml",
    "serial": "python3-serial",
    "scipy": "python3-scipy",
    "matplotlib": "python3-matplotlib",
    "pytest": "python3-pytest",
    "hypothesis": "python3-hypothesis",
    "mcap": "python3-mcap-pip",
    "mcap_ros2": "python3-mcap-ros2-support-pip",
    "rosbags": "python3-rosbags-pip",
    "zstandard": "python3-zstandard",
    "lz4": "python3-lz4",
    "sqlalchemy": "python3-sqlalchemy",
    "psycopg": "python3-psycopg",
    "imucal": "python3-imucal-pip",
    "aiohttp": "python3-aiohttp-pip",
    "foxglove": "python3-foxglove-sdk-pip",
    "setproctitle": "python3-setproctitle",
}
# ROS packages whose Python module has the package's name (interface packages: every *_msgs,
# *_srvs, *_interfaces module). The project's own packages are added from src/.
ROS_MODULES = {"rclpy", "ament_index_python", "rosbag2_py", "rosidl_runtime_py", "launch", "launch_ros"}
# Listed but never imported, on purpose:
ALLOWED_UNUSED = {
    # rosidl: the generated interface code needs its runtime at run time; nothing imports it by name.
    "exec": {"rosidl_default_runtime"},
    # The runner of an ament_python package's tests (`colcon test` calls pytest).
    "test": {"python3-pytest"},
}
# Per package: run-time needs that no import or string in its code shows.
ALLOWED_UNUSED_BY_PACKAGE = {
    # Records /joint_states and the imu/... topics: it loads their types by the names the graph
    # advertises (calib_sequencer.node._message_class), so sensor_msgs is needed without an import.
    "calib_sequencer": {"sensor_msgs"},
    # SQLAlchemy loads psycopg for a postgresql:// store; the package code never imports it by name.
    "autocal_store": {"python3-psycopg"},
}


def _package_name(xml):
    return ET.parse(xml).getroot().findtext("name").strip()


PROJECT_PACKAGES = {_package_name(p) for p in PACKAGE_XMLS}
# The repository's own test support (tests/rostest_support.py ...): on pytest's path, not a package.
TEST_SUPPORT = {p.stem for p in (ROOT / "tests").glob("*.py")}


def _declared(xml):
    root = ET.parse(xml).getroot()

    def tags(*names):
        return {e.text.strip() for name in names for e in root.findall(name)}
    return tags("depend", "exec_depend"), tags("test_depend")


def _imports(files):
    """Top-level module names imported (absolute imports only), with the file of each first import."""
    found = {}
    for path in files:
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name.split(".")[0], path.relative_to(ROOT))
    return found


_TYPE_NAME = re.compile(r"^([a-z][a-z0-9_]*)/(msg|srv|action)/[A-Z][A-Za-z0-9]*$")


def _named_packages(files):
    """Packages named by a whole string constant: the nodes a package starts by name (as autocal
    starts rig_sim) and the interface types it loads by name (`std_msgs/msg/Header`)."""
    named = {}
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if not (isinstance(node, ast.Constant) and isinstance(node.value, str)):
                continue
            match = _TYPE_NAME.match(node.value)
            name = match.group(1) if match else node.value
            if match or name in PROJECT_PACKAGES:
                named.setdefault(name, path.relative_to(ROOT))
    return named


def _interface_uses(package_dir):
    """Packages whose types the .msg/.srv/.action files use (`pkg/Type` field types)."""
    used = {}
    for path in sorted(package_dir.rglob("*")):
        if path.suffix not in (".msg", ".srv", ".action"):
            continue
        for line in path.read_text().splitlines():
            match = re.match(r"\s*([A-Za-z][A-Za-z0-9_]*)/[A-Za-z][A-Za-z0-9_]*(\[[^\]]*\])?\s+\w", line)
            if match:
                used.setdefault(match.group(1), path.relative_to(ROOT))
    return used


def _key(module):
    """The package.xml name of an imported module; None for the standard library."""
    if module in sys.stdlib_module_names or module == "__future__":
        return None
    if module in PROJECT_PACKAGES or module in ROS_MODULES or module.endswith(("_msgs", "_srvs", "_interfaces")):
        return module
    if module in PYTHON_KEYS:
        return PYTHON_KEYS[module]
    raise AssertionError(f"no package.xml name known for module {module!r}: add it to PYTHON_KEYS "
                         f"or ROS_MODULES in {pathlib.Path(__file__).name}")


def _needed(package_dir):
    """(run-time keys, test keys), each {key: file of its first import}."""
    own = {p.parent.name for p in package_dir.glob("*/__init__.py")} | {package_dir.name}
    files = [p for p in package_dir.rglob("*.py") if p.name != "setup.py"]
    test_dir = package_dir / "test"
    groups = {"run": [p for p in files if test_dir not in p.parents],
              "test": [p for p in files if test_dir in p.parents]}
    result = []
    for group, group_files in groups.items():
        keys = {}
        for module, where in _imports(group_files).items():
            if module in own or (group == "test" and module in TEST_SUPPORT):
                continue
            key = _key(module)
            if key is not None:
                keys.setdefault(key, where)
        result.append(keys)
    run, test = result
    for key, where in _interface_uses(package_dir).items():
        run.setdefault(key, where)
    return run, test, _named_packages(groups["run"])


@pytest.mark.parametrize("xml", PACKAGE_XMLS, ids=lambda p: p.parent.name)
def test_package_xml_lists_what_the_package_imports(xml):
    package_dir = xml.parent
    name = _package_name(xml)
    exec_declared, test_declared = _declared(xml)
    run, test, named = _needed(package_dir)
    problems = []
    for key, where in sorted(run.items()):
        if key != name and key not in exec_declared:
            problems.append(f"missing <exec_depend>{key}</exec_depend> (imported in {where})")
    for key, where in sorted(test.items()):
        if key != name and key not in exec_declared | test_declared:
            problems.append(f"missing <test_depend>{key}</test_depend> (imported in {where})")
    # A project package whose node this one starts (its name in a string) is a run-time need too.
    allowed = ALLOWED_UNUSED["exec"] | ALLOWED_UNUSED_BY_PACKAGE.get(name, set())
    for key in sorted(exec_declared - set(run) - set(named) - allowed):
        problems.append(f"<depend>/<exec_depend>{key} is listed but nothing in {name} imports it")
    for key in sorted(test_declared - set(test) - ALLOWED_UNUSED["test"]):
        where = "a run-time dependency already" if key in exec_declared else "not imported by test/"
        problems.append(f"<test_depend>{key} is listed but {where}")
    assert not problems, f"{xml.relative_to(ROOT)}:\n  " + "\n  ".join(problems)


def test_every_package_is_found():
    """The glob finds the packages this test was written against (a moved src/ would skip them all)."""
    assert {"calib_interfaces", "imu_bridge", "rotary_table", "calib_sequencer", "calib_solver",
            "rig_sim", "autocal"} <= PROJECT_PACKAGES
