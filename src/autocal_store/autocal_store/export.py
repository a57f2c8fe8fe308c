"""A stored calibration in other tools' formats: autocal's own file, imucal's JSON, a Kalibr-style IMU YAML, calConsts.

Each export returns {file name: text}; the command prints it or writes it.
- `autocal`: the calibration file (docs/contracts.md "Calibration file") as it was stored.
- `imucal-json`: imucal's `FerrarisCalibrationInfo` JSON (read by `imucal.management.load_calibration_info`)
  for one IMU of the layout (an accelerometer and a gyro triad): raw = K R true + b with K the
  diagonal scale, R the unit sensing directions, true acceleration in m/s^2 from raw in g, gyro in
  deg/s, K_ga the g-sensitivity in (deg/s) per (m/s^2).
- `kalibr`: per IMU, a Kalibr-style IMU YAML (rostopic, update_rate, noise densities and random
  walks in SI units) with the scale-misalignment intrinsics: raw_SI = M true_SI (+ A a) + b.
- `calconsts`: calConsts.h and calConsts.c, exactly as the solver writes them.
"""

from __future__ import annotations

import json
import math

import numpy as np
import yaml

from autocal_core import calibration as calibration_file

from .formats import FORMATS
from .store import StoreError
G0 = 9.80665
DEG = math.pi / 180.0
# Noise figures when the store holds no noise characterisation of the unit: the bridge's covariance
# defaults (src/imu_bridge/config/imu_bridge.yaml), RMS per frame at the frame rate.
DEFAULT_NOISE = {"accel_g": 0.003, "gyro_deg_s": 0.06}


def calibration_of(record):
    """The stored calibration of a record as the value object."""
    document = (record.document or {}).get("calibration")
    if not document:
        raise StoreError(f"unit {record.unit}: run {record.run} holds no calibration ({record.status})")
    return calibration_file.loads(yaml.safe_dump(document, sort_keys=False), source=f"store: unit {record.unit}, run {record.run}")


def imus(record, cal):
    """{imu: (accel triad, gyro triad or None)}: the layout's IMUs as run.yaml recorded them, else each
    accelerometer triad with the first gyro triad."""
    stored = (record.document or {}).get("imus") or {}
    found = {name: (v.get("accel"), v.get("gyro")) for name, v in stored.items()
             if v.get("accel") in cal.triads and (v.get("gyro") is None or v.get("gyro") in cal.triads)}
    if found:
        return found
    accels = [n for n, t in cal.triads.items() if t.kind == "accel"]
    gyros = [n for n, t in cal.triads.items() if t.kind == "gyro"]
    return {f"imu{i + 1}": (a, gyros[0] if gyros else None) for i, a in enumerate(accels)}


def _pick_imu(record, cal, imu):
    pairs = imus(record, cal)
    if not pairs:
        raise StoreError(f"unit {record.unit}: run {record.run}: no accelerometer triad to export")
    if imu is None:
        return next(iter(pairs.items()))
    if imu not in pairs:
        raise StoreError(f"--imu {imu}: not an IMU of unit {record.unit} (allowed: {', '.join(pairs)})")
    return imu, pairs[imu]


def sensor_model(triad):
    """(S, b) of raw = S true + b from a triad's correction true = M [raw; 1]."""
    s = np.linalg.inv(triad.matrix[:, :3])
    return s, -s @ triad.matrix[:, 3]


def _scale_rotation(s):
    """S = K R with K diagonal (each axis' sensitivity) and R's rows unit vectors (its sensing direction)."""
    k = np.linalg.norm(s, axis=1)
    return np.diag(k), s / k[:, None]


