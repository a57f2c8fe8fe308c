"""Benchmark of the main command: `autocal calibrate --sim` with the default procedure.

Prints the wall time against the procedure's physical duration (the plan's physical minimum:
averaging windows, waits, settling and motion profiles at the configured limits), start-up
included, and the calibration's quality on the simulated rig: each estimated parameter's
error in reported sigma against the simulator's ground truth, and the largest residuals.

    source tools/env.sh && python bench/autocal_calibrate.py [--procedure F] [--seed N] [--keep]
"""

import argparse
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np
import yaml

from ament_index_python.packages import get_package_prefix, get_package_share_directory
from calib_sequencer.plan import check
from calib_sequencer.procedure import table_limits
from autocal_core import calibration as calibration_file
from calib_solver.report import truth_errors


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--procedure", default=str(pathlib.Path(
        get_package_share_directory("calib_sequencer"), "procedures", "six_position.yaml")))
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--keep", action="store_true", help="keep the run directory")
    args = parser.parse_args()

    rig = yaml.safe_load(pathlib.Path(get_package_share_directory("autocal"), "config", "rig.yaml").read_text())
    limits = table_limits(rig["calib_sequencer"]["ros__parameters"]["table"], rig["rotary_table"]["ros__parameters"])
    plan, issues = check(args.procedure, limits)
    if issues:
        sys.exit(f"invalid procedure: {issues}")
    out = pathlib.Path(tempfile.mkdtemp(prefix="autocal-bench-"))
    command = [str(pathlib.Path(get_package_prefix("autocal"), "lib", "autocal", "autocal")), "calibrate", "--sim",
               "--procedure", args.procedure, "--out", str(out), "--seed", str(args.seed)]
    start = time.monotonic()
    done = subprocess.run(command, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    wall = time.monotonic() - start
    if done.returncode != 0:
        print(done.stdout[-3000:], done.stderr[-3000:])
        sys.exit(f"autocal calibrate exited {done.returncode}")
    run = next(out.iterdir())
    cal = calibration_file.load(run / "calibration.yaml")
    truth = yaml.safe_load((run / "sim_truth.yaml").read_text())

    print(f"procedure {plan.procedure.name}: physical duration {plan.physical_minimum:.1f} s, "
          f"planned {plan.total_time:.1f} s")
    print(f"wall time of autocal calibrate --sim (start-up included): {wall:.1f} s; "
          f"ratio to the physical duration {wall / plan.physical_minimum:.3f} (target <= 1.1)")
    worst = {}
    for name, triad in cal.triads.items():
        errors = truth_errors(triad, truth["triads"][name]["matrix"])
        z = max(abs(e["error"] / e["sigma"]) for e in errors if e["sigma"] > 0)
        worst[name] = z
        res = np.asarray(triad.fit["max_abs_residual"], dtype=float)
        scale, unit = (1e3, "mg") if triad.kind == "accel" else (1.0, "deg/s")
        print(f"{name:8s} {triad.kind:5s} largest |error|/sigma {z:5.2f} over {len(errors)} parameters; "
              f"max |residual| x y z = {' '.join(f'{v * scale:.4f}' for v in res)} {unit}")
    accel = max(np.max(np.asarray(t.fit["max_abs_residual"])) for t in cal.triads.values() if t.kind == "accel")
    gyro = max(np.max(np.asarray(t.fit["max_abs_residual"])) for t in cal.triads.values() if t.kind == "gyro")
    print(f"all parameters within 3 sigma of the truth: {max(worst.values()) <= 3.0} "
          f"(largest {max(worst.values()):.2f} sigma)")
    print(f"largest accelerometer residual {accel * 1e3:.4f} mg (target < 0.6 mg); "
          f"largest gyro residual {gyro:.5f} deg/s (target < 0.01 deg/s)")
    if args.keep:
        print(f"run directory: {run}")
    else:
        shutil.rmtree(out, ignore_errors=True)


if __name__ == "__main__":
    main()
