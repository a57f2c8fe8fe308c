"""The IEEE Std 952 noise terms from an Allan deviation: white noise, bias instability, random walk, each with its uncertainty and tau range.

The Allan variance of the three terms adds up: AVAR(tau) = N^2 / tau + (0.664 B)^2 + K^2 tau / 3, linear
in N^2, B^2 and K^2. They are fitted together by weighted non-negative least squares on the octave taus
(m = 2^k, nearly independent), each point weighted by its variance 2 AVAR^2 / edf (AVAR of the fitted model,
iterated), from twice the tau of the curve's first peak (below it: the firmware's low-pass filter) to the
last tau with edf >= 2. A term in 1/tau^2 of either sign takes up what is left of the filter (negative)
and quantisation noise (positive) at the short taus. N is the -1/2 line read at tau = 1 s, K the +1/2 line read at tau = 3 s, B the
flat part divided by 0.664. A term's tau range is where it is at least half of the model.
See docs/noise.md.
"""

from __future__ import annotations

import dataclasses
from typing import Optional

import numpy as np
from scipy.optimize import nnls

from imu_noise.allan import AllanDeviation, edf_overlapping, local_slope

FLICKER = 0.664              # ADEV floor of flicker (bias instability) noise / B: sqrt(2 ln 2 / pi)
TERMS = ("white_noise", "bias_instability", "random_walk")
# The octave taus are not independent (overlapping windows): the least-squares sigmas are too small by about
# this factor (Monte Carlo on simulated white + flicker + random walk noise, 64 channels, 3 h: rms z-scores
# 1.6 to 2.7 without it; docs/noise.md).
SIGMA_FACTOR = 2.5


@dataclasses.dataclass
class Term:
    """One fitted term: value and 1-sigma in the channel's unit (per sqrt(Hz), plain, per sqrt(s))."""

    value: float
    sigma: float
    tau_range_s: Optional[tuple]   # (first, last) tau where it is >= half the model, None: nowhere

    def as_dict(self, factor=1.0):
        rng = None if self.tau_range_s is None else [float(self.tau_range_s[0]), float(self.tau_range_s[1])]
        return {"value": float(self.value * factor), "sigma": float(self.sigma * factor), "tau_range_s": rng}


@dataclasses.dataclass
class NoiseFit:
    white_noise: Term          # N: unit / sqrt(Hz) (= unit sqrt(s)): angle / velocity random walk
    bias_instability: Term     # B: unit
    random_walk: Term          # K: unit / sqrt(s): rate / acceleration random walk
    fit_tau_s: tuple           # the taus the fit used
    points: int

    def model_adev(self, tau):
        tau = np.asarray(tau, dtype=float)
        return np.sqrt(self.white_noise.value ** 2 / tau + (FLICKER * self.bias_instability.value) ** 2
                       + self.random_walk.value ** 2 * tau / 3.0)


def fit_channel(dev: AllanDeviation, c: int) -> NoiseFit:
    """Fits the three terms to channel c of an Allan deviation."""
    tau, adev = dev.tau, dev.adev[:, c]
    octave = (dev.m & (dev.m - 1)) == 0
    slope = local_slope(tau, adev)
    rising = np.nonzero(slope > 0)[0]
    # A filtered stream rises to a peak first (the filter's time constant); an unfiltered one falls at once.
    first = tau[0] if not len(rising) or rising[0] > 0 else 2.0 * tau[np.argmax(slope <= 0)]
    n_phase = dev.samples + 1
    edf_white = np.array([edf_overlapping(n_phase, m, -0.5) for m in dev.m])
    use = octave & (tau >= first) & (edf_white >= 2) & (adev > 0)
    t, y, ms = tau[use], adev[use] ** 2, dev.m[use]
    if len(t) < 3:
        if not (slope <= 0).any():
            raise ValueError(f"{dev.names[c]}: the deviation never falls with tau: not a recording at rest "
                             f"(the noise needs the sensor still, e.g. the procedure noise.yaml)")
        raise ValueError(f"{dev.names[c]}: too short a recording for a noise fit ({len(t)} usable taus from "
                         f"{first:.3g} s on)")
    design = np.column_stack([1.0 / t, np.full(len(t), FLICKER ** 2), t / 3.0, 1.0 / t ** 2, -1.0 / t ** 2])
    model = y.copy()
    for _ in range(4):
        slope_m = local_slope(t, np.sqrt(model))
        edf = np.array([edf_overlapping(n_phase, m, s) for m, s in zip(ms, slope_m)])
        sd = np.sqrt(2.0 / edf) * model
        coef, _ = nnls(design / sd[:, None], y / sd)
        model = np.maximum(design @ coef, 1e-300)
    weighted = design / sd[:, None]
    active = coef > 0
    cov = np.zeros((5, 5))
    # Points scattered beyond their variances (the model's shape is not the data's): sigmas widened by the
    # Birge ratio, so a fitted term is never more certain than the fit is good.
    dof = max(1, len(t) - int(active.sum()))
    birge = max(1.0, float(np.sum(((y - model) / sd) ** 2)) / dof)
    if active.any():
        sub = weighted[:, active]
        cov_active = np.linalg.pinv(sub.T @ sub)
        idx = np.nonzero(active)[0]
        cov[np.ix_(idx, idx)] = cov_active * birge
    # Without the term (nnls put it at 0): its sigma is that of its coefficient alone, as an upper scale.
    for j in np.nonzero(~active[:3])[0]:
        col = weighted[:, j]
        cov[j, j] = birge / float(col @ col)
    terms = []
    parts = design * coef
    for j in range(3):
        value = float(np.sqrt(coef[j]))
        var = cov[j, j] * SIGMA_FACTOR ** 2
        # sigma of sqrt(c): dc / (2 sqrt(c)); at c = 0 the bound sqrt(sigma_c).
        sigma = float(np.sqrt(var) / (2 * value)) if value > 0 else float(var ** 0.25)
        dominant = parts[:, j] >= 0.5 * model
        span = (float(t[dominant][0]), float(t[dominant][-1])) if dominant.any() else None
        terms.append(Term(value, sigma, span))
    return NoiseFit(*terms, fit_tau_s=(float(t[0]), float(t[-1])), points=int(len(t)))
