"""The procedure file (YAML): its model, and validation of every field against the schema and the table limits."""

import dataclasses
import hashlib
import pathlib

import yaml
from autocal_core.yamlfile import InputError, brief, finite_number, key_text, one_line, parse_yaml, read_text
from rotary_table.limits import PARAMETER_OF, Limits

COMMANDS = ("HOME", "MOVE", "REMOVE_OFFSET", "WAIT", "STATIC", "ROTATE")

# Fields each command takes: required, optional. `note` is allowed everywhere.
STEP_FIELDS = {
    "HOME": ((), ()),
    "MOVE": (("pos_ia", "pos_oa"), ()),
    "REMOVE_OFFSET": (("time",), ()),
    "WAIT": (("time",), ()),
    "STATIC": (("pos_ia", "pos_oa", "time"), ("reference",)),
    # A rotation may name the pose it starts from; otherwise it turns where the table is.
    "ROTATE": (("time",), ("speed_ia", "speed_oa", "pos_ia", "pos_oa", "reference")),
}
PROCEDURE_FIELDS = {"name", "time_limit", "latitude", "heading", "gyro_at_rest", "steps", "description",
                    "acceptance"}
# A verification procedure's acceptance limits by kind: the largest residual of calibrated data allowed.
ACCEPTANCE_FIELDS = {"accel_mg": "mg", "gyro_deg_s": "deg/s"}
UNITS = {"pos_ia": "deg", "pos_oa": "deg", "speed_ia": "deg/s", "speed_oa": "deg/s", "time": "s",
         "time_limit": "s", "latitude": "deg", "heading": "deg",
         "acceptance.accel_mg": "mg", "acceptance.gyro_deg_s": "deg/s"}


# The table limits a procedure is validated against, named as rotary_table's parameters name them.
LIMIT_NAMES = tuple(f.name for f in dataclasses.fields(Limits))

def table_limits(fallback, table_parameters=None):
    """The limits to validate against: the rotary_table node's own parameters where it has them (name or
    limits.<name>), else the fallback mapping (the sequencer's table.* parameters); ValueError when invalid."""
    # Each limit under its parameter name (max_speed_deg_s, ...) or, for one release, its old name.
    values = {}
    for name in LIMIT_NAMES:
        for key in (name, PARAMETER_OF[name]):
            if key in fallback:
                values[name] = fallback[key]
    for name in LIMIT_NAMES:
        for key in (name, f"limits.{name}", PARAMETER_OF[name]):
            value = (table_parameters or {}).get(key)
            if value is not None and not isinstance(value, bool) and isinstance(value, (int, float, str)):
                values[name] = value
    return Limits.from_mapping(values, source="table limits")


def procedure_path(name):
    """A procedure file by path, or by the name of a shipped one (share/calib_sequencer/procedures/)."""
    path = pathlib.Path(name)
    if path.exists() or path.is_absolute():
        return path
    from ament_index_python.packages import get_package_share_directory

    shipped = pathlib.Path(get_package_share_directory("calib_sequencer"), "procedures", name)
    return shipped if shipped.exists() else shipped.with_suffix(".yaml")


@dataclasses.dataclass(frozen=True)
class Step:
    """One step of a procedure, as written (angles deg, rates deg/s, time s)."""

    index: int                       # 1-based
    command: str
    pos_ia: float | None = None
    pos_oa: float | None = None
    speed_ia: float = 0.0
    speed_oa: float = 0.0
    time: float = 0.0
    reference: tuple | None = None   # (x, y, z) in g or deg/s, sensor frame
    note: str = ""
    raw: dict = dataclasses.field(default_factory=dict, compare=False, repr=False)

    @property
    def is_observation(self):
        return self.command in ("STATIC", "ROTATE")

    def as_yaml(self):
        """The step as written in the procedure, for the step-event stream."""
        return yaml.safe_dump(self.raw, sort_keys=False, default_flow_style=True).strip()


@dataclasses.dataclass(frozen=True)
class Procedure:
    """A validated procedure: its name, time limit, optional Earth-rate inputs and steps."""

    name: str
    time_limit: float
    steps: tuple
    latitude: float | None = None
    heading: float | None = None
    description: str = ""
    text: str = ""
    source: str = "<procedure>"
    acceptance: dict | None = None   # {accel_mg, gyro_deg_s}: limits of a verification procedure
    gyro_at_rest: bool = False       # STATIC windows observe the gyros too (reference: the Earth rate at the pose)

    @property
    def sha256(self):
        return hashlib.sha256(self.text.encode()).hexdigest()


@dataclasses.dataclass(frozen=True)
class Issue:
    """One thing wrong with a procedure: where (step, field), what (value) and the limit it breaks."""

    step: int | None                 # 1-based; None for a procedure-level field
    field: str
    value: object
    limit: str
    message: str

    def __str__(self):
        where = f"step {self.step}" if self.step is not None else "procedure"
        # One line whatever the file holds (a key with a line break, a huge value).
        return one_line(f"{where}: {key_text(self.field)} = {brief(self.value)}: {self.message} (limit: {self.limit})")


