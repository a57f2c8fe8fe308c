"""The calibration value object: every triad's correction, how to apply it, and its YAML file.

`true = matrix @ [raw_x, raw_y, raw_z, 1]` in the frame's units (g, deg/s). Optional terms,
applied only by consumers that know them: the gyro's g-sensitivity (`+ g_sensitivity @ f`,
f the true specific force in g) and a linear temperature term of bias
(`+ temperature.coefficient * (T - temperature.reference)`).
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import pathlib
from typing import Optional

import numpy as np
import yaml

from autocal_core.yamlfile import InputError, brief, finite_number, key_text, one_line, parse_yaml, read_text

FORMAT = "autocal-calibration/1"
KINDS = {"accel": "g", "gyro": "deg/s"}


class CalibrationError(ValueError):
    """A calibration file or object that breaks the contract; the message (one line) names file and entry."""

    def __init__(self, message):
        super().__init__(one_line(message))


@dataclasses.dataclass
class TriadCalibration:
    """One triad's correction plus, when it came from a fit, its parameters and quality."""

    kind: str
    matrix: np.ndarray
    units: str = ""
    g_sensitivity: Optional[np.ndarray] = None   # 3x3, deg/s per g (gyro only)
    temperature: Optional[dict] = None           # {reference: degC, coefficient: [3] per degC}
    fit: dict = dataclasses.field(default_factory=dict)  # parameters, sigmas, residuals, flags
    _rows: Optional[tuple] = dataclasses.field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise CalibrationError(f"kind {self.kind!r}: allowed {', '.join(KINDS)}")
        self.units = self.units or KINDS[self.kind]
        self.matrix = np.asarray(self.matrix, dtype=float).reshape(3, 4)
        if self.g_sensitivity is not None:
            self.g_sensitivity = np.asarray(self.g_sensitivity, dtype=float).reshape(3, 3)

    def apply(self, raw, temperature=None, force=None):
        """True values from raw readings (3 or N x 3), with the optional terms when given."""
        raw = np.asarray(raw, dtype=float)
        out = raw @ self.matrix[:, :3].T + self.matrix[:, 3]
        if self.g_sensitivity is not None and force is not None:
            out = out + np.asarray(force, dtype=float) @ self.g_sensitivity.T
        if self.temperature is not None and temperature is not None:
            dt = np.asarray(temperature, dtype=float) - self.temperature["reference"]
            out = out + np.multiply.outer(dt, np.asarray(self.temperature["coefficient"]))
        return out

    def apply_xyz(self, x, y, z):
        """True (x, y, z) of one sample from plain floats: the bridge's path, cheaper than numpy per sample.

        Applies the matrix only (the optional terms need the true force or a temperature).
        """
        if self._rows is None or self._rows[0] is not self.matrix:
            self._rows = (self.matrix, self.matrix[:, :3].tolist(), self.matrix[:, 3].tolist())
        _, ((a, b, c), (d, e, f), (g, h, i)), (bx, by, bz) = self._rows
        return (a * x + b * y + c * z + bx,
                d * x + e * y + f * z + by,
                g * x + h * y + i * z + bz)

    @property
    def rms_residual(self):
        """The fit's RMS residual per axis (three floats, NaN where the file has null), or None when it has none."""
        rms = self.fit.get("rms_residual")
        return None if rms is None else tuple(math.nan if r is None else float(r) for r in rms)

    @property
    def flags(self):
        return list(self.fit.get("flags") or [])


