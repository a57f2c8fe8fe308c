"""Predicted uncertainty of a calibration before anything moves: window noise through the firmware chain, then the estimator's own fit.

The estimator is linear-Gaussian, so the 1-sigma it will report depends only on the design (the
references of the observations) and the noise of each window's mean, not on the data. The noise of a
window's mean follows from the sensor's white noise per internal sample and the firmware chain
(docs/sensor-unit.md): a 2nd-order Butterworth low-pass at the internal rate, then averaging
`decimation` samples into one frame. The frames are correlated; the effective number of independent
frames of a window is what the variance of its mean says it is (`WindowNoise.effective_frames`).

Noise figures (docs/planning.md, "Noise figures"): the bridge's parameters (accel_noise_g,
gyro_noise_deg_s, sensor_noise overrides), taken as the RMS of the samples the firmware reads, as the
simulated rig uses the same datasheet figures; or a noise.yaml (`load_noise`), of which this reads a
documented subset: a white-noise density per kind and per triad.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from typing import Mapping, Optional, Sequence

import numpy as np
from scipy.signal import lfilter

from autocal_core.yamlfile import InputError, brief, finite_number, parse_yaml, read_text
from .estimator import SolveOptions, solve_triad
from .observations import Observation

# The firmware's chain (docs/sensor-unit.md): FW_TICK_HZ, and the error model's default cutoff.
INTERNAL_RATE_HZ = 500.0
FILTER_CUTOFF_HZ = 5.0
KINDS = ("accel", "gyro")
DEFAULT_RMS = {"accel": 0.003, "gyro": 0.06}     # g, deg/s per internal sample: the bridge's defaults
NOISE_KEYS = {"accel", "gyro", "triads", "firmware", "format", "description"}
FIRMWARE_KEYS = {"internal_rate_hz", "filter_cutoff_hz"}


class NoiseError(ValueError):
    """Noise figures that cannot be used; the message names the file, the entry and the allowed values."""


def butterworth2(cutoff_hz, rate_hz):
    """(b, a) of the firmware's bilinear-transform 2nd-order Butterworth (docs/sensor-unit.md, step 3)."""
    k = math.tan(math.pi * cutoff_hz / rate_hz)
    n = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
    b0 = k * k * n
    return (np.array([b0, 2 * b0, b0]), np.array([1.0, 2 * (k * k - 1) * n, (1 - math.sqrt(2.0) * k + k * k) * n]))


@dataclasses.dataclass(frozen=True)
class WindowNoise:
    """How the firmware chain turns white noise per internal sample into the noise of a window's mean.

    The mean of N frames is the mean of M = N D consecutive filtered samples y = h * x, so
    Var = sigma^2 / M^2 sum_{|l|<M} (M - |l|) r(l), r the impulse response's autocorrelation. Because the
    filter's DC gain is 1 (sum r = 1), Var = sigma^2 (1 - c / M) / M exactly once M exceeds the response's
    length, with c = sum |l| r(l): a long window is worth M internal samples, a short one a little more.
    """

    frame_rate_hz: float
    internal_rate_hz: float = INTERNAL_RATE_HZ
    filter_cutoff_hz: float = FILTER_CUTOFF_HZ

    def __post_init__(self):
        if not self.frame_rate_hz > 0 or not self.internal_rate_hz >= self.frame_rate_hz:
            raise NoiseError(f"firmware chain: internal rate {self.internal_rate_hz:g} Hz below the frame rate "
                             f"{self.frame_rate_hz:g} Hz")
        if not 0 < self.filter_cutoff_hz < self.internal_rate_hz / 2:
            raise NoiseError(f"firmware chain: filter_cutoff_hz {self.filter_cutoff_hz:g} (allowed: 0 < fc < "
                             f"{self.internal_rate_hz / 2:g} Hz, half the internal rate)")
        b, a = butterworth2(self.filter_cutoff_hz, self.internal_rate_hz)
        length = 1
        impulse = np.zeros(1)
        while length < 1 << 20:   # long enough for the response to decay below 1e-12
            length *= 2
            impulse = np.zeros(length)
            impulse[0] = 1.0
            h = lfilter(b, a, impulse)
            if abs(h[-64:]).max() < 1e-12 * abs(h).max():
                break
        r = np.correlate(h, h, mode="full")            # lags -(L-1)..(L-1)
        lags = np.arange(-(h.size - 1), h.size)
        object.__setattr__(self, "_r", r)
        object.__setattr__(self, "_lags", lags)
        object.__setattr__(self, "_c", float(np.sum(np.abs(lags) * r)))

    @property
    def decimation(self):
        return max(1, int(round(self.internal_rate_hz / self.frame_rate_hz)))

    def _factor(self, samples):
        """Var(mean of `samples` consecutive filtered samples) / sigma^2."""
        m = int(samples)
        if m < 1:
            raise NoiseError(f"window of {m} internal samples: at least one is needed")
        if m >= self._lags.max():
            return (1.0 - self._c / m) / m
        keep = np.abs(self._lags) < m
        return float(np.sum((m - np.abs(self._lags[keep])) * self._r[keep])) / (m * m)

    def frames(self, duration_s):
        """Frames of a window of duration_s, as the sequencer counts them."""
        return max(1, int(round(duration_s * self.frame_rate_hz)))

    def mean_factor(self, duration_s):
        """sem / sigma (sigma: RMS per internal sample) of a window's mean."""
        return math.sqrt(self._factor(self.frames(duration_s) * self.decimation))

    def frame_factor(self):
        """RMS of one frame / sigma."""
        return math.sqrt(self._factor(self.decimation))

    def effective_frames(self, duration_s):
        """Independent frames a window is worth: N / tau, tau the integrated autocorrelation time."""
        return (self.frame_factor() / self.mean_factor(duration_s)) ** 2


