"""Generated firmware constants: the header's exact shape, and gcc-compiled compensation matching Python."""

import shutil
import subprocess

import numpy as np
import pytest

from calib_solver import calconsts as constants
from autocal_core.calibration import Calibration, CalibrationError, TriadCalibration

CONTRACT_HEADER = """#ifndef CAL_CONSTS_H
#define CAL_CONSTS_H
#include <stdint.h>
#define CAL_CONSTS_FORMAT 1
#define CAL_KIND_ACCEL 0u
#define CAL_KIND_GYRO 1u
#define CAL_TRIAD_COUNT 3u
typedef struct {
    const char *name;   /* the layout's triad name */
    uint8_t kind;       /* CAL_KIND_ACCEL or CAL_KIND_GYRO */
    float m[3][4];      /* true = m * [raw; 1], in the frame's units */
} cal_triad_t;
extern const cal_triad_t cal_triads[CAL_TRIAD_COUNT];
#endif
"""

# Reads triad index and raw x y z per line, prints the compensated values as the firmware computes them.
HARNESS = r"""
#include <stdio.h>
#include <string.h>
#include "calConsts.h"
int main(void) {
    unsigned t; float r[3];
    printf("%u\n", (unsigned)CAL_TRIAD_COUNT);
    for (unsigned i = 0; i < CAL_TRIAD_COUNT; ++i) printf("%s %u\n", cal_triads[i].name, (unsigned)cal_triads[i].kind);
    while (scanf("%u %f %f %f", &t, &r[0], &r[1], &r[2]) == 4) {
        const float (*m)[4] = cal_triads[t].m;
        for (int k = 0; k < 3; ++k) {
            float v = m[k][0] * r[0] + m[k][1] * r[1] + m[k][2] * r[2] + m[k][3];
            printf("%.9g%c", v, k == 2 ? '\n' : ' ');
        }
    }
    return 0;
}
"""


def _calibration():
    rng = np.random.default_rng(9)
    triads = {}
    for name, kind, scale in (("acc1", "accel", 1.0), ("gyro_lo", "gyro", 1.0), ("acc_counts", "accel", 1 / 2048)):
        m = np.hstack([scale * (np.eye(3) + 0.02 * rng.normal(size=(3, 3))), 0.05 * rng.normal(size=(3, 1))])
        m[0, 1] = 1e-7        # tiny and exact values must survive as literals too
        m[1, 2] = 0.0
        m[2, 0] = -3.0
        triads[name] = TriadCalibration(kind, m)
    return Calibration(triads, unit="SN1", run="r")


def test_header_is_exactly_the_contract_shape():
    assert constants.header_text(_calibration()) == CONTRACT_HEADER


@pytest.mark.parametrize("value", [1.0, -3.0, 0.0, 1e-7, 123456789.0, 0.1, -2.5e-12, 1 / 3])
def test_float_literals_round_trip_float32(value):
    text = constants.c_float(value)
    assert text.endswith("f") and ("." in text or "e" in text)
    assert np.float32(float(text[:-1])) == np.float32(value)


def test_compiled_constants_reproduce_python_compensation_to_float32(tmp_path):
    cal = _calibration()
    constants.write(cal, tmp_path)
    (tmp_path / "harness.c").write_text(HARNESS)
    exe = tmp_path / "harness"
    subprocess.run([shutil.which("gcc"), "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic",
                    "-o", str(exe), "harness.c", "calConsts.c"], cwd=tmp_path, check=True,
                   capture_output=True, text=True)
    rng = np.random.default_rng(4)
    names = list(cal.triads)
    cases = []
    for i, name in enumerate(names):
        span = 2048.0 if name == "acc_counts" else 2.0
        for raw in rng.uniform(-span, span, size=(50, 3)):
            cases.append((i, np.float32(raw).astype(float)))
    stdin = "".join(f"{i} " + " ".join(repr(float(v)) for v in r) + "\n" for i, r in cases)
    out = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True, check=True).stdout.splitlines()
    assert int(out[0]) == len(names)
    assert [line.split() for line in out[1:1 + len(names)]] == \
           [[n, str(0 if cal.triads[n].kind == "accel" else 1)] for n in names]
    eps = np.finfo(np.float32).eps
    for (i, raw), line in zip(cases, out[1 + len(names):], strict=True):
        got = np.array([float(v) for v in line.split()])
        m = cal.triads[names[i]].matrix
        want = cal.apply(names[i], raw)
        magnitude = np.abs(m[:, :3]) @ np.abs(raw) + np.abs(m[:, 3])
        assert np.all(np.abs(got - want) <= 4 * eps * magnitude), (names[i], raw, got, want)


def test_refuses_what_c_cannot_hold():
    with pytest.raises(CalibrationError, match="no triads"):
        constants.header_text(Calibration({}))
    bad = Calibration({'a"b': TriadCalibration("accel", np.hstack([np.eye(3), np.zeros((3, 1))]))})
    with pytest.raises(CalibrationError, match="without quotes"):
        constants.source_text(bad)
    with pytest.raises(CalibrationError, match="not finite"):
        constants.c_float(1e39)   # beyond float32: inf
