"""`autocal recalibrate --table-free RUN_OR_BAG` and `autocal calibrate --table-free`: a calibration from the static poses of a recording, without the table's references."""

import pathlib
import sys

from autocal.commands import UserError


def recalibrate_table_free(args):
    from autocal_core.recording import RecordingError
    from imu_noise.table_free import TableFreeError
    from imu_noise.table_free_run import table_free_calibration

    run = pathlib.Path(args.run)
    if not run.exists():
        raise UserError(f"{run}: no such run directory or bag")
    out = pathlib.Path(args.out) if args.out else (run if run.is_dir() else run.parent) / "table_free"
    try:
        result = table_free_calibration(run, getattr(args, "topic", None))
    except (TableFreeError, RecordingError, ValueError) as exc:
        raise UserError(str(exc)) from None
    out.mkdir(parents=True, exist_ok=True)
    path = result.calibration.save(out / "calibration.yaml")
    print(f"{len(result.intervals)} static intervals (threshold {result.threshold_k:g} x the rest's "
          f"variance, {result.rate_hz:.1f} Hz)")
    for name, fit in result.fits.items():
        bias = ", ".join(f"{b:+.6f} +/- {s:.6f}" for b, s in zip(fit.bias, fit.bias_sigma))
        print(f"  {name} ({fit.kind}): bias [{bias}], rms residual {fit.rms:.3g}")
    print(f"calibration: {path}")
    return 0


def _raw_bias(matrix):
    import numpy as np
    m = np.asarray(matrix, dtype=float)
    return -np.linalg.solve(m[:, :3], m[:, 3])


def compare_biases(run_dir):
    """Lines: every accelerometer triad's raw bias from the table-free and the table calibration (and the truth)."""
    import numpy as np
    import yaml
    from autocal_core import calibration as calibration_file

    run_dir = pathlib.Path(run_dir)
    free = calibration_file.load(run_dir / "table_free" / "calibration.yaml")
    table = calibration_file.load(run_dir / "calibration.yaml") if (run_dir / "calibration.yaml").is_file() else None
    truth_file = run_dir / "sim_truth.yaml"
    truth = yaml.safe_load(truth_file.read_text())["triads"] if truth_file.is_file() else None
    lines = ["accelerometer bias (raw, g): table-free +/- 1 sigma | table method" + (" | truth" if truth else "")]
    free_errors, table_errors = [], []
    for name, triad in free.triads.items():
        if triad.kind != "accel":
            continue
        b, s = np.array(triad.fit["bias"]), np.array(triad.fit["bias_sigma"])
        row = f"  {name}: " + " ".join(f"{v:+.6f}+/-{e:.6f}" for v, e in zip(b, s))
        if table is not None and name in table.triads:
            row += " | " + " ".join(f"{v:+.6f}" for v in _raw_bias(table.triads[name].matrix))
        if truth is not None and name in truth:
            t = _raw_bias(truth[name]["matrix"])
            row += " | " + " ".join(f"{v:+.6f}" for v in t) + f"  (table-free error {np.max(np.abs(b - t) / s):.2f} sigma"
            if table is not None and name in table.triads:
                table_error = _raw_bias(table.triads[name].matrix) - t
                ratio = np.linalg.norm(b - t) / max(np.linalg.norm(table_error), 1e-12)
                row += f", {ratio:.2f} x the table method's"
                free_errors.extend(b - t)
                table_errors.extend(table_error)
            row += ")"
        lines.append(row)
    if free_errors:
        # One triad's ratio is that of two small random errors; over every axis of every triad it settles.
        rms = [float(np.sqrt(np.mean(np.square(e)))) for e in (free_errors, table_errors)]
        lines.append(f"  all {len(free_errors)} axes: rms error table-free {rms[0]:.2e} g, table method {rms[1]:.2e} g, "
                     f"{rms[0] / max(rms[1], 1e-12):.2f} x the table method's")
    return lines


def calibrate_table_free(args):
    """`autocal calibrate --table-free`: the table_free procedure (random orientations) on the rig, then the
    table-free calibration of its recording beside the table method's, without its references."""
    import argparse

    from autocal import commands, rig

    if not args.procedure:
        args.procedure = str(rig.share_file("calib_sequencer", "procedures", "table_free.yaml"))
    _, params = commands._params(args)
    root = pathlib.Path(args.out or params.get("calib_sequencer", {}).get("output_root") or "runs").resolve()
    before = set(root.iterdir()) if root.is_dir() else set()
    code = commands.calibrate(args)
    new = sorted((p for p in (set(root.iterdir()) if root.is_dir() else set()) - before if p.is_dir()),
                 key=lambda p: p.stat().st_mtime)
    if not new:
        raise UserError("the run left no run directory: no table-free calibration")
    run = new[-1]
    if code != 0:
        print("autocal: the table method did not succeed; the table-free calibration goes on", file=sys.stderr)
    recalibrate_table_free(argparse.Namespace(run=str(run), out=None, topic=None))
    for line in compare_biases(run):
        print(line)
    return 0
