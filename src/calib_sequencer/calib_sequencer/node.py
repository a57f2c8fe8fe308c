"""The calib_sequencer node: runs a procedure as the calibration/run_procedure action, recording every run to MCAP."""

import bisect
import collections
import concurrent.futures
import datetime
import importlib
import pathlib
import re
import sys
import threading
import time

import numpy as np
import rclpy
import yaml
from action_msgs.msg import GoalStatus
from calib_interfaces.action import Home, MoveTo, Rotate, RunProcedure
from calib_interfaces.msg import StepEvent
from calib_interfaces.srv import Solve
from calib_solver import observations as obs_module
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from autocal_core.layout import LayoutError, default_layout_file, load_layout
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.parameter import parameter_value_to_python
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from std_srvs.srv import Trigger

from calib_sequencer import plan as plan_module
from calib_sequencer import procedure as procedure_module
from calib_sequencer import window as window_module
from calib_sequencer.recorder import Recorder, qos_profile

# Topics recorded besides the raw frames and the table state (which the node also reads).
RECORD_PREFIXES = ("/imu/",)
RECORD_TOPICS = ("/joint_states", "/diagnostics")
STEP_EVENTS = "calibration/step_events"
LIMIT_NAMES = ("max_speed", "min_speed", "travel_speed", "accel", "decel", "jerk", "inner_min", "inner_max",
               "outer_min", "outer_max", "cable_wrap")


class Abort(Exception):
    """Ends a run early; the reason goes into the result, the ABORT step event and the log."""

    def __init__(self, reason, canceled=False):
        super().__init__(reason)
        self.canceled = canceled


def _message_class(type_name):
    package, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def _float_range(low, high):
    return [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]


class Run:
    """The state of the run in progress: its procedure, plan, recorder, window and what it has observed."""

    def __init__(self, goal_handle, procedure, plan, directory, recorder, unit):
        self.goal_handle = goal_handle
        self.unit = unit
        self.procedure = procedure
        self.plan = plan
        self.directory = directory
        self.recorder = recorder
        self.started = time.monotonic()
        self.window = None
        self.observations = []
        self.offsets = {}            # gyro triad -> bias removed from later gyro windows
        self.table_goal = None       # the table action goal in progress (to cancel on abort)
        self.step_index = 0
        self.step_started = self.started
        self.initial_error = 0

    def elapsed(self):
        return time.monotonic() - self.started


