"""A unit's history: each calibration against the one before, bias and scale changes in units and in sigmas.

The change of a parameter between two calibrations is significant against the combined
1-sigma of both, sqrt(s1^2 + s2^2); beyond DRIFT_SIGMA it is flagged as drift.
"""

from __future__ import annotations

import dataclasses
import math

DRIFT_SIGMA = 3.0
# How a change is shown: bias of an accelerometer in mg, of a gyro in deg/s; scale in ppm.
BIAS_SHOW = {"accel": (1000.0, "mg"), "gyro": (1.0, "deg/s")}
SCALE_SHOW = (1e6, "ppm")


@dataclasses.dataclass
class Change:
    """One parameter's change of one triad between two calibrations, per axis."""

    triad: str
    parameter: str          # bias or scale
    delta: list             # in the triad's units (bias) or dimensionless (scale); None where unknown
    sigma: list             # combined 1-sigma, same units; None where either calibration has none
    factor: float
    unit: str

    @property
    def sigmas(self):
        return [None if d is None or not s else abs(d) / s for d, s in zip(self.delta, self.sigma)]

    @property
    def drift(self):
        return any(n is not None and n > DRIFT_SIGMA for n in self.sigmas)

    def text(self):
        def value(d):
            return "?" if d is None else f"{d * self.factor:+.4g}"

        def nsig(n):
            return "?" if n is None else f"{n:.1f}"
        return (f"{self.parameter} [{' '.join(value(d) for d in self.delta)}] {self.unit} "
                f"({' '.join(nsig(n) for n in self.sigmas)} sigma)")


@dataclasses.dataclass
class Entry:
    record: object
    changes: list           # empty for the first calibration
    previous: object = None

    @property
    def drift(self):
        return [c for c in self.changes if c.drift]


def _vector(parameters, key):
    value = parameters.get(key)
    if not isinstance(value, list) or len(value) != 3:
        return [None, None, None]
    return [v if isinstance(v, (int, float)) and math.isfinite(v) else None for v in value]


def _change(name, kind, parameter, old, new):
    a, b = _vector(old.parameters, parameter), _vector(new.parameters, parameter)
    sa, sb = _vector(old.parameters, parameter + "_sigma"), _vector(new.parameters, parameter + "_sigma")
    delta = [None if x is None or y is None else y - x for x, y in zip(a, b)]
    sigma = [None if x is None or y is None else math.hypot(x, y) for x, y in zip(sa, sb)]
    factor, unit = BIAS_SHOW[kind] if parameter == "bias" else SCALE_SHOW
    return Change(name, parameter, delta, sigma, factor, unit)


def compare(old, new) -> list:
    """The bias and scale changes of every triad the two calibration records share."""
    before = {t.name: t for t in old.triads}
    changes = []
    for triad in new.triads:
        if triad.name in before and triad.kind in BIAS_SHOW:
            for parameter in ("bias", "scale"):
                changes.append(_change(triad.name, triad.kind, parameter, before[triad.name], triad))
    return changes


def history(records) -> list:
    """One Entry per calibration record (oldest first), each compared with the last usable one before it."""
    entries, previous = [], None
    for record in records:
        if record.status == "failed":
            entries.append(Entry(record, [], None))
            continue
        entries.append(Entry(record, compare(previous, record) if previous else [], previous))
        previous = record
    return entries


def line(entry) -> str:
    """The history line of one calibration: date, run, status, then each triad's change and drift flags."""
    r = entry.record
    head = f"{r.time[:19].replace('T', ' ')}  {r.run}  {r.status}"
    if r.status == "failed":
        return head + "  (no calibration)"
    if entry.previous is None:
        return head + "  first calibration"
    parts = []
    for triad in dict.fromkeys(c.triad for c in entry.changes):
        texts = [c.text() for c in entry.changes if c.triad == triad]
        parts.append(f"{triad}: {', '.join(texts)}")
    drift = entry.drift
    flag = ("  DRIFT " + ", ".join(f"{c.triad}.{c.parameter}" for c in drift)) if drift else ""
    return head + "  " + "; ".join(parts) + flag
