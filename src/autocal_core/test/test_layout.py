"""Layout files: the shipped layouts load as documented, and every invalid entry is refused by name."""

import pathlib

import pytest
import yaml

from autocal_core.crc import CHECK, crc16
from autocal_core.layout import LayoutError, load_layout, parse_layout

LAYOUTS = pathlib.Path(__file__).resolve().parents[1] / "layouts"


def test_scc4_is_the_reference_unit():
    layout = load_layout(LAYOUTS / "scc4.yaml")
    assert layout.frame_id == b"SCC4"
    assert layout.rate_hz == 50.0
    assert layout.frame_length == 120
    assert layout.header_length == 16
    assert len(layout.fields) == 26
    assert [f.index for f in layout.fields] == list(range(26))
    # bytes 16..55 gyro block, 56..119 four accel blocks (docs/sensor-unit.md)
    assert layout.fields[0].name == "gyro1.rate" and layout.fields[9].name == "reserved.r2"
    assert layout.fields[10].name == "acc1.temp" and layout.fields[25].name == "acc4.z"
    assert all(f.log for f in layout.fields)  # reserved.r1 carries the firmware's status word
    assert layout.fields[0].show and not layout.fields[4].show
    assert list(layout.triads) == ["gyro_lo", "gyro_hi", "acc1", "acc2", "acc3", "acc4"]
    lo, hi = layout.triads["gyro_lo"], layout.triads["gyro_hi"]
    assert lo.fields == ("gyro1.rate", "gyro2.rate", "gyro4.rate") and lo.indices == (0, 1, 3)
    assert hi.fields == ("gyro1.rate", "gyro3.rate", "gyro4.rate") and hi.indices == (0, 2, 3)
    assert layout.triads["acc4"].indices == (23, 24, 25) and layout.triads["acc4"].kind == "accel"
    assert list(layout.imus) == ["imu1", "imu2", "imu3", "imu4"]
    assert layout.imus["imu3"].gyro == "gyro_hi" and layout.imus["imu3"].frame_id == "imu3_link"
    assert layout.temperature_names() == {
        4: "gyro1", 5: "gyro2", 6: "gyro3", 7: "gyro4", 10: "acc1", 14: "acc2", 18: "acc3", 22: "acc4"}
    assert "SCC4" in layout.text


def test_six_dof_is_the_reduced_unit():
    layout = load_layout(LAYOUTS / "six_dof.yaml")
    assert layout.frame_id == b"IMU6" and layout.frame_length == 48 and layout.header_length == 16
    assert layout.imus["imu"].accel == "acc" and layout.imus["imu"].gyro == "gyro"
    assert layout.triads["gyro"].indices == (3, 4, 5)
    assert layout.temperature_names() == {6: "acc", 7: "gyro"}


def test_layout_is_frozen():
    layout = load_layout(LAYOUTS / "six_dof.yaml")
    with pytest.raises(AttributeError):
        layout.rate_hz = 10
    with pytest.raises(AttributeError):
        layout.fields[0].kind = "gyro"
    with pytest.raises(TypeError):
        layout.triads["new"] = None


def test_temperature_names_get_the_axis_when_a_sensor_has_several():
    layout = parse_layout(yaml.safe_dump(_minimal(fields=[
        {"sensor": "a", "axis": "x", "kind": "accel", "unit": "g"},
        {"sensor": "a", "axis": "y", "kind": "accel", "unit": "g"},
        {"sensor": "a", "axis": "z", "kind": "accel", "unit": "g"},
        {"sensor": "a", "axis": "t1", "kind": "temp", "unit": "degC"},
        {"sensor": "a", "axis": "t2", "kind": "temp", "unit": "degC"},
    ])))
    assert layout.temperature_names() == {3: "a_t1", 4: "a_t2"}
    assert layout.imus["i"].gyro is None
    assert all(f.log for f in layout.fields) and not any(f.show for f in layout.fields)


CRC = {"sensor": "frame", "axis": "crc", "kind": "crc"}


def _minimal(**changes):
    data = {
        "frame_id": "AB",
        "rate_hz": 50,
        "fields": [
            {"sensor": "a", "axis": "x", "kind": "accel", "unit": "g"},
            {"sensor": "a", "axis": "y", "kind": "accel", "unit": "g"},
            {"sensor": "a", "axis": "z", "kind": "accel", "unit": "g"},
        ],
        "triads": {"acc": {"kind": "accel", "x": "a.x", "y": "a.y", "z": "a.z"}},
        "imus": {"i": {"accel": "acc", "frame_id": "i_link"}},
    }
    data.update(changes)
    return data


