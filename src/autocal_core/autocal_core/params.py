"""One way for every node to declare its parameters: name, default, description, range, and an old name.

Names carry their unit as a suffix: `_s` (seconds), `_deg`, `_deg_s`, `_deg_s2`, `_deg_s3`, `_hz`,
`_m`, `_g`; a number without one is dimensionless (a probability, a count, a multiple of sigma).
A parameter renamed to follow that convention keeps its old name for one release: a parameter file
that still sets the old name works, with a warning in the node's log naming the new one.

The table of parameters is plain data (ROS-free); only `declare` touches rclpy, when a node calls it.
"""

from __future__ import annotations

import dataclasses
from typing import Optional

UNIT_SUFFIXES = ("_s", "_deg", "_deg_s", "_deg_s2", "_deg_s3", "_hz", "_m", "_g")


@dataclasses.dataclass(frozen=True)
class Param:
    """One declared parameter: its default fixes the type; range (low, high) applies to numbers."""

    name: str
    default: object
    description: str
    range: Optional[tuple] = None
    old: Optional[str] = None      # the name before the unit-suffix convention, accepted for one release
    read_only: bool = False        # set once at start-up (the node reads it only then)

    def descriptor(self):
        from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

        descriptor = ParameterDescriptor(description=self.description, read_only=self.read_only)
        if self.range is not None:
            low, high = self.range
            if isinstance(self.default, bool):
                raise ValueError(f"parameter {self.name}: a boolean has no range")
            if isinstance(self.default, int):
                descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
            else:
                descriptor.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high))]
        return descriptor


def declare(node, params) -> dict:
    """Declares every parameter on the node and returns {name: value}.

    An old name set in the node's parameter overrides (a parameter file of the previous release)
    gives its value to the new name, unless the new name is set too, and logs a warning. A value out
    of range or of the wrong type under either name raises (rclpy's own exception or ValueError), naming
    the parameter; nodes turn it into one line and exit 2.
    """
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.parameter import Parameter

    values = {}
    for param in params:
        default, given_as_old = param.default, None
        if param.old:
            node.declare_parameter(param.old, None, ParameterDescriptor(
                description=f"renamed {param.name} (accepted for one release)", dynamic_typing=True,
                read_only=param.read_only))
            old = node.get_parameter(param.old)
            if old.type_ != Parameter.Type.NOT_SET:
                given_as_old = _as_type_of(param, old.value)
                default = given_as_old
        node.declare_parameter(param.name, default, param.descriptor())
        value = node.get_parameter(param.name).value
        if given_as_old is not None:
            if value == given_as_old:
                node.get_logger().warning(
                    f"parameter {param.old} is renamed {param.name}: the old name is read this release only")
            else:
                node.get_logger().warning(
                    f"parameters {param.old} (old name) and {param.name} both set: {param.name} is used")
        values[param.name] = value
    return values


def _as_type_of(param, value):
    """An old name's value in the new parameter's type (an int for a float is fine), else ValueError."""
    expected = type(param.default)
    if expected is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if not isinstance(value, expected) or (expected is not bool and isinstance(value, bool)):
        raise ValueError(f"parameter {param.old} (now {param.name}): {value!r} is not a {expected.__name__}")
    return value