@dataclasses.dataclass
class Calibration:
    """The calibration of a unit: identity of unit/run/procedure and every triad's correction."""

    triads: dict
    unit: str = ""
    run: str = ""
    created: str = ""
    procedure: dict = dataclasses.field(default_factory=lambda: {"name": "", "sha256": ""})
    source: dict = dataclasses.field(default_factory=dict)
    options: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if not self.created:
            self.created = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")

    @classmethod
    def identity(cls, triad_kinds, **identity):
        """The calibration that changes nothing, for triads given as {name: kind}."""
        eye = np.hstack([np.eye(3), np.zeros((3, 1))])
        return cls({name: TriadCalibration(kind, eye.copy()) for name, kind in triad_kinds.items()},
                   **identity)

    def apply(self, triad, raw, temperature=None, force=None):
        """True values of one triad from its raw readings (3 or N x 3)."""
        if triad not in self.triads:
            raise CalibrationError(f"triad {triad!r}: not in the calibration "
                                   f"(has {', '.join(self.triads) or 'none'})")
        return self.triads[triad].apply(raw, temperature, force)

    def to_dict(self):
        return {
            "format": FORMAT, "unit": self.unit, "run": self.run, "created": self.created,
            "procedure": dict(self.procedure), "source": _plain(self.source),
            "options": _plain(self.options),
            "triads": {name: _triad_dict(t) for name, t in self.triads.items()},
        }

    def save(self, path):
        """Writes the calibration file atomically and returns its path."""
        return save(self, path)


def _plain(value):
    """numpy values to the plain Python types YAML writes (floats round-trip exactly)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return None if math.isnan(value) else value
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def _triad_dict(triad):
    out = {"kind": triad.kind, "units": triad.units, "matrix": _plain(triad.matrix)}
    if triad.g_sensitivity is not None:
        out["g_sensitivity"] = _plain(triad.g_sensitivity)
    if triad.temperature is not None:
        out["temperature"] = _plain(triad.temperature)
    out.update(_plain(triad.fit))
    out.setdefault("flags", [])
    return out


class _Dumper(getattr(yaml, "CSafeDumper", yaml.SafeDumper)):
    """libyaml's emitter when there is one (a long run's residuals are thousands of numbers)."""


def _flow_list(dumper, data):
    # Short numeric rows (matrix rows, xyz triples) read best on one line.
    flow = len(data) <= 4 and all(isinstance(v, (int, float)) or v is None for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_Dumper.add_representer(list, _flow_list)


def dumps(calibration):
    return yaml.dump(calibration.to_dict(), Dumper=_Dumper, sort_keys=False, width=120)


def save(calibration, path):
    """Writes a calibration file (atomically) and returns its path."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(dumps(calibration))
    tmp.replace(path)
    return path


# Beyond any correction (a gain of a million, an offset of a million g or deg/s: a layout's unit wrong by that
# much is still inside), and small enough that applying it to any float32 reading stays finite.
VALUE_LIMIT = 1e6
TEMPERATURE_RANGE_C = (-273.15, 1000.0)


def _matrix(value, rows, cols, where, limit=VALUE_LIMIT):
    """rows x cols plain numbers (lists of lists, as YAML has them), finite, |value| <= limit; else
    CalibrationError."""
    if not isinstance(value, list) or not all(isinstance(row, list) for row in value) \
            or len({len(row) for row in value}) > 1:
        raise CalibrationError(f"{where}: not a {rows} x {cols} matrix of numbers")
    shape = (len(value), len(value[0]) if value else 0)
    if shape != (rows, cols):
        raise CalibrationError(f"{where}: shape {shape}, expected {rows} rows of {cols} numbers")
    for i, row in enumerate(value):
        for v in row:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise CalibrationError(f"{where}: not a {rows} x {cols} matrix of numbers "
                                       f"(row {i} holds {brief(v)})")
            if finite_number(v) is None:
                raise CalibrationError(f"{where}: holds a non-finite value ({brief(v)} in row {i})")
            if abs(v) > limit:
                raise CalibrationError(f"{where}: {brief(v)} in row {i} (allowed: |value| <= {limit:g})")
    return np.array(value, dtype=float)


def _mapping(data, key, where, shape):
    """An optional mapping entry (missing or null: empty)."""
    value = data.get(key)
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise CalibrationError(f"{where}: {key}: expected {shape}, got {type(value).__name__}")
    return value


