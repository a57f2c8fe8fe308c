"""The calibration estimator: per-triad least squares of the correction matrix M (true = M [raw; 1]).

Two methods over the same observations:

- `sensor_model` (default): weighted least squares of the sensor model raw = S true + bias
  (+ G f + k (T - T0)) per raw axis, the noise being on the raw averages (weights 1/sem^2).
  This is the linear-Gaussian model of docs/estimation.md, so it attains its Cramer-Rao bounds;
  M = [S^-1, -S^-1 bias] follows by inversion.
- `correction`: the source's M = A U~^T (U~ U~^T)^-1, solved as least squares of the true
  values on the raw readings. To first order in the noise it gives the same M.

Uncertainties are 1-sigma from the observations' sem (or, without sem, from the residual
scatter), propagated to every derived parameter by the Jacobian.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Optional, Sequence

import numpy as np
import yaml

from autocal_core import kinematics
from autocal_core.calibration import Calibration, TriadCalibration
from autocal_core.yamlfile import finite_number
from .observations import Observation, by_triad

METHODS = ("sensor_model", "correction")
EARTH_RATE_MODES = ("pairing", "known", "ignore")
AXES = ("x", "y", "z")


class SolveError(ValueError):
    """Input that cannot determine a calibration; the message names the triad and what is missing."""


@dataclasses.dataclass(frozen=True)
class SolveOptions:
    """Model options of a fit (the `options` of the calibration file)."""

    method: str = "sensor_model"
    weighted: bool = True            # weight by 1/sem^2 when every observation has a sem
    earth_rate: str = "pairing"      # pairing: cancelled by the procedure (checked); known: modelled
    latitude: Optional[float] = None  # deg, for earth_rate: known
    heading: float = 0.0             # deg, azimuth of the table's x axis, clockwise from north
    g_sensitivity: bool = False      # fit the gyro's sensitivity to specific force
    temperature: bool = False        # fit a linear temperature term of bias
    outlier_sigma: float = 5.0       # flag an observation beyond this many sigma
    mount: Optional[tuple] = None    # R_mount of docs/kinematics.md (3x3 rows), for Earth rate and force from poses

    @classmethod
    def parse(cls, options=None, source="options", defaults=None):
        """The one way in: options from None, YAML text, a mapping or SolveOptions, over defaults.

        defaults (a mapping, e.g. the solver node's parameters or a run's online options) are taken
        for every option the given ones leave out; errors name the source, the entry and the allowed values.
        """
        if isinstance(options, SolveOptions):
            options = options.to_dict()
        if isinstance(options, str):
            try:
                options = yaml.safe_load(options) if options.strip() else {}
            except yaml.YAMLError as exc:
                mark = getattr(exc, "problem_mark", None)
                where = f" (line {mark.line + 1})" if mark is not None else ""
                raise SolveError(f"{source}: not YAML{where}: {getattr(exc, 'problem', None) or exc}") from None
        if options is not None and not isinstance(options, dict):
            raise SolveError(f"{source}: expected a mapping of option names to values")
        merged = dict(defaults or {})
        merged.update(options or {})
        return cls.from_mapping(merged, source)

    @classmethod
    def from_mapping(cls, mapping, source="options"):
        """Options from a mapping (YAML); errors name the entry and the allowed values."""
        mapping = dict(mapping or {})
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(str(k) for k in set(mapping) - set(fields))
        if unknown:
            raise SolveError(f"{source}: unknown option(s) {', '.join(unknown)} (allowed: {', '.join(fields)})")
        values = {}
        for name, value in mapping.items():
            if name == "method" and value not in METHODS:
                raise SolveError(f"{source}.method: {value!r} (allowed: {', '.join(METHODS)})")
            if name == "earth_rate" and value not in EARTH_RATE_MODES:
                raise SolveError(f"{source}.earth_rate: {value!r} (allowed: {', '.join(EARTH_RATE_MODES)})")
            if name in ("weighted", "g_sensitivity", "temperature") and not isinstance(value, bool):
                raise SolveError(f"{source}.{name}: {value!r} (allowed: true, false)")
            if name in ("latitude", "heading", "outlier_sigma"):
                if value is None and name == "latitude":
                    pass
                elif finite_number(value) is None:
                    raise SolveError(f"{source}.{name}: {value!r} is not a number")
                elif name == "latitude" and not -90 <= value <= 90:
                    raise SolveError(f"{source}.latitude: {value!r} (allowed: -90..90 deg)")
                elif name == "outlier_sigma" and value <= 0:
                    raise SolveError(f"{source}.outlier_sigma: {value!r} (allowed: > 0)")
                value = None if value is None else float(value)
            if name == "mount" and value is not None:
                value = _rotation(value, f"{source}.mount")
            values[name] = value
        options = cls(**values)
        if options.earth_rate == "known" and options.latitude is None:
            raise SolveError(f"{source}.latitude: required with earth_rate: known")
        return options

    def to_dict(self):
        return dataclasses.asdict(self)


def _rotation(value, where):
    """A 3x3 rotation (rows) from YAML, checked orthonormal and right-handed."""
    try:
        matrix = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError, RecursionError):
        raise SolveError(f"{where}: not a 3 x 3 matrix of numbers") from None
    if matrix.shape != (3, 3) or not np.all(np.isfinite(matrix)):
        raise SolveError(f"{where}: expected 3 rows of 3 numbers")
    if np.abs(matrix.T @ matrix - np.eye(3)).max() > 1e-6 or np.linalg.det(matrix) < 0:
        raise SolveError(f"{where}: not a rotation (orthonormal, determinant +1)")
    return tuple(tuple(float(v) for v in row) for row in matrix)


def solve(observations: Sequence[Observation], options: SolveOptions = SolveOptions(), **identity) -> Calibration:
    """The calibration of every triad in the observations (identity: unit, run, procedure, source)."""
    if not observations:
        raise SolveError("no observations to solve")
    triads = {name: solve_triad(name, group, options) for name, group in by_triad(observations).items()}
    return Calibration(triads, options=options.to_dict(), **identity)


# --- one triad ---------------------------------------------------------------------------

def _check_input(name, observations):
    kinds = {o.triad_kind for o in observations}
    if len(kinds) > 1:
        steps = {k: [o.step for o in observations if o.triad_kind == k] for k in sorted(kinds)}
        raise SolveError(f"triad {name}: mixes kinds {steps} (a triad is accel or gyro)")
    for o in observations:
        for what, value in (("reference", o.reference), ("raw", o.raw)):
            if not np.all(np.isfinite(value)):
                raise SolveError(f"triad {name}: step {o.step} holds a non-finite {what} value {value.tolist()}")
        if o.kind == "gyro_angle" and not o.duration_s > 0:
            raise SolveError(f"triad {name}: step {o.step} is an angle without a duration")
    if len(observations) < 4:
        raise SolveError(f"triad {name}: {len(observations)} observation(s); at least 4 independent "
                         f"ones are needed (references spanning x, y and z, plus bias)")


def window_mean(function, obs):
    """Mean of function(theta_ia, theta_oa) over an observation's window.

    Composite Gauss-Legendre, 12 nodes per 90 deg of turn: exact to rounding for the
    trigonometric functions of the kinematics, however long the window.
    """
    ia0, oa0 = obs.pose
    w_ia, w_oa = obs.speed if obs.speed is not None else (0.0, 0.0)
    turn = (abs(w_ia) + abs(w_oa)) * obs.duration_s
    segments = max(1, int(math.ceil(turn / 90.0)))
    nodes, weights = np.polynomial.legendre.leggauss(12)
    edges = np.linspace(0.0, obs.duration_s, segments + 1)
    total = 0.0
    for a, b in zip(edges[:-1], edges[1:]):
        for x, w in zip(nodes, weights):
            s = 0.5 * (a + b) + 0.5 * (b - a) * x
            total = total + 0.5 * (b - a) * w * np.asarray(function(ia0 + w_ia * s, oa0 + w_oa * s))
    return total / obs.duration_s


def _earth_rate(obs, options):
    """Mean Earth rate in sensor axes over the window (deg/s)."""
    w_e = kinematics.earth_rate_table(options.latitude, options.heading)
    return window_mean(lambda ia, oa: kinematics.sensor_to_table(ia, oa, options.mount).T @ w_e, obs)


def _force(name, obs, mount=None):
    if obs.force is not None:
        return obs.force
    if obs.pose is not None:
        return window_mean(lambda ia, oa: kinematics.specific_force(ia, oa, mount), obs)
    raise SolveError(f"triad {name}: step {obs.step} gives neither force_x/y/z nor pose_ia/oa: "
                     f"the g_sensitivity term needs the specific force of every gyro observation")


@dataclasses.dataclass
class _Design:
    true: np.ndarray         # N x 3 true values (rates for angle observations)
    raw: np.ndarray          # N x 3 raw averages
    sem: Optional[np.ndarray]  # N x 3 or None (unweighted)
    extra: np.ndarray        # N x e extra regressors (T - T0, f)
    extra_names: list
    t0: Optional[float]
    flags: list


def _design(name, observations, options):
    kind = observations[0].triad_kind
    rates = [o.as_rate() for o in observations]
    true = np.array([o.reference for o in rates])
    raw = np.array([o.raw for o in rates])
    flags = []
    if kind == "gyro" and options.earth_rate == "known":
        missing = [o.step for o in rates if o.pose is None]
        if missing:
            raise SolveError(f"triad {name}: earth_rate: known needs pose_ia/pose_oa of every gyro "
                             f"observation; missing at step(s) {missing}")
        true = true + np.array([_earth_rate(o, options) for o in rates])
    sem = None
    if options.weighted:
        sems = [o.sem for o in rates]
        if all(s is not None and np.all(s > 0) for s in sems):
            sem = pooled_sem(rates, np.array(sems, dtype=float))
        else:
            bad = [o.step for o, s in zip(rates, sems) if s is None or not np.all(s > 0)]
            flags.append("unweighted:no observation has a sem" if len(bad) == len(rates) else
                         f"unweighted:no sem at step(s) {','.join(map(str, bad))}")
    extra, extra_names, t0 = [], [], None
    if options.temperature:
        missing = [o.step for o in rates if o.temperature is None]
        if missing:
            raise SolveError(f"triad {name}: the temperature term needs a temperature in every observation; "
                             f"missing at step(s) {missing}")
        temps = np.array([o.temperature for o in rates])
        t0 = float(temps.mean())
        extra.append(temps - t0)
        extra_names.append("temperature")
    if options.g_sensitivity and kind == "gyro":
        forces = np.array([_force(name, o, options.mount) for o in rates])
        extra.extend(forces.T)
        extra_names.extend(["force_x", "force_y", "force_z"])
    extra = np.array(extra).T if extra else np.zeros((len(rates), 0))
    return _Design(true, raw, sem, extra, extra_names, t0, flags)


def pooled_sem(observations, sem):
    """The sems (N x 3) with those of alike windows pooled: same length, and at rest or at the same rate.

    A window's sem is an estimate of its own, from about N/tau effective frames (10 in a 1 s window), and a
    fit with few residual degrees of freedom cannot check it: its parameters' errors then follow a t
    distribution of about 10 degrees of freedom, not the normal one their sigmas promise (4.5 sigma 15 times
    as often). Alike windows measure one noise level of the sensor: the root mean square of their sems
    (docs/estimation.md, "Weighting and uncertainties"). Sems that are equal already stay as they are.
    """
    groups = {}
    for k, o in enumerate(observations):
        rate = 0.0 if o.speed is None else round(math.hypot(*o.speed), 6)
        groups.setdefault((o.samples, rate), []).append(k)
    out = sem.copy()
    for members in groups.values():
        # A window far noisier than its group's median (motion in it, a disturbance) is not alike: it keeps
        # its own sem, and the others pool without it.
        var = sem[members] ** 2
        alike = var <= 9.0 * np.median(var, axis=0)
        pooled = np.sqrt(np.sum(np.where(alike, var, 0.0), axis=0) / np.sum(alike, axis=0))
        out[members] = np.where(alike, pooled, sem[members])
    return out


def design_matrix(name, observations, options: SolveOptions = SolveOptions()):
    """The fit's regressors X (N x p: true values, 1, extra terms) and the sems (N x 3 or None) of a triad's
    observations: what `solve_triad` weights and inverts, for designing a procedure (calib_sequencer.planner)."""
    observations = list(observations)
    d = _design(name, observations, options)
    return np.column_stack([d.true, np.ones(len(observations)), d.extra]), d.sem, list(d.extra_names)


def _rank(matrix):
    """Numerical rank of a design; columns scaled to unit norm, a column below 1e-9 (in g, deg/s
    or degC) counts as zero."""
    if matrix.size == 0:
        return 0
    matrix = np.where(np.abs(matrix).max(axis=0) < 1e-9, 0.0, matrix)
    scaled = matrix / np.maximum(np.linalg.norm(matrix, axis=0), 1e-300)
    s = np.linalg.svd(scaled, compute_uv=False)
    return int(np.sum(s > 1e-9 * s[0])) if s[0] > 0 else 0


def _check_determinable(name, inputs, design):
    """Refuses a design that cannot fix every parameter, saying which part is missing."""
    n = len(design.true)
    refs = design.true
    r = _rank(refs)
    if r < 3:
        spans = {1: "only one axis direction", 2: "only a plane", 0: "no direction at all"}[r]
        raise SolveError(f"triad {name}: the references span {spans} (rank {r}); the observations "
                         f"must excite x, y and z (e.g. +-1 g or +-rate on each axis)")
    base = np.column_stack([refs, np.ones(n)])
    if _rank(base) < 4:
        raise SolveError(f"triad {name}: the references do not separate bias from scale: they lie on a "
                         f"plane not through zero; add the opposite poses/directions (need 4 affinely "
                         f"independent references)")
    columns = base
    for k, label in enumerate(design.extra_names):
        columns = np.column_stack([columns, design.extra[:, k]])
        if _rank(columns) < columns.shape[1]:
            what = ("the temperature does not vary independently of the poses"
                    if label == "temperature" else
                    f"the specific force ({label}) does not vary independently of the rates and the other terms")
            raise SolveError(f"triad {name}: cannot fit the {label} term: {what}")


def _qr_solve(x, y, w):
    """Weighted least squares by QR: beta, (X^T W X)^-1, and the leverages."""
    sw = np.sqrt(w)
    q, r = np.linalg.qr(x * sw[:, None])
    beta = np.linalg.solve(r, q.T @ (y * sw))
    r_inv = np.linalg.solve(r, np.eye(r.shape[0]))
    return beta, r_inv @ r_inv.T, np.sum(q * q, axis=1)


def _jacobian(function, theta, step=1e-7):
    """Central-difference Jacobian of a vector function."""
    f0 = function(theta)
    jac = np.empty((f0.size, theta.size))
    for k in range(theta.size):
        h = step * max(1.0, abs(theta[k]))
        tp, tm = theta.copy(), theta.copy()
        tp[k] += h
        tm[k] -= h
        jac[:, k] = (function(tp) - function(tm)) / (2 * h)
    return jac


def nominal_axes(s):
    """The module's nominal mounting: the signed permutation N closest to the rows of S (raw = S true + b).

    Raw axis i reads true axis j with sign N[i, j] = +/-1. A module mounted at 90 deg has N != I;
    its misalignment is what is left after N (a few mrad, not 1571 mrad). N may be a reflection
    (a mirrored module). Piecewise constant in S, so the uncertainty's Jacobian does not see it.
    """
    direction = np.abs(np.asarray(s, dtype=float)) / np.linalg.norm(s, axis=1)[:, None]
    best = max(itertools.permutations(range(3)), key=lambda perm: sum(direction[i, perm[i]] for i in range(3)))
    nominal = np.zeros((3, 3), dtype=int)
    for i, j in enumerate(best):
        nominal[i, j] = 1 if s[i, j] >= 0 else -1
    return nominal


def _decompose(s, b, nominal=None):
    """Bias, scale and misalignment of the sensor model raw = S true + b, relative to the nominal axes.

    misalignment[i, j] (rad, zero diagonal): the angle by which raw axis i leans towards true axis
    j of its nominal frame, from the rows of S N^T normalised.
    """
    scale = np.linalg.norm(s, axis=1)
    direction = s / scale[:, None]
    if nominal is not None:
        direction = direction @ np.asarray(nominal, dtype=float).T
    misalignment = np.arcsin(np.clip(direction, -1, 1))
    np.fill_diagonal(misalignment, 0.0)
    return b, scale, misalignment


def sensor_parameters(matrix, nominal=None):
    """bias, scale, misalignment and the nominal axes of a correction matrix M (true = M [raw; 1]).

    With nominal None, the nominal axes are those closest to M's sensor matrix; give the fit's to
    compare two matrices (an estimate and the truth) in one frame.
    """
    matrix = np.asarray(matrix, dtype=float)
    s = np.linalg.inv(matrix[:, :3])
    nominal = nominal_axes(s) if nominal is None else np.asarray(nominal, dtype=int)
    bias, scale, mis = _decompose(s, -s @ matrix[:, 3], nominal)
    return bias, scale, mis, nominal


def _derived(theta, p, e, nominal=None):
    """All reported quantities as one vector, from the sensor-model parameters (3 rows of p)."""
    beta = theta.reshape(3, p)
    s, b = beta[:, :3], beta[:, 3]
    c = np.linalg.inv(s)
    m = np.column_stack([c, -c @ b])
    bias, scale, mis = _decompose(s, b, nominal)
    extra_c = -c @ beta[:, 4:4 + e] if e else np.zeros((3, 0))
    return np.concatenate([m.ravel(), bias, scale, mis.ravel(), extra_c.ravel()])


def _sensor_from_correction(m, extra_c):
    """Sensor-model parameters (3 rows of p) from the correction form."""
    s = np.linalg.inv(m[:, :3])
    b = -s @ m[:, 3]
    return np.column_stack([s, b, -s @ extra_c]).ravel()


def solve_triad(name, observations: Sequence[Observation], options: SolveOptions = SolveOptions()) -> TriadCalibration:
    """Fits one triad; refuses input that cannot determine it (SolveError naming the triad)."""
    observations = list(observations)
    _check_input(name, observations)
    kind = observations[0].triad_kind
    d = _design(name, observations, options)
    _check_determinable(name, observations, d)
    n, e = len(observations), d.extra.shape[1]
    p = 4 + e
    dof = n - p
    flags = list(d.flags)
    weighted = d.sem is not None

    if options.method == "sensor_model":
        x = np.column_stack([d.true, np.ones(n), d.extra])
        beta = np.empty((3, p))
        cov_blocks, leverage, scatter = [], np.empty((n, 3)), np.empty(3)
        for i in range(3):
            w = 1.0 / d.sem[:, i] ** 2 if weighted else np.ones(n)
            beta[i], cov, leverage[:, i] = _qr_solve(x, d.raw[:, i], w)
            resid = d.raw[:, i] - x @ beta[i]
            scatter[i] = math.sqrt(float(resid @ resid) / dof) if dof > 0 else math.nan
            cov_blocks.append(cov if weighted else cov * scatter[i] ** 2)
        if abs(np.linalg.det(beta[:, :3])) < 1e-12 * np.prod(np.linalg.norm(beta[:, :3], axis=1)):
            raise SolveError(f"triad {name}: the fitted sensitivity matrix is singular: the raw axes "
                             f"are not independent")
        theta = beta.ravel()
        cov_theta = np.zeros((3 * p, 3 * p))
        for i in range(3):
            cov_theta[i * p:(i + 1) * p, i * p:(i + 1) * p] = cov_blocks[i]
    else:
        u = np.column_stack([d.raw, np.ones(n), d.extra])
        # true = M [raw; 1] + extra_c extra: least squares of the true values on the raw readings.
        coef, *_ = np.linalg.lstsq(u, d.true, rcond=None)
        m_full = coef.T
        if abs(np.linalg.det(m_full[:, :3])) < 1e-300:
            raise SolveError(f"triad {name}: the fitted correction matrix is singular")
        theta = _sensor_from_correction(m_full[:, :4], m_full[:, 4:])
        q, _ = np.linalg.qr(u)
        lev = np.sum(q * q, axis=1)
        leverage = np.tile(lev[:, None], (1, 3))
        # First-order noise model: errors of raw propagate as those of the sensor-model fit.
        beta = theta.reshape(3, p)
        x = np.column_stack([d.true, np.ones(n), d.extra])
        resid_raw = d.raw - x @ beta.T
        scatter = np.sqrt(np.sum(resid_raw ** 2, axis=0) / dof) if dof > 0 else np.full(3, np.nan)
        xtx_inv = np.linalg.pinv(x.T @ x)
        cov_theta = np.zeros((3 * p, 3 * p))
        for i in range(3):
            if weighted:
                w = 1.0 / d.sem[:, i] ** 2
                a = xtx_inv @ x.T
                cov = a @ np.diag(1.0 / w) @ a.T
            else:
                cov = xtx_inv * scatter[i] ** 2
            cov_theta[i * p:(i + 1) * p, i * p:(i + 1) * p] = cov

    if weighted and dof > 0:
        # A priori sigmas hold only if the model fits to within the noise; when the residuals
        # say otherwise (chi2 test, p < 0.001: poses off by hand, drift) scale them (Birge).
        x_fit = np.column_stack([d.true, np.ones(n), d.extra])
        chi2_axes = np.sum(((d.raw - x_fit @ theta.reshape(3, p).T) / d.sem) ** 2, axis=0)
        from scipy import stats  # here, not at import: seconds of the solver node's start-up on a busy machine
        for i in range(3):
            if stats.chi2.sf(chi2_axes[i], dof) < 1e-3:
                factor = chi2_axes[i] / dof
                cov_theta[i * p:(i + 1) * p, i * p:(i + 1) * p] *= factor
                flags.append(f"sigma_scaled:axis {AXES[i]} x{math.sqrt(factor):.3g} (residuals exceed "
                             f"the observation noise, chi2/dof {factor:.3g})")
    nominal = nominal_axes(theta.reshape(3, p)[:, :3])
    values = _derived(theta, p, e, nominal)
    if np.all(np.isfinite(cov_theta)):
        jac = _jacobian(lambda t: _derived(t, p, e, nominal), theta)
        sigmas = np.sqrt(np.maximum(np.diag(jac @ cov_theta @ jac.T), 0.0))
    else:
        sigmas = np.full(values.size, np.nan)
        flags.append("no_uncertainty:as many parameters as observations and no sem")
    cut = np.cumsum([12, 3, 3, 9, 3 * e])
    m, bias, scale, mis, extra_c = np.split(values, cut)[:5]
    m_sig, bias_sig, scale_sig, mis_sig, extra_sig = np.split(sigmas, cut)[:5]
    m = m.reshape(3, 4)
    extra_c = extra_c.reshape(3, e)
    extra_sig = extra_sig.reshape(3, e)

    # Residuals in true units: r = true - M [raw; 1] - extra terms (= -C e_raw for the sensor model).
    corrected = d.raw @ m[:, :3].T + m[:, 3] + d.extra @ extra_c.T
    residuals = d.true - corrected
    c = m[:, :3]
    if weighted:
        var_raw = d.sem ** 2 * np.clip(1.0 - leverage, 0.0, None)
    elif dof > 0:
        var_raw = scatter ** 2 * np.clip(1.0 - leverage, 0.0, None)
    else:
        var_raw = np.full((n, 3), np.nan)
    res_sigma = np.sqrt(np.einsum("ij,nj->ni", c ** 2, var_raw))
    with np.errstate(divide="ignore", invalid="ignore"):
        normalized = np.where(res_sigma > 1e-15 * np.abs(d.true).max(), residuals / res_sigma, np.nan)
    chi2 = float(np.sum(((d.raw - np.column_stack([d.true, np.ones(n), d.extra]) @
                          theta.reshape(3, p).T) / d.sem) ** 2)) if weighted else None
    outliers = _outliers(d, weighted, options.outlier_sigma)
    entries = []
    for k, o in enumerate(observations):
        outlier = k in outliers
        if outlier:
            flags.append(f"outlier:step {o.step}")
        entries.append({"step": o.step, "kind": o.kind, "reference": d.true[k].tolist(),
                        "raw": d.raw[k].tolist(), "residual": residuals[k].tolist(),
                        "sigma": res_sigma[k].tolist(), "normalized": normalized[k].tolist(),
                        "outlier": outlier})
    if kind == "gyro" and options.earth_rate == "pairing":
        flags.extend(_pairing_flags(observations, d, options.mount))

    fit = {
        "method": options.method, "weighted": weighted, "observations": n, "dof": 3 * dof,
        "bias": bias, "bias_sigma": bias_sig, "scale": scale, "scale_sigma": scale_sig,
        "nominal_axes": nominal, "misalignment": mis.reshape(3, 3), "misalignment_sigma": mis_sig.reshape(3, 3),
        "matrix_sigma": m_sig.reshape(3, 4),
        "max_abs_residual": np.abs(residuals).max(axis=0), "rms_residual": np.sqrt(np.mean(residuals ** 2, axis=0)),
        "chi2": chi2, "residuals": entries, "flags": flags,
    }
    g_sens, temperature = None, None
    names = d.extra_names
    if "temperature" in names:
        k = names.index("temperature")
        temperature = {"reference": d.t0, "coefficient": extra_c[:, k].tolist(),
                       "coefficient_sigma": extra_sig[:, k].tolist()}
    if "force_x" in names:
        k = names.index("force_x")
        g_sens = extra_c[:, k:k + 3]
        fit["g_sensitivity_sigma"] = extra_sig[:, k:k + 3]
    return TriadCalibration(kind, m, g_sensitivity=g_sens, temperature=temperature, fit=fit)


def _outliers(d, weighted, limit):
    """Indices of observations beyond `limit` sigma, found one at a time.

    The worst studentized residual of the sensor-model fit is set aside and the rest refitted
    until none exceeds the limit: one gross outlier then does not drag its neighbours over it.
    Flagged observations stay in the fit (the operator decides).
    """
    n = len(d.true)
    x = np.column_stack([d.true, np.ones(n), d.extra])
    p = x.shape[1]
    keep = np.ones(n, dtype=bool)
    found = set()
    while keep.sum() > p:
        xs = x[keep]
        if _rank(xs) < p:
            break
        z = np.zeros((n, 3))
        for i in range(3):
            w = 1.0 / d.sem[keep, i] ** 2 if weighted else np.ones(int(keep.sum()))
            beta, _, lev = _qr_solve(xs, d.raw[keep, i], w)
            e = d.raw[keep, i] - xs @ beta
            if weighted:
                sigma = d.sem[keep, i]
            else:
                dof = int(keep.sum()) - p
                sigma = np.full(e.size, math.sqrt(float(e @ e) / dof) if dof > 0 else math.nan)
            with np.errstate(divide="ignore", invalid="ignore"):
                zi = np.abs(e) / (sigma * np.sqrt(np.clip(1.0 - lev, 0.0, None)))
            zi = np.nan_to_num(zi, nan=0.0, posinf=0.0)
            # Robust scale: when every residual exceeds its sigma (the model misfits), an outlier
            # is one that stands out from the others, not from the noise model.
            z[keep, i] = zi / max(1.0, 1.4826 * float(np.median(zi)))
        worst = int(np.argmax(z.max(axis=1)))
        if z[worst].max() <= limit:
            break
        found.add(worst)
        keep[worst] = False
    return found


def _pairing_flags(observations, d, mount=None):
    """Flags gyro observations whose Earth rate the procedure does not cancel.

    Reversing the direction cancels it in the scale, turning the axis over cancels it in the
    bias: the fitted parameters are then orthogonal to any constant table-frame rate. Without
    poses only the direction pairing can be checked.
    """
    refs = d.true
    flags = []
    tol = 1e-6 * max(1.0, float(np.abs(refs).max()))
    unpaired = [o.step for o, r in zip(observations, refs)
                if np.linalg.norm(r) > tol and not np.any(np.linalg.norm(refs + r, axis=1) <= tol * 10)]
    if unpaired:
        flags.append(f"earth_rate_unpaired:step(s) {','.join(map(str, unpaired))} have no opposite direction")
    if all(o.pose is not None for o in observations):
        x = np.column_stack([refs, np.ones(len(refs))])
        up = np.array([window_mean(lambda ia, oa: kinematics.sensor_to_table(ia, oa, mount).T[:, 2], o)
                       for o in observations])
        leak = np.linalg.lstsq(x, up, rcond=None)[0]   # how a constant vertical rate enters the fit
        if np.abs(leak).max() > 1e-3:
            flags.append("earth_rate_not_cancelled:the poses do not turn each axis over; use earth_rate: known")
    return flags
