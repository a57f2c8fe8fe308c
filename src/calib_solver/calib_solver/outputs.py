"""One solve from files to files: observation CSV in; calibration YAML, calConsts.h/.c and report.html out."""

from __future__ import annotations

import dataclasses
import pathlib

from autocal_core.calibration import Calibration, save

from . import calconsts, observations, report
from .estimator import SolveError, SolveOptions, solve

REPORT_NAME = "report.html"


@dataclasses.dataclass
class SolveResult:
    calibration: Calibration
    calibration_file: pathlib.Path
    constants_header: pathlib.Path
    constants_source: pathlib.Path
    report_file: pathlib.Path


def write_outputs(calibration: Calibration, calibration_file) -> SolveResult:
    """Writes the calibration and, beside it, the firmware constants and the HTML report."""
    path = save(calibration, calibration_file)
    header, source = calconsts.write(calibration, path.parent)
    html = report.write_html(calibration, path.parent / REPORT_NAME)
    return SolveResult(calibration, path, header, source, html)


def solve_file(observation_file, output_file=None, options=None, unit="", run="", procedure_name="",
               procedure_hash="") -> SolveResult:
    """Solves an observation file; the calibration goes to output_file (default: beside the CSV)."""
    observation_file = pathlib.Path(observation_file)
    opts = SolveOptions.parse(options)
    obs = observations.read(observation_file)
    cal = solve(obs, opts, unit=unit, run=run,
                procedure={"name": procedure_name, "sha256": procedure_hash},
                source={"observations": str(observation_file.resolve())})
    out = pathlib.Path(output_file) if output_file else observation_file.with_name("calibration.yaml")
    return write_outputs(cal, out)