@dataclasses.dataclass(frozen=True)
class NoiseFigures:
    """White noise per triad axis (RMS per internal sample, in g or deg/s), the chain, and where they came from."""

    rms: Mapping[str, tuple]          # triad name -> (x, y, z)
    window: WindowNoise
    source: str

    def sem(self, triad, duration_s):
        """The predicted standard error of a window's mean, per axis."""
        return np.asarray(self.rms[triad], dtype=float) * self.window.mean_factor(duration_s)


def _sensor_overrides(entries, where):
    """'sensor=rms' entries of the bridge's sensor_noise parameter."""
    out = {}
    for entry in entries or []:
        if entry in ("", None):
            continue
        name, sep, value = str(entry).partition("=")
        number = finite_number(_float_or_none(value)) if sep else None
        if not sep or number is None or number < 0:
            raise NoiseError(f"{where}.sensor_noise: {brief(entry)} (allowed: 'sensor=rms', rms >= 0)")
        out[name.strip()] = float(number)
    return out


def _float_or_none(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def from_bridge(layout, bridge_parameters=None, source="imu_bridge parameters", window=None):
    """Noise figures from the bridge's parameters: kind defaults, then per-sensor overrides, per field."""
    params = dict(bridge_parameters or {})
    by_kind = {}
    for kind, key, old in (("accel", "accel_noise_g", "accel_noise"), ("gyro", "gyro_noise_deg_s", "gyro_noise")):
        value = params.get(key, params.get(old, DEFAULT_RMS[kind]))
        if finite_number(value) is None or value < 0:
            raise NoiseError(f"{source}.{key}: {brief(value)} (allowed: a number >= 0)")
        by_kind[kind] = float(value)
    overrides = _sensor_overrides(params.get("sensor_noise"), source)
    rms = {}
    for name, triad in layout.triads.items():
        rms[name] = tuple(overrides.get(layout.field(f).sensor, by_kind[triad.kind]) for f in triad.fields)
    return NoiseFigures(rms, window or WindowNoise(layout.rate_hz), source)


def _density_entry(value, where, unit):
    """A white-noise density: a number, or a mapping with `density` (one number or [x, y, z])."""
    if isinstance(value, dict):
        unknown = sorted(set(value) - {"density"})
        if unknown or "density" not in value:
            raise NoiseError(f"{where}: expected {{density: ...}} (got keys {', '.join(map(str, value)) or 'none'})")
        value = value["density"]
    values = value if isinstance(value, list) else [value] * 3
    if len(values) != 3 or any(finite_number(v) is None or v < 0 for v in values):
        raise NoiseError(f"{where}.density: {brief(value)} (allowed: a number >= 0 or [x, y, z], {unit})")
    return tuple(float(v) for v in values)


def noise_from_mapping(data, layout, source="<noise>"):
    """Noise figures from a noise.yaml mapping (the subset of docs/planning.md, "Noise figures").

    accel / gyro: {density: N} per kind, triads: {name: {density: N or [x, y, z]}}, optional
    firmware: {internal_rate_hz, filter_cutoff_hz}. Densities are one-sided, in g/sqrt(Hz) and
    (deg/s)/sqrt(Hz) at the sensor; the RMS per internal sample is N sqrt(fs / 2).
    """
    if not isinstance(data, dict):
        raise NoiseError(f"{source}: expected a mapping with accel, gyro, triads or firmware")
    unknown = sorted(str(k) for k in set(data) - NOISE_KEYS)
    if unknown:
        raise NoiseError(f"{source}: unknown entry {', '.join(unknown)} (allowed: {', '.join(sorted(NOISE_KEYS))})")
    fw = data.get("firmware") or {}
    if not isinstance(fw, dict) or set(fw) - FIRMWARE_KEYS:
        raise NoiseError(f"{source}.firmware: expected a mapping of {', '.join(sorted(FIRMWARE_KEYS))}")
    chain = {}
    for key in FIRMWARE_KEYS & set(fw):
        if finite_number(fw[key]) is None or fw[key] <= 0:
            raise NoiseError(f"{source}.firmware.{key}: {brief(fw[key])} (allowed: a number > 0, Hz)")
        chain[key] = float(fw[key])
    try:
        window = WindowNoise(layout.rate_hz, **chain)
    except NoiseError as exc:
        raise NoiseError(f"{source}: {exc}") from None
    to_rms = math.sqrt(window.internal_rate_hz / 2.0)
    units = {"accel": "g/sqrt(Hz)", "gyro": "(deg/s)/sqrt(Hz)"}
    kinds = {}
    for kind in KINDS:
        if kind in data:
            kinds[kind] = _density_entry(data[kind], f"{source}.{kind}", units[kind])
    triads = data.get("triads") or {}
    if not isinstance(triads, dict):
        raise NoiseError(f"{source}.triads: expected a mapping of triad name -> {{density: ...}}")
    for name in triads:
        if name not in layout.triads:
            raise NoiseError(f"{source}.triads.{brief(name)}: not a triad of the layout "
                             f"(allowed: {', '.join(layout.triads)})")
    rms = {}
    for name, triad in layout.triads.items():
        if name in triads:
            density = _density_entry(triads[name], f"{source}.triads.{name}", units[triad.kind])
        elif triad.kind in kinds:
            density = kinds[triad.kind]
        else:
            raise NoiseError(f"{source}: no density for triad {name} (give {triad.kind}: {{density: ...}} "
                             f"or triads.{name})")
        rms[name] = tuple(d * to_rms for d in density)
    return NoiseFigures(rms, window, source)


def load_noise(path, layout):
    """Noise figures from a noise.yaml file."""
    path = pathlib.Path(path)
    try:
        data = parse_yaml(read_text(path, "noise file"), str(path))
    except InputError as exc:
        raise NoiseError(str(exc)) from None
    return noise_from_mapping(data, layout, str(path))


# --- the prediction ------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Window:
    """One planned observation window: a STATIC (accel) or a ROTATE (gyro) step, noise-free."""

    step: int
    kind: str                 # accel or gyro
    reference: np.ndarray     # what the ideal sensor reads (the run's reference), g or deg/s
    duration_s: float
    pose: Optional[tuple] = None
    speed: Optional[tuple] = None
    force: Optional[np.ndarray] = None


def nominal_observations(triad, windows: Sequence[Window], noise: NoiseFigures, nominal=None):
    """The observations a run would give of an ideal sensor: raw = N reference, sem as predicted.

    N (nominal, estimator.nominal_axes: raw axis i reads true axis j with sign N[i, j]) is the module's
    mounting, the identity when None. A parameter belongs to a raw axis, and how well a procedure determines
    it depends on the true direction that axis reads: a module turned on the board gets its own prediction.
    """
    mount = np.eye(3) if nominal is None else np.asarray(nominal, dtype=float)
    out = []
    for w in windows:
        ref = np.asarray(w.reference, dtype=float)
        out.append(Observation(step=w.step, kind=w.kind, triad=triad, reference=ref, raw=mount @ ref,
                               samples=noise.window.frames(w.duration_s), duration_s=w.duration_s,
                               sem=noise.sem(triad, w.duration_s), pose=w.pose, speed=w.speed, force=w.force))
    return out


def predict_triad(triad, windows, noise, options=SolveOptions(), nominal=None):
    """The estimator's fit of nominal observations: its 1-sigma is what a run of this design will report
    (for a module mounted as `nominal` says, the identity when None)."""
    return solve_triad(triad, nominal_observations(triad, windows, noise, nominal), options)


def parameter_sigmas(fit, units):
    """(label, sigma, unit) per parameter of a fit, in the units the report shows (mrad for misalignment)."""
    rows = [(f"bias {a}", fit["bias_sigma"][i], units) for i, a in enumerate("xyz")]
    rows += [(f"scale {a}", fit["scale_sigma"][i], "1") for i, a in enumerate("xyz")]
    mis = np.asarray(fit["misalignment_sigma"])
    rows += [(f"misalignment {'xyz'[i]}{'xyz'[j]}", mis[i, j] * 1e3, "mrad")
             for i in range(3) for j in range(3) if i != j]
    if fit.get("g_sensitivity_sigma") is not None:
        g = np.asarray(fit["g_sensitivity_sigma"])
        rows += [(f"g_sensitivity {'xyz'[i]}{'xyz'[j]}", g[i, j], f"{units}/g") for i in range(3) for j in range(3)]
    return [(label, float(s), unit) for label, s, unit in rows]
