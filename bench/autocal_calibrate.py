"""Benchmark of the main command: `autocal calibrate --sim` with the default procedure.

Prints the wall time against the procedure's physical duration (the plan's physical minimum:
averaging windows, waits, settling and motion profiles at the configured limits), start-up
included, where the rest goes (start-up to the first step, the steps beyond their plan, the
end of the steps to the command's exit, from the recorded step events and the node logs) and
the machine's load, and the calibration's quality on the simulated rig: each estimated
parameter's error in reported sigma against the simulator's ground truth, and the largest residuals.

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
    load_before = pathlib.Path("/proc/loadavg").read_text().split()[:3]
    start, started = time.monotonic(), time.time()
    done = subprocess.run(command, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    wall = time.monotonic() - start
    ended = time.time()
    load_after = pathlib.Path("/proc/loadavg").read_text().split()[:3]
    if done.returncode != 0:
        print(done.stdout[-3000:], done.stderr[-3000:])
        sys.exit(f"autocal calibrate exited {done.returncode}")
    run = next(out.iterdir())
    cal = calibration_file.load(run / "calibration.yaml")
    truth = yaml.safe_load((run / "sim_truth.yaml").read_text())

    print(f"procedure {plan.procedure.name}: physical duration {plan.physical_minimum:.1f} s, "
          f"planned {plan.total_time:.1f} s")
    print(f"wall time of autocal calibrate --sim (start-up included): {wall:.1f} s; "
          f"ratio to the physical duration {wall / plan.physical_minimum:.3f} (target <= 1.02)")
    print(f"machine load (1, 5, 15 min) before {' '.join(load_before)}, after {' '.join(load_after)}")
    phases(run, plan, started, ended)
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


def _log_time(path, text):
    """The time (s since the epoch) of the first line of a node log containing text; None without one."""
    for line in path.read_text(errors="replace").splitlines() if path.exists() else []:
        if text in line and line.startswith("[") and "] [" in line:
            return float(line.split("] [", 2)[1].split("]")[0])
    return None


def phases(run, plan, started, ended):
    """Where the wall time beyond the plan goes, from the bag's step events and the node logs."""
    from calib_sequencer import replay
    recorded = replay.read_run(run)
    starts = {i: t / 1e9 for t, (event, i, *_) in zip(recorded.event_times, recorded.events) if event == 0}
    ends = {i: t / 1e9 for t, (event, i, *_) in zip(recorded.event_times, recorded.events) if event == 1}
    first, last = min(starts.values()), max(ends.values())
    print(f"phases: start-up to the first step {first - started:.2f} s; steps {last - first:.2f} s "
          f"({last - first - plan.physical_minimum:+.2f} s beyond the plan); last step to the command's exit "
          f"{ended - last:.2f} s")
    excess = sorted(((ends[p.step.index] - starts[p.step.index] - p.duration, p.step.index, p.step.command)
                     for p in plan.steps if p.step.index in ends), reverse=True)
    print("steps beyond their plan: " + ", ".join(f"{i} {c} {e:+.2f} s" for e, i, c in excess))
    logs = run / "logs"
    marks = [("simulator's ports", _log_time(logs / "rig_sim.log", "table (ESP301) at")),
             ("sensor port open", _log_time(logs / "imu_bridge.log", " open at ")),
             ("table connected", _log_time(logs / "rotary_table.log", "connected: ")),
             ("sequencer ready", _log_time(logs / "calib_sequencer.log", "ready: action")),
             ("goal accepted", _log_time(logs / "calib_sequencer.log", "goal accepted")),
             ("run prepared", _log_time(logs / "calib_sequencer.log", " steps, planned ")),
             ("first step", first),
             ("solve sent", _log_time(logs / "calib_sequencer.log", "solve sent")),
             ("solved", _log_time(logs / "calib_solver.log", "solved ")),
             ("steps done", _log_time(logs / "calib_sequencer.log", "steps done"))]
    print("from the node logs, s after the command's start: "
          + ", ".join(f"{name} {t - started:.2f}" for name, t in marks if t is not None))
    log = logs / "calib_sequencer.log"
    missing = [line for line in log.read_text(errors="replace").splitlines() if "not recorded" in line] \
        if log.exists() else []
    print(f"nodes whose parameters the run did not record: {len(missing)}" + "".join(f"\n  {m}" for m in missing))


if __name__ == "__main__":
    main()
