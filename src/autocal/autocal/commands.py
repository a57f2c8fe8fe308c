"""What each autocal subcommand does; errors reach the user as one or two lines (UserError)."""

import os
import pathlib
import shutil
import sys
import tempfile
import threading
import time

from autocal import rig
from autocal.graph import Graph, GraphError, dds_environment
from autocal.progress import Progress

SENSOR_TIMEOUT = 15.0      # s for the first frame of the sensor unit, once its node is up
TABLE_TIMEOUT = 15.0       # s for the table node, once up, to report a connected controller
CHECK_POLL_S = 0.01        # s between looks at the rig before the goal (start-up's critical path)
SERVER_TIMEOUT = 60.0      # s for the graph's nodes and action servers to appear


class UserError(RuntimeError):
    """Something the user can fix; printed without a traceback."""


def run(args):
    if args.command == "noise":
        from autocal.noise import noise
        return noise(args)
    if args.command == "record":
        from autocal.record import record
        return record(args)
    if args.command == "calibrate" and getattr(args, "table_free", False):
        from autocal.table_free import calibrate_table_free
        return calibrate_table_free(args)
    if args.command == "recalibrate" and getattr(args, "table_free", False):
        from autocal.table_free import recalibrate_table_free
        return recalibrate_table_free(args)
    from autocal import store_commands, verify
    handler = {"calibrate": calibrate, "up": up, "solve": solve, "recalibrate": recalibrate, "recover": recover,
               "validate": validate, "plan": plan_procedure, "table": table, "live": live, "lab-profile": lab_profile,
               "verify": verify.verify, "store": store_commands.store_import, "units": store_commands.units,
               "history": store_commands.history, "export": store_commands.export,
               "console": _console}[args.command]
    return handler(args)


def _console(args):
    from autocal import console
    return console.run(args)


# --- configuration ------------------------------------------------------------------------------

def _params(args):
    path = pathlib.Path(args.params) if getattr(args, "params", None) else rig.default_params_file()
    try:
        return path, rig.load_params(path)
    except rig.RigConfigError as exc:
        raise UserError(str(exc)) from None


def _layout_path(args, params):
    from autocal_core.layout import LayoutError, default_layout_file, load_layout
    if getattr(args, "layout", None):
        path = pathlib.Path(args.layout)
    else:
        configured = params.get("imu_bridge", {}).get("layout_file") or ""
        path = pathlib.Path(configured) if configured else default_layout_file()
    try:
        load_layout(path)
    except LayoutError as exc:
        raise UserError(f"invalid layout: {exc}") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read the layout file ({exc.strerror})") from None
    return path.resolve()


def _check_error_model(params, layout):
    """The simulator's error model, checked against the layout before its node starts (as the node loads it);
    True when it ages the unit by its earlier runs (run_drift)."""
    from autocal_core.layout import load_layout
    # Not rig_sim.rig: it imports the whole simulator (scipy.signal), seconds before the graph may start.
    from rig_sim.error_model import ErrorModelError, default_error_model_file, load_error_model
    configured = params.get("rig_sim", {}).get("error_model_file") or ""
    try:
        path = pathlib.Path(configured) if configured else default_error_model_file(layout)
        return load_error_model(path, load_layout(layout)).ages
    except ErrorModelError as exc:
        raise UserError(f"invalid error model: {exc}") from None


def _limits(params, params_file):
    """The limits a procedure is checked against: the table node's own, as the sequencer does at run
    time, over the sequencer's fallback `table` section."""
    from calib_sequencer.procedure import table_limits
    table = params.get("calib_sequencer", {}).get("table", {})
    if not isinstance(table, dict):
        raise UserError(f"{params_file}: calib_sequencer.table: must be a mapping of table limits")
    try:
        return table_limits(table, params.get("rotary_table", {}))
    except (TypeError, ValueError) as exc:
        raise UserError(f"table limits of the rig file (rotary_table, calib_sequencer.table): {exc}") from None


