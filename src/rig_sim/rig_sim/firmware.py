"""The interface firmware's signal chain as the simulator runs it: 2nd-order Butterworth low-pass, then decimation by averaging."""

import math

import numpy as np

from rig_sim.iir import lfilter, lfilter_zi


def butterworth2(cutoff_hz, rate_hz):
    """(b, a) of the bilinear-transform 2nd-order Butterworth of docs/sensor-unit.md."""
    k = math.tan(math.pi * cutoff_hz / rate_hz)
    n = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
    b0 = k * k * n
    return (np.array([b0, 2 * b0, b0]),
            np.array([1.0, 2 * (k * k - 1) * n, (1 - math.sqrt(2.0) * k + k * k) * n]))


class FirmwareChain:
    """Filters every channel at the internal rate and averages groups of `decimation` samples."""

    def __init__(self, cutoff_hz, rate_hz, decimation):
        self.b, self.a = butterworth2(cutoff_hz, rate_hz)
        self.decimation = int(decimation)
        self._state = None

    def reset(self, sample):
        """Starts from steady state at a sample (no start-up transient), as the firmware's reset(sample)."""
        sample = np.asarray(sample, dtype=float)
        self._state = lfilter_zi(self.b, self.a)[:, None] * sample[None, :]

    def process(self, samples):
        """samples (n, channels), n a multiple of the decimation -> frames (n / decimation, channels)."""
        samples = np.asarray(samples, dtype=float)
        if self._state is None:
            self.reset(samples[0])
        filtered, self._state = lfilter(self.b, self.a, samples, zi=self._state)
        frames = filtered.shape[0] // self.decimation
        return filtered[:frames * self.decimation].reshape(frames, self.decimation, -1).mean(axis=1)
