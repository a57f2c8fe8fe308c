"""Benchmark: the table-free calibration against the table method on the same simulated unit (36 poses).

Runs `autocal calibrate --table-free --sim --seed N` (the shipped table_free.yaml: 36 random orientations
held 4 s; the table method from the same run's STATIC windows with their references, the table-free one from
the recording alone) and prints every accelerometer triad's bias against the truth: the table-free error in
its sigmas (target: within 3) and against the table method's error (target: at most 3 x).
Usage: bench/imu_noise_table_free.py [--seed 11] [--keep DIR]
"""

import argparse
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--keep", help="keep the run here instead of a temporary directory")
    args = parser.parse_args()
    base = pathlib.Path(args.keep) if args.keep else pathlib.Path(tempfile.mkdtemp(prefix="table-free-bench-"))
    try:
        started = time.perf_counter()
        proc = subprocess.run(["autocal", "calibrate", "--table-free", "--sim", "--seed", str(args.seed),
                               "--out", str(base)], capture_output=True, text=True)
        if proc.returncode != 0:
            print(proc.stdout[-3000:], proc.stderr[-3000:])
            return 1
        lines = proc.stdout.splitlines()
        first = next(i for i, line in enumerate(lines) if line.startswith("accelerometer bias"))
        print("\n".join(lines[first:]))
        print(f"wall time {time.perf_counter() - started:.0f} s (the procedure's 398 s included)")
        return 0
    finally:
        if not args.keep:
            shutil.rmtree(base, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
