"""Calibration without a table (Tedaldi et al. 2014, as imu_tk): accelerometer from |a| = g over static poses, then the gyro by integrating between them.

Accelerometer: true = T K (raw - b), T = [[1, -a_yz, a_zy], [0, 1, -a_zx], [0, 0, 1]] (its frame is the
accelerometer's own, x along its x-axis), K = diag(s), 9 parameters from the static intervals' means by
scipy.optimize.least_squares on |true| - g. Gyro: bias b_g from the longest rest, then true = G (raw - b_g)
with G a full 3x3 (scale, misalignment and the turn into the accelerometer's frame: a triad whose modules
are mounted turned, as scc4's acc3 against gyro_hi, is found by starting from the best of the 24 axis
permutations), fitted so that integrating the corrected rate from the middle of one static interval to
the middle of the next turns the measured gravity direction into the next one. The outputs are in the
accelerometer's own frame (a rotation against the unit's axes is not observable without references). Sigmas from the Jacobian (J^T J)^-1 times the
residual variance. Earth rate is not modelled (a 15 deg/h error of the rest's bias). See docs/noise.md.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import least_squares

MIN_POSES = 9


class TableFreeError(ValueError):
    """Too few or degenerate static poses for a table-free calibration."""


@dataclasses.dataclass
class TriadFit:
    kind: str
    params: np.ndarray          # accel: a_yz, a_zy, a_zx, s_x, s_y, s_z, b_x, b_y, b_z; gyro: G row by row
    sigmas: np.ndarray
    rms: float                  # residual RMS (accel: g; gyro: unit-vector difference)
    residuals: np.ndarray
    bias: np.ndarray            # raw bias (raw reading at zero input)
    bias_sigma: np.ndarray
    poses: int

    @property
    def matrix(self):
        """The 3x4 correction true = M [raw; 1]."""
        a = self.gain()
        return np.hstack([a, (-a @ self.bias)[:, None]])

    def gain(self):
        p = self.params
        if self.kind == "accel":
            t = np.array([[1.0, -p[0], p[1]], [0.0, 1.0, -p[2]], [0.0, 0.0, 1.0]])
            return t @ np.diag(p[3:6])
        return _gyro_gain(p)


def _accel_true(p, raw):
    t = np.array([[1.0, -p[0], p[1]], [0.0, 1.0, -p[2]], [0.0, 0.0, 1.0]])
    return (raw - p[6:9]) @ (t @ np.diag(p[3:6])).T


def mean_sigma(samples):
    """Per axis: the standard error of the mean of correlated samples (n, 3), as the table method's windows
    take it (calib_solver.observations.average_window: the firmware's filter correlates neighbouring frames,
    so std / sqrt(n) would understate it)."""
    from calib_solver.observations import average_window

    return average_window(samples).sem


def _covariance(result, floor_s2=0.0):
    """inv(J'J) times the residuals' variance, or the one the poses' own noise gives when that is larger
    (with few poses the residuals can be small by chance: the sigmas would claim too much)."""
    j = result.jac
    dof = max(1, j.shape[0] - j.shape[1])
    s2 = max(float(result.fun @ result.fun) / dof, floor_s2)
    try:
        return np.linalg.inv(j.T @ j) * s2
    except np.linalg.LinAlgError:
        raise TableFreeError("the poses do not determine every parameter (too few distinct orientations)") from None


def fit_accelerometer(means, gravity=1.0, mean_sigmas=None):
    """The accelerometer's TriadFit from the mean raw readings (n, 3) of n >= 9 static poses.

    mean_sigmas: the standard errors (n, 3) of those means (mean_sigma), a floor under the residuals' scatter."""
    means = np.asarray(means, dtype=float)
    if len(means) < MIN_POSES:
        raise TableFreeError(f"{len(means)} static poses; at least {MIN_POSES} are needed (30-50 recommended)")
    scale0 = gravity / np.median(np.linalg.norm(means, axis=1))
    p0 = np.r_[0.0, 0.0, 0.0, [scale0] * 3, 0.0, 0.0, 0.0]
    result = least_squares(lambda p: np.linalg.norm(_accel_true(p, means), axis=1) - gravity, p0, method="lm",
                           x_scale=np.r_[[1e-3] * 3, [1e-2] * 3, [1e-2] * 3])
    floor = 0.0 if mean_sigmas is None else float(np.nanmean(np.square(mean_sigmas)))
    cov = _covariance(result, floor)
    sig = np.sqrt(np.diag(cov))
    return TriadFit("accel", result.x, sig, float(np.sqrt(np.mean(result.fun ** 2))), result.fun,
                    result.x[6:9].copy(), sig[6:9].copy(), len(means))


def _gyro_gain(p):
    return np.asarray(p, dtype=float).reshape(3, 3)


def _axis_turns():
    """The 24 rotations that map axes onto axes (signed permutations with determinant +1)."""
    import itertools
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            m[range(3), perm] = signs
            if np.linalg.det(m) > 0:
                out.append(m)
    return out


def _rodrigues(v):
    """Rotation matrices (k, 3, 3) of rotation vectors (k, 3)."""
    angle = np.linalg.norm(v, axis=1)
    small = angle < 1e-12
    axis = v / np.where(small, 1.0, angle)[:, None]
    x, y, z = axis.T
    zero = np.zeros_like(x)
    k = np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], 1)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    rot = np.eye(3) + s * k + (1 - c) * (k @ k)
    rot[small] = np.eye(3)
    return rot


