"""A run directory as a store record: the one path for `autocal store import RUN` and the write at a run's end.

The run directory's files are the source: `calibration.yaml` (a calibration), or
`verification_result.yaml` (a verification), `procedure.yaml`, `observations.csv` (the
temperature), and `run.yaml`, which autocal writes at the end of a run (unit, rig, software,
the layout's IMUs). A run without `calibration.yaml` is stored as a failed calibration.
"""

from __future__ import annotations

import datetime
import hashlib
import math
import pathlib
import re

import yaml

from autocal_core import calibration as calibration_file
from autocal_core.yamlfile import InputError, load_yaml

from .store import Record, StoreError, TriadRecord, utc_time

RUN_FILE = "run.yaml"
RUN_FORMAT = "autocal-run/1"
VERIFICATION_FILE = "verification_result.yaml"
VERIFICATION_FORMAT = "autocal-verification/1"
# Flags of the solver that make a calibration doubtful (docs/contracts.md "Calibration file").
DOUBTFUL = ("outlier", "sigma_scaled", "no_uncertainty", "earth_rate_not_cancelled")
_DIR_TIME = re.compile(r"^(\d{8}T\d{6}Z)-(.+)$")
PARAMETERS = ("bias", "bias_sigma", "scale", "scale_sigma", "misalignment", "misalignment_sigma",
              "observations", "dof", "chi2", "method", "weighted")


def write_run_file(run_dir, **fields):
    """run.yaml: what only the command knows (unit, rig, software, layout's IMUs), beside the run's files."""
    path = pathlib.Path(run_dir) / RUN_FILE
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(yaml.safe_dump({"format": RUN_FORMAT, **fields}, sort_keys=False))
    tmp.replace(path)
    return path


def write_verification_file(run_dir, outcome):
    """verification_result.yaml: a verification's outcome (autocal_store.verification.evaluate) in its run."""
    path = pathlib.Path(run_dir) / VERIFICATION_FILE
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(yaml.safe_dump(outcome, sort_keys=False, default_flow_style=None, width=120))
    tmp.replace(path)
    return path


def read_run_file(run_dir):
    path = pathlib.Path(run_dir) / RUN_FILE
    if not path.exists():
        return {}
    try:
        data = load_yaml(path, "run file")
    except InputError as exc:
        raise StoreError(str(exc)) from None
    if not isinstance(data, dict) or data.get("format") != RUN_FORMAT:
        raise StoreError(f"{path}: format {data.get('format') if isinstance(data, dict) else data!r}: "
                         f"expected {RUN_FORMAT}")
    return data


def _dir_identity(run_dir):
    """(time, unit) from a run directory's name `<UTC %Y%m%dT%H%M%SZ>-<unit>`, or (None, None)."""
    match = _DIR_TIME.match(pathlib.Path(run_dir).name)
    if not match:
        return None, None
    stamp = datetime.datetime.strptime(match.group(1), "%Y%m%dT%H%M%SZ").replace(tzinfo=datetime.timezone.utc)
    return utc_time(stamp), match.group(2)


def unit_of_directory(run_dir):
    """The unit a run directory's name `<time>-<unit>` gives, or None."""
    return _dir_identity(run_dir)[1]


def procedure_identity(run_dir):
    """(name, sha256) of the run's procedure.yaml (the text run), or ("", "")."""
    path = pathlib.Path(run_dir) / "procedure.yaml"
    if not path.is_file():
        return "", ""
    text = path.read_text(errors="replace")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        data = None
    name = data.get("name", "") if isinstance(data, dict) else ""
    return str(name or ""), hashlib.sha256(text.encode()).hexdigest()


def mean_temperature(run_dir):
    """The mean temperature (degC) of the run's observations, or None when they have none."""
    path = pathlib.Path(run_dir) / "observations.csv"
    if not path.is_file():
        return None
    from calib_solver import observations
    try:
        obs = observations.read(path)
    except observations.ObservationError as exc:
        raise StoreError(str(exc)) from None
    values = [o.temperature for o in obs if o.temperature is not None and math.isfinite(o.temperature)]
    return sum(values) / len(values) if values else None


def triad_status(triad):
    doubtful = [f for f in triad.flags if f.split(":", 1)[0] in DOUBTFUL]
    return "flagged: " + "; ".join(doubtful) if doubtful else "ok"


def calibration_triads(cal):
    rows = []
    for name, triad in cal.triads.items():
        fit = triad.fit
        rows.append(TriadRecord(
            name=name, kind=triad.kind, units=triad.units, matrix=triad.matrix.tolist(),
            parameters={k: fit[k] for k in PARAMETERS if k in fit},
            residuals={k: fit.get(k) for k in ("rms_residual", "max_abs_residual")},
            status=triad_status(triad)))
    return rows


def _identity(run_dir, run_info, cal=None):
    dir_time, dir_unit = _dir_identity(run_dir)
    unit = run_info.get("unit") or (cal.unit if cal is not None else "") or dir_unit
    run = (cal.run if cal is not None else "") or run_info.get("run") or pathlib.Path(run_dir).name
    return unit, run, dir_time