def _timing(params, params_file):
    import dataclasses

    from calib_sequencer.plan import Timing
    from autocal_core.yamlfile import brief, finite_number
    section = params.get("calib_sequencer", {})
    values = {}
    for name in (f.name for f in dataclasses.fields(Timing)):
        # The parameter is <name>_s (the old name <name> is read for one release, as the node does).
        key = f"{name}_s" if f"{name}_s" in section else name
        if key not in section:
            continue
        value = finite_number(section[key])
        if value is None or value < 0:
            raise UserError(f"{params_file}: calib_sequencer.{key}: {brief(section[key])} "
                            f"(allowed: a duration >= 0 s)")
        values[name] = value
    return Timing(**values)


def _plan(procedure_path, params, params_file):
    """The validated plan of a procedure; every issue at once in the error."""
    from calib_sequencer.plan import check
    if not pathlib.Path(procedure_path).is_file():
        raise UserError(f"{procedure_path}: no such procedure file")
    plan, issues = check(str(procedure_path), _limits(params, params_file), _timing(params, params_file))
    if issues:
        lines = "\n  ".join(str(issue) for issue in issues)
        raise UserError(f"invalid procedure {procedure_path}:\n  {lines}")
    return plan


# --- the graph ----------------------------------------------------------------------------------

class _Rig:
    """The node graph of one command: the simulator (optional) and the four nodes, ended on exit."""

    def __init__(self, args, params_file, params, layout, work):
        self.sim = bool(args.sim)
        # --attach: the graph runs already (autocal up, maybe on another machine of the lab); none is started.
        self.attached = bool(getattr(args, "attach", False))
        if not (self.sim or self.attached) and not (args.imu_port and args.table_port):
            raise UserError("name the rig: --sim, both --imu-port P and --table-port P, or --attach")
        for port in ([] if self.sim or self.attached else [args.imu_port, args.table_port]):
            if not pathlib.Path(port).exists():
                raise UserError(f"{port}: no such serial port")
        self.work = pathlib.Path(work)
        self.env = dds_environment()
        os.environ.update({k: v for k, v in self.env.items() if k.startswith(("RMW_", "FASTRTPS_", "FASTDDS_"))})
        os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
        os.environ["ROS_DOMAIN_ID"] = self.env["ROS_DOMAIN_ID"]
        self.namespace = _namespace(args)
        self.graph = Graph(params_file, self.work / "logs", self.env, self.namespace)
        self.layout = layout
        self.truth_file = self.work / "truth.yaml"
        self.imu_port = str(self.work / "imu") if self.sim else args.imu_port or "the running graph's sensor unit"
        self.table_port = str(self.work / "table") if self.sim else args.table_port or "the running graph's table"
        self.seed = getattr(args, "seed", None)
        self.run_index = getattr(args, "run_index", 0)

    def alive(self):
        dead = self.graph.dead()
        if dead:
            name, code = next(iter(dead.items()))
            tail = self.graph.log_tail(name, 6)
            raise UserError(f"node {name} ended (exit {code}); its log {self.graph.log_dir / (name + '.log')}:\n{tail}")

    def start(self, nodes=("imu_bridge", "rotary_table", "calib_solver", "calib_sequencer"), wait_ports=True):
        """Starts the nodes (and the simulator); wait_ports=False returns at once, wait_ports() then waits.
        A graph started already (_early_rig) is not started again."""
        if self.attached:
            return
        if self.graph.processes:
            if wait_ports:
                self.wait_ports()
            return
        overrides = {
            "imu_bridge": {"port": self.imu_port, "layout_file": str(self.layout)},
            "rotary_table": {"port": self.table_port},
            "calib_sequencer": {"layout_file": str(self.layout)},
            "calib_solver": {},
        }
        try:
            if self.sim:
                sim = {"table_link": self.table_port, "imu_link": self.imu_port,
                       "truth_file": str(self.truth_file), "layout_file": str(self.layout)}
                if self.seed is not None:
                    sim["seed"] = self.seed
                if self.run_index:
                    sim["run_index"] = self.run_index
                self.graph.start("rig_sim", sim)
            # Every node starts beside the simulator: their start-up (seconds of imports on a busy
            # machine) overlaps its own, and the two that open its ports open them as they appear.
            for name in nodes:
                self.graph.start(name, overrides[name])
        except GraphError as exc:
            raise UserError(str(exc)) from None
        if wait_ports:
            self.wait_ports()

    def wait_ports(self):
        """The simulator's serial ports exist (30 s at most; a simulator that ended says why)."""
        if not self.sim or self.attached:
            return
        deadline = time.monotonic() + 30.0
        while not (os.path.exists(self.table_port) and os.path.exists(self.imu_port)):
            self.alive()
            if time.monotonic() > deadline:
                raise UserError("the simulated rig did not create its serial ports within 30 s")
            time.sleep(0.01)   # on the run's critical path: the table node opens the port as it appears

    def stop(self):
        self.graph.stop()