def _gyro_fields():
    return [{"sensor": "g", "axis": a, "kind": "gyro", "unit": "deg/s"} for a in "xyz"]


def _refuse(data, entry, reason, tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert err.value.path == str(path)
    assert err.value.entry == entry, str(err.value)
    assert reason in err.value.reason, str(err.value)
    assert str(path) in str(err.value) and entry in str(err.value)


def test_minimal_layout_is_valid():
    layout = parse_layout(yaml.safe_dump(_minimal()))
    assert layout.frame_length == 8 + 2 + 4 + 12 and layout.header_length == 14


BAD = [
    ("not: [valid", "(file)", "not valid YAML"),
    ("- a\n- b\n", "(top level)", "must be a mapping"),
    ("frame_id: AB\nframe_id: CD\n", "(file)", "duplicate key"),
]


@pytest.mark.parametrize("text, entry, reason", BAD)
def test_refuses_bad_yaml(text, entry, reason, tmp_path):
    _refuse(text, entry, reason, tmp_path)


def test_refuses_a_missing_file(tmp_path):
    with pytest.raises(LayoutError) as err:
        load_layout(tmp_path / "absent.yaml")
    assert "absent.yaml" in str(err.value) and "cannot read" in err.value.reason


def _with_field(i, **changes):
    fields = _minimal()["fields"]
    fields[i] = {**fields[i], **changes}
    return fields


CASES = [
    (dict(extra=1), "(top level)", "unknown key(s) extra"),
    (dict(frame_id=""), "frame_id", "non-empty"),
    (dict(frame_id=12), "frame_id", "non-empty ASCII"),
    (dict(frame_id="SCC\u00e94"), "frame_id", "printable ASCII"),
    (dict(rate_hz=0), "rate_hz", "> 0"),
    (dict(rate_hz=-5.0), "rate_hz", "> 0"),
    (dict(rate_hz="50"), "rate_hz", "finite number"),
    (dict(rate_hz=True), "rate_hz", "finite number"),
    (dict(rate_hz=float("inf")), "rate_hz", "finite"),
    (dict(fields=[]), "fields", "non-empty list"),
    (dict(fields={"a": 1}), "fields", "non-empty list"),
    (dict(fields=_with_field(1, kind="magnet")), "fields[1].kind", "allowed: accel, gyro, temp, other"),
    (dict(fields=_with_field(1, unit="m/s^2")), "fields[1].unit", "allowed: g"),
    (dict(fields=_with_field(1, unit="")), "fields[1].unit", "non-empty"),
    (dict(fields=_with_field(1, sensor="a.b")), "fields[1].sensor", "not a name"),
    (dict(fields=_with_field(1, axis="")), "fields[1].axis", "not a name"),
    (dict(fields=_with_field(1, show="yes please")), "fields[1].show", "true or false"),
    (dict(fields=_with_field(1, log=1)), "fields[1].log", "true or false"),
    (dict(fields=_with_field(1, log=None)), "fields[1].log", "true or false"),
    (dict(fields=_with_field(1, colour="red")), "fields[1]", "unknown key(s) colour"),
    (dict(fields=[{"sensor": "a", "axis": "x", "kind": "accel"}]), "fields[0]", "missing key(s) unit"),
    (dict(fields=_with_field(1, axis="x")), "fields[1]", "sensor/axis/kind a/x/accel repeats fields[0]"),
    (dict(fields=_with_field(1, axis="x", kind="other", unit="1")), "fields[1]", "field name a.x repeats"),
    (dict(triads=[]), "triads", "must be a mapping"),
    (dict(triads={"acc": {"kind": "temp", "x": "a.x", "y": "a.y", "z": "a.z"}}), "triads.acc.kind",
     "allowed: accel, gyro"),
    (dict(triads={"acc": {"kind": "accel", "x": "a.x", "y": "a.w", "z": "a.z"}}), "triads.acc.y", "not a field"),
    (dict(triads={"acc": {"kind": "accel", "x": "a.x", "y": "a.x", "z": "a.z"}}), "triads.acc.y",
     "already axis x"),
    (dict(triads={"acc": {"kind": "accel", "x": "a.x", "y": "a.y"}}), "triads.acc", "missing key(s) z"),
    (dict(triads={"acc": {"kind": "gyro", "x": "a.x", "y": "a.y", "z": "a.z"}}), "triads.acc.x",
     "field a.x is accel, the triad is gyro"),
    (dict(triads={"2acc": {"kind": "accel", "x": "a.x", "y": "a.y", "z": "a.z"}}), "triads.2acc", "not a name"),
    (dict(imus=[]), "imus", "must be a mapping"),
    (dict(imus={"i": {"accel": "nope", "frame_id": "l"}}), "imus.i.accel", "not a triad; triads: acc"),
    (dict(imus={"i": {"accel": "acc", "gyro": "acc", "frame_id": "l"}}), "imus.i.gyro", "expected gyro"),
    (dict(imus={"i": {"accel": "acc"}}), "imus.i", "missing key(s) frame_id"),
    (dict(imus={"i": {"accel": "acc", "frame_id": "a b"}}), "imus.i.frame_id", "without spaces"),
    (dict(imus={"i-1": {"accel": "acc", "frame_id": "l"}}), "imus.i-1", "not a name"),
    # the checksum field
    (dict(fields=[*_minimal()["fields"], {**CRC, "unit": "1"}]), "fields[3].unit", "a crc field has no unit"),
    (dict(fields=[*_minimal()["fields"], {**CRC, "show": True}]), "fields[3].show", "never shown"),
    (dict(fields=[*_minimal()["fields"], {**CRC, "colour": "red"}]), "fields[3]", "unknown key(s) colour"),
    (dict(fields=[*_minimal()["fields"], {**CRC, "log": "no"}]), "fields[3].log", "true or false"),
    (dict(fields=[*_minimal()["fields"], {"kind": "crc", "sensor": "frame"}]), "fields[3]", "missing key(s) axis"),
    (dict(fields=[CRC, *_minimal()["fields"]]), "fields[0].kind", "must be the last field (fields[3])"),
    (dict(fields=[*_minimal()["fields"], CRC, {**CRC, "axis": "crc2"}]), "fields[3].kind",
     "there may be only one"),
    (dict(fields=[*_minimal()["fields"], CRC], triads={"acc": {"kind": "accel", "x": "a.x", "y": "a.y",
                                                                "z": "frame.crc"}}),
     "triads.acc.z", "field frame.crc is crc, the triad is accel"),
]


@pytest.mark.parametrize("changes, entry, reason", CASES)
def test_refuses_invalid_entries(changes, entry, reason, tmp_path):
    _refuse(_minimal(**changes), entry, reason, tmp_path)


def test_refuses_a_missing_top_level_key(tmp_path):
    data = _minimal()
    del data["imus"]
    _refuse(data, "(top level)", "missing key(s) imus", tmp_path)


def test_refuses_an_accel_triad_as_gyro(tmp_path):
    data = _minimal(fields=_minimal()["fields"] + _gyro_fields())
    data["triads"]["gyr"] = {"kind": "gyro", "x": "g.x", "y": "g.y", "z": "g.z"}
    data["imus"]["i"]["accel"] = "gyr"
    _refuse(data, "imus.i.accel", "triad gyr is gyro, expected accel", tmp_path)


def test_crc16_is_ccitt_false():
    assert crc16(b"123456789") == CHECK == 0x29B1
    assert crc16(b"") == 0xFFFF
    assert crc16(b"56789", crc16(b"1234")) == CHECK  # continues a running CRC


def test_scc4_crc_is_scc4_with_a_checksum():
    plain, layout = load_layout(LAYOUTS / "scc4.yaml"), load_layout(LAYOUTS / "scc4_crc.yaml")
    assert layout.frame_id == b"SC4C" and layout.frame_length == 124 and layout.header_length == 16
    assert layout.fields[:-1] == plain.fields
    crc = layout.crc
    assert crc is layout.fields[-1] and crc.name == "frame.crc" and crc.kind == "crc" and crc.index == 26
    assert crc.unit == "" and not crc.show and crc.log
    assert layout.crc_span == (12, 120)  # from the counter (after 8 x 0xFF + "SC4C") up to the slot
    assert dict(layout.triads) == dict(plain.triads) and dict(layout.imus) == dict(plain.imus)
    assert layout.temperature_names() == plain.temperature_names()
    assert plain.crc is None and plain.crc_span is None


def test_a_crc_field_sits_after_every_other_field():
    layout = parse_layout(yaml.safe_dump(_minimal(fields=[*_minimal()["fields"], {**CRC, "show": False}])))
    assert layout.frame_length == 8 + 2 + 4 + 16 and layout.crc_span == (10, 26)