class ProcedureError(ValueError):
    """A procedure that must not run; lists every issue found, not the first only."""

    def __init__(self, source, issues):
        self.source = source
        self.issues = list(issues)
        lines = "\n".join(f"  {issue}" for issue in self.issues)
        super().__init__(f"{source}: {len(self.issues)} error(s):\n{lines}")


def _is_number(value):
    """A finite YAML number (not a bool; an int too large for a float is not one)."""
    return finite_number(value) is not None


class _Checker:
    """Collects issues while the fields are read, so that all of them are reported at once."""

    def __init__(self, limits):
        self.limits = limits
        self.issues = []

    def add(self, step, field, value, limit, message):
        self.issues.append(Issue(step, field, value, limit, message))

    def number(self, step, field, value, low=None, high=None, low_open=False):
        """A finite number within [low, high] (low excluded when low_open); None when it is not."""
        unit = UNITS.get(field, "")
        allowed = self._range_text(low, high, low_open, unit)
        if not _is_number(value):
            self.add(step, field, value, allowed, "not a finite number")
            return None
        value = float(value)
        if low is not None and (value < low or (low_open and value == low)):
            self.add(step, field, value, allowed, f"below the lowest allowed value {low:g} {unit}".rstrip())
            return None
        if high is not None and value > high:
            self.add(step, field, value, allowed, f"above the highest allowed value {high:g} {unit}".rstrip())
            return None
        return value

    @staticmethod
    def _range_text(low, high, low_open, unit):
        if low is None and high is None:
            return "finite number"
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        return f"{'(' if low_open else '['}{lo}, {hi}] {unit}".rstrip()

    def speed(self, step, field, value):
        """A signed axis rate: 0 (axis still), or min_speed..max_speed in magnitude."""
        lim = self.limits
        allowed = f"0 or {lim.min_speed:g}..{lim.max_speed:g} deg/s in magnitude"
        if not _is_number(value):
            self.add(step, field, value, allowed, "not a finite number")
            return None
        value = float(value)
        if abs(value) > lim.max_speed:
            self.add(step, field, value, allowed, f"exceeds the table's max speed {lim.max_speed:g} deg/s")
            return None
        if 0 < abs(value) < lim.min_speed:
            self.add(step, field, value, allowed, f"below the table's min speed {lim.min_speed:g} deg/s")
            return None
        return value


def load(path, limits=Limits()):
    """Reads and validates a procedure file; raises ProcedureError listing every issue."""
    path = pathlib.Path(path)
    try:
        text = read_text(path, "procedure file")
    except InputError as error:
        raise ProcedureError(str(path), [Issue(None, "file", str(path), "a readable UTF-8 procedure file",
                                               error.reason)]) from None
    return parse(text, source=str(path), limits=limits)


def parse(text, source="<procedure>", limits=Limits()):
    """Parses and validates procedure YAML text; raises ProcedureError listing every issue."""
    try:
        data = parse_yaml(text, source)
    except InputError as error:
        raise ProcedureError(source, [Issue(None, "yaml", "", "valid YAML", error.reason)]) from None
    procedure = from_mapping(data, source=source, limits=limits, text=text)
    return procedure


