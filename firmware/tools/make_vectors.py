#!/usr/bin/env python3
"""Writes the shared test vectors of firmware/test/vectors (run once; the files are committed)."""

import binascii
import pathlib
import struct
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parents[1]
VECTORS = ROOT / "firmware" / "test" / "vectors"
sys.path[:0] = [str(HERE), str(ROOT / "src" / "autocal_core"), str(ROOT / "src" / "calib_solver")]
import reference  # noqa: E402
from calib_solver import calconsts as constants  # noqa: E402
from autocal_core.calibration import Calibration, TriadCalibration  # noqa: E402
from autocal_core.layout import load_layout  # noqa: E402

LAYOUTS = ROOT / "src" / "autocal_core" / "layouts"
TICKS = 400  # 40 frames at 50 Hz
CUTOFF_HZ = 5.0  # also in test/test_vectors.c
SYNC = b"\xff" * 8


def bits(x):
    return struct.unpack("<I", struct.pack("<f", x))[0]


def encoder_vector(name, rng):
    """Frames of edge-case float32 values (all finite and below 2^127: what the bridge accepts).

    A layout with a crc field gets its CRC-16/CCITT-FALSE (binascii.crc_hqx, init 0xFFFF) in the
    last column, computed here independently of the encoders it checks."""
    layout = load_layout(LAYOUTS / f"{name}.yaml")
    n = len(layout.fields)
    special = [0.0, -0.0, 1.0, -1.0, 1e-45, -1e-45, 1.17549435e-38, 3.4e-39, 1.7014117e38, -1.7014117e38,
               16777215.0, 16777217.0, 0.1, -123.456, 1.0 / 3.0, 2.0 ** -126, 65504.0, 9.80665]
    counters = [0, 1, 2, 3, 255, 256, 65535, 16777214, 16777215]
    rows = []
    for k, counter in enumerate(counters):
        if k < 3:
            vals = [special[(k * n + i) % len(special)] for i in range(n)]
        else:
            vals = list(rng.normal(0.0, 10.0 ** rng.integers(-6, 6), n))
        vals = [float(np.float32(v)) for v in vals]
        b = [bits(v) for v in vals]
        if layout.crc_span:
            start, end = layout.crc_span
            frame = SYNC + layout.frame_id + struct.pack("<f", float(counter)) + struct.pack(f"<{n}I", *b)
            b[-1] = bits(float(binascii.crc_hqx(frame[start:end], 0xFFFF)))
        rows.append((counter, b))
    csv = [",".join(["counter", *layout.field_names])]
    blob = b""
    for counter, b in rows:
        csv.append(",".join([str(counter), *(f"0x{x:08x}" for x in b)]))
        blob += SYNC + layout.frame_id + struct.pack("<f", float(counter)) + struct.pack(f"<{n}I", *b)
    (VECTORS / f"encoder_{name}.csv").write_text("\n".join(csv) + "\n")
    (VECTORS / f"encoder_{name}.bin").write_bytes(blob)


def samples_scc4(layout, rng):
    """A unit being turned and shaken: rates with tones above and below the cutoff, gravity plus
    vibration, slow temperatures; every value a float32."""
    t = np.arange(TICKS) / 500.0
    v = np.zeros((TICKS, len(layout.fields)))
    for f in layout.fields:
        i = f.index
        if f.kind == "gyro":
            v[:, i] = 10.0 * (i + 1) * np.sin(2 * np.pi * 0.7 * t + i) + 3.0 * np.sin(2 * np.pi * 40.0 * t) \
                + rng.normal(0, 0.06, TICKS)
        elif f.kind == "accel":
            g = {"x": 0.1, "y": -0.2, "z": 0.97}[f.axis]
            v[:, i] = g + 0.05 * np.sin(2 * np.pi * 2.0 * t + i) + 0.02 * np.sin(2 * np.pi * 60 * t) \
                + rng.normal(0, 0.003, TICKS)
        elif f.kind == "temp":
            v[:, i] = 24.0 + 0.5 * i / 10 + 0.2 * t + rng.normal(0, 0.05, TICKS)
    return v.astype(np.float32)


def calibration_scc4(layout, rng):
    """Matrices near the identity, rounded to float32 so the YAML and calConsts hold the same numbers."""
    triads = {}
    for name, triad in layout.triads.items():
        m = np.hstack([np.eye(3), np.zeros((3, 1))])
        m[:, :3] += rng.normal(0, 0.01, (3, 3))
        m[:, 3] = rng.normal(0, 0.05 if triad.kind == "accel" else 0.5, 3)
        triads[name] = TriadCalibration(triad.kind, m.astype(np.float32).astype(np.float64))
    return Calibration(triads, unit="vector-unit", run="test-vectors", created="2026-12-14T00:00:00+00:00")


def fmt(x):
    return "%.9g" % x


def main():
    rng = np.random.default_rng(20261214)
    VECTORS.mkdir(parents=True, exist_ok=True)
    for name in ("scc4", "six_dof"):
        encoder_vector(name, rng)
    encoder_vector("scc4_crc", np.random.default_rng(20261216))  # its own stream: the others stay as they were
    layout = load_layout(LAYOUTS / "scc4.yaml")
    samples = samples_scc4(layout, rng)
    lines = [",".join(layout.field_names)] + [",".join(fmt(x) for x in row) for row in samples]
    (VECTORS / "pipeline_scc4_samples.csv").write_text("\n".join(lines) + "\n")
    cal = calibration_scc4(layout, rng)
    cal.save(VECTORS / "pipeline_scc4_calibration.yaml")
    constants.write(cal, VECTORS / "cal")  # the solver's own writer: the firmware compiles it unchanged
    for mode in ("off", "before", "after"):
        frames = reference.pipeline(samples, layout, cal, mode, CUTOFF_HZ)
        lines = [",".join(layout.field_names)] + [",".join(fmt(x) for x in row) for row in frames]
        (VECTORS / f"pipeline_scc4_expected_{mode}.csv").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
