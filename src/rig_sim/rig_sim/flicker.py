"""Flicker (1/f) bias noise, the IEEE Std 952 bias instability B, as a bank of first-order Gauss-Markov processes.

Gauss-Markov processes with correlation times spread evenly in log over a band add up to a 1/f spectrum
(two-sided S(f) = B^2 / (2 pi f)) inside it, so the Allan deviation is flat at 0.664 B for taus well inside
the band. The amplitudes are normalised with the bank's exact Allan variance at the band's log-centre; the
processes start from their steady state (a stationary noise, no start-up drift). See docs/noise.md.
"""

import numpy as np

from rig_sim.iir import lfilter

FLICKER = 0.664              # sqrt(2 ln 2 / pi): the ADEV floor of flicker noise per unit of B
PER_DECADE = 2               # correlation times per decade of the band
DEFAULT_BAND_S = (0.005, 1.0e5)


def correlation_times(band_s=DEFAULT_BAND_S):
    lo, hi = (float(v) for v in band_s)
    count = max(2, int(round(np.log10(hi / lo) * PER_DECADE)) + 1)
    return np.geomspace(lo, hi, count)


def gauss_markov_avar(tau, sigma, t):
    """Allan variance of a first-order Gauss-Markov process (steady sigma, correlation time t) at tau."""
    x = np.asarray(tau, dtype=float) / t
    return sigma ** 2 / x ** 2 * (2 * x - 3 + 4 * np.exp(-x) - np.exp(-2 * x))


def bank_sigmas(b, band_s=DEFAULT_BAND_S):
    """Steady sigma of each process of the bank for bias instability b (one value, the unit's)."""
    times = correlation_times(band_s)
    centre = float(np.sqrt(times[0] * times[-1]))
    unit = sum(gauss_markov_avar(centre, 1.0, t) for t in times)
    return times, np.full(len(times), FLICKER * float(b) / np.sqrt(unit))


def bank_adev(tau, b, band_s=DEFAULT_BAND_S):
    """The exact Allan deviation of the bank (continuous time) at tau."""
    times, sigmas = bank_sigmas(b, band_s)
    return np.sqrt(sum(gauss_markov_avar(tau, s, t) for s, t in zip(sigmas, times)))


class FlickerBank:
    """Per channel flicker noise stepped at a fixed interval dt_s: `step(n)` gives the next n values (n, channels)."""

    def __init__(self, b, dt_s, rng, band_s=DEFAULT_BAND_S):
        self.b = np.atleast_1d(np.asarray(b, dtype=float))
        self.times, unit_sigmas = bank_sigmas(1.0, band_s)
        self.sigmas = unit_sigmas[:, None] * self.b[None, :]           # (processes, channels)
        self.phi = np.exp(-float(dt_s) / self.times)
        self.rng = rng
        self.state = rng.standard_normal(self.sigmas.shape) * self.sigmas  # steady state

    def step(self, n):
        out = np.zeros((n, len(self.b)))
        for i, phi in enumerate(self.phi):
            w = self.rng.standard_normal((n, len(self.b))) * self.sigmas[i] * np.sqrt(1 - phi * phi)
            y, _ = lfilter([1.0], [1.0, -phi], w, zi=(phi * self.state[i])[None, :])
            self.state[i] = y[-1]
            out += y
        return out
