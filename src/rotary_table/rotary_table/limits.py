"""The table's limits and the outer axis' cable wrap: every goal is checked here before anything is sent."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from rotary_table import profile

__all__ = ["Limits", "LimitsConfigError", "OutOfLimitsError", "WrapTracker", "ABSOLUTE_BOUNDS", "MIN_SPEED",
           "PARAMETER_OF"]

MIN_SPEED = 0.1
# The bounds the configured limits themselves must keep (docs/system.md, stage data sheet).
ABSOLUTE_BOUNDS = {
    "max_speed": (0.1, 40.0),
    "min_speed": (0.1, 40.0),
    "travel_speed": (0.1, 40.0),
    "accel": (0.1, 160.0),
    "decel": (0.1, 160.0),
    "jerk": (1.0, 100000.0),
    "inner_min": (-360.0, 360.0),
    "inner_max": (-360.0, 360.0),
    "outer_min": (-360.0, 360.0),
    "outer_max": (-360.0, 360.0),
    "cable_wrap": (1.0, 360.0),
}
TRAJECTORIES = ("trapezoidal", "s_curve")
# The ROS parameter that sets each limit (its unit as suffix); messages name the limit itself.
PARAMETER_OF = {
    "max_speed": "max_speed_deg_s", "min_speed": "min_speed_deg_s", "travel_speed": "travel_speed_deg_s",
    "accel": "accel_deg_s2", "decel": "decel_deg_s2", "jerk": "jerk_deg_s3",
    "inner_min": "inner_min_deg", "inner_max": "inner_max_deg", "outer_min": "outer_min_deg",
    "outer_max": "outer_max_deg", "cable_wrap": "cable_wrap_deg", "trajectory": "trajectory",
}


class LimitsConfigError(ValueError):
    """A configured limit outside its absolute bounds; names the source, the entry and what is allowed."""


class OutOfLimitsError(ValueError):
    """A goal outside the limits: names the limit, the offending value and what is allowed."""

    def __init__(self, limit, message):
        super().__init__(f"rejected: {message} (limit {limit})")
        self.limit = limit


@dataclass(frozen=True)
class Limits:
    """What the operator allows the table to do (deg, deg/s, deg/s^2, deg/s^3)."""

    max_speed: float = 40.0
    min_speed: float = 0.1
    travel_speed: float = 30.0
    accel: float = 100.0
    decel: float = 100.0
    jerk: float = 1000.0
    inner_min: float = -180.0
    inner_max: float = 180.0
    outer_min: float = -180.0
    outer_max: float = 180.0
    cable_wrap: float = 360.0
    trajectory: str = "trapezoidal"

    @classmethod
    def from_mapping(cls, values, source="parameters"):
        """Limits from a mapping (parameters, YAML), validated; LimitsConfigError names source and entry."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise LimitsConfigError(f"{source}: unknown entry {unknown[0]!r}; allowed: {sorted(known)}")
        merged = {f.name: values.get(f.name, f.default) for f in fields(cls)}
        for name, (low, high) in ABSOLUTE_BOUNDS.items():
            value = merged[name]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or not low <= value <= high:
                raise LimitsConfigError(f"{source}: {name} = {value!r} is outside the absolute bounds [{low}, {high}]")
            merged[name] = float(value)
        if merged["trajectory"] not in TRAJECTORIES:
            raise LimitsConfigError(f"{source}: trajectory = {merged['trajectory']!r}; allowed: {list(TRAJECTORIES)}")
        if merged["min_speed"] > merged["max_speed"]:
            raise LimitsConfigError(f"{source}: min_speed = {merged['min_speed']} exceeds max_speed = "
                              f"{merged['max_speed']}")
        if merged["travel_speed"] > merged["max_speed"]:
            raise LimitsConfigError(f"{source}: travel_speed = {merged['travel_speed']} exceeds max_speed = "
                              f"{merged['max_speed']}")
        for axis in ("inner", "outer"):
            if merged[f"{axis}_min"] >= merged[f"{axis}_max"]:
                raise LimitsConfigError(f"{source}: {axis}_min = {merged[f'{axis}_min']} must be below "
                                  f"{axis}_max = {merged[f'{axis}_max']}")
        for name in ("outer_min", "outer_max"):
            if abs(merged[name]) > merged["cable_wrap"]:
                raise LimitsConfigError(f"{source}: {name} = {merged[name]} lies beyond the cable wrap "
                                  f"+/-{merged['cable_wrap']}")
        return cls(**merged)

    @property
    def jerk_or_none(self):
        """The jerk the profiles use: None (infinite) in trapezoidal mode."""
        return self.jerk if self.trajectory == "s_curve" else None

    # ---- goals ----------------------------------------------------------------------------

    def _speed(self, name, value, allow_zero_default=None):
        if not math.isfinite(value):
            raise OutOfLimitsError("max_speed", f"{name} = {value} is not a number")
        if value == 0 and allow_zero_default is not None:
            return allow_zero_default
        if value < 0 and allow_zero_default is not None:
            raise OutOfLimitsError("min_speed", f"{name} = {value:g} deg/s: a speed is >= 0 (0: travel_speed)")
        if abs(value) > self.max_speed:
            raise OutOfLimitsError("max_speed", f"{name} = {value:g} deg/s exceeds max_speed {self.max_speed:g} deg/s")
        if abs(value) < self.min_speed:
            raise OutOfLimitsError("min_speed", f"{name} = {value:g} deg/s is below min_speed {self.min_speed:g} deg/s")
        return abs(value)

    def check_move(self, inner_angle, outer_angle, speed):
        """The speed a move_to goal runs at; OutOfLimitsError when its speed or a target is outside the limits."""
        speed = self._speed("speed", speed, allow_zero_default=self.travel_speed)
        for axis, angle in (("inner", inner_angle), ("outer", outer_angle)):
            low, high = getattr(self, f"{axis}_min"), getattr(self, f"{axis}_max")
            if not math.isfinite(angle) or not low <= angle <= high:
                raise OutOfLimitsError(f"{axis}_min/{axis}_max",
                                 f"{axis}_angle = {angle:g} deg is outside the {axis} position limits "
                                 f"[{low:g}, {high:g}] deg")
        return speed

    def check_rotate(self, inner_rate, outer_rate, duration, outer_wrap, slack):
        """Checks a rotate goal from a standing outer axis at outer_wrap (deg from home).

        slack: seconds the rate may be held beyond duration (steady detection, the stop command's
        latency). A rotation until cancelled must at least fit its ramp and stop; the node ends it
        at the cable wrap.
        """
        if not math.isfinite(duration) or duration < 0:
            raise OutOfLimitsError("duration", f"duration = {duration} s must be a finite number >= 0")
        for name, rate in (("inner_rate", inner_rate), ("outer_rate", outer_rate)):
            if rate != 0:
                self._speed(name, rate)
            elif not math.isfinite(rate):
                raise OutOfLimitsError("max_speed", f"{name} = {rate} is not a number")
        if inner_rate == 0 and outer_rate == 0:
            raise OutOfLimitsError("min_speed", "inner_rate and outer_rate are both 0: nothing to rotate")
        if outer_rate != 0:
            end = outer_wrap + self.rotation_travel(outer_rate, duration + slack if duration > 0 else 0.0)
            if abs(end) > self.cable_wrap:
                what = f"{duration:g} s at " if duration > 0 else "the ramps of "
                raise OutOfLimitsError("cable_wrap",
                                 f"{what}outer_rate = {outer_rate:g} deg/s from the wrap {outer_wrap:.3f} deg "
                                 f"would end at {end:.3f} deg, beyond the cable wrap +/-{self.cable_wrap:g} deg")

    def rotation_travel(self, rate, hold):
        """Signed degrees a rotation travels: ramp up, hold seconds at the rate, stopping overshoot."""
        return profile.rotation(rate, hold, self.accel, self.decel, self.jerk_or_none).distance

    def stop_travel(self, velocity):
        """Signed overshoot of stopping an axis turning at velocity (ST with the configured decel)."""
        return profile.stopping_distance(velocity, self.decel, self.jerk_or_none)


class WrapTracker:
    """The outer axis' cable wrap: its total travel from home, every turn counted.

    The ESP301 counts positions without folding them into a turn, so the wrap is the outer position
    relative to where the home search ended; the tracker also keeps the extremes it has seen.
    """

    def __init__(self, cable_wrap):
        self.cable_wrap = float(cable_wrap)
        self.origin = 0.0
        self.homed = False
        self.wrap = 0.0
        self.low = self.high = 0.0

    def update(self, outer_position):
        self.wrap = outer_position - self.origin
        self.low, self.high = min(self.low, self.wrap), max(self.high, self.wrap)
        return self.wrap

    def set_home(self, outer_position=0.0):
        self.origin = float(outer_position)
        self.homed = True
        self.wrap = self.low = self.high = 0.0

    def position_of(self, wrap):
        """The controller position of a given wrap."""
        return self.origin + wrap

    @property
    def exceeded(self):
        return max(-self.low, self.high) > self.cable_wrap + 1e-6
