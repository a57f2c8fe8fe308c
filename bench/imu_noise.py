"""Benchmark: `autocal noise` on a simulated 3 h, 200 Hz recording: wall time, peak memory, every axis' terms against the truth.

Writes the recording with the simulator's fast offline mode (calib_sequencer.offline_recording, error model
rig_sim/config/error_model_noise.yaml, timed on its own), then runs `autocal noise RUN` as a child process:
its wall time and peak RSS (getrusage of the child), and the fitted white noise, bias instability and random
walk of all 16 axes against the truth file (targets: within 10 %, 25 %, 10 %; under 30 s and 1 GiB).
Usage: bench/imu_noise.py [--hours 3] [--keep DIR] [--seed N]
"""

import argparse
import pathlib
import resource
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np
import yaml

from calib_sequencer.offline_recording import write_recording

G = 9.80665
TERMS = ("white_noise", "bias_instability", "random_walk")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=3.0)
    parser.add_argument("--keep", help="write (or reuse) the recording here instead of a temporary directory")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    base = pathlib.Path(args.keep) if args.keep else pathlib.Path(tempfile.mkdtemp(prefix="noise-bench-"))
    run = base / "run"
    try:
        if not (run / "sim_truth.yaml").is_file():
            shutil.rmtree(run, ignore_errors=True)
            t = time.perf_counter()
            write_recording(run, args.hours * 3600.0, seed=args.seed)
            took = time.perf_counter() - t
            print(f"recording: {args.hours:g} h of 200 Hz frames written in {took:.1f} s "
                  f"({args.hours * 3600 / took:.0f} x real time), {(run / 'bag' / 'bag_0.mcap').stat().st_size / 2**20:.0f} MiB")
        t = time.perf_counter()
        proc = subprocess.run(["autocal", "noise", str(run), "--out", str(base / "noise")], capture_output=True, text=True)
        wall = time.perf_counter() - t
        usage = resource.getrusage(resource.RUSAGE_CHILDREN)
        peak_mib, cpu = usage.ru_maxrss / 1024.0, usage.ru_utime + usage.ru_stime
        if proc.returncode != 0:
            print(proc.stdout, proc.stderr)
            return 1
        load = open("/proc/loadavg").read().split()[0]
        print(f"autocal noise: {wall:.1f} s wall ({cpu:.1f} s CPU, load average {load}), peak RSS {peak_mib:.0f} MiB "
              f"(targets < 30 s, < 1024 MiB)")
        noise = yaml.safe_load((base / "noise" / "noise.yaml").read_text())
        truth = yaml.safe_load((run / "sim_truth.yaml").read_text())["noise"]
        worst = {k: (0.0, "") for k in TERMS}
        zmax = {k: 0.0 for k in TERMS}
        seen = set()
        for group in noise["streams"]["/imu/raw_frame"]["groups"].values():
            for entry in group.values():
                field = entry["field"]
                if field in seen:
                    continue
                seen.add(field)
                factor = G if entry["kind"] == "accel" else np.pi / 180.0
                for k in TERMS:
                    true = truth[field][k] * factor
                    got, sigma = entry[k]["si"]["value"], entry[k]["si"]["sigma"]
                    rel = abs(got / true - 1.0)
                    if rel > worst[k][0]:
                        worst[k] = (rel, field)
                    zmax[k] = max(zmax[k], abs(got - true) / sigma)
        limits = {"white_noise": 0.10, "bias_instability": 0.25, "random_walk": 0.10}
        for k in TERMS:
            rel, field = worst[k]
            ok = "ok" if rel <= limits[k] else "MISSED"
            print(f"{k}: largest error over {len(seen)} axes {100 * rel:.1f} % ({field}), target {100 * limits[k]:.0f} % "
                  f"[{ok}]; largest |error| / sigma {zmax[k]:.2f}")
        return 0
    finally:
        if not args.keep:
            shutil.rmtree(base, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
