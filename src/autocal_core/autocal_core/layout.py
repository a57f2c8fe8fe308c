"""The layout file: which float32 fields a sensor unit's frame carries (with an optional checksum), and how they form triads and IMUs."""

import pathlib
import re
import types
from dataclasses import dataclass

from autocal_core.yamlfile import (InputError, brief, finite_number, key_text, mapping_problem, one_line, parse_yaml,
                                   read_text)

SYNC = b"\xff" * 8
KINDS = ("accel", "gyro", "temp", "other", "crc")
# The frame checksum (autocal_core.crc): no unit, never shown, at most one, the last field.
CRC_KIND = "crc"
TRIAD_KINDS = ("accel", "gyro")
# Units on the wire (docs/contracts.md, "Units and conventions"); consumers convert to SI from these.
UNITS = {"accel": ("g",), "gyro": ("deg/s",), "temp": ("degC",)}
AXES = ("x", "y", "z")
# Names become ROS topic tokens (imu/<imu>/..., imu/temperature/<sensor>) and C identifiers.
NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")

_TOP_KEYS = {"frame_id", "rate_hz", "fields", "triads", "imus"}
_FIELD_KEYS = {"sensor", "axis", "kind", "unit", "show", "log"}
_TRIAD_KEYS = {"kind", "x", "y", "z"}
_IMU_KEYS = {"accel", "gyro", "frame_id"}


class LayoutError(ValueError):
    """An invalid layout file: names the file, the entry and the reason."""

    def __init__(self, path, entry, reason):
        self.path = str(path)
        self.entry = entry
        self.reason = reason
        super().__init__(one_line(f"{self.path}: {entry}: {reason}"))


@dataclass(frozen=True)
class Field:
    """One float32 of the frame after the sample counter."""

    name: str  # sensor.axis
    sensor: str
    axis: str
    kind: str
    unit: str
    show: bool
    log: bool
    index: int  # position among the fields (0 = first value after the counter)


@dataclass(frozen=True)
class Triad:
    """Three fields of one kind forming a three-axis sensor (x, y, z)."""

    name: str
    kind: str
    fields: tuple  # three field names, x, y, z
    indices: tuple  # their three field indices


@dataclass(frozen=True)
class Imu:
    """An accelerometer triad with an optional gyro triad, published as one sensor_msgs/Imu."""

    name: str
    accel: str  # triad name
    gyro: "str | None"  # triad name or None (not reported)
    frame_id: str  # the ROS frame


@dataclass(frozen=True, eq=False)
class Layout:
    """A validated layout; the frame is SYNC + frame_id + float32 counter + one float32 per field.

    With a crc field (the last one), its slot holds the CRC-16 of the bytes crc_span covers: from
    the counter (the first byte after SYNC + frame_id) up to the slot, as an integer-valued float32.
    """

    path: str
    frame_id: bytes
    rate_hz: float
    fields: tuple
    triads: types.MappingProxyType  # name -> Triad, file order
    imus: types.MappingProxyType  # name -> Imu, file order
    frame_length: int
    header_length: int  # bytes before the first field
    text: str  # the file's text, for recording with a run
    crc_span: "tuple | None" = None  # (start, end) frame byte offsets the CRC covers; its slot starts at end

    @property
    def crc(self):
        """The crc field, or None (the frame carries no checksum)."""
        return self.fields[-1] if self.crc_span else None

    @property
    def field_names(self):
        return tuple(f.name for f in self.fields)

    def field(self, name):
        """The field called sensor.axis (KeyError if there is none)."""
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(name)

    def temperature_names(self):
        """Field index -> topic token for every temp field: the sensor, with _<axis> if it has several."""
        temps = [f for f in self.fields if f.kind == "temp"]
        per_sensor = {}
        for f in temps:
            per_sensor[f.sensor] = per_sensor.get(f.sensor, 0) + 1
        return {f.index: f.sensor if per_sensor[f.sensor] == 1 else f"{f.sensor}_{f.axis}" for f in temps}


