"""The sequencer's diagnostics status: idle, or the run in progress with its step, counter restarts and rejected frames."""

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue


def run_status(run, files):
    """The DiagnosticStatus of the run in progress (run and its RunDirectory), or idle when there is none."""
    status = DiagnosticStatus(name="calib_sequencer: run", hardware_id="calib_sequencer",
                              level=DiagnosticStatus.OK, message="idle")
    if run is not None and files is not None:
        status.message = f"running {run.procedure.name} step {run.step_index}/{len(run.procedure.steps)}"
        status.values = [KeyValue(key="elapsed_s", value=f"{run.elapsed():.1f}"),
                         KeyValue(key="run_directory", value=str(files.directory))]
        if run.counter_restarts:
            status.level = DiagnosticStatus.WARN
            status.message += f"; the sensor counter restarted {run.counter_restarts} time(s)"
            status.values.append(KeyValue(key="counter_restarts", value=str(run.counter_restarts)))
        if run.rejected_frames:
            status.values.append(KeyValue(key="rejected_frames", value=str(run.rejected_frames)))
    return status
