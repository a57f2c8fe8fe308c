"""A table-free calibration of a recording: static intervals found in the data, every triad fitted (imu_noise.table_free), as a calibration file.

For an autocal run every IMU of the recorded layout pairs its accelerometer triad with its gyro triad;
for a sensor_msgs/Imu topic the message's two triads. The static intervals come from the first IMU's
accelerometer (the unit moves as one). The poses the table may have been at are never read.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from autocal_core.calibration import Calibration, TriadCalibration
from imu_noise.source import DEG, G, Blocks
from imu_noise.table_free import (TableFreeError, _accel_true, calibrate as fit_triads, fit_accelerometer, fit_gyroscope,
                                  mean_sigma)


@dataclasses.dataclass
class TableFreeResult:
    calibration: Calibration
    intervals: list              # [(first, last + 1)] samples of the static intervals
    threshold_k: float
    rate_hz: float
    fits: dict                   # triad -> TriadFit
    salvage: object


def _read_all(path, topics):
    source = Blocks(path, topics)
    parts = {}
    for stream, values, _ in source:
        parts.setdefault(stream.topic, []).append(values)
    return source.streams, {t: np.vstack(v) for t, v in parts.items()}, source.reader


def _axis_residuals(fit, values, columns, found, gravity):
    if fit.kind == "gyro":
        return np.asarray(fit.residuals, dtype=float).reshape(-1, 3)
    means = np.array([values[s:e, columns].mean(axis=0) for s, e in found])
    true = _accel_true(fit.params, means)
    return true - gravity * true / np.linalg.norm(true, axis=1)[:, None]


def table_free_calibration(path, topics=None, gravity=1.0, k=None, unit=""):
    """The TableFreeResult of a recording (run directory, bag or .mcap); raises TableFreeError, RecordingError."""
    streams, data, reader = _read_all(path, topics)
    stream = next(iter(streams.values()))
    values = data[stream.topic]
    rate = stream.rate_hz
    if rate is None:
        raise TableFreeError(f"{reader.bag}: {stream.topic}: too few messages for a rate")
    # Back to the calibration file's units: g and deg/s.
    scale = np.array([1.0 / G if kind == "accel" else 1.0 / DEG for kind in stream.kinds])
    values = values * scale
    pairs = [(a, g) for a, g, _ in stream.imus.values()]

    def cols(group):
        return [stream.axes.index(f) for f in stream.groups[group].values()]

    first_accel, first_gyro = pairs[0]
    acc, gyr, found, k = fit_triads(values[:, cols(first_accel)],
                                    values[:, cols(first_gyro)] if first_gyro else None, rate, gravity, k)
    fits = {first_accel: acc}
    if gyr is not None:
        fits[first_gyro] = gyr
    for accel_group, gyro_group in pairs[1:]:
        if accel_group not in fits:
            a = values[:, cols(accel_group)]
            fits[accel_group] = fit_accelerometer(np.array([a[s:e].mean(axis=0) for s, e in found]), gravity,
                                                  np.array([mean_sigma(a[s:e]) for s, e in found]))
        if gyro_group and gyro_group not in fits:
            fa = fits[accel_group]
            means = np.array([values[s:e, cols(accel_group)].mean(axis=0) for s, e in found])
            dirs = _accel_true(fa.params, means)
            dirs /= np.linalg.norm(dirs, axis=1)[:, None]
            g = values[:, cols(gyro_group)]
            a, b = max(found, key=lambda r: r[1] - r[0])
            fit = fit_gyroscope(g, dirs, found, g[a:b].mean(axis=0), rate)
            fit.bias_sigma = mean_sigma(g[a:b])
            fits[gyro_group] = fit
    triads = {}
    for name, fit in fits.items():
        residuals = _axis_residuals(fit, values, cols(name), found, gravity)
        triads[name] = TriadCalibration(fit.kind, fit.matrix, fit={
            "method": "table_free",
            "bias": fit.bias.tolist(), "bias_sigma": np.nan_to_num(fit.bias_sigma, nan=0.0).tolist(),
            "gain": fit.gain().tolist(), "parameters": fit.params.tolist(), "sigmas": fit.sigmas.tolist(),
            "poses": fit.poses, "fit_rms": fit.rms,
            # Per axis: accel, true - g u at every pose (u its direction), g; gyro, the gravity direction
            # predicted by the integration minus the measured one (unit vector).
            "rms_residual": np.sqrt(np.mean(residuals ** 2, axis=0)).tolist(),
            "max_abs_residual": np.max(np.abs(residuals), axis=0).tolist(),
            "frame": "the accelerometer's own (Tedaldi 2014): x along its x axis, y in its x-y plane"})
    calibration = Calibration(triads, unit=unit, run=str(reader.bag),
                              procedure={"name": "table_free", "sha256": ""},
                              source={"bag": str(reader.bag)},
                              options={"method": "table_free", "gravity_g": gravity, "threshold_k": float(k),
                                       "static_intervals": len(found)})
    return TableFreeResult(calibration, found, k, rate, fits, reader.salvage)
