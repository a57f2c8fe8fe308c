"""Procedures the console offers (shipped, and files under the output root), their validation, and the run history."""

import pathlib
import re

import yaml

from operator_console.manual import ApiError

# A run directory's name (docs/contracts.md, "Run recording"): <UTC %Y%m%dT%H%M%SZ>-<unit>.
RUN_NAME = re.compile(r"^\d{8}T\d{6}Z-.+$")
REPORT_NAME = "report.html"
# Procedure files under the output root, searched this deep (a run directory holds its own copy: skipped).
MAX_DEPTH = 3


def shipped_procedures():
    from ament_index_python.packages import get_package_share_directory
    return pathlib.Path(get_package_share_directory("calib_sequencer"), "procedures")


def is_run_directory(path):
    return path.is_dir() and bool(RUN_NAME.match(path.name)) and (path / "procedure.yaml").is_file()


def procedures(output_root, shipped=None):
    """[{id, name, source, path}]: the shipped procedures, then *.yaml under the output root outside run directories."""
    shipped = pathlib.Path(shipped) if shipped else shipped_procedures()
    found = [{"id": f"shipped/{p.name}", "name": p.stem, "source": "shipped", "path": str(p)}
             for p in sorted(shipped.glob("*.yaml"))]
    root = pathlib.Path(output_root)

    def walk(folder, depth):
        try:
            entries = sorted(folder.iterdir())
        except OSError:
            return
        for entry in entries:
            if entry.is_dir() and depth < MAX_DEPTH and not is_run_directory(entry) and not entry.is_symlink():
                walk(entry, depth + 1)
            elif entry.is_file() and entry.suffix in (".yaml", ".yml"):
                rel = entry.relative_to(root).as_posix()
                found.append({"id": f"root/{rel}", "name": rel, "source": "output root", "path": str(entry)})

    if root.is_dir():
        walk(root, 0)
    return found


def resolve(procedure_id, output_root, shipped=None):
    """The file of a procedure id from procedures(); ApiError 404 naming the id when it is not offered."""
    if not isinstance(procedure_id, str) or not procedure_id:
        raise ApiError(400, "bad_request", "field 'procedure' must be a procedure id from GET /api/procedures")
    for entry in procedures(output_root, shipped):
        if entry["id"] == procedure_id:
            return pathlib.Path(entry["path"])
    raise ApiError(404, "no_procedure", f"procedure {procedure_id!r} is not offered (see GET /api/procedures)")


def validate(path, limits, timing):
    """{valid, name, steps, planned_s, errors}: every issue of the procedure against the table's limits."""
    from calib_sequencer.plan import check
    plan, issues = check(str(path), limits, timing)
    answer = {"valid": not issues, "errors": [str(i) for i in issues], "name": None, "steps": None,
              "planned_s": None}
    if plan is not None:
        answer.update(name=plan.procedure.name, steps=len(plan.steps), planned_s=round(plan.total_time, 1),
                      physical_minimum_s=round(plan.physical_minimum, 1), max_wrap_deg=round(plan.max_wrap, 1))
    return answer


def run_status(path):
    """succeeded (a calibration), failed (observations, no calibration) or incomplete (neither yet)."""
    if (path / "calibration.yaml").is_file():
        return "succeeded"
    if (path / "observations.csv").is_file():
        return "failed"
    return "incomplete"


def history(output_root, current=None):
    """The run directories under the output root, newest first: {name, status, procedure, report}."""
    root = pathlib.Path(output_root)
    if not root.is_dir():
        return []
    runs = []
    for path in sorted((p for p in root.iterdir() if is_run_directory(p)), key=lambda p: p.name, reverse=True):
        status = "running" if current and path.resolve() == pathlib.Path(current).resolve() else run_status(path)
        try:
            procedure = (yaml.safe_load((path / "procedure.yaml").read_text(errors="replace")) or {}).get("name")
        except (yaml.YAMLError, AttributeError, OSError):
            procedure = None
        report = (path / REPORT_NAME).is_file()
        runs.append({"name": path.name, "status": status, "procedure": procedure if isinstance(procedure, str) else None,
                     "report": f"/runs/{path.name}/{REPORT_NAME}" if report else None})
    return runs


def run_file(output_root, name, filename):
    """A file of a run directory for the page (its report); ApiError 404 for anything else."""
    root = pathlib.Path(output_root).resolve()
    path = (root / name / filename).resolve()
    if not RUN_NAME.match(name) or "/" in filename or path.parent.parent != root or not path.is_file():
        raise ApiError(404, "not_found", f"no file {filename!r} in run {name!r}")
    return path


def parameters(calibration_file):
    """Per triad: bias, scale and misalignment with their sigmas, from the run's calibration.yaml."""
    from autocal_core import calibration as calibration_module
    cal = calibration_module.load(calibration_file)
    out = []
    for name, triad in cal.triads.items():
        fit = triad.fit
        entry = {"triad": name, "kind": triad.kind, "units": triad.units}
        for key in ("bias", "scale"):
            entry[key] = fit.get(key)
            entry[f"{key}_sigma"] = fit.get(f"{key}_sigma")
        out.append(entry)
    return out


def residuals(summaries):
    """ResidualSummary messages as rows of the page's residual table."""
    return [{"triad": r.triad, "kind": r.kind, "units": r.units, "observations": int(r.observations),
             "max_abs": [float(v) for v in r.max_abs_residual], "rms": [float(v) for v in r.rms_residual],
             "flags": list(r.flags)} for r in summaries]
