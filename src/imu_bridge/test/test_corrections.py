"""Calibration files applied to the layout's triads, and the range switch of the doubled gyro axis."""

import pathlib

import numpy as np
import pytest

from imu_bridge.corrections import CalibrationError, CalibrationMismatch, load_corrections
from autocal_core.layout import load_layout
from imu_bridge.range_switch import RangeSwitch

SCC4 = load_layout(pathlib.Path(__file__).resolve().parents[2] / "autocal_core" / "layouts" / "scc4.yaml")

CALIBRATION = """\
format: autocal-calibration/1
unit: test
run: r1
created: '2026-12-14T05:00:00+00:00'
procedure: {name: six, sha256: abc}
source: {}
options: {}
triads:
  acc1:
    kind: accel
    units: g
    matrix: [[1.01, 0.002, -0.001, 0.01], [0.0, 0.99, 0.003, -0.02], [0.001, 0.0, 1.0, 0.005]]
    rms_residual: [0.001, 0.002, 0.003]
  gyro_lo:
    kind: gyro
    units: deg/s
    matrix: [[1.0, 0, 0, 0.5], [0, 1.02, 0, -0.25], [0, 0, 0.98, 0.1]]
"""


def write(tmp_path, text):
    path = tmp_path / "calibration.yaml"
    path.write_text(text)
    return path


def test_applies_each_triads_matrix(tmp_path):
    corrections = load_corrections(write(tmp_path, CALIBRATION), SCC4)
    assert set(corrections) == {"acc1", "gyro_lo"}
    raw = np.array([0.1, -0.2, 0.98])
    m = np.array([[1.01, 0.002, -0.001, 0.01], [0.0, 0.99, 0.003, -0.02], [0.001, 0.0, 1.0, 0.005]])
    assert corrections["acc1"].apply_xyz(*raw) == pytest.approx(m @ np.append(raw, 1.0), abs=1e-15)
    assert corrections["acc1"].rms_residual == (0.001, 0.002, 0.003)
    assert corrections["gyro_lo"].rms_residual is None
    assert corrections["gyro_lo"].apply_xyz(10.0, 20.0, -5.0) == pytest.approx((10.5, 20.15, -4.8))


def test_a_triad_not_in_the_layout_is_refused(tmp_path):
    path = write(tmp_path, CALIBRATION.replace("gyro_lo:", "gyro9:"))
    with pytest.raises(CalibrationMismatch, match=r"triads\.gyro9: not a triad of layout"):
        load_corrections(path, SCC4)


def test_a_triad_of_another_kind_is_refused(tmp_path):
    path = write(tmp_path, CALIBRATION.replace("  gyro_lo:\n    kind: gyro\n    units: deg/s",
                                               "  acc2:\n    kind: gyro\n    units: deg/s"))
    with pytest.raises(CalibrationMismatch, match=r"triads\.acc2\.kind: gyro, but the layout's triad is accel"):
        load_corrections(path, SCC4)


def test_a_broken_file_is_refused_with_its_name(tmp_path):
    path = write(tmp_path, CALIBRATION.replace("[0, 0, 0.98, 0.1]", "[0, 0, 0.98]"))
    with pytest.raises(CalibrationError, match=r"calibration\.yaml: triads\.gyro_lo\.matrix"):
        load_corrections(path, SCC4)
    with pytest.raises(CalibrationError, match="cannot read"):
        load_corrections(tmp_path / "missing.yaml", SCC4)


def test_range_switch_takes_the_high_range_axis_near_saturation_with_hysteresis():
    switch = RangeSwitch(SCC4, "gyro_lo", "gyro_hi", threshold=90.0, hysteresis=10.0)
    assert switch.axes == (1,)  # only y differs: gyro2 (D02) against gyro3 (D04)
    values = [0.0] * 26
    sequence = []
    for y in [10.0, 89.9, 90.0, 120.0, 85.0, 80.1, 79.9, -95.0]:
        values[1] = y  # gyro2.rate
        sequence.append(switch.update(values))
    assert sequence == [(), (), (1,), (1,), (1,), (1,), (), (1,)]
    assert switch.switches == 3
    assert RangeSwitch.merge((1.0, 2.0, 3.0), (1.5, 250.0, 3.5), (1,)) == (1.0, 250.0, 3.0)
    assert RangeSwitch.merge((1.0, 2.0, 3.0), (1.5, 250.0, 3.5), ()) == (1.0, 2.0, 3.0)


@pytest.mark.parametrize("args, message", [
    (("gyro_lo", "gyro_x", 90.0), "not a triad"),
    (("gyro_lo", "acc1", 90.0), "gyro_lo is gyro, acc1 is accel"),
    (("gyro_lo", "gyro_lo", 90.0), "nothing to switch"),
    (("gyro_lo", "gyro_hi", 0.0), "threshold"),
    (("gyro_lo", "gyro_hi", 90.0, 95.0), "hysteresis"),
])
def test_range_switch_refuses_bad_settings(args, message):
    with pytest.raises(ValueError, match=message):
        RangeSwitch(SCC4, *args)
