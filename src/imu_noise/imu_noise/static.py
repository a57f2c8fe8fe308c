"""Static detection from raw data alone: a variance detector on the accelerometer with an automatically chosen threshold (as imu_tk does).

The score of a sample is the norm of the three accelerometer axes' variances over a centred window
(window_s); a sample is static when the score is below k times the score at rest: the 10th percentile of
the recording's scores (imu_tk takes the initial rest's; a run on the table starts with HOME, moving, so
the quietest tenth of the recording stands in for it: at least that much of any calibration is at rest). `choose_threshold` tries k = 1 .. 10 and keeps the one whose static
intervals give the smallest accelerometer calibration residual (imu_noise.table_free). See docs/noise.md.
"""

from __future__ import annotations

import numpy as np

WINDOW_S = 1.0
INIT_S = 10.0
MIN_STATIC_S = 1.5


def variance_score(accel, rate_hz, window_s=WINDOW_S):
    """Per sample: the norm of the per-axis variances over a centred window of window_s."""
    accel = np.asarray(accel, dtype=float)
    n = len(accel)
    w = max(3, int(round(window_s * rate_hz)) | 1)
    half = w // 2
    x = accel - accel.mean(axis=0)
    c1 = np.vstack([np.zeros((1, 3)), np.cumsum(x, axis=0)])
    c2 = np.vstack([np.zeros((1, 3)), np.cumsum(x * x, axis=0)])
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) + half + 1, 0, n)
    count = (hi - lo)[:, None]
    mean = (c1[hi] - c1[lo]) / count
    var = np.maximum((c2[hi] - c2[lo]) / count - mean * mean, 0.0)
    return np.sqrt((var * var).sum(axis=1))


def intervals(static, rate_hz, min_s=MIN_STATIC_S):
    """[(first, last + 1)] sample ranges of the runs of True at least min_s long."""
    static = np.asarray(static, dtype=bool)
    edges = np.diff(np.concatenate([[0], static.astype(np.int8), [0]]))
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    keep = (ends - starts) >= min_s * rate_hz
    return [(int(a), int(b)) for a, b in zip(starts[keep], ends[keep])]


def init_score(score, rate_hz, init_s=INIT_S):
    """The score at rest: the 10th percentile of the scores (not below the median of a still recording's)."""
    return float(np.percentile(score, 10))


def static_intervals(accel, rate_hz, k=None, window_s=WINDOW_S, init_s=INIT_S, min_s=MIN_STATIC_S):
    """The static intervals of a recording at threshold k x the initial rest's score (k None: chosen, see above)."""
    score = variance_score(accel, rate_hz, window_s)
    if k is None:
        k = choose_threshold(accel, rate_hz, score, init_s, min_s)[0]
    return intervals(score < k * init_score(score, rate_hz, init_s), rate_hz, min_s)


def choose_threshold(accel, rate_hz, score=None, init_s=INIT_S, min_s=MIN_STATIC_S, gravity=1.0):
    """(k, intervals): the k in 1..10 whose intervals (>= 9 of them) fit |a| = g best."""
    from imu_noise.table_free import fit_accelerometer, TableFreeError

    score = variance_score(accel, rate_hz) if score is None else score
    base = init_score(score, rate_hz, init_s)
    best = None
    for k in range(1, 11):
        found = intervals(score < k * base, rate_hz, min_s)
        if len(found) < 9:
            continue
        means = np.array([np.asarray(accel[a:b]).mean(axis=0) for a, b in found])
        try:
            fit = fit_accelerometer(means, gravity)
        except TableFreeError:
            continue
        if best is None or fit.rms < best[0]:
            best = (fit.rms, k, found)
    if best is None:
        raise ValueError("no threshold of 1 to 10 times the score at rest gives 9 static intervals "
                         "(the recording must start at rest and hold >= 9 orientations)")
    return best[1], best[2]


def moving_windows(accel, rate_hz, windows, k=3.0, init=None):
    """Indices of the windows [(first, last + 1)] whose accelerometer moved: score above k x the rest's score.

    init: the score of a known rest (default: the median score of the windows themselves)."""
    score = variance_score(accel, rate_hz)
    scores = [float(np.max(score[a:b])) if b > a else 0.0 for a, b in windows]
    base = init if init is not None else float(np.median([np.median(score[a:b]) for a, b in windows if b > a]))
    return [i for i, s in enumerate(scores) if s > k * base]


def window_motion(run_path, k=10.0):
    """[(step, command, score / rest score, moved)] for every STATIC and ROTATE window of an autocal run.

    STATIC: the accelerometer's variance score (the first accel triad of the layout); ROTATE: the gyro's
    (the first gyro triad), which a steady rotation keeps at its rest level. The rest: the 10th percentile
    of the run's scores. moved: the window's largest score above k times the rest's."""
    from autocal_core.recording import read_run

    run = read_run(run_path)
    if run.layout is None or not len(run.counters):
        return []
    names = run.field_names
    rate = run.layout.rate_hz
    out = []
    triads = {kind: next((t for t in run.layout.triads.values() if t.kind == kind), None) for kind in ("accel", "gyro")}
    data, rests = {}, {}
    for kind, triad in triads.items():
        if triad is not None:
            data[kind] = run.values[:, [names.index(f) for f in triad.fields]]
            rests[kind] = float(np.percentile(variance_score(data[kind], rate), 10))
    for spec in run.windows:
        kind = spec.get("kind")
        if kind not in data or "first_counter" not in spec:
            continue
        inside = (run.counters >= spec["first_counter"]) & (run.counters <= spec["last_counter"])
        if inside.sum() < 3:
            continue
        # The score from the window's own samples: the moves and ramps around it are not its motion.
        score = variance_score(data[kind][inside], rate, min(WINDOW_S, inside.sum() / rate / 2))
        rest = rests[kind]
        ratio = float(score.max() / rest) if rest > 0 else float("inf")
        out.append((int(spec.get("step", -1)), "STATIC" if kind == "accel" else "ROTATE", ratio, ratio > k))
    return out
