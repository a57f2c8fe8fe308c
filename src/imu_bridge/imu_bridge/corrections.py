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
    return check_corrections(load(path), layout, path)


def store_corrections(unit, store, layout):
    """The corrections of a unit's calibration in force in the calibration store (autocal_store).

    Raises CalibrationError when the store cannot give one (no store, no unit, no calibration),
    CalibrationMismatch as load_corrections does."""
    from autocal_store.export import calibration_of
    from autocal_store.store import Store, StoreError, location
    try:
        with Store(location(store or None)) as opened:
            record = opened.calibration_at(unit)
            source = f"store {opened.display}: unit {unit}, run {record.run}"
        return check_corrections(calibration_of(record), layout, source), source
    except StoreError as exc:
        raise CalibrationError(str(exc)) from None


def check_corrections(calibration, layout, path):
    """The calibration's triads, each checked against the layout (path names where it came from)."""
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


__all__ = ["CalibrationError", "CalibrationMismatch", "check_corrections", "load_corrections", "store_corrections"]