def _namespace(args):
    """The namespace of the rig a command works on (--rig NAME: /NAME; none: the root)."""
    try:
        return rig.rig_namespace(getattr(args, "rig", None))
    except rig.RigConfigError as exc:
        raise UserError(str(exc)) from None


def _check_hardware(client, rig_):
    """The nodes first (start-up and discovery: seconds on a loaded machine), then the instruments behind them.

    A node not yet seen is not a silent instrument: each wait says which of the two it was.
    """
    from autocal.client import ClientError
    try:
        for topic, node in (("imu/raw_frame", "imu_bridge"), ("table/state", "rotary_table")):
            client.wait(lambda topic=topic: client.node.count_publishers(topic) > 0, SERVER_TIMEOUT,
                        f"the {node} node did not appear in the graph (no publisher of {topic})", rig_.alive,
                        interval=CHECK_POLL_S)
        client.wait(lambda: client.frames > 0, SENSOR_TIMEOUT,
                    f"sensor silent: no frame from {rig_.imu_port}", rig_.alive, interval=CHECK_POLL_S)
        # The table node publishes its state at every poll, connected or not: until one arrives, this command
        # has not yet matched it (discovery), which says nothing of the controller.
        client.wait(lambda: client.table_state is not None, SERVER_TIMEOUT,
                    "the rotary_table node is in the graph but none of its states reached this command", rig_.alive,
                    interval=CHECK_POLL_S)
        try:
            client.wait(lambda: client.table_state.connected, TABLE_TIMEOUT,
                        f"table not responding on {rig_.table_port}", rig_.alive, interval=CHECK_POLL_S)
        except ClientError as exc:
            text = client.table_state.last_error_text or "no answer"
            raise ClientError(f"{exc}; the rotary_table node reports it not connected: {text}") from None
    except ClientError as exc:
        raise UserError(str(exc)) from None


# --- calibrate ----------------------------------------------------------------------------------

def calibrate(args):
    params_file, params = _params(args)
    procedure = pathlib.Path(args.procedure) if args.procedure else rig.share_file(
        "calib_sequencer", "procedures", "six_position.yaml")
    layout = _layout_path(args, params)
    ages = _check_error_model(params, layout) if args.sim else False
    out = pathlib.Path(args.out or params.get("calib_sequencer", {}).get("output_root") or "runs").resolve()
    unit = args.unit or ("sim" if args.sim else "unit")
    # The store opens as the graph starts, so a wrong --store fails in a second, not after the run; a simulated
    # unit that ages by its calibrations there (error model run_drift) waits for it before the simulator starts.
    store = _StoreCheck(args, unit)
    rig_ = _early_rig(args, params_file, params, layout, ages)
    try:
        from autocal import store_commands
        plan = _plan(procedure, params, params_file)
        if ages:
            args.run_index = store.runs()
        from autocal import verify
        certificate = verify.RunCertificate(args, layout)
        prediction = _Prediction(plan, layout, params, params_file)
    except BaseException:
        if rig_ is not None:   # nothing ran on it: it goes with its scratch
            rig_.stop()
            shutil.rmtree(rig_.work, ignore_errors=True)
        raise
    stored = []

    def report(result, rig_):
        # The nodes end meanwhile (stop() waits for them after this): the report, the store's record and the
        # certificate (begun during the closing steps when the solve was in by then) are made while they do.
        succeeded = certificate.result(result)
        code = _report_run(result, rig_, plan, params, params_file, prediction)
        if succeeded:
            stored.append(store_commands.store_record(args, result.run_directory))
        return code
    try:
        result, code = run_procedure(args, procedure, plan, params_file, params, layout, out, unit, report,
                                     running=prediction.start, solved=certificate.staged, ready=store.runs,
                                     rig_=rig_)
        return _finish_run(args, result, layout, code, stored[0] if stored else None, certificate.started)
    finally:
        certificate.finish()   # an error on the way too: the certificate ends (or goes) before the command