def default_layout_file():
    """The reference unit's layout (layouts/scc4.yaml): the installed copy, else the source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        return pathlib.Path(get_package_share_directory("autocal_core"), "layouts", "scc4.yaml")
    except (ImportError, LookupError):
        return pathlib.Path(__file__).resolve().parents[1] / "layouts" / "scc4.yaml"


def load_layout(path):
    """Reads and validates a layout file; raises LayoutError naming the file, the entry and the reason."""
    path = pathlib.Path(path)
    try:
        text = read_text(path, "layout file")
    except InputError as exc:
        raise LayoutError(path, "(file)", exc.reason) from None
    return parse_layout(text, path)


def parse_layout(text, path="<string>"):
    """Validates a layout given as YAML text; path only names it in errors."""
    try:
        data = parse_yaml(text, str(path))
    except InputError as exc:
        raise LayoutError(path, "(file)", exc.reason) from None
    return _Validator(path).layout(data, text)


class _Validator:
    def __init__(self, path):
        self.path = path

    def fail(self, entry, reason):
        raise LayoutError(self.path, entry, reason)

    def mapping(self, value, entry, required, allowed):
        problem = mapping_problem(value, allowed, required)
        if problem:
            self.fail(entry, problem)

    def name(self, value, entry):
        if not isinstance(value, str) or not NAME.match(value):
            self.fail(entry, f"{brief(value)} is not a name (letter, then letters, digits or _)")
        return value

    def choice(self, value, entry, allowed):
        if value not in allowed:
            self.fail(entry, f"{brief(value)} is not allowed; allowed: {', '.join(allowed)}")
        return value

    def layout(self, data, text):
        self.mapping(data, "(top level)", sorted(_TOP_KEYS), _TOP_KEYS)
        frame_id = self.frame_id(data["frame_id"])
        rate = finite_number(data["rate_hz"])
        if rate is None or rate <= 0:
            self.fail("rate_hz", f"{brief(data['rate_hz'])} must be a finite number > 0 (frames per second)")
        fields = self.fields(data["fields"])
        triads = self.triads(data["triads"], fields)
        imus = self.imus(data["imus"], triads)
        header = len(SYNC) + len(frame_id) + 4
        length = header + 4 * len(fields)
        crc_span = (len(SYNC) + len(frame_id), length - 4) if fields[-1].kind == CRC_KIND else None
        return Layout(
            path=str(self.path), frame_id=frame_id, rate_hz=float(rate), fields=fields,
            triads=types.MappingProxyType(triads), imus=types.MappingProxyType(imus),
            frame_length=length, header_length=header, text=text, crc_span=crc_span)

    def frame_id(self, value):
        if not isinstance(value, str) or not value:
            self.fail("frame_id", f"{brief(value)} must be a non-empty ASCII string")
        if not value.isascii() or not value.isprintable():
            self.fail("frame_id", f"{brief(value)} must be printable ASCII (it follows the 8 x 0xFF sync bytes)")
        return value.encode("ascii")

    def fields(self, items):
        if not isinstance(items, list) or not items:
            self.fail("fields", "must be a non-empty list of {sensor, axis, kind, unit, show?, log?}")
        fields, names, triples = [], {}, {}
        for i, item in enumerate(items):
            entry = f"fields[{i}]"
            crc = isinstance(item, dict) and item.get("kind") == CRC_KIND
            if crc:
                self.crc_field(item, entry, i, len(items))
                unit = ""
            else:
                self.mapping(item, entry, ("sensor", "axis", "kind", "unit"), _FIELD_KEYS)
            sensor = self.name(item["sensor"], f"{entry}.sensor")
            axis = self.name(item["axis"], f"{entry}.axis")
            kind = self.choice(item["kind"], f"{entry}.kind", KINDS)
            if not crc:
                unit = item["unit"]
                if not isinstance(unit, str) or not unit:
                    self.fail(f"{entry}.unit", f"{brief(unit)} must be a non-empty string")
            if kind in UNITS:
                self.choice(unit, f"{entry}.unit", UNITS[kind])
            flags = {}
            for flag, default in (("show", False), ("log", True)):
                value = item.get(flag, default)
                if not isinstance(value, bool):
                    self.fail(f"{entry}.{flag}", f"{brief(value)} must be true or false")
                flags[flag] = value
            triple = (sensor, axis, kind)
            if triple in triples:
                self.fail(entry, f"sensor/axis/kind {sensor}/{axis}/{kind} repeats fields[{triples[triple]}]")
            name = f"{sensor}.{axis}"
            # Triads refer to fields by sensor.axis, so the name must be unambiguous too.
            if name in names:
                self.fail(entry, f"field name {name} repeats fields[{names[name]}]")
            triples[triple] = names[name] = i
            fields.append(Field(name, sensor, axis, kind, unit, flags["show"], flags["log"], i))
        return tuple(fields)

    def crc_field(self, item, entry, index, count):
        """The checksum's own rules: {sensor, axis, kind: crc, log?}, the last field (so it covers all others)."""
        if "unit" in item:
            self.fail(f"{entry}.unit", "a crc field has no unit (remove the key)")
        if item.get("show", False) is not False:
            self.fail(f"{entry}.show", f"{item['show']!r}: a crc field is never shown (remove the key)")
        self.mapping(item, entry, ("sensor", "axis", "kind"), _FIELD_KEYS - {"unit"})
        if index != count - 1:
            self.fail(f"{entry}.kind", f"a crc field must be the last field (fields[{count - 1}]) and "
                                       "there may be only one; it covers the counter and every field before it")

    def triads(self, items, fields):
        if not isinstance(items, dict):
            self.fail("triads", "must be a mapping of name -> {kind, x, y, z}")
        by_name = {f.name: f for f in fields}
        triads = {}
        for name, item in items.items():
            entry = f"triads.{key_text(name)}"
            self.name(name, entry)
            self.mapping(item, entry, ("kind", *AXES), _TRIAD_KEYS)
            kind = self.choice(item["kind"], f"{entry}.kind", TRIAD_KINDS)
            members = []
            for axis in AXES:
                ref = item[axis]
                if not isinstance(ref, str) or ref not in by_name:
                    self.fail(f"{entry}.{axis}", f"{brief(ref)} is not a field (sensor.axis of one of fields)")
                field = by_name[ref]
                if field.kind != kind:
                    self.fail(f"{entry}.{axis}", f"field {ref} is {field.kind}, the triad is {kind}")
                if field in members:
                    self.fail(f"{entry}.{axis}", f"field {ref} is already axis {AXES[members.index(field)]}")
                members.append(field)
            triads[name] = Triad(name, kind, tuple(f.name for f in members), tuple(f.index for f in members))
        return triads

    def imus(self, items, triads):
        if not isinstance(items, dict):
            self.fail("imus", "must be a mapping of name -> {accel, gyro?, frame_id}")
        imus = {}
        for name, item in items.items():
            entry = f"imus.{key_text(name)}"
            self.name(name, entry)
            self.mapping(item, entry, ("accel", "frame_id"), _IMU_KEYS)
            refs = {}
            for role in ("accel", "gyro"):
                ref = item.get(role)
                if ref is None and role == "gyro":
                    refs[role] = None
                    continue
                if not isinstance(ref, str) or ref not in triads:
                    self.fail(f"{entry}.{role}", f"{brief(ref)} is not a triad; triads: {', '.join(triads) or '(none)'}")
                if triads[ref].kind != role:
                    self.fail(f"{entry}.{role}", f"triad {ref} is {triads[ref].kind}, expected {role}")
                refs[role] = ref
            frame = item["frame_id"]
            if not isinstance(frame, str) or not frame or any(c.isspace() for c in frame):
                self.fail(f"{entry}.frame_id", f"{brief(frame)} must be a non-empty ROS frame name without spaces")
            imus[name] = Imu(name, refs["accel"], refs["gyro"], frame)
        return imus
