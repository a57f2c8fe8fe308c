"""A verification: the calibration in force applied to a run's observations, residuals against acceptance limits.

For every triad of the calibration, every observation of its kind in the run (accelerometers:
static windows, gyros: rotations) is corrected with the calibration (matrix, and its optional
g-sensitivity and temperature terms) and compared with the reference. A triad PASSes when its
largest absolute residual on any axis is within the limit of its kind (mg, deg/s); the run
PASSes when every triad does. A triad without observations in the run FAILs (not verified).
"""

from __future__ import annotations

import datetime

import numpy as np

from .runs import VERIFICATION_FORMAT

# Residuals are judged in these units: the procedure's acceptance is given in them.
SHOW = {"accel": (1000.0, "mg", "accel_mg"), "gyro": (1.0, "deg/s", "gyro_deg_s")}


class VerificationError(ValueError):
    """A verification that cannot be evaluated (no limits, nothing to compare); one line."""


def evaluate(observations, calibration, acceptance, *, unit, run, procedure, calibration_run,
             calibration_source, time=None) -> dict:
    """The verification result (the document of verification_result.yaml)."""
    if not acceptance:
        raise VerificationError(f"procedure {procedure.get('name') or '?'}: no acceptance limits "
                                f"(acceptance: {{accel_mg: ..., gyro_deg_s: ...}})")
    triads = {}
    for name, triad in calibration.triads.items():
        factor, units, key = SHOW[triad.kind]
        if key not in acceptance:
            raise VerificationError(f"procedure {procedure.get('name') or '?'}: acceptance.{key} missing "
                                    f"(triad {name} is a {triad.kind} triad)")
        limit = float(acceptance[key])
        rows = [o for o in observations if o.triad == name and o.kind == triad.kind]
        entry = {"kind": triad.kind, "units": units, "limit": limit, "matrix": triad.matrix.tolist(),
                 "observations": len(rows)}
        if not rows:
            entry.update(status="FAIL", reason="no observation of this triad in the run")
            triads[name] = entry
            continue
        residuals = []
        for o in rows:
            force = o.force if triad.kind == "gyro" else None
            corrected = triad.apply(o.raw, o.temperature, force)
            residuals.append((np.asarray(corrected) - np.asarray(o.reference)) * factor)
        residuals = np.array(residuals)
        worst = np.abs(residuals).max(axis=0)
        entry.update(
            max_abs_residual=worst.tolist(), rms_residual=np.sqrt((residuals ** 2).mean(axis=0)).tolist(),
            steps=[int(o.step) for o in rows], residuals=residuals.tolist(),
            status="PASS" if float(worst.max()) <= limit else "FAIL")
        triads[name] = entry
    status = "PASS" if triads and all(t["status"] == "PASS" for t in triads.values()) else "FAIL"
    return {
        "format": VERIFICATION_FORMAT, "unit": unit, "run": run,
        "time": time or datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "procedure": dict(procedure), "acceptance": dict(acceptance),
        "calibration": {"run": calibration_run, "source": calibration_source},
        "status": status, "triads": triads,
    }


def summary(result) -> str:
    """The lines `autocal verify` prints: one per triad, then PASS or FAIL."""
    lines = []
    for name, t in result["triads"].items():
        if "max_abs_residual" in t:
            worst = " ".join(f"{v:.4g}" for v in t["max_abs_residual"])
            lines.append(f"{name:<10} {t['kind']:<6} max |residual| [{worst}] {t['units']} "
                         f"(limit {t['limit']:g}): {t['status']}")
        else:
            lines.append(f"{name:<10} {t['kind']:<6} {t.get('reason', '')}: {t['status']}")
    lines.append(result["status"])
    return "\n".join(lines)