def imucal_json(record, cal, imu=None):
    name, (accel, gyro) = _pick_imu(record, cal, imu)
    if gyro is None:
        raise StoreError(f"unit {record.unit}: IMU {name} has no gyro triad: imucal's Ferraris calibration needs one")
    s_a, b_a = sensor_model(cal.triads[accel])
    k_a, r_a = _scale_rotation(s_a / G0)
    gt = cal.triads[gyro]
    s_g, b_g = sensor_model(gt)
    k_g, r_g = _scale_rotation(s_g)
    g_sens = gt.g_sensitivity if gt.g_sensitivity is not None else np.zeros((3, 3))
    k_ga = -s_g @ g_sens / G0
    data = {
        "acc_unit": "m/s^2", "gyr_unit": "deg/s", "from_acc_unit": "g", "from_gyr_unit": "deg/s",
        "comment": (f"autocal store: unit {record.unit}, run {record.run}, {record.time}, IMU {name} "
                    f"(accel {accel}, gyro {gyro}); the temperature term is not part of this format"),
        "K_a": k_a.tolist(), "R_a": r_a.tolist(), "b_a": b_a.tolist(),
        "K_g": k_g.tolist(), "R_g": r_g.tolist(), "K_ga": k_ga.tolist(), "b_g": b_g.tolist(),
        "cal_type": "Ferraris", "_format_version": "2.0.0",
    }
    return {f"{record.unit}_{name}_imucal.json": json.dumps(data, indent=4) + "\n"}


def _noise(noise_record, triad, kind, rate_hz):
    """(noise density, random walk) in SI per sqrt(Hz) for a triad: from a stored noise record, else the
    bridge's RMS default over the frame bandwidth (random walk unknown: None)."""
    factor = G0 if kind == "accel" else DEG
    if noise_record is not None:
        for t in noise_record.triads:
            if t.name == triad:
                density = t.parameters.get("noise_density")
                walk = t.parameters.get("random_walk")
                pick = (lambda v: None if v is None else float(np.max(np.atleast_1d(v))) * factor)
                return pick(density), pick(walk)
    rms = DEFAULT_NOISE["accel_g" if kind == "accel" else "gyro_deg_s"]
    return rms / math.sqrt(rate_hz / 2.0) * factor, None


def kalibr_yaml(record, cal, noise_record=None):
    rate = float((record.document or {}).get("rate_hz") or 50.0)
    out = {}
    for name, (accel, gyro) in imus(record, cal).items():
        s_a, b_a = sensor_model(cal.triads[accel])
        a_density, a_walk = _noise(noise_record, accel, "accel", rate)
        entry = {"rostopic": f"/imu/{name}/data_raw", "update_rate": rate,
                 "accelerometer_noise_density": a_density, "accelerometer_random_walk": a_walk}
        intr = {"accelerometers": {"triad": accel, "M": s_a.tolist(), "b": (b_a * G0).tolist()}}
        if gyro is not None:
            gt = cal.triads[gyro]
            s_g, b_g = sensor_model(gt)
            g_density, g_walk = _noise(noise_record, gyro, "gyro", rate)
            entry.update({"gyroscope_noise_density": g_density, "gyroscope_random_walk": g_walk})
            g_sens = gt.g_sensitivity if gt.g_sensitivity is not None else np.zeros((3, 3))
            intr["gyroscopes"] = {"triad": gyro, "M": s_g.tolist(), "A": (-s_g @ g_sens * DEG / G0).tolist(),
                                  "b": (b_g * DEG).tolist()}
        entry.update({"model": "scale-misalignment", **intr, "T_i_b": np.eye(4).tolist(), "time_offset": 0.0})
        out[name] = entry
    source = "a stored noise characterisation" if noise_record is not None else \
        "the bridge's default RMS noise (no noise characterisation stored; random walks unknown)"
    head = (f"# Kalibr-style IMU description from the autocal store: unit {record.unit}, calibration run "
            f"{record.run} ({record.time}).\n# SI units: raw = M true + A a + b (m/s^2, rad/s); noise from "
            f"{source}.\n")
    return {f"{record.unit}_imu.yaml": head + yaml.safe_dump(out, sort_keys=False, default_flow_style=None)}


def export(record, fmt, imu=None, noise_record=None) -> dict:
    """{file name: text} of a calibration record in a format of FORMATS."""
    if fmt not in FORMATS:
        raise StoreError(f"--format {fmt}: allowed {', '.join(FORMATS)}")
    cal = calibration_of(record)
    if fmt == "autocal":
        return {"calibration.yaml": calibration_file.dumps(cal)}
    if fmt == "imucal-json":
        return imucal_json(record, cal, imu)
    if fmt == "kalibr":
        return kalibr_yaml(record, cal, noise_record)
    from calib_solver import calconsts
    return {calconsts.HEADER_NAME: calconsts.header_text(cal), calconsts.SOURCE_NAME: calconsts.source_text(cal)}
