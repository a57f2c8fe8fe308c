"""ROS 2 node of calib_solver: the `calibration/solve` service over the ROS-free estimator."""

import rclpy
import rclpy.executors
import rclpy.signals
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.node import Node

from calib_interfaces.msg import ResidualSummary
from calib_interfaces.srv import Solve

from autocal_core.calibration import CalibrationError
from .estimator import EARTH_RATE_MODES, METHODS, SolveError, SolveOptions
from .observations import ObservationError
from .outputs import solve_file


class SolverNode(Node):
    """Serves calibration/solve; the parameters are the default model options of every solve."""

    def __init__(self):
        super().__init__("calib_solver")
        self.declare_parameter("method", "sensor_model", ParameterDescriptor(
            description=f"Least-squares form: {', '.join(METHODS)}"))
        self.declare_parameter("weighted", True, ParameterDescriptor(
            description="Weight observations by 1/sem^2 when every one has a sem"))
        self.declare_parameter("earth_rate", "pairing", ParameterDescriptor(
            description=f"Earth rate: {', '.join(EARTH_RATE_MODES)} (known needs latitude)"))
        self.declare_parameter("latitude", 49.2, ParameterDescriptor(
            description="Latitude of the rig, deg (used with earth_rate: known)",
            floating_point_range=[FloatingPointRange(from_value=-90.0, to_value=90.0)]))
        self.declare_parameter("heading", 0.0, ParameterDescriptor(
            description="Azimuth of the table's x axis, deg clockwise from north",
            floating_point_range=[FloatingPointRange(from_value=-360.0, to_value=360.0)]))
        self.declare_parameter("g_sensitivity", False, ParameterDescriptor(
            description="Fit the gyro's sensitivity to specific force"))
        self.declare_parameter("temperature", False, ParameterDescriptor(
            description="Fit a linear temperature term of bias"))
        self.declare_parameter("outlier_sigma", 5.0, ParameterDescriptor(
            description="Flag an observation whose residual exceeds this many sigma",
            floating_point_range=[FloatingPointRange(from_value=1.0, to_value=100.0)]))
        self.create_service(Solve, "calibration/solve", self.on_solve)

    def default_options(self):
        names = ("method", "weighted", "earth_rate", "latitude", "heading", "g_sensitivity",
                 "temperature", "outlier_sigma")
        return {name: self.get_parameter(name).value for name in names}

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
    node = SolverNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