def from_mapping(data, source="<procedure>", limits=Limits(), text=None):
    """Validates a procedure given as a mapping (the YAML document); raises ProcedureError."""
    check = _Checker(limits)
    if not isinstance(data, dict):
        raise ProcedureError(source, [Issue(None, "document", type(data).__name__, "a mapping",
                                            "a procedure is a mapping with name, time_limit and steps")])
    for key in data:
        if key not in PROCEDURE_FIELDS:
            check.add(None, str(key), data[key], f"one of {sorted(PROCEDURE_FIELDS)}", "unknown field")

    name = data.get("name")
    if not isinstance(name, str) or not name.strip():
        check.add(None, "name", name, "a non-empty string", "missing or not a name")
        name = ""
    time_limit = None
    if "time_limit" not in data:
        check.add(None, "time_limit", None, "(0, inf) s", "missing")
    else:
        time_limit = check.number(None, "time_limit", data["time_limit"], low=0.0, low_open=True)
    latitude = heading = None
    if data.get("latitude") is not None:
        latitude = check.number(None, "latitude", data["latitude"], -90.0, 90.0)
    if data.get("heading") is not None:
        heading = check.number(None, "heading", data["heading"], -360.0, 360.0)
        if data.get("latitude") is None:
            check.add(None, "heading", data["heading"], "only with latitude",
                      "the Earth rate needs the latitude as well as the heading")
    gyro_at_rest = data.get("gyro_at_rest", False)
    if not isinstance(gyro_at_rest, bool):
        check.add(None, "gyro_at_rest", gyro_at_rest, "true or false", "not a boolean")
        gyro_at_rest = False
    elif gyro_at_rest and data.get("latitude") is None:
        # At rest the gyros read the Earth rate (0.004 deg/s), several times their bias sigma: it must be known.
        check.add(None, "gyro_at_rest", gyro_at_rest, "only with latitude",
                  "the gyros' reference at rest is the Earth rate, which needs the latitude")
    description = data.get("description", "")
    if not isinstance(description, str):
        check.add(None, "description", description, "a string", "not a string")
        description = ""

    acceptance = None
    if data.get("acceptance") is not None:
        acceptance = {}
        if not isinstance(data["acceptance"], dict) or not data["acceptance"]:
            check.add(None, "acceptance", data["acceptance"], f"a mapping of {', '.join(ACCEPTANCE_FIELDS)}",
                      "not a mapping of limits")
        else:
            for key, value in data["acceptance"].items():
                if key not in ACCEPTANCE_FIELDS:
                    check.add(None, f"acceptance.{key_text(key)}", value, f"one of {sorted(ACCEPTANCE_FIELDS)}",
                              "unknown field")
                    continue
                number = check.number(None, f"acceptance.{key}", value, low=0.0, low_open=True)
                if number is not None:
                    acceptance[key] = number

    raw_steps = data.get("steps")
    steps = []
    if not isinstance(raw_steps, list) or not raw_steps:
        check.add(None, "steps", raw_steps, "a non-empty list of step mappings", "missing or empty")
    else:
        for number, raw in enumerate(raw_steps, start=1):
            step = _step(check, number, raw)
            if step is not None:
                steps.append(step)

    if check.issues:
        raise ProcedureError(source, check.issues)
    if text is None:
        text = yaml.safe_dump(data, sort_keys=False)
    return Procedure(name=name, time_limit=time_limit, steps=tuple(steps), latitude=latitude,
                     heading=heading if heading is not None else (0.0 if latitude is not None else None),
                     description=description, text=text, source=source, acceptance=acceptance,
                     gyro_at_rest=gyro_at_rest)


def _step(check, number, raw):
    """One step's fields, checked; None when it has issues (they are in check.issues)."""
    lim = check.limits
    if not isinstance(raw, dict):
        check.add(number, "step", raw, "a mapping with command and its fields", "not a mapping")
        return None
    command = raw.get("command")
    if command not in COMMANDS:
        check.add(number, "command", command, f"one of {', '.join(COMMANDS)}", "unknown or missing command")
        return None
    required, optional = STEP_FIELDS[command]
    allowed = set(required) | set(optional) | {"command", "note"}
    before = len(check.issues)
    for key in raw:
        if key not in allowed:
            check.add(number, str(key), raw[key], f"{command} takes {', '.join(sorted(allowed - {'command'}))}",
                      f"not a field of {command}")
    for key in required:
        if key not in raw:
            check.add(number, key, None, f"required by {command}", "missing")

    values = {}
    if "pos_ia" in raw:
        values["pos_ia"] = check.number(number, "pos_ia", raw["pos_ia"], lim.inner_min, lim.inner_max)
    if "pos_oa" in raw:
        values["pos_oa"] = check.number(number, "pos_oa", raw["pos_oa"], lim.outer_min, lim.outer_max)
    if command == "ROTATE" and (("pos_ia" in raw) != ("pos_oa" in raw)):
        check.add(number, "pos_ia" if "pos_oa" in raw else "pos_oa", None, "both start angles or neither",
                  "a rotation's start pose needs both axes")
    for key in ("speed_ia", "speed_oa"):
        if key in raw:
            values[key] = check.speed(number, key, raw[key])
    if command == "ROTATE" and not any(_is_number(raw.get(k)) and raw.get(k) != 0 for k in ("speed_ia", "speed_oa")):
        if all(k not in raw or _is_number(raw[k]) for k in ("speed_ia", "speed_oa")):
            check.add(number, "speed_ia", raw.get("speed_ia", 0), "at least one axis rate non-zero",
                      "ROTATE needs a rate on at least one axis")
    if "time" in raw:
        values["time"] = check.number(number, "time", raw["time"], low=0.0, low_open=True)
    reference = None
    if "reference" in raw:
        ref = raw["reference"]
        unit = "g" if command == "STATIC" else "deg/s"
        if not (isinstance(ref, list) and len(ref) == 3 and all(_is_number(v) for v in ref)):
            check.add(number, "reference", ref, f"[x, y, z] in {unit}, finite numbers", "not three finite numbers")
        else:
            reference = tuple(float(v) for v in ref)
    note = raw.get("note", "")
    if not isinstance(note, str):
        check.add(number, "note", note, "a string", "not a string")
    if len(check.issues) > before:
        return None
    return Step(index=number, command=command, pos_ia=values.get("pos_ia"), pos_oa=values.get("pos_oa"),
                speed_ia=values.get("speed_ia") or 0.0, speed_oa=values.get("speed_oa") or 0.0,
                time=values.get("time") or 0.0, reference=reference, note=note, raw=dict(raw))
