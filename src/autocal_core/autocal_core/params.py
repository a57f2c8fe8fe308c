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

    def descriptor(self):
        from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

        descriptor = ParameterDescriptor(description=self.description)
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
    gives its value to the new name, unless the new name is set too, and logs a warning; a value out
    of range or of the wrong type under either name raises rclpy's own exception, which names the
    parameter (nodes turn it into one line and exit 2).
    """
    from rclpy.parameter import Parameter

    values = {}
    for param in params:
        node.declare_parameter(param.name, param.default, param.descriptor())
        if param.old:
            from rcl_interfaces.msg import ParameterDescriptor
            node.declare_parameter(param.old, None, ParameterDescriptor(
                description=f"renamed {param.name} (accepted for one release)", dynamic_typing=True))
            old = node.get_parameter(param.old)
            if old.type_ != Parameter.Type.NOT_SET:
                current = node.get_parameter(param.name).value
                if current == param.default:
                    value = old.value
                    if isinstance(param.default, float) and isinstance(value, int) and not isinstance(value, bool):
                        value = float(value)
                    result = node.set_parameters([Parameter(param.name, value=value)])[0]
                    if not result.successful:
                        raise ValueError(f"parameter {param.old} (now {param.name}) = {value!r}: {result.reason}")
                    node.get_logger().warning(
                        f"parameter {param.old} is renamed {param.name}: the old name is read this release only")
                else:
                    node.get_logger().warning(
                        f"parameters {param.old} (old name) and {param.name} both set: {param.name} is used")
        values[param.name] = node.get_parameter(param.name).value
    return values

