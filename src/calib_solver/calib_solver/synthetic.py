"""Synthetic observation sets of a known sensor, for tests and benchmarks (no rig, no ROS)."""

from __future__ import annotations

import dataclasses
from typing import Optional

import numpy as np

from autocal_core import kinematics
from .estimator import window_mean
from .observations import Observation

# docs/kinematics.md: the six poses, each putting one sensor axis up.
SIX_POSES = ((0, 0), (0, 180), (0, 90), (0, -90), (90, 90), (-90, 90))
# Rotations that turn each sensor axis both ways with the axis both up and down, so Earth rate
# cancels: (pose_ia, pose_oa, speed_ia sign, speed_oa sign).
GYRO_TURNS = (
    (0, 0, 1, 0), (0, 0, -1, 0), (0, 180, 1, 0), (0, 180, -1, 0),      # z up / down, inner axis
    (0, 0, 0, 1), (0, 0, 0, -1), (180, 0, 0, 1), (180, 0, 0, -1),      # x along / against OA
    (90, 0, 0, 1), (90, 0, 0, -1), (-90, 0, 0, 1), (-90, 0, 0, -1),    # y along / against OA
)


@dataclasses.dataclass
class Sensor:
    """raw = S true + bias + G f + k (T - T0) + noise (the sensor model the solver inverts)."""

    s: np.ndarray
    bias: np.ndarray
    g_sensitivity: Optional[np.ndarray] = None
    temp_coefficient: Optional[np.ndarray] = None
    t0: float = 25.0

    @classmethod
    def random(cls, rng, scale_error=0.01, misalignment=0.005, bias=0.02, g_sensitivity=None,
               temp_coefficient=None, gain=1.0):
        s = gain * (np.diag(1 + scale_error * rng.normal(size=3))
                    + misalignment * (rng.normal(size=(3, 3)) * (1 - np.eye(3))))
        g = None if g_sensitivity is None else g_sensitivity * rng.normal(size=(3, 3))
        k = None if temp_coefficient is None else temp_coefficient * rng.normal(size=3)
        return cls(s, bias * rng.normal(size=3), g, k)

    def read(self, true, force=None, temperature=None):
        out = self.s @ true + self.bias
        if self.g_sensitivity is not None and force is not None:
            out = out + self.g_sensitivity @ force
        if self.temp_coefficient is not None and temperature is not None:
            out = out + self.temp_coefficient * (temperature - self.t0)
        return out

    def correction(self):
        """The matrix the solver should find: true = M [raw; 1]."""
        c = np.linalg.inv(self.s)
        return np.column_stack([c, -c @ self.bias])


def accel_observations(sensor, rng=None, sigma=0.0, poses=SIX_POSES, triad="acc1", samples=250,
                       rate_hz=50.0, temperatures=None, with_sem=True):
    """One STATIC observation per pose; white noise of std sigma on each average."""
    out = []
    for k, (ia, oa) in enumerate(poses):
        f = kinematics.specific_force(ia, oa)
        t = None if temperatures is None else float(temperatures[k])
        raw = sensor.read(f, temperature=t)
        if sigma:
            raw = raw + sigma * rng.normal(size=3)
        out.append(Observation(k + 1, "accel", triad, f, raw, samples, samples / rate_hz, temperature=t,
                               sem=[sigma] * 3 if (with_sem and sigma) else None, pose=(ia, oa)))
    return out


def gyro_observations(sensor, rng=None, sigma=0.0, rates=(10.0,), turns=GYRO_TURNS, triad="gyro_lo",
                      duration_s=None, latitude=None, heading=0.0, samples=None, with_sem=True,
                      first_step=1, static_poses=(), static_s=5.0, mount=None):
    """One ROTATE observation per turn and rate; references without Earth rate, truth with it
    when a latitude is given. Each window lasts a whole turn unless duration_s is given.
    static_poses add observations at rest (rate 0, gravity along each axis: what determines
    the g-sensitivity, since over whole turns the force averages to the rotation axis)."""
    out = []
    step = first_step
    plan = [(rate, turn) for rate in rates for turn in turns] + [(0.0, (ia, oa, 0, 0)) for ia, oa in static_poses]
    for rate, (ia, oa, sia, soa) in plan:
        if True:
            speed = (sia * rate, soa * rate)
            duration = static_s if rate == 0 else (duration_s or 360.0 / rate)
            obs = Observation(step, "gyro", triad, np.zeros(3), np.zeros(3), samples or int(duration * 50),
                              duration, pose=(float(ia), float(oa)), speed=speed)
            ref = window_mean(lambda a, o: kinematics.angular_rate(a, o, speed[0], speed[1], mount), obs)
            true = ref
            if latitude is not None:
                true = window_mean(lambda a, o: kinematics.angular_rate(
                    a, o, speed[0], speed[1], mount, latitude_deg=latitude, heading_deg=heading), obs)
            force = window_mean(lambda a, o: kinematics.specific_force(a, o, mount), obs)
            raw = sensor.read(true, force=force)
            if sigma:
                raw = raw + sigma * rng.normal(size=3)
            obs.reference, obs.raw = ref, raw
            obs.sem = np.full(3, sigma) if (with_sem and sigma) else None
            out.append(obs)
            step += 1
    return out
