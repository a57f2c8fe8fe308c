"""Byte compatibility of the firmware with imu_bridge, and its signal chain against scipy/numpy, from the Python side."""

import pathlib
import struct
import subprocess
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
FIRMWARE = ROOT / "firmware"
VECTORS = FIRMWARE / "test" / "vectors"
HOST_BUILD = FIRMWARE / "build" / "host"
LAYOUTS = ROOT / "src" / "autocal_core" / "layouts"
sys.path.insert(0, str(FIRMWARE / "tools"))
import reference  # noqa: E402

from calib_solver import calconsts as constants  # noqa: E402
from autocal_core.calibration import Calibration, load  # noqa: E402
from imu_bridge.decoder import FrameDecoder, encode_frames  # noqa: E402
from autocal_core.crc import crc16, frame_crc_ok  # noqa: E402
from autocal_core.layout import load_layout  # noqa: E402

CUTOFF_HZ = 5.0  # tools/make_vectors.py
F32_EPS = float(np.finfo(np.float32).eps)


def read_table(path):
    lines = path.read_text().splitlines()
    return lines[0].split(","), [line.split(",") for line in lines[1:]]


def decode_all(layout, data):
    decoder = FrameDecoder(layout)
    frames = decoder.feed(data)
    # End of stream: the line falls silent, which proves the last frame's length to a decoder that
    # confirms lengths (imu_bridge's idle(), landing as this is written), then nothing follows.
    if hasattr(decoder, "idle"):
        frames += decoder.idle()
    return frames + decoder.flush(), decoder.stats


@pytest.mark.parametrize("name", ["scc4", "six_dof", "scc4_crc"])
def test_decoder_reads_the_encoder_vectors_back_exactly(name):
    layout = load_layout(LAYOUTS / f"{name}.yaml")
    header, rows = read_table(VECTORS / f"encoder_{name}.csv")
    assert header == ["counter", *layout.field_names]
    data = (VECTORS / f"encoder_{name}.bin").read_bytes()
    assert len(data) == len(rows) * layout.frame_length
    frames, stats = decode_all(layout, data)
    assert stats.rejected_frames == 0 and stats.skipped_bytes == 0
    assert [f.counter for f in frames] == [int(r[0]) for r in rows]
    for frame, row in zip(frames, rows):
        # Bit for bit, so -0.0 and denormals count too.
        got = [struct.unpack("<I", struct.pack("<f", v))[0] for v in frame.values]
        assert got == [int(x, 16) for x in row[1:]]


@pytest.mark.parametrize("name", ["scc4", "six_dof", "scc4_crc"])
def test_bridge_encoder_writes_the_same_bytes(name):
    layout = load_layout(LAYOUTS / f"{name}.yaml")
    _, rows = read_table(VECTORS / f"encoder_{name}.csv")
    counters = [int(r[0]) for r in rows]
    values = np.array([[int(x, 16) for x in r[1:]] for r in rows], dtype="<u4").view("<f4")
    assert encode_frames(layout, counters, values) == (VECTORS / f"encoder_{name}.bin").read_bytes()


def test_the_crc_vectors_hold_the_crc_of_python_and_of_c():
    """encoder_scc4_crc: make_vectors.py's CRC (binascii) = autocal_core.crc's = what the C
    encoder wrote (ctest firmware_vectors compares its fw_frame_seal bytes with the same .bin)."""
    layout = load_layout(LAYOUTS / "scc4_crc.yaml")
    data = (VECTORS / "encoder_scc4_crc.bin").read_bytes()
    frames = [data[i:i + layout.frame_length] for i in range(0, len(data), layout.frame_length)]
    assert len(frames) >= 5
    for frame in frames:
        assert frame_crc_ok(layout, frame)
        assert struct.unpack("<f", frame[-4:])[0] == crc16(frame[12:120])


def test_fw_host_sends_frames_whose_crc_the_bridge_accepts(tmp_path):
    """The C unit with the scc4_crc layout: every frame's CRC checks in the bridge's decoder, and a
    flipped byte in any of them is caught."""
    layout = load_layout(LAYOUTS / "scc4_crc.yaml")
    out = tmp_path / "frames.bin"
    subprocess.run([str(HOST_BUILD / "fw_host"), "--layout", "scc4_crc", "--sim", "--frames", "20",
                    "--output", str(out)], check=True, timeout=60, capture_output=True)
    data = out.read_bytes()
    frames, stats = decode_all(layout, data)
    assert [f.counter for f in frames] == list(range(20)) and stats.rejected_frames == 0
    damaged = bytearray(data)
    damaged[5 * layout.frame_length + 60] ^= 0x04
    frames, stats = decode_all(layout, bytes(damaged))
    assert [f.counter for f in frames] == [c for c in range(20) if c != 5]
    assert stats.crc_failures == 1

    # From samples (the scc4 samples file: scc4_crc's fields but its crc): the scc4 frames plus the CRC.
    outputs = {}
    for name in ("scc4", "scc4_crc"):
        outputs[name] = tmp_path / f"{name}.bin"
        subprocess.run([str(HOST_BUILD / "fw_host"), "--layout", name, "--input",
                        str(VECTORS / "pipeline_scc4_samples.csv"), "--comp", "off", "--output",
                        str(outputs[name])], check=True, timeout=60, capture_output=True)
    plain, checked = outputs["scc4"].read_bytes(), outputs["scc4_crc"].read_bytes()
    assert len(plain) // 120 == len(checked) // 124 == 40
    for k in range(40):
        a, b = plain[120 * k:120 * (k + 1)], checked[124 * k:124 * (k + 1)]
        assert b[12:120] == a[12:120] and frame_crc_ok(layout, b)