def _integrate(segments, gain, bias, dt):
    """Rotation (k, 3, 3) over each padded segment (k, L, 3) of raw rates: body(start) <- body(end)."""
    rates = (segments - bias) @ gain.T                  # deg/s, padding rows give 0 after masking below
    rates *= np.radians(1.0) * dt
    rot = np.repeat(np.eye(3)[None], len(segments), axis=0)
    for i in range(segments.shape[1]):
        rot = rot @ _rodrigues(rates[:, i])
    return rot


def fit_gyroscope(gyro, accel_true_dirs, intervals, bias, rate_hz):
    """The gyro's TriadFit: gyro raw (n, 3) deg/s, the unit gravity directions of each static interval in the
    accelerometer's calibrated frame (m, 3), the intervals [(first, last + 1)], the rest's raw bias."""
    gyro = np.asarray(gyro, dtype=float)
    if len(intervals) < MIN_POSES:
        raise TableFreeError(f"{len(intervals)} static poses; at least {MIN_POSES} are needed")
    # From the middle of one interval to the middle of the next: what moved at the intervals' edges (the
    # detector's window, the firmware's filter) is integrated too; at rest the corrected rate is ~0.
    middle = [(a + b) // 2 for a, b in intervals]
    spans = [(middle[i], middle[i + 1]) for i in range(len(intervals) - 1)]
    length = max(b - a for a, b in spans)
    segments = np.zeros((len(spans), length, 3))
    for i, (a, b) in enumerate(spans):
        segments[i, :b - a] = gyro[a:b]
        segments[i, b - a:] = bias                      # padding: zero rate after the bias
    dt = 1.0 / rate_hz
    u = np.asarray(accel_true_dirs, dtype=float)

    def residuals(p):
        rot = _integrate(segments, _gyro_gain(p), bias, dt)
        # The specific force is fixed in space: in the end pose's frame it is R^T times the start's.
        predicted = np.einsum("kji,kj->ki", rot, u[:-1])
        return (predicted - u[1:]).ravel()

    p0 = min((turn.ravel() for turn in _axis_turns()), key=lambda p: float(np.sum(residuals(p) ** 2)))
    result = least_squares(residuals, p0, method="lm", x_scale=1e-2)
    cov = _covariance(result)
    sig = np.sqrt(np.diag(cov))
    return TriadFit("gyro", result.x, sig, float(np.sqrt(np.mean(result.fun ** 2))), result.fun,
                    np.asarray(bias, dtype=float), np.full(3, np.nan), len(intervals))


def calibrate(accel, gyro, rate_hz, gravity=1.0, k=None):
    """(accel TriadFit, gyro TriadFit or None, intervals, k) from raw accel (g) and gyro (deg/s, or None)."""
    from imu_noise.static import choose_threshold, variance_score

    accel = np.asarray(accel, dtype=float)
    score = variance_score(accel, rate_hz)
    if k is None:
        k, found = choose_threshold(accel, rate_hz, score, gravity=gravity)
    else:
        from imu_noise.static import init_score, intervals as runs
        found = runs(score < k * init_score(score, rate_hz), rate_hz)
    means = np.array([accel[a:b].mean(axis=0) for a, b in found])
    acc = fit_accelerometer(means, gravity, np.array([mean_sigma(accel[a:b]) for a, b in found]))
    if gyro is None:
        return acc, None, found, k
    rest = max(found, key=lambda r: r[1] - r[0])      # the longest rest: the gyro's bias
    bias = np.asarray(gyro[rest[0]:rest[1]], dtype=float).mean(axis=0)
    dirs = _accel_true(acc.params, means)
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    gyr = fit_gyroscope(gyro, dirs, found, bias, rate_hz)
    gyr.bias_sigma = mean_sigma(np.asarray(gyro[rest[0]:rest[1]], dtype=float))
    return acc, gyr, found, k
