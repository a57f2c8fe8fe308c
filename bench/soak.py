"""Soak: consecutive short calibrations on the simulated rig with link and controller faults on.

Each run of `autocal calibrate --sim --procedure short.yaml` must end one of two ways:
  - success: exit 0 and the calibration within 3 sigma of the simulator's truth (at most 2 of the
    64 independent parameters beyond 3 sigma, as chance allows: 0.2 expected; none beyond 4.5 sigma;
    the 72 less gyro_hi's x and z axes, which read gyro_lo's channels), or
  - a clear failure: a non-zero exit with a one-line reason (no traceback) and the table at rest
    at the end of the recording (when there is one);
and in both cases no process of the run left behind and every file of the run directory readable
(calibration, observations, the bag through the project's own reader).
Prints one line per run and the counts.

    source tools/env.sh && python bench/soak.py [--runs 20] [--keep] [--first-seed 100]
"""

import argparse
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

import yaml
from ament_index_python.packages import get_package_prefix, get_package_share_directory

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
from autocal_core import calibration as calibration_file  # noqa: E402
from calib_solver import observations  # noqa: E402
from calib_solver.report import shared_axes, truth_z  # noqa: E402
from rostest_support import processes_mentioning, scratch_directory  # noqa: E402

# Faults per frame (sensor link) and per reply (controller): rare, as on a bad cable, but
# enough that every run meets several of each kind.
FAULTS = {
    "fault_flipped_bytes": 0.003, "fault_dropped_frames": 0.003, "fault_truncated_frames": 0.002,
    "fault_garbage_inserts": 0.002, "fault_ff_runs": 0.001,
    "slow_reply_probability": 0.003,
}
CONTROLLER_FAULTS = {"lost_reply_probability": 0.002, "garbled_reply_probability": 0.002}


def _params_file(directory):
    rig = yaml.safe_load(pathlib.Path(get_package_share_directory("autocal"), "config", "rig.yaml").read_text())
    sim = rig["rig_sim"]["ros__parameters"]
    sim.update(FAULTS)
    declared = pathlib.Path(get_package_share_directory("rig_sim"), "config", "rig_sim.yaml").read_text()
    # Controller reply faults where this version of the simulator has them.
    sim.update({k: v for k, v in CONTROLLER_FAULTS.items() if k in declared})
    path = pathlib.Path(directory) / "soak_rig.yaml"
    path.write_text(yaml.safe_dump(rig, sort_keys=False))
    return path, sorted(k for k in CONTROLLER_FAULTS if k not in sim)


def _read_bag(run):
    """Every message of the run's bag through the project's reader: (count, last table state)."""
    from autocal_core import recording
    if not (run / "bag").is_dir():
        return 0, None
    rec = recording.open_recording(run)
    states = list(rec.messages(topics=["/table/state"]))
    return rec.message_count, (states[-1] if states else None)


def _check_files(run):
    """Problems reading the run directory's files (an empty list when all are readable)."""
    problems = []
    if (run / "calibration.yaml").exists():
        try:
            calibration_file.load(run / "calibration.yaml")
        except Exception as exc:  # noqa: BLE001 - any failure to read is what the soak looks for
            problems.append(f"calibration.yaml: {exc}")
    if (run / "observations.csv").exists():
        try:
            observations.read(run / "observations.csv")
        except Exception as exc:  # noqa: BLE001
            problems.append(f"observations.csv: {exc}")
    try:
        _read_bag(run)
    except Exception as exc:  # noqa: BLE001
        problems.append(f"bag: {exc}")
    return problems


def _truth_check(run):
    from autocal_core.layout import load_layout
    cal = calibration_file.load(run / "calibration.yaml")
    truth = yaml.safe_load((run / "sim_truth.yaml").read_text())
    # Each physical estimate once: gyro_hi's x and z axes are gyro_lo's channels (64 of the 72 parameters).
    z = truth_z(cal, truth["triads"], shared_axes(load_layout(truth["layout"])))
    beyond = sum(v > 3.0 for v in z)
    return beyond <= 2 and max(z) <= 4.5, f"{beyond} of {len(z)} parameters beyond 3 sigma, largest {max(z):.2f}"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--keep", action="store_true", help="keep the run directories")
    parser.add_argument("--first-seed", type=int, default=100, help="seed of the first run (then one more each)")
    parser.add_argument("--layout", default="scc4_crc.yaml",
                        help="layout of the simulated unit (default scc4_crc.yaml: frames with a checksum)")
    args = parser.parse_args()
    out = pathlib.Path(tempfile.mkdtemp(prefix="autocal-soak-"))
    params, missing = _params_file(out)
    procedure = pathlib.Path(get_package_share_directory("calib_sequencer"), "procedures", "short.yaml")
    # Flipped bytes inside finite values are caught only by a frame checksum: the layout with one.
    layout = pathlib.Path(get_package_share_directory("autocal_core"), "layouts", args.layout)
    autocal = pathlib.Path(get_package_prefix("autocal"), "lib", "autocal", "autocal")
    print(f"layout {layout.name}; faults: {FAULTS}; controller: "
          f"{'not in this simulator: ' + ', '.join(missing) if missing else CONTROLLER_FAULTS}")
    counts = {"succeeded": 0, "failed cleanly": 0, "defects": 0}
    start = time.monotonic()
    for i in range(args.runs):
        runs = out / f"run{i:02d}"
        t0 = time.monotonic()
        done = subprocess.run([str(autocal), "calibrate", "--sim", "--procedure", str(procedure), "--layout", str(layout),
                               "--params",
                               str(params), "--out", str(runs), "--seed", str(args.first_seed + i)],
                              capture_output=True, text=True, stdin=subprocess.DEVNULL, timeout=900)
        wall = time.monotonic() - t0
        try:
            scratch = scratch_directory(done.stdout + done.stderr)
        except StopIteration:  # the command ended before it printed its scratch directory
            scratch = None
        orphans = processes_mentioning(scratch) if scratch else []
        run = next(iter(sorted(runs.iterdir())), None) if runs.exists() else None
        problems = _check_files(run) if run else []
        if orphans:
            problems.append(f"processes left: {orphans}")
        if done.returncode == 0:
            ok, detail = _truth_check(run)
            if not ok:
                problems.append(f"truth: {detail}")
        else:
            reason = done.stderr.strip().splitlines()
            detail = reason[-1] if reason else "(no reason printed)"
            if not reason or "Traceback" in done.stderr:
                problems.append("no clear reason")
            if run is not None:
                _, last = _read_bag(run)
                if last is not None and (abs(last.inner_velocity) > 1e-3 or abs(last.outer_velocity) > 1e-3):
                    problems.append(f"the table still moved at the end ({last.inner_velocity:.3f}, "
                                    f"{last.outer_velocity:.3f} deg/s)")
        kind = "defects" if problems else ("succeeded" if done.returncode == 0 else "failed cleanly")
        counts[kind] += 1
        print(f"run {i + 1:2d}: exit {done.returncode}, {wall:5.1f} s, {kind}: {detail}"
              + (f"; PROBLEMS: {'; '.join(problems)}" if problems else ""), flush=True)
    print(f"{args.runs} runs in {time.monotonic() - start:.0f} s: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    if args.keep:
        print(f"run directories: {out}")
    else:
        shutil.rmtree(out, ignore_errors=True)
    sys.exit(1 if counts["defects"] else 0)


if __name__ == "__main__":
    main()
