"""Benchmark: are the table-free calibration's accelerometer bias sigmas honest? z-scores over offline tumbles.

For each seed, the simulator's fast offline mode writes a hand-tumbled recording (a 20 s rest, then POSES
random orientations held 4 s), the table-free calibration fits it, and every accelerometer triad's bias is
compared with the truth in its own sigmas. Honest sigmas give an rms z-score near 1 and about 0.27 % beyond
3. Usage: bench/imu_noise_table_free_sigmas.py [--seeds 1 9] [--poses 12]
"""

import argparse
import pathlib
import sys
import tempfile

import numpy as np
import yaml

# bench/ is sys.path[0] when this runs as a script, and bench/imu_noise.py would shadow the package.
sys.path[:] = [p for p in sys.path if pathlib.Path(p or ".").resolve() != pathlib.Path(__file__).resolve().parent]
from calib_sequencer.offline_recording import write_tumbled  # noqa: E402
from imu_noise.table_free_run import table_free_calibration  # noqa: E402


def _raw_bias(matrix):
    m = np.asarray(matrix, dtype=float)
    return -np.linalg.solve(m[:, :3], m[:, 3])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs=2, default=(1, 9), metavar=("FIRST", "END"))
    parser.add_argument("--poses", type=int, default=12)
    args = parser.parse_args()
    zs = []
    with tempfile.TemporaryDirectory(prefix="table-free-sigmas-") as base:
        for seed in range(*args.seeds):
            run = write_tumbled(pathlib.Path(base) / f"seed{seed}", poses=args.poses, seed=seed, rest_s=20.0)
            result = table_free_calibration(run)
            truth = yaml.safe_load((run / "sim_truth.yaml").read_text())["triads"]
            for name, fit in result.fits.items():
                if fit.kind == "accel":
                    z = (fit.bias - _raw_bias(truth[name]["matrix"])) / fit.bias_sigma
                    zs.extend(z.tolist())
                    print(f"seed {seed} {name}: z {np.round(z, 2).tolist()}", flush=True)
    zs = np.array(zs)
    print(f"{len(zs)} biases: rms z-score {np.sqrt(np.mean(zs ** 2)):.3f} (honest: ~1), "
          f"{np.mean(np.abs(zs) > 3) * 100:.1f} % beyond 3 (honest: 0.3 %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