def _early_rig(args, params_file, params, layout, ages):
    """The simulated rig, started before the procedure is checked: the nodes' start-up (about a second of CPU
    shared by two cores) then overlaps the check (0.1-0.2 s of the command's own, one core) instead of following
    it; a procedure refused stops it again. None for a real rig (its controller is not touched before the
    procedure is known good), an attached graph, and a simulated unit that ages by its calibrations (the
    simulator waits for the store's count)."""
    if not args.sim or ages or getattr(args, "attach", False):
        return None
    rig_ = _Rig(args, params_file, params, layout, pathlib.Path(tempfile.mkdtemp(prefix="autocal-")))
    try:
        rig_.start(wait_ports=False)
    except BaseException:
        rig_.stop()
        shutil.rmtree(rig_.work, ignore_errors=True)
        raise
    return rig_


class _StoreCheck:
    """The store opened and the unit's calibrations counted in a thread, beside the graph's start (the store's
    first query, its modules' import included, is 0.2 to 0.5 s); runs() waits for it."""

    def __init__(self, args, unit):
        self._count = self._error = None
        self._thread = threading.Thread(target=self._ask, args=(args, unit), name="store-check", daemon=True)
        self._thread.start()

    def _ask(self, args, unit):
        from autocal import store_commands
        try:
            self._count = store_commands.runs_before(args, unit)
        except Exception as exc:  # noqa: BLE001 - raised in the command's own thread by runs()
            self._error = exc

    def runs(self):
        """The unit's calibrations in the store; the store's error (UserError: a wrong --store) raised here."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._count


def run_procedure(args, procedure, plan, params_file, params, layout, out, unit, report, running=None,
                  solved=None, ready=None, rig_=None):
    """Runs a procedure on the rig (simulated or real) through the node graph; returns (result, report's code).

    ready(): called once the rig answers, before the goal goes (it may raise UserError: the graph then ends);
    running(): called once the goal runs (work for the report may start then, off the start-up's path);
    solved(run_directory, staged_calibration): called (from the client's thread) with each feedback that names
    the solve's staged calibration, while the closing steps run.
    rig_: a _Rig started already (_early_rig); it is this function's to stop from then on.
    """
    if rig_ is None:
        rig_ = _Rig(args, params_file, params, layout, pathlib.Path(tempfile.mkdtemp(prefix="autocal-")))
    work = rig_.work
    print(f"autocal: {plan.procedure.name}: {len(plan.steps)} steps, planned {plan.total_time:.0f} s on the "
          f"{_rig_text(rig_)} "
          f"(ROS_DOMAIN_ID {rig_.env['ROS_DOMAIN_ID']}, node logs in {rig_.graph.log_dir})", flush=True)
    client = closing = None
    handle = None
    result = None
    refused = False
    try:
        rig_.start(wait_ports=False)
        # The command's own ROS start-up (rclpy's import included) overlaps the nodes'.
        from autocal.client import ClientError, RigClient
        from calib_interfaces.action import RunProcedure
        client = RigClient(namespace=rig_.namespace)
        rig_.wait_ports()
        _check_hardware(client, rig_)
        if ready is not None:
            try:
                ready()
            except UserError:   # not the rig's fault (a wrong --store): its logs say nothing of it
                refused = True
                raise
        progress = Progress()

        def on_feedback(feedback):
            progress.update(feedback)
            if solved is not None and feedback.staged_calibration:
                solved(feedback.run_directory, feedback.staged_calibration)
        goal = RunProcedure.Goal(output_root=str(out), unit_name=unit)
        if rig_.attached:  # the graph may run on another machine: the procedure goes as text
            goal.procedure_yaml = procedure.read_text()
        else:
            goal.procedure_file = str(procedure.resolve())
        try:
            handle = client.send_goal("run_procedure", goal, on_feedback, SERVER_TIMEOUT, rig_.alive)
            if running is not None:
                running()
            result = client.result(handle, plan.total_time * 3 + 300.0, rig_.alive)
        except ClientError as exc:
            raise UserError(str(exc)) from None
        finally:
            progress.finish()
        handle = None
        # The run is over and the table stands. This command's participant leaves the graph first (its teardown
        # takes milliseconds; waited for below): its DDS then does not handle the nodes' endpoints going away,
        # where Fast DDS 2.14 can deadlock (RigClient.close).
        client.close(timeout=0)
        closing, client = client, None
        # The nodes shut down while the report is made (stop() waits).
        rig_.graph.interrupt()
        code = report(result, rig_)
    except KeyboardInterrupt:
        if client is not None:
            _interrupt(client, handle)
        raise
    finally:
        for each in (client, closing):
            if each is not None:
                each.close()
        rig_.stop()
        _keep_with_run(result, rig_, work, keep_logs=not refused)
    return result, code


def _finish_run(args, result, layout, code, stored=None, certificate=False):
    """A finished run goes into the calibration store (stored: the store's answer when the report stored it
    already), and its certificate into the run directory (certificate: one is being written meanwhile)."""
    from autocal import store_commands
    if not (result.run_directory and pathlib.Path(result.run_directory).is_dir()):
        return code
    if stored is None:
        stored = store_commands.record_run(args, result.run_directory, layout,
                                           message="" if result.success else result.message)
    if code == 0 and not certificate:
        from autocal import verify
        verify.write_certificate(args, result.run_directory)
    return code or stored


def _rig_text(rig_):
    if rig_.attached:
        return f"running graph (namespace {rig_.namespace})"
    return "simulated rig" if rig_.sim else f"rig at {rig_.imu_port}, {rig_.table_port}"


def _interrupt(client, handle):
    """Ctrl-C: the table stops first (AB), then the run is cancelled and may close its recording."""
    print("\nautocal: stopping the table", file=sys.stderr, flush=True)
    client.stop_table()
    if handle is None:
        return
    handle.cancel_goal_async()
    try:
        client.result(handle, 15.0)
    except Exception:  # the recording is the sequencer's to close; the table is stopped already
        pass


def _keep_with_run(result, rig_, work, keep_logs=True):
    """The simulator's ground truth and the node logs go into the run directory; the scratch goes (without a
    run directory it stays for its logs, unless keep_logs is False)."""
    run_dir = pathlib.Path(result.run_directory) if result is not None and result.run_directory else None
    if run_dir is None or not run_dir.is_dir():
        if keep_logs:
            print(f"autocal: node logs kept in {rig_.graph.log_dir}", file=sys.stderr)
        else:
            shutil.rmtree(work, ignore_errors=True)
        return
    if rig_.truth_file.exists():
        shutil.copy2(rig_.truth_file, run_dir / "sim_truth.yaml")
    shutil.copytree(rig_.graph.log_dir, run_dir / "logs", dirs_exist_ok=True)
    shutil.rmtree(work, ignore_errors=True)


def _report_run(result, rig_, plan=None, params=None, params_file=None, prediction=None):
    from autocal_core import calibration as calibration_file
    if result.run_directory:
        print(f"run directory: {result.run_directory}")
    if not result.success:
        print(f"autocal: calibration failed: {result.message}", file=sys.stderr)
        return 1
    if not result.calibration_file:     # a procedure without observations (autocal record): the bag is the result
        print(f"recording: {pathlib.Path(result.run_directory) / 'bag'}")
        return 0
    cal = calibration_file.load(result.calibration_file)
    print(_residual_table(cal))
    if rig_.sim and rig_.truth_file.exists():
        print(_truth_table(cal, rig_.truth_file))
    if plan is not None:
        _report_prediction(result, rig_, prediction or _Prediction(plan, rig_.layout, params, params_file), cal)
    print(f"calibration: {result.calibration_file}")
    return 0


class _Prediction:
    """The procedure's predicted 1-sigma (autocal.planning.predict), computed in a thread while the run goes:
    seconds of numerics on a busy machine that would otherwise follow the run."""

    def __init__(self, plan, layout, params, params_file):
        self._inputs = (plan, layout, params, None, params_file)
        self._thread = None
        self._outcome = None

    def start(self):
        if self._thread is None:
            # A daemon: a Ctrl-C during the run does not wait for it.
            self._thread = threading.Thread(target=self._compute, name="prediction", daemon=True)
            self._thread.start()

    def _compute(self):
        from autocal import planning
        try:
            self._outcome = planning.predict(*self._inputs)
        except Exception as exc:  # noqa: BLE001 - handed to table(), in the command's own thread
            self._outcome = exc

    def table(self, calibration):
        """Predicted beside achieved (autocal.planning.comparison); UserError when it cannot be predicted."""
        from autocal import planning
        self.start()
        self._thread.join()
        if isinstance(self._outcome, planning.PlanningError):
            raise UserError(str(self._outcome))
        if isinstance(self._outcome, BaseException):
            raise self._outcome
        plan, _, params, _, _ = self._inputs
        try:
            return planning.comparison(plan, self._outcome, params, calibration)
        except planning.PlanningError as exc:
            raise UserError(str(exc)) from None


def _report_prediction(result, rig_, prediction, cal):
    """Predicted beside achieved 1-sigma, printed and kept in the run directory (prediction.txt)."""
    try:
        text = prediction.table(cal)
    except UserError as exc:   # the calibration stands; only the comparison is missing
        print(f"autocal: no prediction: {exc}", file=sys.stderr)
        return
    print("predicted and achieved 1-sigma:\n" + text)
    if result.run_directory and pathlib.Path(result.run_directory).is_dir():
        pathlib.Path(result.run_directory, "prediction.txt").write_text(text + "\n")


def _residual_table(cal):
    from calib_solver import report
    return report.residual_table(cal)


def _truth_table(cal, truth_file):
    from calib_solver import report
    return report.truth_table(cal, truth_file)


# --- up: the graph alone ------------------------------------------------------------------------

def up(args):
    params_file, params = _params(args)
    layout = _layout_path(args, params)
    if args.sim:
        _check_error_model(params, layout)
    rig_ = _Rig(args, params_file, params, layout, tempfile.mkdtemp(prefix="autocal-"))
    try:
        rig_.start()
        print(f"autocal: graph running (ROS_DOMAIN_ID {rig_.env['ROS_DOMAIN_ID']}, logs in {rig_.graph.log_dir}); "
              f"Ctrl-C stops the table and the graph", flush=True)
        while True:
            rig_.alive()
            time.sleep(0.5)
    finally:
        rig_.stop()


# --- offline tools ------------------------------------------------------------------------------

def solve(args):
    from autocal_core.calibration import CalibrationError
    from calib_solver import observations, outputs, report
    from calib_solver.estimator import SolveError
    path = pathlib.Path(args.observations)
    if not path.exists():
        raise UserError(f"{path}: no such observation file")
    try:
        result = outputs.solve_file(path, args.out, {"method": args.method} if args.method else None)
    except (SolveError, CalibrationError) as exc:  # the solve or its outputs; the file names it
        raise UserError(f"{path}: {exc}") from None
    except observations.ObservationError as exc:
        raise UserError(str(exc)) from None
    print(report.residual_table(result.calibration))
    _motion_check(run)
    print(f"calibration: {result.calibration_file}")
    return 0


def _motion_check(run):
    """One line: were the STATIC / ROTATE windows free of motion (imu_noise's variance detector)?"""
    from imu_noise.static import window_motion
    try:
        checked = window_motion(run)
    except Exception as exc:  # noqa: BLE001 - the check only informs; the calibration stands
        print(f"autocal: motion check of the windows not done ({exc})", file=sys.stderr)
        return
    moved = [f"step {step} ({command}, {ratio:.0f} x the rest)" for step, command, ratio, flag in checked if flag]
    print(f"windows free of motion: {len(checked) - len(moved)} of {len(checked)}"
          + (f"; moved: {', '.join(moved)}" if moved else ""))


def recalibrate(args):
    from calib_solver import recalibrate as recal
    from calib_solver import report
    options = {name: value for name, value in (
        ("trim", args.trim), ("method", args.method), ("earth_rate", args.earth_rate), ("latitude", args.latitude),
        ("heading", args.heading), ("g_sensitivity", args.g_sensitivity or None),
        ("temperature", args.temperature or None)) if value is not None}
    run = pathlib.Path(args.run)
    if not run.exists():
        raise UserError(f"{run}: no such run directory or bag")
    out = pathlib.Path(args.out) if args.out else (run if run.is_dir() else run.parent) / "recalibrated"
    try:
        result = recal.recalibrate(run, out, options)
    except (recal.RecalibrationError, ValueError, OSError) as exc:
        raise UserError(str(exc)) from None
    if result.salvage.damaged:
        print(f"autocal: {result.salvage.describe()}; what remains covers the procedure", file=sys.stderr)
    print(report.residual_table(result.calibration))
    _motion_check(run)
    print(f"calibration: {result.calibration_file}")
    return 0


def recover(args):
    """A clean, indexed copy of a damaged recording: bag_recovered/ (MCAP + metadata.yaml) beside its bag."""
    from autocal_core.recording import RecordingError, find_bag
    from calib_sequencer.recorder import RecorderError, recover as recover_bag
    try:
        bag = find_bag(args.run)
    except RecordingError as exc:
        raise UserError(str(exc)) from None
    # run/bag/bag_0.mcap -> run/bag_recovered/; another .mcap -> <name>_recovered/ beside it
    default = (bag.parent.with_name(bag.parent.name + "_recovered") if bag.name == "bag_0.mcap"
               else bag.with_name(bag.stem + "_recovered"))
    out = pathlib.Path(args.out) if args.out else default
    if out.resolve() == bag.parent.resolve():
        raise UserError(f"{out}: is the damaged bag's own directory; name another with --out")
    try:
        count, salvage = recover_bag(bag, out, with_salvage=True)
    except (RecorderError, OSError) as exc:
        raise UserError(str(exc)) from None
    print(salvage.describe())
    print(f"recovered: {count} messages into {out} (bag_0.mcap, metadata.yaml)")
    return 0


def validate(args):
    params_file, params = _params(args)
    plan = _plan(pathlib.Path(args.procedure), params, params_file)
    prediction = _planning("prediction_text", plan, _layout_path(args, params), params, getattr(args, "noise", None),
                           params_file)
    minutes, seconds = divmod(int(round(plan.total_time)), 60)
    print(f"{args.procedure}: valid: {plan.procedure.name}, {len(plan.steps)} steps, "
          f"planned duration {minutes} min {seconds} s ({plan.total_time:.1f} s, physical minimum "
          f"{plan.physical_minimum:.1f} s), largest outer-axis wrap {plan.max_wrap:.1f} deg")
    print(prediction)
    return 0


def lab_profile(args):
    """Writes the lab's DDS profile for this machine and says how to choose it."""
    from autocal import lab_profile as lab
    try:
        text = lab.profile_xml(lab.interface_address(args.interface), args.peer)
    except lab.LabProfileError as exc:
        raise UserError(str(exc)) from None
    out = pathlib.Path(args.out or "fastdds_lab.xml").resolve()
    try:
        out.write_text(text)
    except OSError as exc:
        raise UserError(f"{out}: cannot write the profile ({exc.strerror})") from None
    print(f"lab profile: {out}\nchoose it for every autocal command and node of this machine:\n"
          f"  export AUTOCAL_DDS_PROFILE={out}")
    return 0


def _planning(name, *args):
    """A function of autocal.planning (procedure design), its errors as the user's."""
    from autocal import planning
    try:
        return getattr(planning, name)(*args)
    except planning.PlanningError as exc:
        raise UserError(str(exc)) from None


def plan_procedure(args):
    """autocal plan: the shortest procedure that reaches the targets (autocal.planning)."""
    params_file, params = _params(args)
    return _planning("plan_command", args, params, params_file, _limits(params, params_file),
                     _timing(params, params_file), _layout_path(args, params))


# --- manual controls ----------------------------------------------------------------------------

def _client(args):
    from autocal.client import RigClient
    namespace = _namespace(args)
    env = dds_environment()
    os.environ.update({k: v for k, v in env.items() if k.startswith(("RMW_", "FASTRTPS_", "FASTDDS_", "ROS_"))})
    os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    return RigClient(namespace=namespace)


def table(args):
    from autocal.client import MATCH_TIMEOUT_S, ClientError
    from calib_interfaces.action import Home, MoveTo, Rotate
    client = _client(args)
    handle = None
    try:
        if args.table_command == "stop":
            answer = client.stop_table(timeout=5.0)
            if answer is None:
                raise UserError("no table/stop service answered within 5 s: is the rotary_table node running "
                                f"(ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']})?")
            print(f"stop: {answer.message or ('ok' if answer.success else 'failed')}")
            return 0 if answer.success else 1
        if args.table_command == "state":
            missing = ("no table/state publisher within 5 s: is the rotary_table node running "
                       f"(ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']})?")
            try:
                client.wait(lambda: client.table_state or client.node.count_publishers("table/state"), 5.0, missing)
                # Its publisher is there: its first state may take a while to reach a client just started.
                client.wait(lambda: client.table_state, MATCH_TIMEOUT_S, "the table node publishes table/state, "
                            "but no state reached this command")
            except ClientError as exc:
                raise UserError(str(exc)) from None
            s = client.table_state
            print(f"connected {s.connected}  inner {s.inner_position:9.4f} deg {s.inner_velocity:8.3f} deg/s  "
                  f"outer {s.outer_position:9.4f} deg {s.outer_velocity:8.3f} deg/s  wrap {s.outer_wrap:.1f} deg  "
                  f"goal {s.active_goal or '-'}  error {s.last_error_code} {s.last_error_text}")
            return 0
        name, goal = {
            "home": lambda: ("home", Home.Goal()),
            "move": lambda: ("move_to", MoveTo.Goal(inner_angle=args.ia, outer_angle=args.oa, speed=args.speed)),
            "rotate": lambda: ("rotate", Rotate.Goal(inner_rate=args.ria, outer_rate=args.roa, duration=args.time)),
        }[args.table_command]()

        def show(feedback):
            print(f"\rinner {feedback.inner_position:9.4f} deg {feedback.inner_velocity:8.3f} deg/s  "
                  f"outer {feedback.outer_position:9.4f} deg {feedback.outer_velocity:8.3f} deg/s", end="", flush=True)
        try:
            handle = client.send_goal(name, goal, show, 5.0)
            result = client.result(handle, 24 * 3600.0)
        except ClientError as exc:
            raise UserError(f"{exc}: is the rotary_table node running "
                            f"(ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']})?") from None
        handle = None
        print()
        print(f"{name}: {'done' if result.success else 'failed'}: {result.message}")
        return 0 if result.success else 1
    except KeyboardInterrupt:
        if handle is not None:
            handle.cancel_goal_async()
        client.stop_table()
        raise
    finally:
        client.close()


def live(args):
    from autocal.client import ClientError
    from autocal_core.layout import LayoutError, default_layout_file, load_layout
    path = pathlib.Path(args.layout) if args.layout else default_layout_file()
    try:
        layout = load_layout(path)
    except (LayoutError, OSError) as exc:
        raise UserError(str(exc)) from None
    shown = [f.name for f in layout.fields if args.all or f.show]
    client = _client(args)
    try:
        try:
            client.wait(lambda: client.frame, 10.0, "sensor silent: no imu/raw_frame within 10 s: is imu_bridge "
                        f"running (ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']})?")
        except ClientError as exc:
            raise UserError(str(exc)) from None
        tty = sys.stdout.isatty() and args.frames is None
        print("  ".join(f"{name:>12}" for name in ["counter", *shown]))
        last, printed = None, 0
        while args.frames is None or printed < args.frames:
            frame = client.frame
            if frame is not None and frame.sample_counter != last:
                last = frame.sample_counter
                values = dict(zip(frame.field_names, frame.values))
                line = "  ".join([f"{frame.sample_counter:>12d}", *(f"{values.get(n, float('nan')):12.5f}" for n in shown)])
                print(("\r" + line) if tty else line, end="" if tty else "\n", flush=True)
                printed += 1
            time.sleep(0.1)
        return 0
    finally:
        client.close()