def samples_and_layout():
    layout = load_layout(LAYOUTS / "scc4.yaml")
    header, rows = read_table(VECTORS / "pipeline_scc4_samples.csv")
    assert header == list(layout.field_names)
    return np.array(rows, dtype=np.float32), layout


def calibration():
    return reference.as_float32_matrices(load(VECTORS / "pipeline_scc4_calibration.yaml"))


@pytest.mark.parametrize("mode", ["off", "before", "after"])
def test_committed_expectations_are_what_scipy_computes(mode):
    samples, layout = samples_and_layout()
    expected = np.array(read_table(VECTORS / f"pipeline_scc4_expected_{mode}.csv")[1], dtype=np.float32)
    live = reference.pipeline(samples, layout, calibration(), mode, CUTOFF_HZ)
    np.testing.assert_array_max_ulp(live, expected, maxulp=1)


def run_host(tmp_path, samples_path, mode, cutoff):
    out = tmp_path / f"frames_{mode}_{cutoff}.bin"
    subprocess.run([str(HOST_BUILD / "fw_host_vectors"), "--layout", "scc4", "--input", str(samples_path),
                    "--comp", mode, "--cutoff", str(cutoff), "--output", str(out)],
                   check=True, timeout=60, capture_output=True)
    return out.read_bytes()


def assert_float32_close(got, want, samples):
    """Within 4 float32 units in the last place of each channel's magnitude."""
    scale = np.maximum(np.abs(samples).max(axis=0), np.abs(want).max(axis=0))
    ulps = np.abs(got.astype(np.float64) - want) / (F32_EPS * np.where(scale > 0, scale, 1.0))
    assert ulps.max() <= 4.0, f"largest difference {ulps.max():.1f} ulp at {np.unravel_index(ulps.argmax(), ulps.shape)}"


@pytest.mark.parametrize("mode,cutoff", [
    ("off", CUTOFF_HZ),    # the filter alone against scipy.signal
    ("after", 0.0),        # the compensation alone against calib_solver's apply
    ("before", CUTOFF_HZ),
    ("after", CUTOFF_HZ),
    ("off", 20.0),
])
def test_host_port_matches_the_reference_to_float32_precision(tmp_path, mode, cutoff):
    samples, layout = samples_and_layout()
    data = run_host(tmp_path, VECTORS / "pipeline_scc4_samples.csv", mode, cutoff)
    frames, stats = decode_all(layout, data)
    assert stats.rejected_frames == 0 and stats.lost_frames == 0
    assert [f.counter for f in frames] == list(range(len(samples) // 10))
    got = np.array([f.values for f in frames], dtype=np.float32)
    want = reference.pipeline(samples, layout, calibration(), mode, cutoff)
    assert_float32_close(got, want, samples)
    if mode != "off":
        # The matrices matter: without them the frames differ well beyond float32 precision.
        plain = reference.pipeline(samples, layout, calibration(), "off", cutoff)
        assert np.abs(got - plain).max() > 1e-3


def test_the_vectors_calconsts_are_the_solvers_output():
    """firmware/test/vectors/cal is exactly what calib_solver.calconsts writes for the vectors' calibration."""
    cal = load(VECTORS / "pipeline_scc4_calibration.yaml")
    assert (VECTORS / "cal" / "calConsts.h").read_text() == constants.header_text(cal)
    assert (VECTORS / "cal" / "calConsts.c").read_text() == constants.source_text(cal)


def test_the_default_calconsts_are_the_solvers_identity():
    layout = load_layout(LAYOUTS / "scc4.yaml")
    cal = Calibration.identity({n: t.kind for n, t in layout.triads.items()}, unit="identity (no compensation)",
                               run="firmware default", created="2026-12-14T00:00:00+00:00")
    assert (FIRMWARE / "cal" / "calConsts.h").read_text() == constants.header_text(cal)
    assert (FIRMWARE / "cal" / "calConsts.c").read_text() == constants.source_text(cal)


CHECK_C = r"""
#include <stdio.h>
#include "fw/compensation.h"
int main(void)
{
    const fw_layout_t *l = fw_layout_find("scc4");
    fw_comp_t c;
    if (fw_comp_init(&c, l, cal_triads, CAL_TRIAD_COUNT, NULL) != FW_COMP_OK)
        return 3;
    printf("%u %u\n", (unsigned)CAL_CONSTS_FORMAT, (unsigned)c.matched);
    for (unsigned k = 0; k < CAL_TRIAD_COUNT; k++) {
        printf("%s %u", cal_triads[k].name, (unsigned)cal_triads[k].kind);
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 4; j++)
                printf(" %.9g", (double)cal_triads[k].m[i][j]);
        printf("\n");
    }
    return 0;
}
"""


def test_a_fresh_solver_pair_compiles_unchanged_into_the_core(tmp_path):
    """calib_solver writes calConsts.h/.c now; the core compiles them with its own strict flags."""
    rng = np.random.default_rng(7)
    layout = load_layout(LAYOUTS / "scc4.yaml")
    cal = Calibration.identity({n: t.kind for n, t in layout.triads.items()})
    for triad in cal.triads.values():
        triad.matrix = triad.matrix + rng.normal(0, 0.02, (3, 4))
    constants.write(cal, tmp_path)
    (tmp_path / "check.c").write_text(CHECK_C)
    core = sorted((FIRMWARE / "core" / "src").glob("*.c"))
    exe = tmp_path / "check"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O1",
                    f"-I{FIRMWARE / 'core' / 'include'}", f"-I{tmp_path}", *map(str, core),
                    str(HOST_BUILD / "generated" / "fw_layouts.c"), str(tmp_path / "calConsts.c"),
                    str(tmp_path / "check.c"), "-lm", "-o", str(exe)], check=True, timeout=120)
    lines = subprocess.run([str(exe)], check=True, capture_output=True, text=True, timeout=10).stdout.splitlines()
    assert lines[0] == f"1 {len(layout.triads)}"
    for line, (name, triad) in zip(lines[1:], cal.triads.items()):
        words = line.split()
        assert words[0] == name and int(words[1]) == (1 if triad.kind == "gyro" else 0)
        np.testing.assert_array_equal(np.array(words[2:], dtype=np.float32),
                                      triad.matrix.astype(np.float32).ravel())


