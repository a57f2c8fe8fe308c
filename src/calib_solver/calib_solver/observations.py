"""Observations: the solver's input contract (CSV) and the averaging of a window of raw frames into one.

An observation is one averaged reading of a triad against its known true value. The same
`average_window` runs online (the sequencer) and offline (recalibration from a bag), so both
produce identical numbers from identical frames.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import pathlib
from typing import Iterable, Optional, Sequence

import numpy as np
from autocal_core.layout import NAME
from autocal_core.yamlfile import InputError, brief, one_line, read_text

KINDS = ("accel", "gyro", "gyro_angle")
# The triad kind each observation kind calibrates, and the triad's units.
TRIAD_KIND = {"accel": "accel", "gyro": "gyro", "gyro_angle": "gyro"}
UNITS = {"accel": "g", "gyro": "deg/s"}

REQUIRED_COLUMNS = ("step", "kind", "triad", "ref_x", "ref_y", "ref_z",
                    "raw_x", "raw_y", "raw_z", "samples", "duration_s")
# Optional columns, in the order they are written. pose/speed let the solver add Earth rate,
# force lets it fit the gyro's g-sensitivity.
OPTIONAL_COLUMNS = ("temperature", "std_x", "std_y", "std_z", "sem_x", "sem_y", "sem_z",
                    "pose_ia", "pose_oa", "speed_ia", "speed_oa",
                    "force_x", "force_y", "force_z")
AXES = ("x", "y", "z")
# No reading, duration or count of this rig comes near; beyond it a value is garbage, and squaring it in the
# solver would overflow into a calibration of NaN.
MAX_ABS = 1e9


class ObservationError(ValueError):
    """An observation file or window that breaks the contract; the message (one line) names where."""

    def __init__(self, message):
        super().__init__(one_line(message))


@dataclasses.dataclass(frozen=True)
class WindowAverage:
    """The average of a window of frames: mean, sample std, honest sem and effective sample size."""

    mean: np.ndarray
    std: np.ndarray
    sem: np.ndarray
    samples: int
    effective_samples: np.ndarray


@dataclasses.dataclass
class Observation:
    """One averaged reading of a triad (raw) against its true value (reference).

    kind `accel` (g) and `gyro` (deg/s) hold averages; `gyro_angle` holds the angle (deg)
    integrated over `duration_s`, both for the reference and the raw reading (a hand turn
    is known by its total angle, not by its rate).
    """

    step: int
    kind: str
    triad: str
    reference: np.ndarray
    raw: np.ndarray
    samples: int
    duration_s: float
    temperature: Optional[float] = None
    std: Optional[np.ndarray] = None
    sem: Optional[np.ndarray] = None
    pose: Optional[tuple] = None      # (theta_ia, theta_oa) at the start of the window, deg
    speed: Optional[tuple] = None     # (rate_ia, rate_oa) during the window, deg/s
    force: Optional[np.ndarray] = None  # true specific force during a gyro observation, g

    def __post_init__(self):
        self.reference = np.asarray(self.reference, dtype=float).reshape(3)
        self.raw = np.asarray(self.raw, dtype=float).reshape(3)
        for name in ("std", "sem", "force"):
            value = getattr(self, name)
            if value is not None:
                setattr(self, name, np.asarray(value, dtype=float).reshape(3))

    @property
    def triad_kind(self):
        return TRIAD_KIND[self.kind]

    def as_rate(self):
        """The observation as a mean (gyro_angle divided by its duration); others unchanged."""
        if self.kind != "gyro_angle":
            return self
        t = self.duration_s
        return dataclasses.replace(
            self, kind="gyro", reference=self.reference / t, raw=self.raw / t,
            std=self.std, sem=None if self.sem is None else self.sem / t)


# --- averaging a window -----------------------------------------------------------------

def integrated_autocorrelation_time(x):
    """tau = 1 + 2 sum rho_k by Geyer's initial monotone sequence (at least 1: never optimistic).

    Var(mean) = tau sigma^2 / N for a stationary series; white noise gives tau = 1, the
    filtered and decimated frames of the sensor unit about 5 (sigma/sqrt(N) under-states the
    spread of an average by sqrt(tau)).
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 4:
        return 1.0
    d = x - x.mean()
    var = float(d @ d) / n
    if var <= 0.0:
        return 1.0
    size = 1 << int(2 * n - 1).bit_length()
    spectrum = np.fft.rfft(d, size)
    acov = np.fft.irfft(spectrum * np.conj(spectrum), size)[:n] / n
    rho = acov / acov[0]
    # Pairs Gamma_m = rho_2m + rho_2m+1 are positive and decreasing for a reversible chain;
    # stop at the first non-positive pair and force monotonicity (Geyer 1992).
    pairs = rho[: 2 * (n // 2)].reshape(-1, 2).sum(axis=1)
    positive = np.nonzero(pairs <= 0.0)[0]
    m = int(positive[0]) if positive.size else pairs.size
    gamma = np.minimum.accumulate(pairs[:m])
    tau = -1.0 + 2.0 * float(gamma.sum())
    return max(tau, 1.0)


def average_window(samples):
    """Mean, sample std, sem honest for correlated samples, and effective N of an N x 3 window.

    Frames must be in order (the correlation is estimated along the window). A window of one
    frame has no spread estimate: std and sem are NaN.
    """
    data = np.asarray(samples, dtype=float)
    if data.ndim != 2 or data.shape[1] != 3:
        raise ObservationError(f"window: expected an N x 3 array of frames, got shape {data.shape}")
    n = data.shape[0]
    if n == 0:
        raise ObservationError("window: no frames to average")
    if not np.all(np.isfinite(data)):
        bad = int(np.nonzero(~np.all(np.isfinite(data), axis=1))[0][0])
        raise ObservationError(f"window: frame {bad} holds a non-finite value")
    mean = data.mean(axis=0)
    if n < 2:
        nan = np.full(3, np.nan)
        return WindowAverage(mean, nan, nan, n, np.ones(3))
    std = data.std(axis=0, ddof=1)
    tau = np.array([integrated_autocorrelation_time(data[:, k]) for k in range(3)])
    # The spread about the window's own mean misses the mean's own variance: for correlated
    # samples E[std^2] = sigma^2 (1 - tau/N) / (1 - 1/N), so correct for it (exact for white noise).
    shrink = np.clip((1.0 - tau / n) / (1.0 - 1.0 / n), 0.5, 1.0)
    sem = std * np.sqrt(tau / n / shrink)
    return WindowAverage(mean, std, sem, n, n / tau)


def observation_from_window(step, kind, triad, reference, samples, rate_hz, temperature=None,
                            pose=None, speed=None, force=None):
    """An observation from a window of raw frames (N x 3, in order) at the frame rate.

    For `gyro_angle` the reference is the turn's total angle (deg) and the raw reading is the
    frames integrated over the window (mean x duration).
    """
    if kind not in KINDS:
        raise ObservationError(f"observation kind {kind!r}: allowed {', '.join(KINDS)}")
    if not rate_hz > 0:
        raise ObservationError(f"rate_hz {rate_hz!r}: must be > 0")
    avg = average_window(samples)
    duration = avg.samples / float(rate_hz)
    raw, sem = avg.mean, avg.sem
    if kind == "gyro_angle":
        raw, sem = raw * duration, sem * duration
    return Observation(step=int(step), kind=kind, triad=str(triad), reference=reference, raw=raw,
                       samples=avg.samples, duration_s=duration, temperature=temperature,
                       std=avg.std, sem=sem, pose=pose, speed=speed, force=force)


# --- the CSV contract ------------------------------------------------------------------

def _fmt(value):
    return "" if value is None or (isinstance(value, float) and math.isnan(value)) else repr(float(value))


def _row(obs):
    row = {"step": str(obs.step), "kind": obs.kind, "triad": obs.triad,
           "samples": str(obs.samples), "duration_s": _fmt(obs.duration_s),
           "temperature": _fmt(obs.temperature)}
    for i, axis in enumerate(AXES):
        row[f"ref_{axis}"] = _fmt(obs.reference[i])
        row[f"raw_{axis}"] = _fmt(obs.raw[i])
        row[f"std_{axis}"] = "" if obs.std is None else _fmt(obs.std[i])
        row[f"sem_{axis}"] = "" if obs.sem is None else _fmt(obs.sem[i])
        row[f"force_{axis}"] = "" if obs.force is None else _fmt(obs.force[i])
    row["pose_ia"], row["pose_oa"] = ("", "") if obs.pose is None else map(_fmt, obs.pose)
    row["speed_ia"], row["speed_oa"] = ("", "") if obs.speed is None else map(_fmt, obs.speed)
    return row


def dumps(observations: Iterable[Observation]) -> str:
    """The observation file's text: required columns, then every optional column any row uses."""
    observations = list(observations)
    rows = [_row(o) for o in observations]
    used = [c for c in OPTIONAL_COLUMNS if any(r[c] != "" for r in rows)]
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=list(REQUIRED_COLUMNS) + used, lineterminator="\n",
                            extrasaction="ignore")
    writer.writeheader()
    writer.writerows(rows)
    return out.getvalue()


def write(path, observations: Iterable[Observation]):
    """Writes the observation file (atomically: a reader never sees half a file)."""
    path = pathlib.Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(dumps(observations))
    tmp.replace(path)
    return path


def _number(text, where, column, integer=False, positive=False, optional=False):
    text = (text or "").strip()
    if text == "":
        if optional:
            return None
        raise ObservationError(f"{where}, column {column}: empty (a number is required)")
    try:
        value = int(text) if integer else float(text)
    except ValueError:
        kind = "an integer" if integer else "a number"
        raise ObservationError(f"{where}, column {column}: {brief(text)} is not {kind}") from None
    if not math.isfinite(value):
        raise ObservationError(f"{where}, column {column}: {brief(text)} is not finite")
    if abs(value) > MAX_ABS:
        raise ObservationError(f"{where}, column {column}: {brief(text)} is out of range "
                               f"(allowed: |value| <= {MAX_ABS:g})")
    if positive and value <= 0:
        raise ObservationError(f"{where}, column {column}: {brief(text)} must be > 0")
    return value


def _vector(row, prefix, where, optional=False):
    cols = [f"{prefix}_{a}" for a in AXES]
    values = [_number(row.get(c), where, c, optional=optional) for c in cols]
    present = [v is not None for v in values]
    if not any(present):
        return None
    if not all(present):
        missing = [c for c, p in zip(cols, present) if not p]
        raise ObservationError(f"{where}, column {missing[0]}: empty while "
                               f"{', '.join(c for c, p in zip(cols, present) if p)} is given")
    return np.array(values)


def _pair(row, names, where):
    values = [_number(row.get(c), where, c, optional=True) for c in names]
    if all(v is None for v in values):
        return None
    if any(v is None for v in values):
        raise ObservationError(f"{where}, columns {' and '.join(names)}: give both or neither")
    return tuple(values)


def loads(text: str, source="<observations>") -> list:
    """Parses an observation file's text; errors name the file, the line and the column."""
    reader = csv.DictReader(io.StringIO(text, newline=""), strict=True)
    try:
        return _rows(reader, source)
    except csv.Error as exc:  # a quote left open, a field past the csv module's size limit
        raise ObservationError(f"{source}: line {reader.reader.line_num}: not CSV: {exc}") from None


def _rows(reader, source):
    header = reader.fieldnames or []
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise ObservationError(f"{source}: missing column(s) {', '.join(missing)} "
                               f"(required: {', '.join(REQUIRED_COLUMNS)})")
    unknown = [brief(c) for c in header if c not in REQUIRED_COLUMNS + OPTIONAL_COLUMNS]
    if unknown:
        raise ObservationError(f"{source}: unknown column(s) {', '.join(unknown[:5])} "
                               f"(optional: {', '.join(OPTIONAL_COLUMNS)})")
    repeated = sorted({c for c in header if header.count(c) > 1})
    if repeated:
        raise ObservationError(f"{source}: column(s) {', '.join(repeated)} given twice")
    observations = []
    for row in reader:
        where = f"{source}: line {reader.line_num}"
        if None in row:
            raise ObservationError(f"{where}: more values than columns")
        kind = (row["kind"] or "").strip()
        if kind not in KINDS:
            raise ObservationError(f"{where}, column kind: {brief(kind)} (allowed: {', '.join(KINDS)})")
        triad = (row["triad"] or "").strip()
        if not triad:
            raise ObservationError(f"{where}, column triad: empty (the layout's triad name)")
        if not NAME.match(triad):
            raise ObservationError(f"{where}, column triad: {brief(triad)} is not a triad name "
                                   f"(letter, then letters, digits or _)")
        samples = _number(row["samples"], where, "samples", integer=True, positive=True)
        obs = Observation(
            step=_number(row["step"], where, "step", integer=True),
            kind=kind, triad=triad,
            reference=_vector(row, "ref", where), raw=_vector(row, "raw", where),
            samples=samples,
            duration_s=_number(row["duration_s"], where, "duration_s", positive=True),
            temperature=_number(row.get("temperature"), where, "temperature", optional=True),
            std=_vector(row, "std", where, optional=True),
            sem=_vector(row, "sem", where, optional=True),
            pose=_pair(row, ("pose_ia", "pose_oa"), where),
            speed=_pair(row, ("speed_ia", "speed_oa"), where),
            force=_vector(row, "force", where, optional=True))
        for name in ("std", "sem"):
            value = getattr(obs, name)
            if value is not None and np.any(value < 0):
                axis = AXES[int(np.nonzero(value < 0)[0][0])]
                raise ObservationError(f"{where}, column {name}_{axis}: must be >= 0")
        observations.append(obs)
    if not observations:
        raise ObservationError(f"{source}: no observations (only a header)")
    return observations


def read(path) -> list:
    """Reads and validates an observation file."""
    path = pathlib.Path(path)
    try:
        text = read_text(path, "observation file")
    except InputError as exc:
        raise ObservationError(str(exc)) from None
    return loads(text, source=str(path))


def by_triad(observations: Sequence[Observation]) -> dict:
    """Observations grouped by triad name, in first-seen order."""
    groups = {}
    for obs in observations:
        groups.setdefault(obs.triad, []).append(obs)
    return groups
