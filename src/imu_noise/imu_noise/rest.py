"""The longest rest of a recording, found while it streams: the noise of a recording that moves is the noise of its quietest span.

An Allan deviation over a recording that moves measures the motion, not the sensor. While `analyse` streams
a recording, a RestTracker keeps, per chunk of CHUNK samples, every axis' mean and variance (a few numbers
per chunk: 3 h at 200 Hz is 9,400 chunks). A chunk moved when any axis' variance exceeds VARIANCE_K times
that axis' rest variance (the 10th percentile of its chunks') or its mean jumped from the previous chunk's by
more than JUMP_SIGMAS times the scatter of the still chunks' jumps. When no chunk moved the recording is one rest and is
used whole; otherwise the longest run of still chunks is the span to analyse (docs/noise.md).
"""

from __future__ import annotations

import numpy as np

CHUNK = 64
VARIANCE_K = 10.0
JUMP_SIGMAS = 20.0
MIN_REST_CHUNKS = 8


class RestTracker:
    """Chunk statistics of one stream's samples, fed block by block."""

    def __init__(self, channels):
        self.channels = channels
        self.pending = np.zeros((0, channels))
        self.means, self.variances = [], []

    def add(self, values):
        data = np.vstack([self.pending, values]) if len(self.pending) else np.asarray(values, dtype=float)
        whole = len(data) // CHUNK * CHUNK
        if whole:
            chunks = data[:whole].reshape(-1, CHUNK, self.channels)
            self.means.extend(chunks.mean(axis=1))
            self.variances.extend(chunks.var(axis=1))
        self.pending = data[whole:]

    def moved(self):
        """Per chunk: True where the stream moved (see the module's docstring)."""
        if not self.means:
            return np.zeros(0, dtype=bool)
        means, variances = np.array(self.means), np.array(self.variances)
        # A quantised axis can have chunks of zero variance: its rest is at least a hundredth of the median's.
        rest = np.maximum(np.maximum(np.percentile(variances, 10, axis=0), 1e-2 * np.median(variances, axis=0)),
                          np.finfo(float).tiny)
        moved = (variances > VARIANCE_K * rest).any(axis=1)
        jumps = np.abs(np.diff(means, axis=0))
        # The firmware's filter correlates samples, so a chunk mean scatters more than sqrt(var / CHUNK):
        # the scatter of still chunks' jumps measured (their 25th percentile is 0.319 sigma of a normal).
        scatter = np.sqrt(2.0 * rest / CHUNK)
        if len(jumps) >= 8:
            scatter = np.maximum(scatter, np.percentile(jumps, 25, axis=0) / 0.319)
        jump = jumps > JUMP_SIGMAS * scatter
        moved[1:] |= jump.any(axis=1)
        return moved

    def rest_span(self):
        """(first, end) sample range of the longest rest, or None when the recording never moved."""
        moved = self.moved()
        if not moved.any():
            return None
        still = np.concatenate([[0], (~moved).astype(np.int8), [0]])
        edges = np.diff(still)
        starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
        a = b = 0
        if len(starts):
            longest = int(np.argmax(ends - starts))
            # The chunks at either end can hold the end of a settling or the onset of a move: both left out.
            a, b = int(starts[longest]) + 1, int(ends[longest]) - 1
        if b - a < MIN_REST_CHUNKS:
            raise ValueError(f"the recording moves: its longest rest is {max(b - a, 0) * CHUNK} samples, a noise "
                             f"analysis needs at least {MIN_REST_CHUNKS * CHUNK} at rest (a recording at rest: "
                             f"the noise.yaml procedure or autocal record)")
        return a * CHUNK, b * CHUNK