class Sequencer(Node):
    """Validates, plans and runs calibration procedures through the rotary_table actions; calls the solver."""

    def __init__(self):
        super().__init__("calib_sequencer")
        self._declare_parameters()
        self.callbacks = ReentrantCallbackGroup()
        self._condition = threading.Condition()
        self._run = None
        self._busy = threading.Lock()
        self._closing = False
        self._last_frame_time = None
        self._table_state = None
        self._table_state_time = None
        self._table_history = collections.deque(maxlen=1200)   # (stamp ns, inner, outer velocity), 2 min at 10 Hz
        self._recorded = {}     # absolute topic -> (type name, offered QoS)
        self.layout = self._load_layout()
        self._field_order = window_module.FieldOrder(self.layout) if self.layout is not None else None
        # The recorded streams (hundreds of messages a second) get a node and a single-threaded executor of
        # their own: rclpy's multi-threaded executor cannot keep up with them on a busy machine.
        self.io = Node("calib_sequencer_io", context=self.context)

        self.step_events = self.create_publisher(StepEvent, STEP_EVENTS, QoSProfile(
            depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._home = ActionClient(self, Home, "table/home", callback_group=self.callbacks)
        self._move = ActionClient(self, MoveTo, "table/move_to", callback_group=self.callbacks)
        self._rotate = ActionClient(self, Rotate, "table/rotate", callback_group=self.callbacks)
        self._stop = self.create_client(Trigger, "table/stop", callback_group=self.callbacks)
        self._solve = self.create_client(Solve, "calibration/solve", callback_group=self.callbacks)
        self._subscribe(self.resolve_topic_name("imu/raw_frame"), "calib_interfaces/msg/RawFrame", self._on_frame)
        self._subscribe(self.resolve_topic_name("table/state"), "calib_interfaces/msg/TableState", self._on_table)
        self._server = ActionServer(
            self, RunProcedure, "calibration/run_procedure", execute_callback=self._execute,
            goal_callback=self._on_goal, cancel_callback=lambda _: CancelResponse.ACCEPT,
            callback_group=self.callbacks)
        self.io.create_timer(0.5, self._discover)
        self.io.create_timer(0.1, self._flush)
        self.create_timer(1.0, self._publish_diagnostics, callback_group=self.callbacks)
        self.get_logger().info("ready: action calibration/run_procedure")

    # --- parameters ---------------------------------------------------------------------------------------

    def _declare_parameters(self):
        def declare(name, default, description, low=None, high=None):
            descriptor = ParameterDescriptor(description=description)
            if low is not None:
                descriptor.floating_point_range = _float_range(low, high)
            self.declare_parameter(name, default, descriptor)

        declare("output_root", "runs", "directory under which run directories <time>-<unit>/ are made")
        declare("layout_file", "", "the sensor unit's layout file; empty: imu_bridge's scc4.yaml")
        declare("settle_time", 0.5, "s at rest after a move before a STATIC/REMOVE_OFFSET window", 0.0, 60.0)
        declare("rate_settle_time", 0.2, "s after a steady rate before a ROTATE window", 0.0, 60.0)
        declare("stop_latency", 1.0, "s a rotation is held past its window (the table stops itself then)", 0.0, 10.0)
        declare("home_search_time", 0.3, "s the table's home search spends at home (plan only)", 0.0, 60.0)
        declare("table_rotate_slack", 0.5, "s rotary_table adds to a rotation's hold in its wrap check (plan only)",
                0.0, 60.0)
        declare("stream_timeout", 1.0, "s without a raw frame before the sensor stream counts as lost", 0.05, 60.0)
        declare("command_margin", 20.0, "s a table action may run beyond its planned duration", 1.0, 600.0)
        declare("server_timeout", 10.0, "s to wait for the table and solver servers", 0.1, 300.0)
        declare("solve_timeout", 120.0, "s the solve service may take", 1.0, 3600.0)
        declare("solver_options_yaml", "", "solver options as a YAML mapping; empty: the solver's defaults")
        defaults = procedure_module.TableLimits()
        for name in LIMIT_NAMES:
            declare(f"table.{name}", float(getattr(defaults, name)),
                    f"table limit {name} the procedure is validated against", -360.0, 100000.0)
        self.declare_parameter("table.trajectory", defaults.trajectory, ParameterDescriptor(
            description="motion profile the table runs: trapezoidal or s_curve"))

    def _param(self, name):
        return self.get_parameter(name).value

    def _call(self, client, request, timeout):
        """A service call from a run's thread; None when the service is absent or silent."""
        if not client.wait_for_service(timeout_sec=timeout):
            return None
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        return future.result() if self._wait_event(done, timeout) else None

    def _wait_event(self, event, timeout):
        """Waits for an event, giving up early when the node shuts down (its threads must end)."""
        deadline = time.monotonic() + timeout
        while not event.wait(0.1):
            if self._closing or time.monotonic() > deadline:
                return False
        return True

    def _parameter_clients(self, name, namespace="/"):
        base = f"{namespace.rstrip('/')}/{name}"
        return (self.create_client(ListParameters, f"{base}/list_parameters", callback_group=self.callbacks),
                self.create_client(GetParameters, f"{base}/get_parameters", callback_group=self.callbacks))

    def _query_parameters(self, lister, getter, timeout=1.0):
        """Another node's parameters (name -> value) through its parameter services; {} when it does not answer."""
        listing = self._call(lister, ListParameters.Request(), timeout)
        if listing is None or not listing.result.names:
            return {}
        names = list(listing.result.names)
        values = self._call(getter, GetParameters.Request(names=names), timeout)
        if values is None:
            return {}
        found = {}
        for n, v in zip(names, values.values):
            value = parameter_value_to_python(v)
            found[n] = value if isinstance(value, (bool, int, float, str, type(None))) else list(value)
        return found

    def _graph_parameters(self):
        """The parameters of every node of the rig (recorded with the run), this one's included.

        The nodes are asked all at once: one after the other, discovering each node's parameter
        services added a second or two to every run's start.
        """
        # Only nodes that offer parameter services (a command-line client may offer none).
        targets = [(name, namespace) for name, namespace in self.get_node_names_and_namespaces()
                   if name not in (self.get_name(), self.io.get_name()) and not name.startswith("_")
                   and any(service.endswith("/get_parameters") for service, _ in
                           self.get_service_names_and_types_by_node(name, namespace))]
        clients = {target: self._parameter_clients(*target) for target in targets}
        try:
            with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, len(targets))) as pool:
                answers = dict(zip(targets, pool.map(lambda t: self._query_parameters(*clients[t]), targets)))
        finally:
            for lister, getter in clients.values():
                self.destroy_client(lister)
                self.destroy_client(getter)
        found = {}
        for (name, namespace), values in answers.items():
            if values:
                found[f"{namespace.rstrip('/')}/{name}"] = values
            else:
                self.get_logger().warning(f"no parameters from node {namespace.rstrip('/')}/{name}: not recorded")
        names = self.list_parameters([], 0).names
        found[self.get_fully_qualified_name()] = {p.name: p.value for p in self.get_parameters(names)}
        return found

    def _limits(self, table_parameters=None):
        """The limits to validate against: the rotary_table node's own where it has them, else this node's."""
        values = {name: self._param(f"table.{name}") for name in LIMIT_NAMES}
        values["trajectory"] = self._param("table.trajectory")
        for name in values:
            for key in (name, f"limits.{name}"):
                value = (table_parameters or {}).get(key)
                if value is not None and not isinstance(value, bool) and isinstance(value, (int, float, str)):
                    values[name] = value
        return procedure_module.TableLimits.from_mapping(values)

    def _timing(self):
        return plan_module.Timing(self._param("settle_time"), self._param("rate_settle_time"),
                                  self._param("stop_latency"), self._param("home_search_time"),
                                  self._param("table_rotate_slack"))

    def _load_layout(self):
        path = self._param("layout_file")
        if not path:
            path = str(default_layout_file())
        try:
            return load_layout(path)
        except LayoutError as error:
            self.get_logger().error(f"layout: {error}")
            return None

    # --- subscriptions (one raw subscription per topic feeds both the recorder and the node) ----------------

    def _subscribe(self, topic, type_name, handler=None, reliable=True):
        if topic in self._recorded:
            return
        cls = _message_class(type_name)
        # Deep enough queues for a busy machine: late frames are fine (windows open by sample time), lost are not.
        qos = QoSProfile(depth=200, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT)

        def callback(data, topic=topic, cls=cls):
            stamp = self.get_clock().now().nanoseconds
            run = self._run
            if run is not None and run.recorder.has_topic(topic):
                run.recorder.write(topic, data, stamp)
            if handler is not None:
                handler(deserialize_message(data, cls))

        self.io.create_subscription(cls, topic, callback, qos, raw=True)
        self._recorded[topic] = (type_name, self._offered_qos(topic))
        run = self._run
        if run is not None:
            run.recorder.add_topic(topic, type_name, offered_qos=self._recorded[topic][1])

    def _offered_qos(self, topic):
        profiles = []
        for info in self.get_publishers_info_by_topic(topic):
            q = info.qos_profile
            profiles.append(qos_profile(
                reliability="best_effort" if q.reliability == ReliabilityPolicy.BEST_EFFORT else "reliable",
                durability="transient_local" if q.durability == DurabilityPolicy.TRANSIENT_LOCAL else "volatile",
                history="keep_all" if q.history == HistoryPolicy.KEEP_ALL else "keep_last", depth=q.depth))
        return profiles or [qos_profile()]

    def _discover(self):
        """Subscribes to every topic the run records as it appears (IMU streams, temperatures, joints...)."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recorded or not types:
                continue
            if topic.startswith(RECORD_PREFIXES) or topic in RECORD_TOPICS:
                infos = self.get_publishers_info_by_topic(topic)
                reliable = all(i.qos_profile.reliability != ReliabilityPolicy.BEST_EFFORT for i in infos)
                try:
                    self._subscribe(topic, types[0], reliable=reliable)
                except (ImportError, AttributeError, ValueError) as error:
                    self.get_logger().warning(f"cannot record {topic} ({types[0]}): {error}")

    def _on_frame(self, frame):
        with self._condition:
            self._last_frame_time = time.monotonic()
            run = self._run
            if run is not None and run.window is not None:
                run.window.add(frame.sample_counter, self._field_order(frame.field_names, frame.values),
                               frame.header.stamp.sec * 1_000_000_000 + frame.header.stamp.nanosec)
            self._condition.notify_all()

    def _on_table(self, state):
        with self._condition:
            self._table_state = state
            self._table_state_time = time.monotonic()
            stamp = state.header.stamp.sec * 1_000_000_000 + state.header.stamp.nanosec
            self._table_history.append((stamp, state.inner_velocity, state.outer_velocity))
            self._condition.notify_all()

    def _rate_held(self, stamps, rates, tolerance):
        """True when, at every sample time, the table's latest state before it showed the axes at their rates."""
        history = list(self._table_history)
        times = [t for t, _, _ in history]
        for stamp in stamps:
            k = bisect.bisect_right(times, stamp) - 1
            if stamp is None or k < 0:
                return False
            _, inner, outer = history[k]
            if abs(inner - rates[0]) > tolerance or abs(outer - rates[1]) > tolerance:
                return False
        return True

    def _flush(self):
        run = self._run
        if run is not None:
            run.recorder.flush_if_due()

    def _publish_diagnostics(self):
        run = self._run
        status = DiagnosticStatus(name="calib_sequencer: run", hardware_id="calib_sequencer")
        if run is None:
            status.level, status.message = DiagnosticStatus.OK, "idle"
        else:
            status.level = DiagnosticStatus.OK
            status.message = f"running {run.procedure.name} step {run.step_index}/{len(run.procedure.steps)}"
            status.values = [KeyValue(key="elapsed_s", value=f"{run.elapsed():.1f}"),
                             KeyValue(key="run_directory", value=str(run.directory))]
        array = DiagnosticArray(status=[status])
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
        try:
            return self._execute_locked(goal_handle)
        finally:
            self._busy.release()

    def _execute_locked(self, goal_handle):
        goal = goal_handle.request
        result = RunProcedure.Result()
        try:
            procedure, plan = self._prepare(goal)
        except (procedure_module.ProcedureError, Abort, ValueError) as error:
            self.get_logger().error(f"procedure rejected: {error}")
            goal_handle.abort()
            result.message = str(error)
            return result
        run = self._open_run(goal_handle, goal, procedure, plan)
        self.get_logger().info(f"run {run.directory.name}: {procedure.name}, {len(procedure.steps)} steps, "
                               f"planned {plan.total_time:.1f} s")
        result.run_directory = str(run.directory)
        try:
            self._wait_ready(run)
            for planned in plan.steps:
                self._run_step(run, planned)
        except Exception as error:  # noqa: BLE001 - Abort or a fault: the node keeps running, the run aborts
            canceled = isinstance(error, Abort) and error.canceled
            reason = str(error) if isinstance(error, Abort) else repr(error)
            self.get_logger().error(f"run {run.directory.name} aborted at step {run.step_index}: {reason}")
            self._end_aborted(run, reason)
            result.message = f"aborted at step {run.step_index}: {reason}; recorded data kept in {run.directory}"
            if self._closing:
                return result
            if canceled:
                goal_handle.canceled()
            else:
                goal_handle.abort()
            return result
        csv_path = self._close_run(run)
        self._solve_run(run, csv_path, result)
        if self._closing:
            return result
        if result.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    def _end_aborted(self, run, reason):
        """Stops the table, records the ABORT event and keeps the data; a dying node skips what it cannot do."""
        for action in (lambda: self._stop_table(run), lambda: self._event(run, StepEvent.ABORT, run.step_index,
                                                                           reason)):
            if self._closing:
                break
            try:
                action()
            except Exception as error:  # noqa: BLE001 - the data must still be kept
                self.get_logger().error(f"while aborting: {error!r}")
        self._close_run(run)

    def _prepare(self, goal):
        if self.layout is None:
            raise Abort(f"no valid layout ({self._param('layout_file') or 'scc4.yaml'}): see the node's log")
        self._rig_parameters = self._graph_parameters()
        table = next((v for k, v in self._rig_parameters.items() if k.rsplit("/", 1)[-1] == "rotary_table"), None)
        limits = self._limits(table)
        if goal.procedure_yaml:
            procedure = procedure_module.parse(goal.procedure_yaml, source="procedure_yaml", limits=limits)
        elif goal.procedure_file:
            procedure = procedure_module.load(self._procedure_path(goal.procedure_file), limits)
        else:
            raise Abort("the goal names no procedure (procedure_file or procedure_yaml)")
        state = self._table_state
        start = (state.inner_position, state.outer_position) if state is not None else (0.0, 0.0)
        plan = plan_module.validate(procedure, limits, self._timing(), start_pose=start)
        return procedure, plan

    @staticmethod
    def _procedure_path(name):
        path = pathlib.Path(name)
        if path.exists() or path.is_absolute():
            return path
        from ament_index_python.packages import get_package_share_directory

        shipped = pathlib.Path(get_package_share_directory("calib_sequencer"), "procedures", name)
        return shipped if shipped.exists() else shipped.with_suffix(".yaml")

    def _open_run(self, goal_handle, goal, procedure, plan):
        root = pathlib.Path(goal.output_root or self._param("output_root"))
        unit = re.sub(r"[^A-Za-z0-9_.-]+", "_", goal.unit_name or "unit")
        stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        directory = root / f"{stamp}-{unit}"
        suffix = 1
        while directory.exists():
            suffix += 1
            directory = root / f"{stamp}-{unit}-{suffix}"
        directory.mkdir(parents=True)
        (directory / "procedure.yaml").write_text(procedure.text)
        recorder = Recorder(directory / "bag")
        recorder.add_topic(self.resolve_topic_name(STEP_EVENTS), "calib_interfaces/msg/StepEvent",
                           offered_qos=[qos_profile(durability="transient_local", depth=50)])
        for topic, (type_name, qos) in list(self._recorded.items()):
            recorder.add_topic(topic, type_name, offered_qos=qos)
        recorder.add_metadata("procedure", {"name": procedure.name, "sha256": procedure.sha256,
                                            "text": procedure.text, "source": procedure.source})
        recorder.add_metadata("parameters", {node: yaml.safe_dump(values, sort_keys=True)
                                             for node, values in self._rig_parameters.items()})
        recorder.add_metadata("layout", {"path": self.layout.path, "text": self.layout.text})
        recorder.add_metadata("plan", {"total_time_s": f"{plan.total_time:.3f}",
                                       "physical_minimum_s": f"{plan.physical_minimum:.3f}",
                                       "max_wrap_deg": f"{plan.max_wrap:.3f}"})
        run = Run(goal_handle, procedure, plan, directory, recorder, unit)
        state = self._table_state
        run.initial_error = state.last_error_code if state is not None else 0
        self._run = run
        return run

    def _close_run(self, run):
        """Closes the bag and writes the observation file; returns the CSV path (None without observations)."""
        self._run = None
        with self._condition:
            run.window = None
        run.recorder.close()
        if not run.observations:
            return None
        return obs_module.write(run.directory / "observations.csv", run.observations)

    def _solve_run(self, run, csv_path, result):
        if csv_path is None:
            result.success = True
            result.message = f"run complete in {run.elapsed():.1f} s; no observations to solve"
            return
        if not self._solve.wait_for_service(timeout_sec=self._param("server_timeout")):
            result.message = f"run recorded in {run.directory}, but calibration/solve is not available"
            return
        request = Solve.Request(observation_file=str(csv_path), output_file=str(run.directory / "calibration.yaml"),
                                options_yaml=self._solver_options(run), unit_name=run.unit,
                                run_id=run.directory.name, procedure_name=run.procedure.name,
                                procedure_hash=run.procedure.sha256)
        future = self._solve.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        if not self._wait_event(done, self._param("solve_timeout")):
            result.message = f"run recorded in {run.directory}, but calibration/solve timed out"
            return
        response = future.result()
        result.success = bool(response.success)
        result.calibration_file = response.calibration_file
        result.residuals = list(response.residuals)
        result.message = (f"run complete in {run.elapsed():.1f} s (planned {run.plan.total_time:.1f} s); "
                          + (f"calibration {response.calibration_file}" if response.success
                             else f"solve failed: {response.message}"))

    def _solver_options(self, run):
        text = self._param("solver_options_yaml")
        options = yaml.safe_load(text) if text else {}
        if run.procedure.latitude is not None and isinstance(options, dict):
            # The automatic references already hold the Earth rate: the solver must not add it again.
            options.setdefault("earth_rate", "ignore")
        return yaml.safe_dump(options) if options else ""

    # --- waiting, with every abort condition checked ------------------------------------------------------

    def _check(self, run):
        if self._closing:
            raise Abort("the node is shutting down")
        if run.goal_handle.is_cancel_requested:
            raise Abort("canceled by the client", canceled=True)
        if run.elapsed() > run.procedure.time_limit:
            raise Abort(f"time limit {run.procedure.time_limit:g} s exceeded ({run.elapsed():.1f} s)")
        if not self._stream_alive():
            raise Abort(f"sensor stream lost: no raw frame for more than {self._param('stream_timeout'):g} s")
        state = self._table_state
        if state is not None:
            if not state.connected:
                raise Abort("table error: the controller is not connected")
            if state.last_error_code not in (0, run.initial_error):
                raise Abort(f"table error {state.last_error_code}: {state.last_error_text}")

    def _wait(self, run, predicate, timeout, what):
        deadline = time.monotonic() + timeout
        with self._condition:
            while True:
                value = predicate()
                if value:
                    return value
                self._check(run)
                if time.monotonic() > deadline:
                    raise Abort(f"timed out after {timeout:.1f} s waiting for {what}")
                self._condition.wait(0.05)

    def _notify(self, *_):
        with self._condition:
            self._condition.notify_all()

    def _wait_ready(self, run):
        timeout = self._param("server_timeout")
        # A procedure of waits and offsets only (a noise record, say) needs no table.
        uses_table = any(s.command in ("HOME", "MOVE", "STATIC", "ROTATE") for s in run.procedure.steps)
        for client, name in ((self._home, "table/home"), (self._move, "table/move_to"),
                             (self._rotate, "table/rotate")):
            if uses_table and not client.wait_for_server(timeout_sec=timeout):
                raise Abort(f"the table action {name} is not available")
        deadline = time.monotonic() + timeout
        with self._condition:
            while not self._stream_alive():
                if time.monotonic() > deadline:
                    raise Abort(f"sensor stream lost: no raw frame on imu/raw_frame within {timeout:g} s")
                self._condition.wait(0.05)

    def _stream_alive(self):
        last = self._last_frame_time
        return last is not None and time.monotonic() - last <= self._param("stream_timeout")

    # --- steps --------------------------------------------------------------------------------------------

    def _run_step(self, run, planned):
        step = planned.step
        run.step_index = step.index
        run.step_started = time.monotonic()
        self._check(run)
        self._event(run, StepEvent.START, step.index, "")
        self._feedback(run, "starting")
        observation_yaml = ""
        if step.command == "HOME":
            self._table_goal(run, self._home, Home.Goal(), planned.duration, "home")
        elif step.command == "MOVE":
            self._move_to(run, step.pos_ia, step.pos_oa, planned)
        elif step.command == "WAIT":
            end = time.monotonic() + step.time
            while time.monotonic() < end:
                self._wait(run, lambda: time.monotonic() >= end, step.time + 1.0, "the end of the wait")
        elif step.command in ("STATIC", "REMOVE_OFFSET"):
            if step.command == "STATIC":
                self._move_to(run, step.pos_ia, step.pos_oa, planned)
            observation_yaml = self._average(run, planned, skip_time=planned.settle)
        elif step.command == "ROTATE":
            if step.pos_ia is not None:
                self._move_to(run, step.pos_ia, step.pos_oa, planned)
            observation_yaml = self._rotate_and_average(run, planned)
        self._event(run, StepEvent.END, step.index, "ok", observation_yaml)

    def _move_to(self, run, inner, outer, planned):
        state = self._table_state
        if state is not None and not (state.inner_moving or state.outer_moving) \
                and abs(state.inner_position - inner) < 1e-3 and abs(state.outer_position - outer) < 1e-3:
            return
        self._table_goal(run, self._move, MoveTo.Goal(inner_angle=float(inner), outer_angle=float(outer)),
                         planned.duration, "move_to")

    def _table_goal(self, run, client, goal, planned_duration, name, feedback=None):
        """Sends a table goal and waits for its result; a failure aborts the run."""
        future = client.send_goal_async(goal, feedback_callback=feedback)
        future.add_done_callback(self._notify)
        timeout = self._param("server_timeout")
        self._wait(run, future.done, timeout, f"table/{name} to accept the goal")
        handle = future.result()
        if not handle.accepted:
            raise Abort(f"table error: table/{name} rejected the goal")
        result_future = handle.get_result_async()
        run.table_goal = (handle, result_future)
        result_future.add_done_callback(self._notify)
        if feedback is not None:
            return handle, result_future
        self._wait(run, result_future.done, planned_duration + self._param("command_margin"),
                   f"table/{name} to finish")
        run.table_goal = None
        self._table_result(result_future, name)
        return handle, result_future

    @staticmethod
    def _table_result(result_future, name):
        response = result_future.result()
        result = response.result
        if response.status != GoalStatus.STATUS_SUCCEEDED or not result.success:
            raise Abort(f"table error: table/{name} ended with status {response.status}, "
                        f"error {result.error_code}: {result.message}")

    def _triads(self, kind):
        return window_module.triads_of(self.layout, kind)

    def _open_window(self, run, kind, duration, skip_time):
        """A window that opens skip_time after now (the condition holds now) and lasts duration, in frames."""
        window = window_module.Window(kind, round(duration * self.layout.rate_hz))
        window.arm(self.get_clock().now().nanoseconds + int(skip_time * 1e9))
        with self._condition:
            run.window = window
        return window

    def _collect(self, run, window, timeout, check_table=None):
        """Waits for a window's last frame, sending the live average as feedback along the way."""
        deadline = time.monotonic() + timeout
        next_feedback = 0.0
        while not window.complete:
            if check_table is not None:
                check_table()
            now = time.monotonic()
            if now > deadline:
                raise Abort(f"timed out after {timeout:.1f} s waiting for the averaging window")
            if now >= next_feedback:
                self._feedback(run, "averaging" if window.frames else "settling", window)
                next_feedback = now + 0.25
            self._wait(run, lambda: window.complete or time.monotonic() >= next_feedback,
                       max(0.0, deadline - time.monotonic()) + 0.1, "the averaging window")
        with self._condition:
            run.window = None

    def _average(self, run, planned, skip_time):
        """A window at rest: STATIC -> accel observations, REMOVE_OFFSET -> the gyro offsets."""
        step = planned.step
        kind = window_module.KIND_OF_COMMAND[step.command]
        window = self._open_window(run, kind, step.time, skip_time)
        self._collect(run, window, skip_time + step.time + self._param("command_margin"))
        triads = self._triads(kind)
        pose = planned.window_pose
        if kind == "accel":
            reference = planned.reference
            spec = window_module.window_spec(step.index, kind, window, self.layout.rate_hz, triads,
                                             references={t.name: reference for t in triads}, pose=pose,
                                             speed=(0.0, 0.0))
            run.observations.extend(window_module.evaluate(spec, window.frames, self.layout))
        else:
            earth = plan_module.earth_rate_at_rest(*pose, run.procedure.latitude, run.procedure.heading)
            spec = window_module.window_spec(step.index, kind, window, self.layout.rate_hz, triads,
                                             references={t.name: earth for t in triads}, pose=pose)
            offsets = window_module.evaluate(spec, window.frames, self.layout)
            run.offsets.update(offsets)
            spec["offsets"] = {name: [float(v) for v in value] for name, value in offsets.items()}
        return window_module.dump_spec(spec)

    def _rotate_and_average(self, run, planned):
        step = planned.step
        steady = threading.Event()

        def on_feedback(message):
            if message.feedback.steady:
                steady.set()
                self._notify()

        # The table ends the rotation itself stop_latency after the window should have ended (the plan's
        # allowance, inside the cable-wrap check): a sequencer that dies mid-rotation leaves no table spinning.
        hold = self._param("rate_settle_time") + step.time + self._param("stop_latency")
        goal = Rotate.Goal(inner_rate=float(step.speed_ia), outer_rate=float(step.speed_oa), duration=hold)
        handle, result_future = self._table_goal(run, self._rotate, goal, planned.duration, "rotate",
                                                 feedback=on_feedback)
        ramp = planned.settle - self._param("rate_settle_time")
        self._wait(run, lambda: steady.is_set() or result_future.done(), ramp + self._param("command_margin"),
                   "a steady rate")
        if result_future.done():
            self._table_result(result_future, "rotate")
            raise Abort("table error: table/rotate ended before the rate was steady")
        window = self._open_window(run, "gyro", step.time, self._param("rate_settle_time"))
        state = self._table_state

        def table_failed():
            if result_future.done():
                self._table_result(result_future, "rotate")   # raises unless the rotation ended well

        self._collect(run, window, self._param("rate_settle_time") + step.time + self._param("command_margin"),
                      table_failed)
        if result_future.done():
            # The table held the rate as long as planned and stopped before the window's last frame came in:
            # frames late (fine, if they were measured at the rate) or slower than the layout's rate (not fine).
            if not self._rate_held(window.stamps, (step.speed_ia, step.speed_oa), self._rate_tolerance()):
                raise Abort(f"the rotation ended before its averaging window was complete: frames of the window "
                            f"were measured after the table left its rate (does the unit stream at "
                            f"{self.layout.rate_hz:g} Hz as its layout says?)")
        # The rate is no longer needed: stop at once (cancel = ST with the configured deceleration).
        cancel = handle.cancel_goal_async()
        cancel.add_done_callback(self._notify)
        pose = planned.window_pose
        if state is not None:
            pose = (state.inner_position + step.speed_ia * self._param("rate_settle_time"),
                    state.outer_position + step.speed_oa * self._param("rate_settle_time"))
        if step.reference is None:
            reference = plan_module.rotation_reference(*pose, step.speed_ia, step.speed_oa, step.time,
                                                       run.procedure.latitude, run.procedure.heading)
        else:
            reference = np.array(step.reference)
        force = plan_module.mean_specific_force(*pose, step.speed_ia, step.speed_oa, step.time)
        triads = self._triads("gyro")
        spec = window_module.window_spec(step.index, "gyro", window, self.layout.rate_hz, triads,
                                         references={t.name: reference for t in triads},
                                         offsets=run.offsets, pose=pose, speed=(step.speed_ia, step.speed_oa),
                                         force=force)
        run.observations.extend(window_module.evaluate(spec, window.frames, self.layout))
        self._wait(run, result_future.done, self._param("command_margin"), "the table to stop the rotation")
        run.table_goal = None
        response = result_future.result()
        if response.status not in (GoalStatus.STATUS_CANCELED, GoalStatus.STATUS_SUCCEEDED):
            # What the cancel asked for is a standing table; an abort without a controller error (code <= 0)
            # that leaves it standing is that, whatever the table calls it.
            if response.status != GoalStatus.STATUS_ABORTED or response.result.error_code > 0:
                raise Abort(f"table error: table/rotate ended with status {response.status}, "
                            f"error {response.result.error_code}: {response.result.message}")
            self._wait(run, self._table_standing, 2.0 + self._param("command_margin"), "the table to stand")
            self.get_logger().warning(f"table/rotate answered the cancel with an abort "
                                      f"({response.result.message}); the table stands: the run goes on")
        return window_module.dump_spec(spec)

    def _rate_tolerance(self):
        """rotary_table's own steady tolerance (deg/s) when its parameters were read, else 0.1."""
        for node, values in getattr(self, "_rig_parameters", {}).items():
            if node.rsplit("/", 1)[-1] == "rotary_table" and isinstance(values.get("steady_tolerance"), float):
                return values["steady_tolerance"]
        return 0.1

    def _table_standing(self):
        state = self._table_state
        return state is not None and state.connected and not (state.inner_moving or state.outer_moving)

    def _stop_table(self, run):
        """Stops the table: cancels the goal in progress (ST, waited for), AB through table/stop if it still moves."""
        goal = run.table_goal
        run.table_goal = None
        if goal is not None:
            handle, result_future = goal
            done = threading.Event()
            result_future.add_done_callback(lambda _: done.set())
            handle.cancel_goal_async()
            self._wait_event(done, 5.0)
        state = self._table_state
        moving = state is None or not state.connected or state.inner_moving or state.outer_moving
        if (goal is not None and not result_future.done()) or moving:
            response = self._call(self._stop, Trigger.Request(), 2.0)
            if response is None:
                self.get_logger().error("table/stop did not answer: cannot confirm the table stopped")
            else:
                self.get_logger().warning(f"table/stop: {response.message}")

    # --- events and feedback ------------------------------------------------------------------------------

    def _event(self, run, kind, index, message, observation_yaml=""):
        steps = run.procedure.steps
        step = steps[index - 1] if 1 <= index <= len(steps) else None
        event = StepEvent(event=kind, index=index, count=len(steps), command=step.command if step else "",
                          step_yaml=step.as_yaml() if step else "", observation_yaml=observation_yaml,
                          message=message)
        event.header.stamp = self.get_clock().now().to_msg()
        self.step_events.publish(event)
        topic = self.resolve_topic_name(STEP_EVENTS)
        run.recorder.write(topic, serialize_message(event), self.get_clock().now().nanoseconds)

    def _feedback(self, run, state, window=None):
        index = run.step_index
        planned = run.plan.steps[index - 1]
        in_step = time.monotonic() - run.step_started
        feedback = RunProcedure.Feedback(step_index=index, step_count=len(run.plan.steps),
                                         command=planned.step.command, elapsed=run.elapsed(),
                                         remaining=run.plan.remaining_after(index)
                                         + max(0.0, planned.duration - in_step), state=state)
        if window is not None:
            mean = window.mean_values()
            if mean is not None:
                for triad in self._triads(window.kind):
                    values = mean[list(triad.indices)] - run.offsets.get(triad.name, 0.0) \
                        if window.kind == "gyro" else mean[list(triad.indices)]
                    feedback.live_names.extend(f"{triad.name}.{axis}" for axis in "xyz")
                    feedback.live_average.extend(float(v) for v in values)
        run.goal_handle.publish_feedback(feedback)

    def shutdown(self, timeout=5.0):
        """Closes the bag of a run still in progress (SIGINT/SIGTERM), so it needs no recovery.

        The run's thread then ends at its next check; a rotation in progress stops by itself (its duration).
        """
        self._closing = True
        run = self._run
        if run is not None:
            self._run = None
            run.recorder.close()
            self.get_logger().warning(f"shutting down during run {run.directory.name}: bag closed")
        with self._condition:
            self._condition.notify_all()
        # Let the run's thread reach its end (it checks the flag) before the node is destroyed under it.
        if self._busy.acquire(timeout=timeout):
            self._busy.release()


def _spin_io(executor):
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


def main(args=None):
    rclpy.init(args=args)
    node = Sequencer()
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    io_executor = SingleThreadedExecutor()
    io_executor.add_node(node.io)
    io_thread = threading.Thread(target=_spin_io, args=(io_executor,), daemon=True)
    io_thread.start()
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.shutdown()
        executor.shutdown(timeout_sec=5.0)
        io_executor.shutdown(timeout_sec=2.0)
        io_thread.join(2.0)
        for each in (node.io, node):
            try:
                each.destroy_node()
            except Exception as error:  # noqa: BLE001 - at exit, after the context is gone: report, do not fail
                print(f"calib_sequencer: while destroying a node: {error!r}", file=sys.stderr)
        rclpy.try_shutdown()
