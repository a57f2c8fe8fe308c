"""A run's calibration/solve call, sent as soon as its last observation is in, its outputs staged until the run succeeds.

The steps after the last observation (the closing HOME: seconds of table motion) add nothing to the solve, so
the solver works while the table moves. Its files go into a staging directory inside the run directory and
move beside the bag only once the run has succeeded: an aborted run keeps its recording but no calibration.
"""

import pathlib
import shutil
import threading

import yaml

from autocal_core import services

STAGING = ".solve"


class RunSolve:
    """One solve request of one run directory; `send` never blocks the run."""

    def __init__(self, client, directory, closing=lambda: False, solved=lambda staged_calibration: None):
        """solved(path): called with the staged calibration as soon as a solve succeeded (a client may start on
        it while the closing steps run); never called for a failed one."""
        self.client = client
        self.directory = pathlib.Path(directory)
        self.staging = self.directory / STAGING
        self.closing = closing
        self.solved = solved
        self.future = None
        self._done = threading.Event()

    @property
    def sent(self):
        return self.future is not None

    def send(self, request_of):
        """Sends `request_of(output_file)` when the solver is there; False (nothing sent) when it is not yet."""
        if self.sent:
            return True
        if not self.client.service_is_ready():
            return False
        self.staging.mkdir(exist_ok=True)
        self.future = self.client.call_async(request_of(self.staging / "calibration.yaml"))
        self.future.add_done_callback(self._on_done)
        return True

    def _on_done(self, future):
        self._done.set()
        response = future.result() if not future.cancelled() and future.exception() is None else None
        if response is not None and response.success and response.calibration_file:
            self.solved(response.calibration_file)

    def wait(self, timeout):
        """The solver's response, or None when it did not come within timeout s (or the node shuts down)."""
        if not self.sent or not services.wait_event(self._done, timeout, self.closing):
            return None
        return self.future.result()

    def adopt(self, response):
        """The staged outputs move into the run directory; the response then names them there."""
        for staged in sorted(self.staging.iterdir()):
            staged.replace(self.directory / staged.name)
        self.staging.rmdir()
        for field in ("calibration_file", "constants_header", "constants_source", "report_file"):
            value = getattr(response, field)
            if value:
                setattr(response, field, str(self.directory / pathlib.Path(value).name))
        return response

    def discard(self, timeout):
        """An aborted run: the solve in flight may end (bounded wait), then its staged outputs go."""
        if self.sent:
            self.wait(timeout)
        shutil.rmtree(self.staging, ignore_errors=True)


def solve_request(run, files, csv_path, options_yaml):
    """The run's Solve request for an output file (the staging directory's calibration.yaml)."""
    from calib_interfaces.srv import Solve

    options = yaml.safe_load(options_yaml or "{}") or {}
    if run.procedure.latitude is not None and isinstance(options, dict):
        # The automatic references already hold the Earth rate: the solver must not add it again.
        options.setdefault("earth_rate", "ignore")

    def request_of(output_file):
        return Solve.Request(observation_file=str(csv_path), output_file=str(output_file),
                             options_yaml=yaml.safe_dump(options) if options else "", unit_name=files.unit,
                             run_id=files.directory.name, procedure_name=run.procedure.name,
                             procedure_hash=run.procedure.sha256)
    return request_of


def finish(solve, run, files, csv_path, result, request_of, solver_ready, solve_timeout):
    """The run's result from its solve, sent now when it was not sent early (solver_ready(): the service waited for)."""
    if csv_path is None:
        result.success = True
        result.message = f"run complete in {run.elapsed():.1f} s; no observations to solve"
        return
    if not solve.sent and not (solver_ready() and solve.send(request_of())):
        result.message = f"run recorded in {files.directory}, but calibration/solve is not available"
        return
    response = solve.wait(solve_timeout)
    if response is None:
        solve.discard(0.0)
        result.message = f"run recorded in {files.directory}, but calibration/solve timed out"
        return
    if response.success:
        solve.adopt(response)
    else:
        solve.discard(0.0)
    result.success = bool(response.success)
    result.calibration_file = response.calibration_file
    result.residuals = list(response.residuals)
    result.message = (f"run complete in {run.elapsed():.1f} s (planned {run.plan.total_time:.1f} s); "
                      + (f"calibration {response.calibration_file}" if response.success
                         else f"solve failed: {response.message}"))
