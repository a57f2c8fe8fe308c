"""The rig's parameter file (ROS 2 format, one section per node) and the run's working files."""

import pathlib
import re

from ament_index_python.packages import get_package_share_directory
from autocal_core.yamlfile import InputError, brief, finite_number, key_text, load_yaml, one_line

# `uncertainty` is no node: the rig's error figures for the certificate's budget (ROS ignores the section).
SECTIONS = ("rig_sim", "imu_bridge", "rotary_table", "calib_sequencer", "calib_solver", "uncertainty")
# Parameters autocal itself reads before any node starts: file names and directories.
PATHS = {"rig_sim": ("layout_file", "error_model_file"), "imu_bridge": ("layout_file", "calibration_file"),
         "calib_sequencer": ("layout_file", "output_root")}
_INT64 = 2 ** 63


class RigConfigError(ValueError):
    """A rig parameter file that cannot be used; the message (one line) names the file and the entry."""

    def __init__(self, message):
        super().__init__(one_line(message))


_RIG_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def rig_namespace(name):
    """The ROS namespace of a rig named `name` (--rig): /<name>; "/" without a name (the default rig)."""
    if name is None:
        return "/"
    if not _RIG_NAME.fullmatch(name):
        raise RigConfigError(f"--rig {name!r}: a rig name is one ROS name token "
                             f"(letters, digits and _, starting with a letter)")
    return f"/{name}"


def add_rig_option(parser):
    """--rig NAME on a command that starts or reaches a rig's graph (docs/lab.md)."""
    parser.add_argument("--rig", metavar="NAME", help="the rig's namespace: its nodes, topics, services and actions "
                        "under /NAME/ (default: none, the root namespace)")


def default_params_file():
    return pathlib.Path(get_package_share_directory("autocal"), "config", "rig.yaml")


def share_file(package, *parts):
    return pathlib.Path(get_package_share_directory(package), *parts)


def _kind(value):
    if isinstance(value, bool):
        return "bool"
    return "number" if isinstance(value, (int, float)) else "string" if isinstance(value, str) else None


def _value_problem(value):
    """Why a value is no ROS 2 parameter value (None: it is one): a scalar or a list of one kind of scalar."""
    if isinstance(value, list):
        if len({_kind(v) for v in value}) > 1 or any(_kind(v) is None for v in value):
            return f"{brief(value)} is not a parameter value (a list of numbers, of strings or of booleans)"
        return next((p for p in map(_value_problem, value) if p), None)
    if _kind(value) is None:
        return f"{brief(value)} is not a parameter value (a number, string, boolean or a list of one of them)"
    if isinstance(value, float) and finite_number(value) is None:
        return f"{brief(value)} must be a finite number"
    if isinstance(value, int) and not isinstance(value, bool) and not -_INT64 <= value < _INT64:
        return f"{brief(value)} is beyond a 64-bit integer"
    return None


def _check(path, node, parameters, prefix=""):
    """Every parameter of a section a ROS 2 value (a mapping is a group of nested parameter names)."""
    for name, value in parameters.items():
        entry = f"{node}.{prefix}{key_text(name)}"
        if not isinstance(name, str):
            raise RigConfigError(f"{path}: {entry}: a parameter name is a string")
        if isinstance(value, dict):
            _check(path, node, value, f"{prefix}{name}.")
            continue
        problem = _value_problem(value)
        if problem:
            raise RigConfigError(f"{path}: {entry}: {problem}")
        if not prefix and name in PATHS.get(node, ()) and not isinstance(value, str):
            raise RigConfigError(f"{path}: {entry}: {brief(value)} must be a file or directory name (a string)")


def load_params(path):
    """{node: {parameter: value}} of a ROS 2 parameter file, checked for the rig's sections."""
    path = pathlib.Path(path)
    try:
        data = load_yaml(path, "parameter file")
    except InputError as exc:
        raise RigConfigError(str(exc)) from None
    if not isinstance(data, dict):
        raise RigConfigError(f"{path}: a ROS 2 parameter file is a mapping of node names")
    params = {}
    for node, section in data.items():
        if node not in SECTIONS and node != "/**":
            raise RigConfigError(f"{path}: section {brief(node)}: not a node of the rig "
                                 f"(allowed: {', '.join(SECTIONS)})")
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
            raise RigConfigError(f"{path}: section {brief(node)}: needs a ros__parameters mapping")
        _check(path, node, section["ros__parameters"])
        params[node] = section["ros__parameters"]
    return params
