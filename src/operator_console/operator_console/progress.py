"""A run as the page shows it: its start, progress from the sequencer's feedback, and its end (residuals, parameters)."""

import pathlib

from operator_console import runs


def started(procedure_id, checked):
    """The run's entry in the state at its start, from runs.validate's answer."""
    return {"status": "starting", "procedure": procedure_id, "name": checked["name"], "step": 0,
            "count": checked["steps"], "command": "", "state": "", "elapsed": 0.0, "remaining": checked["planned_s"],
            "live": {}, "message": "", "run_directory": None, "report": None, "residuals": None, "parameters": None}


def from_feedback(f):
    """RunProcedure feedback -> the changes of the run's entry."""
    return {"step": int(f.step_index), "count": int(f.step_count), "command": f.command, "state": f.state,
            "elapsed": round(f.elapsed, 1), "remaining": round(f.remaining, 1),
            "live": {n: round(v, 6) for n, v in zip(f.live_names, f.live_average)}}


def from_result(status, result, warn):
    """The end: status (succeeded, aborted, canceled, failed), the RunProcedure result; warn(text) for the log."""
    changes = {"status": status if status != "succeeded" or result.success else "failed",
               "message": result.message, "residuals": runs.residuals(result.residuals)}
    if result.run_directory:
        run_dir = pathlib.Path(result.run_directory)
        changes["run_directory"] = run_dir.name
        if (run_dir / runs.REPORT_NAME).is_file():
            changes["report"] = f"/runs/{run_dir.name}/{runs.REPORT_NAME}"
    if result.calibration_file:
        try:
            changes["parameters"] = runs.parameters(result.calibration_file)
        except Exception as exc:  # noqa: BLE001 - the residuals still show
            warn(f"parameters of {result.calibration_file} not read: {exc}")
    return changes