def _fit(entry, where):
    """The fit entries consumers read (rms_residual, flags) checked; the rest is the solver's record."""
    fit = {k: v for k, v in entry.items() if k not in ("kind", "units", "matrix", "g_sensitivity", "temperature")}
    rms = fit.get("rms_residual")
    if rms is not None and (not isinstance(rms, list) or len(rms) != 3
                            or not all(r is None or finite_number(r) is not None for r in rms)):
        raise CalibrationError(f"{where}.rms_residual: {brief(rms)} (allowed: 3 finite numbers or null)")
    flags = fit.get("flags")
    if flags is not None and (not isinstance(flags, list) or not all(isinstance(f, str) for f in flags)):
        raise CalibrationError(f"{where}.flags: {brief(flags)} (allowed: a list of strings)")
    return fit


def loads(text, source="<calibration>"):
    """Parses and validates a calibration file's text; errors name the file and the entry."""
    try:
        data = parse_yaml(text, source)
    except InputError as exc:
        raise CalibrationError(str(exc)) from None
    if not isinstance(data, dict):
        raise CalibrationError(f"{source}: expected a mapping at the top")
    if data.get("format") != FORMAT:
        raise CalibrationError(f"{source}: format {brief(data.get('format'))}: this reader reads {FORMAT!r}")
    triads = data.get("triads")
    if not isinstance(triads, dict) or not triads:
        raise CalibrationError(f"{source}: triads: expected a non-empty mapping of triad name to entry")
    parsed = {}
    for name, entry in triads.items():
        where = f"{source}: triads.{key_text(name)}"
        if not isinstance(entry, dict):
            raise CalibrationError(f"{where}: expected a mapping")
        kind = entry.get("kind")
        if not isinstance(kind, str) or kind not in KINDS:
            raise CalibrationError(f"{where}.kind: {brief(kind)} (allowed: {', '.join(KINDS)})")
        units = entry.get("units", KINDS[kind])
        if units != KINDS[kind]:
            raise CalibrationError(f"{where}.units: {brief(units)} (a {kind} triad is in {KINDS[kind]})")
        if "matrix" not in entry:
            raise CalibrationError(f"{where}.matrix: missing (3 rows of 4 numbers)")
        matrix = _matrix(entry["matrix"], 3, 4, f"{where}.matrix")
        g_sens = entry.get("g_sensitivity")
        if g_sens is not None:
            g_sens = _matrix(g_sens, 3, 3, f"{where}.g_sensitivity")
        temperature = entry.get("temperature")
        if temperature is not None:
            if not isinstance(temperature, dict) or "reference" not in temperature or "coefficient" not in temperature:
                raise CalibrationError(f"{where}.temperature: expected {{reference, coefficient: [3]}}")
            reference = finite_number(temperature["reference"])
            low, high = TEMPERATURE_RANGE_C
            if reference is None or not low <= reference <= high:
                raise CalibrationError(f"{where}.temperature.reference: {brief(temperature['reference'])} "
                                       f"(allowed: a finite number, degC, {low:g} to {high:g})")
            temperature = {"reference": reference,
                           "coefficient": _matrix([temperature["coefficient"]], 1, 3,
                                                  f"{where}.temperature.coefficient")[0].tolist(),
                           **{k: v for k, v in temperature.items() if k not in ("reference", "coefficient")}}
        parsed[str(name)] = TriadCalibration(kind, matrix, units, g_sens, temperature, _fit(entry, where))
    procedure = _mapping(data, "procedure", source, "{name, sha256}")
    return Calibration(parsed, unit=str(data.get("unit") or ""), run=str(data.get("run") or ""),
                       created=str(data.get("created") or ""), procedure=procedure,
                       source=_mapping(data, "source", source, "a mapping"),
                       options=_mapping(data, "options", source, "a mapping of solver options"))


def load(path):
    """Reads and validates a calibration file."""
    path = pathlib.Path(path)
    try:
        text = read_text(path, "calibration file")
    except InputError as exc:
        raise CalibrationError(str(exc)) from None
    return loads(text, source=str(path))
