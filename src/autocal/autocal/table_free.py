"""`autocal recalibrate --table-free RUN_OR_BAG`: a calibration from the static poses of a recording, without the table's references."""

import pathlib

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
    print(f"{len(result.intervals)} static intervals (threshold {result.threshold_k:g} x the initial rest's "
          f"variance, {result.rate_hz:.1f} Hz)")
    for name, fit in result.fits.items():
        bias = ", ".join(f"{b:+.6f} +/- {s:.6f}" for b, s in zip(fit.bias, fit.bias_sigma))
        print(f"  {name} ({fit.kind}): bias [{bias}], rms residual {fit.rms:.3g}")
    print(f"calibration: {path}")
    return 0
