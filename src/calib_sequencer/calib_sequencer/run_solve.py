"""A run's calibration/solve call, sent as soon as its last observation is in, its outputs staged until the run succeeds.

The steps after the last observation (the closing HOME: seconds of table motion) add nothing to the solve, so
the solver works while the table moves. Its files go into a staging directory inside the run directory and
move beside the bag only once the run has succeeded: an aborted run keeps its recording but no calibration.
"""

import pathlib
import shutil
import threading

from calib_sequencer import parameters

STAGING = ".solve"


class RunSolve:
    """One solve request of one run directory; `send` never blocks the run."""

    def __init__(self, client, directory, closing=lambda: False):
        self.client = client
        self.directory = pathlib.Path(directory)
        self.staging = self.directory / STAGING
        self.closing = closing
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
        self.future.add_done_callback(lambda _: self._done.set())
        return True

    def wait(self, timeout):
        """The solver's response, or None when it did not come within timeout s (or the node shuts down)."""
        if not self.sent or not parameters.wait_event(self._done, timeout, self.closing):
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