def _finite_f32():
    from hypothesis import strategies as st

    # What the bridge accepts: finite and below 2^127 in magnitude (denormals and -0.0 included).
    return st.floats(width=32, allow_nan=False, allow_infinity=False, min_value=-1.7014117331926443e38,
                     max_value=1.7014117331926443e38)


def test_any_accepted_value_crosses_from_firmware_to_bridge_exactly(tmp_path):
    """Property: frames of arbitrary float32 values, sent through the C core unfiltered and
    uncompensated (each value held for the 10 ticks of its frame), decode to the same values."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    layout = load_layout(LAYOUTS / "six_dof.yaml")
    n = len(layout.fields)

    @settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(st.lists(st.lists(_finite_f32(), min_size=n, max_size=n), min_size=1, max_size=5))
    def check(frames):
        path = tmp_path / "samples.csv"
        rows = [",".join(layout.field_names)]
        for frame in frames:
            rows += [",".join("%.9g" % v for v in frame)] * 10
        path.write_text("\n".join(rows) + "\n")
        out = tmp_path / "frames.bin"
        subprocess.run([str(HOST_BUILD / "fw_host"), "--layout", "six_dof", "--input", str(path), "--comp", "off",
                        "--cutoff", "0", "--output", str(out)], check=True, timeout=60, capture_output=True)
        decoded, stats = decode_all(layout, out.read_bytes())
        assert stats.rejected_frames == 0
        assert [f.counter for f in decoded] == list(range(len(frames)))
        # Equal as numbers (the mean of ten -0.0 is 0.0: the sign of a zero does not survive averaging).
        want = np.array(frames, dtype=np.float32)
        got = np.array([f.values for f in decoded], dtype=np.float32)
        np.testing.assert_array_equal(got, want)

    check()


@pytest.mark.parametrize("header,words", [
    ("acc.x,acc.y,acc.z,gyro.x,gyro.z,gyro.y,acc.temp,gyro.temp", "column 5 is 'gyro.z', expected 'gyro.y'"),
    ("acc.x,acc.y,acc.z,gyro.x,gyro.y,gyro.z,acc.temp", "column 8 is '(missing)', expected 'gyro.temp'"),
    ("acc.x,acc.y,acc.z,gyro.x,gyro.y,gyro.z,acc.temp,gyro.temp,flags", "extra column 'flags'"),
])
def test_the_host_port_refuses_samples_that_do_not_fit_the_layout(tmp_path, header, words):
    path = tmp_path / "samples.csv"
    path.write_text(header + "\n" + ",".join(["1"] * 9) + "\n")
    run = subprocess.run([str(HOST_BUILD / "fw_host"), "--layout", "six_dof", "--input", str(path),
                          "--comp", "off", "--output", str(tmp_path / "out.bin")],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 1 and words in run.stderr, run.stderr
