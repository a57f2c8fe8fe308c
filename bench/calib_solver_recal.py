"""Benchmark: offline recalibration of a one-hour recording (50 Hz raw frames, scc4 layout) in seconds.

Writes the run with the sequencer's recorder (not timed), solves it once as the run would
(observations.csv -> calibration.yaml), then times `recalibrate` (read the MCAP, re-average
every window, solve, write calibration, constants and report) and checks it reproduces the
online calibration exactly. Usage: bench/calib_solver_recal.py [--minutes 60] [--keep DIR]
"""

import argparse
import pathlib
import shutil
import sys
import tempfile
import time

import numpy as np

from calib_solver import outputs, recalibrate

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import synthetic_run  # noqa: E402  (the tests' synthetic run writer)

LAYOUT = ROOT / "src" / "imu_bridge" / "config" / "layouts" / "scc4.yaml"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--keep", help="keep the run here instead of a temporary directory")
    args = parser.parse_args()
    base = pathlib.Path(args.keep) if args.keep else pathlib.Path(tempfile.mkdtemp(prefix="recal-bench-"))
    try:
        # One six-position block (50 s statics, whole 36 s turns, 10 s moves) lasts 912 s.
        block = 6 * (50 + 10) + 12 * (36 + 10)
        repeat = max(1, int(round(args.minutes * 60 / block)))
        plan = synthetic_run.six_position_plan(static_s=50, rotate_s=36, gap_s=10, repeat=repeat)
        run = base / "run"
        shutil.rmtree(run, ignore_errors=True)
        t = time.perf_counter()
        synthetic_run.write_run(run, LAYOUT, plan, seed=1)
        written = time.perf_counter() - t
        recording = recalibrate.read_recording(run)
        frames = len(recording.counters)
        from calib_solver import observations
        observations.write(run / "observations.csv", recalibrate.window_observations(recording))
        online = outputs.solve_file(run / "observations.csv")
        t = time.perf_counter()
        result = recalibrate.recalibrate(run, run / "recalibrated")
        seconds = time.perf_counter() - t
        t = time.perf_counter()
        recalibrate.read_recording(run)
        read_s = time.perf_counter() - t
        exact = all(np.array_equal(result.calibration.triads[n].matrix, tr.matrix)
                    for n, tr in online.calibration.triads.items())
        size = (run / "bag" / "bag_0.mcap").stat().st_size / 2**20
        print(f"recording: {frames} frames ({frames / 50 / 3600:.2f} h at 50 Hz), {len(plan)} windows, "
              f"{len(online.calibration.triads)} triads, bag {size:.0f} MiB (written in {written:.1f} s)")
        print(f"offline recalibration: {seconds:.2f} s (of which reading the MCAP {read_s:.2f} s); "
              f"reproduces the online calibration exactly: {exact}")
        print(f"target: < 10 s -> {'met' if seconds < 10 and exact else 'NOT met'}")
        return 0 if seconds < 10 and exact else 1
    finally:
        if not args.keep:
            shutil.rmtree(base, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
