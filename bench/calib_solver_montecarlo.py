"""Benchmark: estimator efficiency against the Cramer-Rao bounds and 2-sigma coverage (docs/estimation.md).

Monte Carlo of six-position calibrations with white noise: an accelerometer (six poses, 1 g)
and a gyro (twelve paired turns at 10 deg/s). Efficiency = CRB^2 / MSE per parameter class
(bias, scale, misalignment), the CRB of each derived parameter by the Jacobian of the
linear model's bound at the truth. Coverage = share of runs with the truth within +-2 reported
sigma. Two noise cases: sem given exactly (white noise on each average) and sem estimated by
`average_window` from the raw samples of each window (250 white samples), and the same with
correlated samples (AR(1), phi = 0.65: sigma/sqrt(N) under-states the spread 2.2x, as
docs/sensor-unit.md says after the board's 5 Hz filter and decimation).
Usage: bench/calib_solver_montecarlo.py [--runs 1000] [--seed 1]
"""

import argparse
import sys
import time

import numpy as np
from scipy import signal

from calib_solver import synthetic
from calib_solver.estimator import solve_triad
from calib_solver.observations import average_window

PHI = 0.65


def derived(beta):
    """bias, scale, misalignment (off-diagonal) from the sensor-model rows [S | b]."""
    s, b = beta[:, :3], beta[:, 3]
    scale = np.linalg.norm(s, axis=1)
    mis = np.arcsin(s / scale[:, None])[~np.eye(3, dtype=bool)]
    return np.concatenate([b, scale, mis])


def crb(sensor, refs, sigma):
    """Cramer-Rao bound (1-sigma) of bias, scale and misalignment for white noise sigma per average."""
    x = np.column_stack([refs, np.ones(len(refs))])
    cov_row = sigma ** 2 * np.linalg.inv(x.T @ x)
    beta = np.column_stack([sensor.s, sensor.bias])
    cov = np.kron(np.eye(3), cov_row)
    theta = beta.ravel()
    jac = np.empty((12, 12))
    for k in range(12):
        h = 1e-7
        tp, tm = theta.copy(), theta.copy()
        tp[k] += h
        tm[k] -= h
        jac[:, k] = (derived(tp.reshape(3, 4)) - derived(tm.reshape(3, 4))) / (2 * h)
    return np.sqrt(np.diag(jac @ cov @ jac.T))


def estimate(triad):
    fit = triad.fit
    off = ~np.eye(3, dtype=bool)
    value = np.concatenate([fit["bias"], fit["scale"], np.asarray(fit["misalignment"])[off]])
    sigma = np.concatenate([fit["bias_sigma"], fit["scale_sigma"], np.asarray(fit["misalignment_sigma"])[off]])
    return value, sigma


def with_estimated_sem(observations, sensor_sigma, rng, samples=250, phi=0.0):
    """Noise-free averages become windows of `samples` samples (white, or AR(1) with coefficient
    phi, like filtered and decimated frames) whose average has noise sensor_sigma; each
    observation then carries average_window's mean and sem. Returns the naive sem ratio too."""
    k = np.arange(1, samples)
    inflation = 1 + 2 * np.sum((1 - k / samples) * phi ** k)          # var(mean) = s^2 inflation / N
    scale = sensor_sigma * np.sqrt(samples / inflation)
    naive = []
    for o in observations:
        e = rng.normal(size=(samples, 3))
        e[1:] *= np.sqrt(1 - phi ** 2)             # stationary from the first sample
        x = signal.lfilter([1.0], [1.0, -phi], e, axis=0)
        window = average_window(o.raw + scale * x)
        o.raw, o.sem = window.mean, window.sem
        naive.append(window.std / np.sqrt(samples))
    return observations, np.array(naive)


def run(kind, runs, rng, sem_mode):
    sigma = 2e-4 if kind == "accel" else 3e-3          # per average: g, deg/s
    errors, sigmas, bounds, naive_sigmas = [], [], None, []
    for _ in range(runs):
        sensor = synthetic.Sensor.random(rng, scale_error=0.01, misalignment=0.005,
                                         bias=0.02 if kind == "accel" else 0.3)
        given = sigma if sem_mode == "given" else 0.0
        if kind == "accel":
            obs = synthetic.accel_observations(sensor, rng, given)
        else:
            obs = synthetic.gyro_observations(sensor, rng, given, rates=(10.0,))
        if sem_mode != "given":
            obs, naive = with_estimated_sem(obs, sigma, rng, phi=PHI if sem_mode == "correlated" else 0.0)
            naive_sigmas.append(float(np.mean(naive)))
        truth = derived(np.column_stack([sensor.s, sensor.bias]))
        value, reported = estimate(solve_triad("t", obs))
        errors.append(value - truth)
        sigmas.append(reported)
        refs = np.array([o.reference for o in obs])
        bound = crb(sensor, refs, sigma)
        bounds = bound[None] if bounds is None else np.vstack([bounds, bound])
    errors, sigmas = np.array(errors), np.array(sigmas)
    groups = {"bias": slice(0, 3), "scale": slice(3, 6), "misalignment": slice(6, 12)}
    out = {}
    for name, cut in groups.items():
        mse = np.mean(errors[:, cut] ** 2)
        bound = np.mean(bounds[:, cut] ** 2)
        coverage = np.mean(np.abs(errors[:, cut]) <= 2 * sigmas[:, cut])
        out[name] = (bound / mse, coverage, np.sqrt(mse), np.sqrt(bound))
    naive_ratio = float(np.mean(naive_sigmas)) / sigma if naive_sigmas else None
    return out, naive_ratio


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    ok = True
    start = time.perf_counter()
    print(f"{args.runs} six-position calibrations per case, white noise; efficiency = CRB^2/MSE (target >= 0.9), "
          f"coverage of +-2 sigma (target 93-97 % with sem given, >= 93 % with sem estimated; correlated frames: coverage >= 90 %)")
    print(f"{'triad':6} {'sem':9} {'parameter':13} {'efficiency':>10} {'coverage':>9} {'RMS error':>11} {'CRB':>11}")
    for kind in ("accel", "gyro"):
        for sem_mode in ("given", "estimated", "correlated"):
            results, naive_ratio = run(kind, args.runs, rng, sem_mode)
            for name, (eff, cov, rms, bound) in results.items():
                # The targets are for white noise (given and estimated sem). With correlated
                # frames the sem of a 250-frame window is itself uncertain (about 50 effective
                # samples) and the weights with it: informational, only a floor on coverage.
                if sem_mode == "correlated":
                    good = cov >= 0.90
                else:
                    good = eff >= 0.9 and (0.93 <= cov <= 0.97 if sem_mode == "given" else cov >= 0.93)
                ok &= good
                print(f"{kind:6} {sem_mode:9} {name:13} {eff:10.3f} {100 * cov:8.1f}% {rms:11.3e} {bound:11.3e}"
                      f"{'' if good else '  <- outside target'}")
            if sem_mode == "correlated":
                print(f"{kind:6} {sem_mode:9} naive sigma/sqrt(N) would report {naive_ratio:.2f} x the true "
                      f"spread of an average (AR(1), phi {PHI})")
    print(f"all targets met: {ok} ({time.perf_counter() - start:.1f} s)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
