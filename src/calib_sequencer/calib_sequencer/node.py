"""The calib_sequencer node: runs a procedure as the calibration/run_procedure action, recording every run to MCAP."""

import threading

import rclpy
from calib_interfaces.action import RunProcedure
from calib_interfaces.msg import RawFrame, StepEvent
from calib_interfaces.srv import Solve
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from autocal_core import teardown
from autocal_core.executors import ThreadedExecutor
from autocal_core.layout import LayoutError, default_layout_file, load_layout
from calib_sequencer import parameters
from calib_sequencer import plan as plan_module
from calib_sequencer import procedure as procedure_module
from calib_sequencer import run as run_module
from calib_sequencer import window as window_module
from calib_sequencer.recorder import RunDirectory, qos_profile
from calib_sequencer.recording import Recording
from calib_sequencer import run_solve
from calib_sequencer.diagnostics import run_status
from calib_sequencer.run_solve import RunSolve
from calib_sequencer.report import STEP_EVENTS, Report
from calib_sequencer.table_client import TableClient


def _stamp_ns(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


class Sequencer(Node):
    """Validates, plans and runs calibration procedures through the rotary_table actions; calls the solver."""

    def __init__(self):
        super().__init__("calib_sequencer")
        parameters.declare(self)
        self.callbacks = ReentrantCallbackGroup()
        self._busy = threading.Lock()
        self._closing = False
        self._rig_parameters = {}
        self.layout = self._load_layout()
        self._field_order = window_module.FieldOrder(self.layout) if self.layout is not None else None
        # The recorded streams (hundreds of messages a second) get a node and a single-threaded executor of
        # their own: rclpy's multi-threaded executor cannot keep up with them on a busy machine.
        self.io = Node("calib_sequencer_io", context=self.context)

        self.step_events = self.create_publisher(StepEvent, STEP_EVENTS, QoSProfile(
            depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.diagnostics = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        table = TableClient(self, self.callbacks, lambda: self.runner.notify(), lambda: self._closing)
        # The report is the run's own (its goal and directory): set when a run opens.
        self.runner = run_module.Runner(table, None, self.layout, lambda: self.get_clock().now().nanoseconds)
        self._solve = self.create_client(Solve, "calibration/solve", callback_group=self.callbacks)
        self.recording = Recording(self, self.io, self.runner.condition)
        self.recording.subscribe(self.resolve_topic_name("imu/raw_frame"), "calib_interfaces/msg/RawFrame",
                                 self._on_frame, raw_handler=True, during_runs=True)
        self.recording.subscribe(self.resolve_topic_name("table/state"), "calib_interfaces/msg/TableState",
                                 self._on_table)
        self._server = ActionServer(
            self, RunProcedure, "calibration/run_procedure", execute_callback=self._execute,
            goal_callback=self._on_goal, cancel_callback=lambda _: CancelResponse.ACCEPT,
            callback_group=self.callbacks)
        self.io.create_timer(0.5, self.recording.discover)
        # The rig's nodes' parameter clients, made as the nodes appear: matched by the time a run reads them.
        self._parameter_clients = parameters.ParameterClients(self, skip=(self.io.get_name(),),
                                                              callback_group=self.callbacks,
                                                              closing=lambda: self._closing)
        self.create_timer(0.2, self._parameter_clients.refresh, callback_group=self.callbacks)
        self.io.create_timer(0.1, self.recording.flush)
        self.create_timer(1.0, self._publish_diagnostics, callback_group=self.callbacks)
        self.get_logger().info("ready: action calibration/run_procedure")

    # --- parameters ---------------------------------------------------------------------------------------

    def _param(self, name):
        return self.get_parameter(name).value

    def _settings(self):
        table = parameters.of_node(self._rig_parameters, "rotary_table") or {}
        tolerance = table.get("steady_tolerance")     # rotary_table's own, when its parameters were read
        return run_module.Settings(
            rate_settle_time=self._param("rate_settle_time_s"), stop_latency=self._param("stop_latency_s"),
            stream_timeout=self._param("stream_timeout_s"), command_margin=self._param("command_margin_s"),
            server_timeout=self._param("server_timeout_s"),
            rate_tolerance=tolerance if isinstance(tolerance, float) else 0.1)

    def _timing(self):
        return plan_module.Timing(self._param("settle_time_s"), self._param("rate_settle_time_s"),
                                  self._param("stop_latency_s"), self._param("home_search_time_s"),
                                  self._param("table_rotate_slack_s"))

    def _load_layout(self):
        try:
            return load_layout(self._param("layout_file") or str(default_layout_file()))
        except LayoutError as error:
            self.get_logger().error(f"layout: {error}")
            return None

    def _on_frame(self, data):
        # Called under the runner's lock (no run opens or closes meanwhile). A frame after a run's end (until
        # the subscription is dropped) only tells the stream is there: no message object for it.
        if self.runner.run is None:
            self.runner.on_frame(None, None, None)
            return
        frame = deserialize_message(data, RawFrame)
        values = self._field_order(frame.field_names, frame.values) if self._field_order is not None else None
        self.runner.on_frame(frame.sample_counter, values, _stamp_ns(frame.header))

    def _on_table(self, s):
        self.runner.on_table_state(run_module.TableState(
            _stamp_ns(s.header), s.connected, s.inner_position, s.outer_position, s.inner_velocity, s.outer_velocity,
            s.inner_moving, s.outer_moving, s.last_error_code, s.last_error_text, s.outer_wrap, s.stop_count))

    def _publish_diagnostics(self):
        array = DiagnosticArray(status=[run_status(self.runner.run, self.recording.files)])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics.publish(array)

    # --- the action ---------------------------------------------------------------------------------------

    def _on_goal(self, goal):
        # One run at a time: the table and the sensor unit cannot serve two.
        if self._busy.locked():
            self.get_logger().warning("rejected a run_procedure goal: a run is in progress")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _execute(self, goal_handle):
        if not self._busy.acquire(blocking=False):
            goal_handle.abort()
            return RunProcedure.Result(success=False, message="a run is in progress")
        self.get_logger().info("run_procedure goal accepted: preparing its run")
        self.recording.arm(True)    # the run's subscriptions match their publishers while it is prepared
        try:
            return self._execute_locked(goal_handle)
        finally:
            self.recording.arm(False)
            self._busy.release()

    def _execute_locked(self, goal_handle):
        goal = goal_handle.request
        result = RunProcedure.Result()
        try:
            procedure, plan = self._prepare(goal)
        except (procedure_module.ProcedureError, run_module.Abort, ValueError) as error:
            self.get_logger().error(f"procedure rejected: {error}")
            goal_handle.abort()
            result.message = str(error)
            return result
        run = run_module.Run(procedure, plan, self._settings(), lambda: goal_handle.is_cancel_requested)
        files = self._open_run(goal, run, goal_handle)
        self.get_logger().info(f"run {files.directory.name}: {procedure.name}, {len(procedure.steps)} steps, "
                               f"planned {plan.total_time:.1f} s")
        result.run_directory = str(files.directory)
        solve = RunSolve(self._solve, files.directory, lambda: self._closing, self.runner.report.solved)
        run.observed = lambda: self._solve_early(run, files, solve)
        try:
            self.runner.execute(run)
        except Exception as error:  # noqa: BLE001 - Abort or a fault: the node keeps running, the run aborts
            reason = str(error) if isinstance(error, run_module.Abort) else repr(error)
            self.get_logger().error(f"run {files.directory.name} aborted at step {run.step_index}: {reason}")
            self._close_run(run, files)
            solve.discard(self._param("solve_timeout_s"))
            result.message = f"aborted at step {run.step_index}: {reason}; recorded data kept in {files.directory}"
            if self._closing:
                return result
            if getattr(error, "canceled", False):
                goal_handle.canceled()
            else:
                goal_handle.abort()
            return result
        self.get_logger().info(f"run {files.directory.name}: steps done in {run.elapsed():.1f} s")
        self._solve_run(run, files, self._close_run(run, files), result, solve)
        if self._closing:
            return result
        if result.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    def _prepare(self, goal):
        if self.layout is None:
            raise run_module.Abort(f"no valid layout ({self._param('layout_file') or 'scc4.yaml'}): see the node's log")
        self._rig_parameters = parameters.graph_parameters(
            self._parameter_clients, closing=lambda: self._closing,
            timeout=parameters.timing_value(self, "server_timeout"), expect=("rotary_table",))
        own = {n: self._param(f"table.{procedure_module.PARAMETER_OF[n]}") for n in procedure_module.LIMIT_NAMES}
        limits = procedure_module.table_limits(own, parameters.of_node(self._rig_parameters, "rotary_table"))
        if goal.procedure_yaml:
            procedure = procedure_module.parse(goal.procedure_yaml, source="procedure_yaml", limits=limits)
        elif goal.procedure_file:
            procedure = procedure_module.load(procedure_module.procedure_path(goal.procedure_file), limits)
        else:
            raise run_module.Abort("the goal names no procedure (procedure_file or procedure_yaml)")
        state = self.runner.table_state
        if state is None:
            return procedure, plan_module.validate(procedure, limits, self._timing())
        return procedure, plan_module.validate(procedure, limits, self._timing(), (state.inner_position,
                                               state.outer_position), start_wrap=state.outer_wrap)

    def _open_run(self, goal, run, goal_handle):
        topics = {self.resolve_topic_name(STEP_EVENTS): ("calib_interfaces/msg/StepEvent",
                                                         [qos_profile(durability="transient_local", depth=50)])}
        # The directory and the bag's start are made outside the recording's lock: every frame callback
        # waits for that lock, and a slow start (a loaded machine) held them past the stream's time-out,
        # so step 1 aborted on a "lost" stream. Topics discovered meanwhile are added under the lock.
        with self.runner.condition:
            snapshot = dict(self.recording.topics)
        topics.update(snapshot)
        files = RunDirectory.open(goal.output_root or self._param("output_root"), goal.unit_name,
                                  run.procedure, run.plan, self._rig_parameters, self.layout, topics)
        with self.runner.condition:
            self.runner.report = Report(self, goal_handle, run, files)
            self.recording.open(files, snapshot)
            # The raw frames' subscription is made for the run: a frame of a run before this one proves nothing.
            self.runner.last_frame_time = None
            self.runner.begin(run)
        self.recording.wait_for_streams(lambda: self._closing)
        return files

    def _close_run(self, run, files):
        """Closes the bag and writes the observation file; returns the CSV path (None without observations)."""
        with self.runner.condition:  # no callback writes to the bag once it is closing
            self.recording.files = None
        self.runner.end(run)
        return files.close(run.observations)

    def _solve_request(self, run, files, csv_path):
        return run_solve.solve_request(run, files, csv_path, self._param("solver_options_yaml"))

    def _solve_early(self, run, files, solve):
        """The last observation is in: the solve starts while the remaining steps (the closing HOME) run."""
        try:
            csv_path = files.write_observations(run.observations)
            sent = csv_path is not None and solve.send(self._solve_request(run, files, csv_path))
        except OSError as error:  # the run goes on; the solve is sent at its end
            self.get_logger().warning(f"run {files.directory.name}: early solve not sent ({error})")
            return
        if sent:
            self.get_logger().info(f"run {files.directory.name}: last observation in at {run.elapsed():.1f} s, "
                                   f"solve sent")

    def _solve_run(self, run, files, csv_path, result, solve):
        run_solve.finish(solve, run, files, csv_path, result, lambda: self._solve_request(run, files, csv_path),
                         lambda: self._solve.wait_for_service(timeout_sec=self._param("server_timeout_s")),
                         self._param("solve_timeout_s"))

    def shutdown(self, timeout=5.0):
        """Closes the bag of a run still in progress (SIGINT/SIGTERM), so it needs no recovery.

        The run's thread then ends at its next check; a rotation in progress stops by itself (its duration).
        """
        self._closing = True
        with self.runner.condition:
            files, self.recording.files = self.recording.files, None
        if files is not None:
            files.recorder.close()
            self.get_logger().warning(f"shutting down during run {files.directory.name}: bag closed")
        self.runner.close()
        # Let the run's thread reach its end (it checks the flag) before the node is destroyed under it.
        if self._busy.acquire(timeout=timeout):
            self._busy.release()


def main(args=None):
    rclpy.init(args=args)
    node = Sequencer()
    executor = ThreadedExecutor(num_threads=4)
    executor.add_node(node)
    io_executor = SingleThreadedExecutor()
    io_executor.add_node(node.io)
    threading.Thread(target=teardown.spin, args=(io_executor.spin,), daemon=True).start()
    try:
        teardown.spin(executor.spin)
    finally:
        node.shutdown()     # the bag is closed first
        teardown.finish("calib_sequencer", (node.io, node), (executor, io_executor), executor_timeout=4.0,
                        timeout=10.0)
    teardown.leave()
