"""The overlapping Allan deviation of rate samples, accumulated block by block so a long recording never has to be in memory.

For tau = m tau0 the estimator is the overlapping one, sum over k of (x[k+2m] - 2 x[k+m] + x[k])^2 / (2 tau^2),
x the integrated samples (phase). For m below 2 * STRIDE_RATIO every k is used (exactly allantools' oadev);
above, k runs in steps of d = 2^floor(log2(m / STRIDE_RATIO)) (allantools' calc_adev_phase with that stride):
terms spaced d << m apart are nearly the same, so the loss of degrees of freedom is negligible, while
only the last 2m/d phase values of each stride need keeping. See docs/noise.md.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.stats import chi2

STRIDE_RATIO = 64            # m / d for the strided taus
PER_DECADE = 10              # taus per decade of m (the plots); fits use the octaves m = 2^k
ONE_SIGMA = 0.6826894921370859


def tau_grid(max_m=2 ** 40, per_decade=PER_DECADE):
    """(m, d) pairs: averaging factor and stride, m a multiple of d, increasing, each m once."""
    out, seen = [], set()
    exponent = 0.0
    while True:
        m = int(round(10 ** exponent))
        exponent += 1.0 / per_decade
        if m > max_m:
            break
        d = 1 if m < 2 * STRIDE_RATIO else 2 ** int(np.floor(np.log2(m / STRIDE_RATIO)))
        m = max(d, int(round(m / d)) * d)
        if m not in seen:
            seen.add(m)
            out.append((m, d))
    for k in range(41):                        # every octave, for the fits
        m = 2 ** k
        if m > max_m:
            break
        d = 1 if m < 2 * STRIDE_RATIO else m // STRIDE_RATIO
        if m not in seen:
            seen.add(m)
            out.append((m, d))
    return sorted(out)


class AllanAccumulator:
    """Feeds blocks of rate samples (n, channels) at a fixed rate; `result()` gives the deviation so far.

    Memory: a few kilobytes per channel and stride level, whatever the length of the recording.
    """

    def __init__(self, rate_hz, channels, max_m=2 ** 40):
        self.rate_hz = float(rate_hz)
        self.channels = int(channels)
        self.grid = tau_grid(max_m)
        self.levels = {}                      # d -> [(m, n = m / d, index into grid)]
        for i, (m, d) in enumerate(self.grid):
            self.levels.setdefault(d, []).append((m, m // d, i))
        self.tails = {d: np.zeros((0, self.channels)) for d in self.levels}
        self.sums = np.zeros((len(self.grid), self.channels))
        self.counts = np.zeros(len(self.grid), dtype=np.int64)
        self.samples = 0                      # rate samples fed; phase points = samples + 1
        self.offset = None                    # subtracted from every sample (the deviation does not see it)
        self.phase = np.zeros(self.channels)  # x at index `samples`

    def add(self, block):
        block = np.asarray(block, dtype=float)
        if block.ndim == 1:
            block = block[:, None]
        if block.shape[0] == 0:
            return
        if block.shape[1] != self.channels:
            raise ValueError(f"block of {block.shape[1]} channels, the accumulator has {self.channels}")
        if self.offset is None:
            self.offset = block.mean(axis=0)
        # Phase points with global indices samples+1 .. samples+n (index `samples` is already kept).
        x = self.phase + np.cumsum((block - self.offset) / self.rate_hz, axis=0)
        first_index = self.samples + 1
        if self.samples == 0:
            x = np.vstack([np.zeros((1, self.channels)), x])
            first_index = 0
        self.samples += block.shape[0]
        self.phase = x[-1].copy()
        for d, taus in self.levels.items():
            start = (-first_index) % d
            new = x[start::d]
            if new.shape[0] == 0:
                continue
            tail = self.tails[d]
            z = np.vstack([tail, new]) if tail.shape[0] else new
            for m, n, i in taus:
                lo = max(0, tail.shape[0] - 2 * n)
                if z.shape[0] - 2 * n <= lo:
                    continue
                a, b, c = z[lo:-2 * n], z[lo + n:z.shape[0] - n], z[lo + 2 * n:]
                diff = c - 2.0 * b + a
                self.sums[i] += np.einsum("ij,ij->j", diff, diff)
                self.counts[i] += diff.shape[0]
            keep = 2 * max(n for _, n, _ in taus)
            self.tails[d] = z[-keep:].copy()

    def result(self, names=None, min_terms=2):
        """The AllanDeviation of the samples fed so far (taus with at least min_terms terms)."""
        keep = self.counts >= min_terms
        m = np.array([g[0] for g in self.grid])[keep]
        stride = np.array([g[1] for g in self.grid])[keep]
        tau = m / self.rate_hz
        avar = self.sums[keep] / (2.0 * tau[:, None] ** 2 * self.counts[keep][:, None])
        names = list(names) if names is not None else [f"ch{i}" for i in range(self.channels)]
        return AllanDeviation(self.rate_hz, self.samples, m, stride, self.counts[keep], tau, np.sqrt(avar), names)


@dataclasses.dataclass
class AllanDeviation:
    """Overlapping Allan deviation per channel: adev[i, c] at tau[i], with its 1-sigma confidence interval."""

    rate_hz: float
    samples: int
    m: np.ndarray
    stride: np.ndarray
    terms: np.ndarray
    tau: np.ndarray
    adev: np.ndarray            # (taus, channels)
    names: list

    def channel(self, name):
        return self.adev[:, self.names.index(name)]

    def edf(self, c):
        """Equivalent degrees of freedom of each tau of channel c, for the noise type its local slope shows."""
        slope = local_slope(self.tau, self.adev[:, c])
        return np.array([edf_overlapping(self.samples + 1, m, s) for m, s in zip(self.m, slope)])

    def interval(self, c, level=ONE_SIGMA):
        """(low, high) deviation bounds of channel c: chi-squared with the edf, two-sided at `level`."""
        edf = self.edf(c)
        lo = self.adev[:, c] * np.sqrt(edf / chi2.ppf(0.5 + level / 2, edf))
        hi = self.adev[:, c] * np.sqrt(edf / chi2.ppf(0.5 - level / 2, edf))
        return lo, hi


def local_slope(tau, adev):
    """d log(adev) / d log(tau) at each tau (neighbours' central difference)."""
    if len(tau) < 2:
        return np.zeros(len(tau))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.gradient(np.log(np.maximum(adev, 1e-300)), np.log(tau))


def edf_overlapping(n_phase, m, slope):
    """Equivalent degrees of freedom of the overlapping Allan variance (the approximations of NIST SP 1065, table 5).

    The noise type is taken from the deviation's slope: -1/2 white FM (white noise of the rate), 0 flicker FM
    (bias instability), +1/2 random walk FM (rate random walk); -1 and steeper: white PM (quantisation, filtering).
    """
    n, m = float(n_phase), float(m)
    if n <= 2 * m + 1:
        return 1.0
    if slope < -0.75:
        edf = (n + 1) * (n - 2 * m) / (2 * (n - m))
    elif slope < -0.25:
        edf = (3 * (n - 1) / (2 * m) - 2 * (n - 2) / n) * 4 * m * m / (4 * m * m + 5)
    elif slope < 0.25:
        edf = 2 * (n - 2) ** 2 / (2.3 * n - 4.9) if m == 1 else 5 * n * n / (4 * m * (n + 3 * m))
    else:
        edf = (n - 2) / m * ((n - 1) ** 2 - 3 * m * (n - 1) + 4 * m * m) / (n - 3) ** 2
    return float(max(edf, 1.0))
