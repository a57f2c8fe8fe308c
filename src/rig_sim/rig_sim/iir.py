"""Recursive (IIR) filtering for the simulator: scipy.signal.lfilter, imported only when a block is long.

The running simulator filters one frame's internal samples at a time (10 of them), and importing
scipy.signal costs 0.6 to 0.8 s of CPU at the simulator's start, the critical path of every
calibration's start-up (its ports appear after it). A short block is filtered by a loop over its
samples, vectorised over the channels; a long one (offline generation, the Monte Carlo) by scipy.
Both are the transposed direct form II of scipy.signal.lfilter, so they agree to rounding.
"""

import numpy as np

SHORT = 256             # samples: up to this, the loop (a few microseconds per sample); beyond, scipy


def lfilter(b, a, x, zi):
    """scipy.signal.lfilter(b, a, x, axis=0, zi=zi) with a[0] == 1: (y, final state), x of shape (n, channels)."""
    x = np.asarray(x, dtype=float)
    if len(x) > SHORT:
        from scipy.signal import lfilter as scipy_lfilter
        return scipy_lfilter(b, a, x, axis=0, zi=zi)
    order = max(len(a), len(b)) - 1
    b = [float(v) for v in b] + [0.0] * (order + 1 - len(b))     # plain floats: a few us less per sample
    a = [float(v) for v in a] + [0.0] * (order + 1 - len(a))
    z = list(np.array(zi, dtype=float).reshape(order, *x.shape[1:]))
    y = np.empty_like(x)
    for k, xk in enumerate(x):
        yk = b[0] * xk + z[0]
        for i in range(order - 1):
            z[i] = b[i + 1] * xk - a[i + 1] * yk + z[i + 1]
        z[order - 1] = b[order] * xk - a[order] * yk
        y[k] = yk
    return y, np.array(z)


def lfilter_zi(b, a):
    """scipy.signal.lfilter_zi (a[0] == 1): the state of the filter at rest under a unit step input."""
    b = np.asarray(b, dtype=float)
    a = np.asarray(a, dtype=float)
    order = max(len(a), len(b)) - 1
    b = np.pad(b, (0, order + 1 - len(b)))
    a = np.pad(a, (0, order + 1 - len(a)))
    # (I - A^T) zi = b[1:] - a[1:] b[0], A the companion matrix of a (scipy's derivation).
    companion = np.zeros((order, order))
    companion[0] = -a[1:]
    companion[1:, :-1] += np.eye(order - 1)
    return np.linalg.solve(np.eye(order) - companion.T, b[1:] - a[1:] * b[0])
