"""Benchmark: our least squares against imucal's Ferraris method on the same simulated data.

Each run simulates one Ferraris session of a 6-DOF sensor with white noise: six static poses
(raw samples at 100 Hz) and three turns of 360 deg. imucal (PyPI) computes K_a, R_a, b_a from
them; we solve the same windows (six accel observations). The accelerometer bias of Ferraris
uses the two poses of each axis, ours all six (docs/estimation.md: sigma/sqrt(2) vs sigma/sqrt(6)):
printed is the ratio of RMS bias errors, and the same for the scale/misalignment block, which
should agree. Usage: bench/calib_solver_vs_imucal.py [--runs 300] [--seed 2]
"""

import argparse
import sys
import time

import numpy as np
from imucal import FerrarisCalibration, FerrarisSignalRegions

from calib_solver import synthetic
from autocal_core import kinematics
from calib_solver.estimator import solve_triad
from calib_solver.sections import observations_from_sections

RATE = 100.0
POSES = {"x_p": (90, 90), "x_a": (-90, 90), "y_p": (0, 90), "y_a": (0, -90), "z_p": (0, 0), "z_a": (0, 180)}
TURN_AXIS = {"x_rot": 0, "y_rot": 1, "z_rot": 2}


def session(rng, accel, gyro, static_s=3.0, turn_s=6.0, acc_noise=3e-3, gyr_noise=0.06):
    """Raw sample regions of one session: (acc, gyr) per section name."""
    regions = {}
    n = int(static_s * RATE)
    for name, pose in POSES.items():
        f = kinematics.specific_force(*pose)
        acc = accel.read(f) + acc_noise * rng.normal(size=(n, 3))
        gyr = gyro.read(np.zeros(3)) + gyr_noise * rng.normal(size=(n, 3))
        regions[name] = (acc, gyr)
    m = int(turn_s * RATE)
    up = {"x_rot": "x_p", "y_rot": "y_p", "z_rot": "z_p"}
    for name, k in TURN_AXIS.items():
        rate = np.zeros(3)
        rate[k] = 360.0 / turn_s
        f = kinematics.specific_force(*POSES[up[name]])
        acc = accel.read(f) + acc_noise * rng.normal(size=(m, 3))
        gyr = gyro.read(rate) + gyr_noise * rng.normal(size=(m, 3))
        regions[name] = (acc, gyr)
    return regions


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=300)
    parser.add_argument("--seed", type=int, default=2)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    ours_b, theirs_b, ours_m, theirs_m = [], [], [], []
    start = time.perf_counter()
    for _ in range(args.runs):
        accel = synthetic.Sensor.random(rng, scale_error=0.02, misalignment=0.01, bias=0.05)
        gyro = synthetic.Sensor.random(rng, scale_error=0.02, misalignment=0.01, bias=0.5)
        regions = session(rng, accel, gyro)
        statics = {k: regions[k] for k in POSES}
        turns = {k: regions[k] for k in TURN_AXIS}
        obs = observations_from_sections(statics, turns, RATE)
        acc = solve_triad("acc", [o for o in obs if o.triad == "acc"])
        fields = {f"acc_{k}": v[0] for k, v in regions.items()} | {f"gyr_{k}": v[1] for k, v in regions.items()}
        info = FerrarisCalibration(grav=1.0, expected_angle=360.0).compute(
            FerrarisSignalRegions(**fields), RATE, from_acc_unit="a.u.", from_gyr_unit="a.u.")
        truth_c = np.linalg.inv(accel.s)
        ours_b.append(np.asarray(acc.fit["bias"]) - accel.bias)
        theirs_b.append(info.b_a - accel.bias)
        ours_m.append(acc.matrix[:, :3] - truth_c)
        theirs_m.append(np.linalg.inv(info.R_a) @ np.linalg.inv(info.K_a) - truth_c)
    rms = lambda e: float(np.sqrt(np.mean(np.square(e))))
    bias_ratio = rms(ours_b) / rms(theirs_b)
    block_ratio = rms(ours_m) / rms(theirs_m)
    print(f"{args.runs} simulated Ferraris sessions (3 s static poses, 100 Hz, 3 mg white noise), "
          f"{time.perf_counter() - start:.1f} s")
    print(f"accelerometer bias RMS error: ours {rms(ours_b):.3e} g, imucal Ferraris {rms(theirs_b):.3e} g, "
          f"ratio {bias_ratio:.3f} (expected 1/sqrt(3) = {1 / np.sqrt(3):.3f})")
    print(f"scale/misalignment block RMS error: ours {rms(ours_m):.3e}, imucal {rms(theirs_m):.3e}, "
          f"ratio {block_ratio:.3f} (expected 1)")
    ok = bias_ratio < 1.0
    print(f"our bias error is smaller: {ok}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