def calibration_record(run_dir, unit=None, calibration_path=None) -> Record:
    """The calibration record of a run directory (status failed when it holds no calibration).

    calibration_path: the run's calibration file when it is not (yet) the directory's calibration.yaml.
    """
    run_dir = pathlib.Path(run_dir).resolve()
    if not run_dir.is_dir():
        raise StoreError(f"{run_dir}: no such run directory")
    info = read_run_file(run_dir)
    cal_path = pathlib.Path(calibration_path) if calibration_path else run_dir / "calibration.yaml"
    cal = None
    if cal_path.exists():
        try:
            cal = calibration_file.load(cal_path)
        except calibration_file.CalibrationError as exc:
            raise StoreError(str(exc)) from None
    found_unit, run, dir_time = _identity(run_dir, info, cal)
    unit = unit or found_unit
    if not unit:
        raise StoreError(f"{run_dir}: no unit named (not in run.yaml, calibration.yaml or the directory's "
                         f"name <time>-<unit>): give --unit NAME")
    name, sha = procedure_identity(run_dir)
    if cal is not None:
        name = cal.procedure.get("name") or name
        sha = cal.procedure.get("sha256") or sha
    if cal is None and not (run_dir / "procedure.yaml").exists() and not (run_dir / "bag").exists():
        raise StoreError(f"{run_dir}: not a run directory (no calibration.yaml, procedure.yaml or bag/)")
    time = (cal.created if cal is not None and cal.created else None) or info.get("time") or dir_time
    if not time:
        raise StoreError(f"{run_dir}: no time for the run (no calibration.yaml, run.yaml or <time>-<unit> name)")
    triads = calibration_triads(cal) if cal is not None else []
    if cal is None:
        status = "failed"
    else:
        status = "flagged" if any(t.status != "ok" for t in triads) else "ok"
    document = {"calibration": cal.to_dict() if cal is not None else None,
                "imus": info.get("imus") or {}, "rate_hz": info.get("rate_hz"),
                "message": info.get("message", "")}
    return Record(unit=unit, kind="calibration", run=run, time=time, status=status,
                  rig=str(info.get("rig") or "unknown"), procedure_name=name, procedure_sha256=sha,
                  software=str(info.get("software") or "unknown"), temperature=mean_temperature(run_dir),
                  run_directory=str(run_dir), document=document, triads=triads)


def verification_record(run_dir, unit=None) -> Record:
    """The verification record of a run directory (its verification_result.yaml)."""
    run_dir = pathlib.Path(run_dir).resolve()
    path = run_dir / VERIFICATION_FILE
    try:
        data = load_yaml(path, "verification result")
    except InputError as exc:
        raise StoreError(str(exc)) from None
    if not isinstance(data, dict) or data.get("format") != VERIFICATION_FORMAT:
        raise StoreError(f"{path}: format: expected {VERIFICATION_FORMAT}")
    info = read_run_file(run_dir)
    found_unit, run, dir_time = _identity(run_dir, info)
    triads = [TriadRecord(name, t["kind"], t["units"], t.get("matrix"), {"limit": t["limit"]},
                          {k: t[k] for k in ("max_abs_residual", "rms_residual") if k in t}, t["status"])
              for name, t in (data.get("triads") or {}).items()]
    return Record(unit=unit or data.get("unit") or found_unit, kind="verification", run=data.get("run") or run,
                  time=data.get("time") or dir_time, status=data["status"], rig=str(info.get("rig") or "unknown"),
                  procedure_name=data.get("procedure", {}).get("name", ""),
                  procedure_sha256=data.get("procedure", {}).get("sha256", ""),
                  software=str(info.get("software") or "unknown"), temperature=mean_temperature(run_dir),
                  run_directory=str(run_dir), document=data, triads=triads,
                  verifies=(data.get("calibration") or {}).get("run") or None)


def records_of(run_dir, unit=None) -> list:
    """The records a run directory holds: its calibration (also a failed one) unless it is a verification
    run, and its verification when it has verification_result.yaml (a recording verified offline has both)."""
    run_dir = pathlib.Path(run_dir)
    found = []
    verified = (run_dir / VERIFICATION_FILE).exists()
    if (run_dir / "calibration.yaml").exists() or not verified:
        found.append(calibration_record(run_dir, unit))
    if verified:
        found.append(verification_record(run_dir, unit))
    return found


def import_run(store, run_dir, unit=None):
    """Stores a run directory's records (calibration first, so a verification finds it); returns the last
    record and whether it was added (all records are in `store_all`'s answer)."""
    return store_all(store, run_dir, unit)[-1]


def store_all(store, run_dir, unit=None):
    """[(record, added)] for every record of a run directory, each in its own transaction."""
    out = []
    for record in records_of(run_dir, unit):
        record.id, added = store.add(record)
        out.append((record, added))
    return out
