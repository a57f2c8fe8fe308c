"""The uncertainty budget of a calibration's parameters: the fit's statistical sigma plus the rig's own errors.

The rig's figures (the rig file's `uncertainty` section; URS150BPP stage data from docs/system.md)
are bounds, taken as rectangular distributions (u = a / sqrt(3)). What each adds, per axis:
- accelerometer bias: a tilt error of the table angle puts g sin(theta) on a horizontal axis;
  each axis is seen up and down, so it enters as g theta / sqrt(2);
- accelerometer scale: the local gravity against the 1 g reference (relative), and the
  second-order tilt term theta^2 / 2;
- gyro bias: the Earth rate's horizontal part through the heading's error, Omega cos(lat) delta;
- gyro scale: the table's rate error (relative);
- misalignment (both kinds): the table angle error and the unit's alignment in its fixture (rad).
The expanded uncertainty is U = k u with k = 2.
"""

from __future__ import annotations

import dataclasses
import math

EARTH_RATE_DEG_S = 0.004178
K = 2.0


@dataclasses.dataclass(frozen=True)
class RigErrors:
    """The rig's error figures (bounds), as the rig file's `uncertainty` section states them."""

    table_angle_accuracy_deg: float = 0.03
    table_wobble_deg: float = 0.0029
    table_rate_error_relative: float = 1e-4
    gravity_relative: float = 1e-4
    fixture_alignment_deg: float = 0.05
    heading_deg: float = 1.0
    latitude_deg: float = 49.2

    @classmethod
    def from_params(cls, section):
        """From a parameter mapping (unknown keys refused by name, values finite and >= 0)."""
        names = {f.name for f in dataclasses.fields(cls)}
        values = {}
        for key, value in (section or {}).items():
            if key not in names:
                raise ValueError(f"uncertainty.{key}: unknown (allowed: {', '.join(sorted(names))})")
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or (value < 0 and key != "latitude_deg"):
                raise ValueError(f"uncertainty.{key}: {value!r} (allowed: a finite number >= 0)")
            values[key] = float(value)
        return cls(**values)


def _rect(bound):
    return bound / math.sqrt(3.0)


def contributions(kind, parameter, rig: RigErrors) -> dict:
    """{source: 1-sigma} the rig adds to one parameter of a triad (in the parameter's units)."""
    theta = math.radians(math.hypot(rig.table_angle_accuracy_deg, rig.table_wobble_deg))
    alignment = math.radians(rig.fixture_alignment_deg)
    if parameter == "misalignment":
        return {"table angle": _rect(theta), "fixture alignment": _rect(alignment)}
    if kind == "accel" and parameter == "bias":
        return {"table angle": _rect(theta) / math.sqrt(2.0)}
    if kind == "accel" and parameter == "scale":
        return {"local gravity": _rect(rig.gravity_relative), "table angle": _rect(theta) ** 2 / 2.0}
    if kind == "gyro" and parameter == "bias":
        return {"Earth rate (heading)": EARTH_RATE_DEG_S * math.cos(math.radians(rig.latitude_deg))
                * _rect(math.radians(rig.heading_deg))}
    if kind == "gyro" and parameter == "scale":
        return {"table rate": _rect(rig.table_rate_error_relative)}
    return {}


def expanded(statistical, kind, parameter, rig: RigErrors):
    """U (k = 2) of one value from its statistical sigma (None: unknown) and the rig's contributions."""
    parts = list(contributions(kind, parameter, rig).values())
    if statistical is None:
        return None
    return K * math.sqrt(statistical ** 2 + sum(p ** 2 for p in parts))
