"""ROS 2 node of calib_solver: the `calibration/solve` service over the ROS-free estimator."""

import rclpy
import rclpy.exceptions
import rclpy.executors
import rclpy.signals
from rclpy.node import Node

from calib_interfaces.msg import ResidualSummary
from calib_interfaces.srv import Solve

from autocal_core import teardown
from autocal_core.calibration import CalibrationError
from autocal_core.params import Param, declare

from .estimator import EARTH_RATE_MODES, METHODS, SolveError, SolveOptions
from .observations import ObservationError
from .outputs import solve_file


# Node parameter -> solve option (calib_solver.estimator.SolveOptions): the defaults of every solve.
PARAMS = (
    Param("method", "sensor_model", f"least-squares form: {', '.join(METHODS)}"),
    Param("weighted", True, "weight observations by 1/sem^2 when every one has a sem"),
    Param("earth_rate", "pairing", f"Earth rate: {', '.join(EARTH_RATE_MODES)} (known needs the latitude)"),
    Param("latitude_deg", 49.2, "latitude of the rig, deg (used with earth_rate: known)", (-90.0, 90.0),
          old="latitude"),
    Param("heading_deg", 0.0, "azimuth of the table's x axis, deg clockwise from north", (-360.0, 360.0),
          old="heading"),
    Param("g_sensitivity", False, "fit the gyro's sensitivity to specific force"),
    Param("temperature", False, "fit a linear temperature term of bias"),
    Param("outlier_sigma", 5.0, "flag an observation whose residual exceeds this many sigma", (1.0, 100.0)),
)
OPTION_OF = {"latitude_deg": "latitude", "heading_deg": "heading"}
WARM_UP_AFTER_S = 10.0   # s after the node starts


class SolverNode(Node):
    """Serves calibration/solve; the parameters are the default model options of every solve."""

    def __init__(self):
        super().__init__("calib_solver")
        declare(self, PARAMS)
        self.create_service(Solve, "calibration/solve", self.on_solve)
        # The solve's heavy modules load once the graph has started, not with the node (start-up is the
        # run's critical path) nor with the first solve (the end of the run waits for it).
        self._warm_up = self.create_timer(WARM_UP_AFTER_S, self._load_solve_modules)

    def _load_solve_modules(self):
        self._warm_up.cancel()
        import matplotlib.backends.backend_agg  # noqa: F401 - the report's plots
        import matplotlib.figure  # noqa: F401
        import scipy.stats  # noqa: F401 - the fit's chi2 test

    def default_options(self):
        return {OPTION_OF.get(p.name, p.name): self.get_parameter(p.name).value for p in PARAMS}

    def on_solve(self, request, response):
        try:
            options = SolveOptions.parse(request.options_yaml, "options_yaml", defaults=self.default_options())
            result = solve_file(request.observation_file, request.output_file or None,
                                options, unit=request.unit_name,
                                run=request.run_id, procedure_name=request.procedure_name,
                                procedure_hash=request.procedure_hash)
        except (ObservationError, SolveError, CalibrationError, OSError) as exc:
            response.success = False
            response.message = str(exc)
            self.get_logger().error(f"solve {request.observation_file}: {exc}")
            return response
        response.success = True
        response.message = "ok"
        response.calibration_file = str(result.calibration_file)
        response.constants_header = str(result.constants_header)
        response.constants_source = str(result.constants_source)
        response.report_file = str(result.report_file)
        for name, triad in result.calibration.triads.items():
            fit = triad.fit
            response.residuals.append(ResidualSummary(
                triad=name, kind=triad.kind, units=triad.units, observations=int(fit["observations"]),
                max_abs_residual=[float(v) for v in fit["max_abs_residual"]],
                rms_residual=[float(v) for v in fit["rms_residual"]], flags=list(triad.flags)))
        self.get_logger().info(f"solved {request.observation_file}: {response.calibration_file}")
        return response


def main(args=None):
    # rclpy's own handlers (SIGINT and SIGTERM) shut the context down and wake the spin.
    rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.ALL)
    try:
        node = SolverNode()
    except (ValueError, rclpy.exceptions.InvalidParameterValueException,
            rclpy.exceptions.InvalidParameterTypeException) as exc:
        rclpy.logging.get_logger("calib_solver").fatal(f"parameter refused: {exc}")
        rclpy.try_shutdown()
        raise SystemExit(2) from None
    try:
        teardown.spin(lambda: rclpy.spin(node))
    finally:
        teardown.finish("calib_solver", [node])
    teardown.leave()
