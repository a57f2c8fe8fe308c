"""The corrections the bridge applies: a calibration file's triads checked against the layout's IMUs."""

import numpy as np

from autocal_core.calibration import CalibrationError, load


class CalibrationMismatch(ValueError):
    """A calibration that does not fit the layout: names the file, the entry and the reason."""


def load_corrections(path, layout):
    """The calibration's triads (autocal_core TriadCalibration, applied with apply_xyz) for the layout.

    Raises CalibrationError (unreadable or invalid file) or CalibrationMismatch (a triad of the file is
    not in the layout, or has another kind). Triads of the layout missing from the file are simply absent.
    """
    calibration = load(path)
    for name, triad in calibration.triads.items():
        entry = f"{path}: triads.{name}"
        if name not in layout.triads:
            raise CalibrationMismatch(f"{entry}: not a triad of layout {layout.path} "
                                      f"(triads: {', '.join(layout.triads)})")
        if triad.kind != layout.triads[name].kind:
            raise CalibrationMismatch(f"{entry}.kind: {triad.kind}, but the layout's triad is "
                                      f"{layout.triads[name].kind}")
        try:
            rms = triad.rms_residual
        except (TypeError, ValueError):
            rms = ()
        if rms is not None and (len(rms) != 3 or not all(np.isfinite(rms))):
            raise CalibrationMismatch(f"{entry}.rms_residual: expected three finite numbers")
    return dict(calibration.triads)


__all__ = ["CalibrationError", "CalibrationMismatch", "load_corrections"]
