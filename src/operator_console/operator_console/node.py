"""The operator_console node: finds the rigs, listens to the one shown, calls its table and sequencer, serves the page."""

import os
import pathlib
import threading
import time

import rclpy
from action_msgs.msg import GoalStatus
from ament_index_python.packages import get_package_share_directory
from autocal_core import params, services, teardown
from autocal_core.layout import LayoutError, default_layout_file, load_layout
from autocal_core.params import Param
from calib_interfaces.action import Home, MoveTo, Rotate, RunProcedure
from calib_interfaces.msg import RawFrame, TableState
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rotary_table.limits import PARAMETER_OF
from std_srvs.srv import Trigger

from operator_console import access, manual, progress, rigs, runs
from operator_console.frames import FrameReader
from operator_console.manual import ApiError
from operator_console.server import ConsoleServer
from operator_console.state import ConsoleState

ANSWER_TIMEOUT_S = 5.0       # a goal's acceptance, the stop service's answer
STOP_ASK_AGAIN_S = 1.0       # a STOP unanswered this long is asked again (a second AB is harmless)
PROBE_AGAIN_S = 0.3          # an action server's probe unanswered this long is asked again
DISCOVERY_PERIOD_S = 1.0     # how often the graph is searched for rigs
PARAMS = (
    Param("bind", "127.0.0.1", "address the page is served on; any but loopback needs the token", read_only=True),
    Param("http_port", 8080, "port of the page (0: any free port)", (0, 65535), read_only=True),
    Param("output_root", "runs", "root of the run directories and procedure files", read_only=True),
    Param("layout_file", "", "layout of the sensor unit (empty: autocal_core's scc4.yaml)", read_only=True),
    Param("unit_name", "unit", "name of the unit under calibration in the runs started here"),
    Param("url_file", "", "file the page's URL is written to once it listens (empty: none)", read_only=True),
    Param("token_file", "", "token of a non-loopback bind (empty: <output_root>/console-token)", read_only=True),
    Param("push_rate_hz", 20.0, "pushes of state and frames to each page per second", (1.0, 100.0),
          read_only=True),
    Param("foxglove", False, "also serve the table state and the frames to Foxglove", read_only=True),
    Param("foxglove_port", 8765, "port of the Foxglove server on 127.0.0.1 (0: any free port)", (0, 65535),
          read_only=True),
)
STATUS = {GoalStatus.STATUS_SUCCEEDED: "succeeded", GoalStatus.STATUS_CANCELED: "canceled",
          GoalStatus.STATUS_ABORTED: "aborted"}


def _wait(future, timeout):
    """Waits (off the executor's thread) for an rclpy future; False on time-out."""
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    return done.wait(timeout)


class StopCall:
    """One STOP: table/stop asked, and asked again (ask_again) while no answer came; done at the first answer.

    Fast DDS drops an answer sent before the server has matched the client's reader (a rig discovered a moment
    before): the table stopped, the page would say "no answer". A second request's answer then comes.
    """

    def __init__(self, client):
        self._client = client
        self._lock = threading.Lock()
        self._futures = []
        self._callbacks = []
        self.answered = threading.Event()
        self.ask_again()

    def ask_again(self):
        future = self._client.call_async(Trigger.Request())
        with self._lock:
            self._futures.append(future)
        future.add_done_callback(self._on_answer)

    def _on_answer(self, _future):
        with self._lock:
            if self.answered.is_set():
                return
            self.answered.set()
            callbacks = list(self._callbacks)
        for callback in callbacks:
            callback(self)

    def add_done_callback(self, callback):
        with self._lock:
            if not self.answered.is_set():
                self._callbacks.append(callback)
                return
        callback(self)

    def result(self):
        with self._lock:
            return next(f for f in self._futures if f.done()).result()


class RigLink:
    """The console's subscriptions and clients of one rig, each message into that rig's own state.

    Made when the rig is first shown, then kept: a message of another rig never reaches this state (no
    crosstalk by construction), and a rig shown again shows its state at once. Re-made at each switch,
    a rig's table state waited for the table to match the new reader (once more than 20 s on a loaded
    machine). Only the frames' subscription, the costly one, is the shown rig's alone (show(), hide()).
    """

    def __init__(self, node, namespace, state):
        self.node, self.namespace, self.state = node, namespace, state
        name = self._name
        actions = {"home": (Home, "table/home"), "move_to": (MoveTo, "table/move_to"),
                   "rotate": (Rotate, "table/rotate"), "run_procedure": (RunProcedure, "calibration/run_procedure")}
        self.actions = {kind: ActionClient(node, kind_type, name(action))
                        for kind, (kind_type, action) in actions.items()}
        # Made after the action clients: a goal is sent once the action's cancel service has answered a probe
        # (ConsoleNode._wait_served).
        self.probes = {kind: services.probe_client(node, name(action)) for kind, (_, action) in actions.items()}
        self.params_client = node.create_client(GetParameters, name("rotary_table/get_parameters"))
        self.limits_asked = None     # the future of the limits' question not yet answered
        self.frame_reader = FrameReader()
        self.frames = None
        self.subscriptions = [
            node.create_subscription(TableState, name("table/state"), self._on_table, 10),
            node.create_subscription(DiagnosticArray, name("diagnostics"), self._on_diagnostics, 20)]

    def _name(self, relative):
        return rigs.topic(self.namespace, relative)

    @property
    def shown(self):
        return self.node.link is self

    def show(self):
        """On the executor's thread: this rig's frames from now on (the plots start afresh)."""
        if self.frames is None:
            self.state.restart_frames()
            # Best effort: a slow console never holds the bridge's publisher back.
            # Its bytes (raw): unpacked in place by FrameReader, the frames' rate costs no message objects.
            self.frames = self.node.create_subscription(
                RawFrame, self._name("imu/raw_frame"), self._on_frame,
                QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT), raw=True)

    def hide(self):
        """On the executor's thread: no frame of this rig is taken after it."""
        if self.frames is not None:
            self.node.destroy_subscription(self.frames)
            self.frames = None

    def _on_table(self, msg):
        self.state.on_table(msg)
        if self.node.foxglove is not None and self.shown:
            self.node.foxglove.on_table(msg, self.state.homed)

    def _on_frame(self, data):
        names, values, counter, lost = self.frame_reader.read(data)
        self.state.on_frame(names, values, lost)
        if self.node.foxglove is not None and self.shown:
            self.node.foxglove.on_frame(names, values, counter, lost)

    def _on_diagnostics(self, msg):
        self.state.on_diagnostics([(s.name, s.level[0] if isinstance(s.level, bytes) else s.level, s.message,
                                    {kv.key: kv.value for kv in s.values}) for s in msg.status])


class ConsoleNode(Node):
    """One more node of the lab's graph; shows one rig at a time (at first its own namespace's)."""

    def __init__(self):
        super().__init__("operator_console")
        p = params.declare(self, PARAMS)
        self.output_root = pathlib.Path(p["output_root"]).resolve()
        self.unit_name = p["unit_name"]
        layout_path = pathlib.Path(p["layout_file"]) if p["layout_file"] else default_layout_file()
        try:
            layout = load_layout(layout_path)
        except (LayoutError, OSError) as exc:
            raise ValueError(f"layout_file: {exc}") from None
        logged = [f for f in layout.fields if f.log]
        self._fields = ([f.name for f in logged if f.show and f.kind != "temp"],
                        [f.name for f in logged if f.kind == "temp"])
        self.control = access.Control()
        share = pathlib.Path(get_package_share_directory("operator_console"))
        self.api_doc = share / "console.md"
        self._lock = threading.Lock()
        self._run = None             # (goal handle, started monotonic) of the console's own run
        self._run_started = None

        self.foxglove = None
        if p["foxglove"]:
            from operator_console.foxglove_live import FoxgloveLive
            self.foxglove = FoxgloveLive("127.0.0.1", p["foxglove_port"])
            self.get_logger().info(f"Foxglove server at ws://127.0.0.1:{self.foxglove.port}")
        # The rigs: every one found gets a table/stop client at once (a STOP never waits for discovery);
        # the shown one (at first the console's own namespace) its subscriptions and other clients.
        self._found = {}               # namespace -> rig node names, as last discovered
        self.stop_clients = {}
        self.links = {}                # namespace -> RigLink of every rig shown so far
        self.link = self._link(self.get_namespace())
        self.link.show()
        self.create_timer(DISCOVERY_PERIOD_S, self._discover)
        self.create_timer(2.0, self._ask_limits)

        token = None
        if not access.is_loopback(p["bind"]):
            token_file = pathlib.Path(p["token_file"]) if p["token_file"] else self.output_root / "console-token"
            if token_file.is_file():
                token = access.read_token(token_file)
            else:
                token = access.make_token(token_file)
                self.get_logger().info(f"console token (also in {token_file}): {token}")
        self.server = ConsoleServer(self, p["bind"], p["http_port"], token, p["push_rate_hz"])
        url = self.server.start()
        if p["url_file"]:
            tmp = pathlib.Path(p["url_file"] + ".tmp")
            tmp.write_text(url + "\n" + (f"ws://127.0.0.1:{self.foxglove.port}\n" if self.foxglove else ""))
            os.replace(tmp, p["url_file"])
        self.get_logger().info(f"operator console at {url}")

    # ---- the rigs --------------------------------------------------------------------------------

    @property
    def state(self):
        """The shown rig's state (ConsoleState)."""
        return self.link.state

    def _stop_client(self, namespace):
        if namespace not in self.stop_clients:
            self.stop_clients[namespace] = self.create_client(Trigger, rigs.topic(namespace, "table/stop"))
        return self.stop_clients[namespace]

    def _link(self, namespace):
        if namespace not in self.links:
            self._stop_client(namespace)
            self.links[namespace] = RigLink(self, namespace, ConsoleState(*self._fields, rig=namespace))
        return self.links[namespace]

    def _discover(self):
        nodes = self.get_node_names_and_namespaces()
        topics = [t for t in rigs.rig_topic_candidates(name for name, _ in self.get_topic_names_and_types())
                  if self.count_publishers(t) > 0]
        found = rigs.discover(nodes, topics)
        for namespace in found:
            self._stop_client(namespace)
        with self._lock:
            self._found = found

    def rig_list(self):
        """GET /api/rigs, and each push: every rig found, the shown one marked."""
        with self._lock:
            found = dict(self._found)
        return rigs.listing(found, self.link.namespace)

    def _resolve_rig(self, body):
        value = body.get("rig") if isinstance(body, dict) else None
        with self._lock:
            found = dict(self._found)
        try:
            return rigs.resolve(value, found, self.link.namespace)
        except ValueError as exc:
            raise ApiError(404, "no_rig", str(exc)) from None

    def _check_rig(self, body):
        """A page's action names the rig it shows: refused when the console has switched to another since."""
        namespace = self._resolve_rig(body)
        if namespace != self.link.namespace:
            raise ApiError(409, "rig_changed", f"this request is for rig {rigs.name_of(namespace)!r}, but the "
                                               f"console shows {rigs.name_of(self.link.namespace)!r} now")
        return {k: v for k, v in body.items() if k != "rig"} if isinstance(body, dict) else body

    def show_rig(self, body):
        """POST /api/rigs/shown {rig}: the console's view, goals and STOP go to that rig from now on."""
        if not isinstance(body, dict) or set(body) != {"rig"}:
            raise ApiError(400, "bad_request", "the body must be {\"rig\": NAME} (\"\": the root namespace)")
        namespace = self._resolve_rig(body)
        self._no_run()
        if namespace != self.link.namespace:
            def switch():
                old, self.link = self.link, self._link(namespace)
                old.hide()
                self.link.show()
            self._on_executor(switch, "show rig")
            self.get_logger().info(f"showing rig {namespace}")
        return {"shown": rigs.name_of(namespace), "rigs": self.rig_list()}

    def _ask_limits(self):
        """The table node's own limits (its parameters), asked until it answers, then now and then again.

        A question still unanswered at the next tick is dropped and asked again: Fast DDS drops an answer to a
        client the server has not matched yet (this one is asked as soon as the service is seen), and a
        dropped answer never completes its future.
        """
        link = self.link
        if not link.params_client.service_is_ready():
            return
        if link.limits_asked is not None:
            link.params_client.remove_pending_request(link.limits_asked)
        names = list(PARAMETER_OF.values())
        future = link.params_client.call_async(GetParameters.Request(names=names))
        link.limits_asked = future

        def done(f):
            if link.limits_asked is f:
                link.limits_asked = None
            try:
                values = {n: parameter_value_to_python(v) for n, v in zip(names, f.result().values)}
                from calib_sequencer.procedure import table_limits
                link.state.set_limits(table_limits({}, values))
            except Exception as exc:  # noqa: BLE001 - keep the last limits, say why
                self.get_logger().warning(f"table limits not read: {exc}")
        future.add_done_callback(done)

    def log_error(self, text):
        self.get_logger().error(text)

    # ---- the table ------------------------------------------------------------------------------

    def stop_async(self, body=None):
        """table/stop (AB on the wire) of the rig the body names (`rig`; none: the shown one): any page, any time.

        The request leaves at once; returns (StopCall, rig name): the caller asks again each STOP_ASK_AGAIN_S
        while no answer came. A page names the rig it shows, so a STOP pressed just as the console switched
        still stops the rig the operator saw.
        """
        namespace = self._resolve_rig(body)
        client = self.stop_clients.get(namespace)
        service = rigs.topic(namespace, "table/stop")
        if client is None or not client.service_is_ready():   # no waiting here: this runs on the server's loop
            raise ApiError(503, "no_table", f"no {service} service: is the rotary_table node running?",
                           rig=rigs.name_of(namespace))
        return StopCall(client), rigs.name_of(namespace)

    @staticmethod
    def stop_answer(call, rig=None):
        answer = call.result()
        return {"success": bool(answer.success), "message": answer.message, "rig": rig}

    def stop(self):
        call, rig = self.stop_async()
        deadline = time.monotonic() + ANSWER_TIMEOUT_S
        while not call.answered.wait(max(0.0, min(STOP_ASK_AGAIN_S, deadline - time.monotonic()))):
            if time.monotonic() >= deadline:
                raise ApiError(504, "no_answer", f"table/stop did not answer within {ANSWER_TIMEOUT_S:g} s")
            call.ask_again()
        return self.stop_answer(call, rig)

    def _no_run(self):
        with self._lock:
            if self._run is not None:
                raise ApiError(409, "run_active", "a run is in progress: cancel it first (or STOP)")

    def _on_executor(self, call, what):
        """call() run on the executor's thread, its value returned here (a server thread).

        rclpy's ActionClient files a request's future only after sending it, without a lock: an answer
        handled by the executor in between is dropped ("unexpected goal response") and the future never
        completes. Sent from the executor's own thread, no answer can be handled in between.
        """
        box, done = {}, threading.Event()

        def run():
            try:
                box["value"] = call()
            except Exception as exc:  # noqa: BLE001 - raised again in the caller's thread
                box["error"] = exc
            finally:
                done.set()
        self.executor.create_task(run)
        if not done.wait(ANSWER_TIMEOUT_S):
            raise ApiError(504, "no_answer", f"{what}: the node's executor did not run the call within "
                                             f"{ANSWER_TIMEOUT_S:g} s")
        if "error" in box:
            raise box["error"]
        return box["value"]

    def _send(self, name, goal, feedback=None):
        """Sends a goal; (handle, result future) once it is accepted, ApiError otherwise."""
        link = self.link
        client = link.actions[name]
        if not client.server_is_ready() and not client.wait_for_server(timeout_sec=1.0):
            server = "calibration/run_procedure" if name == "run_procedure" else f"table/{name}"
            raise ApiError(503, "no_server", f"no action server {server}: is its node running?")
        self._wait_served(link, name)
        if hasattr(goal, "client"):
            goal.client = self.get_fully_qualified_name()   # the table stops the goal should this node die
        future = self._on_executor(lambda: client.send_goal_async(goal, feedback_callback=feedback), name)
        if not _wait(future, ANSWER_TIMEOUT_S):
            raise ApiError(504, "no_answer", f"{name}: the goal was not answered within {ANSWER_TIMEOUT_S:g} s")
        handle = future.result()
        if not handle.accepted:
            raise ApiError(409, "rejected", f"{name}: the goal was rejected")
        return handle, self._on_executor(handle.get_result_async, name)

    def _wait_served(self, link, name):
        """Returns once the action's server has matched this node's readers (asked before each goal: a table
        node restarted is a new server that has to match them again).

        Its endpoints in the graph are not enough: a server that has not yet matched the client's readers sends
        the goal's answer into the void (the table moves, the page says "not answered"; a rig just shown on a
        loaded machine). A server that has answered the probe has matched the action client too
        (autocal_core.services); the probe is asked again every PROBE_AGAIN_S until answered.
        """
        probe = link.probes[name]
        if not services.served(probe, ANSWER_TIMEOUT_S, attempts=(PROBE_AGAIN_S,)):
            raise ApiError(504, "no_answer", f"{probe.srv_name}: the action server did not answer within "
                                             f"{ANSWER_TIMEOUT_S:g} s")

    def _manual(self, name, goal, what):
        self._no_run()
        state = self.state
        handle, result = self._send(name, goal)
        state.set_last_goal({"goal": name, "what": what, "status": "running", "message": ""})

        def done(f):
            result = f.result()
            state.set_last_goal({"goal": name, "what": what, "status": STATUS.get(result.status, "ended"),
                                 "message": result.result.message})
        result.add_done_callback(done)
        return {"accepted": True, "goal": name, "what": what, "rig": rigs.name_of(state.rig)}

    def home(self, body):
        manual.check_home(self._check_rig(body))
        return self._manual("home", Home.Goal(), "home")

    def move(self, body):
        body = self._check_rig(body)
        ia, oa, speed = manual.check_move(body, self.state.limits)
        return self._manual("move_to", MoveTo.Goal(inner_angle=ia, outer_angle=oa, speed=speed),
                            f"move to IA {ia:g} deg, OA {oa:g} deg" + (f" at {speed:g} deg/s" if speed else ""))

    def rotate(self, body):
        body = self._check_rig(body)
        table = self.state.table_snapshot()
        ria, roa, duration = manual.check_rotate(body, self.state.limits, table and table["outer_wrap"])
        return self._manual("rotate", Rotate.Goal(inner_rate=ria, outer_rate=roa, duration=duration),
                            f"rotate IA {ria:g} deg/s, OA {roa:g} deg/s for "
                            + (f"{duration:g} s" if duration else "until stopped"))

    # ---- procedures and runs --------------------------------------------------------------------

    def procedures(self):
        return {"procedures": runs.procedures(self.output_root), "output_root": str(self.output_root)}

    def _limits(self):
        if self.state.limits is None:
            raise ApiError(503, "no_limits", "the table node's limits are not known yet (is rotary_table running?)")
        return self.state.limits

    def validate(self, body):
        from calib_sequencer.plan import Timing
        body = self._check_rig(body)
        path = runs.resolve((body or {}).get("procedure"), self.output_root)
        return dict(runs.validate(path, self._limits(), Timing()), procedure=body["procedure"])

    def start_run(self, body):
        from calib_sequencer.plan import Timing
        body = self._check_rig(body)
        procedure_id = (body or {}).get("procedure")
        path = runs.resolve(procedure_id, self.output_root)
        checked = runs.validate(path, self._limits(), Timing())
        if not checked["valid"]:
            raise ApiError(422, "invalid_procedure", "; ".join(checked["errors"]), errors=checked["errors"])
        self._no_run()
        self.output_root.mkdir(parents=True, exist_ok=True)
        run = progress.started(procedure_id, checked)
        state = self.state
        state.set_run(run)
        goal = RunProcedure.Goal(procedure_file=str(path), output_root=str(self.output_root), unit_name=self.unit_name)
        with self._lock:
            self._run_started = time.time()
        try:
            handle, result = self._send("run_procedure", goal,
                                        lambda m: state.update_run(**progress.from_feedback(m.feedback)))
        except ApiError as exc:
            state.update_run(status="failed", message=exc.detail)
            raise
        with self._lock:
            self._run = handle
        state.update_run(status="running")
        result.add_done_callback(lambda f: self._on_run_result(f, state))
        return {"accepted": True, "procedure": procedure_id, "steps": checked["steps"],
                "planned_s": checked["planned_s"], "rig": rigs.name_of(state.rig)}

    def _on_run_result(self, future, state):
        response = future.result()
        status = STATUS.get(response.status, "failed")
        state.update_run(**progress.from_result(status, response.result, self.get_logger().warning))
        with self._lock:
            self._run = None

    def cancel_run(self, body):
        """Stops the table first (AB), then cancels the run, which closes its recording."""
        with self._lock:
            handle = self._run
        self._check_rig(body)
        if handle is None:
            raise ApiError(404, "no_run", "no run of this console is in progress")
        answer = self.stop()
        self._on_executor(handle.cancel_goal_async, "cancel")
        self.state.update_run(status="canceling")
        return {"canceling": True, "stop": answer}

    def history(self):
        current = None
        with self._lock:
            started = self._run_started if self._run is not None else None
        if started is not None:  # the newest run directory made since this run started is the running one
            made = [p for p in self.output_root.glob("*") if runs.is_run_directory(p)
                    and p.stat().st_mtime >= started - 1.0]
            current = max(made, key=lambda p: p.name) if made else None
        return {"runs": runs.history(self.output_root, current), "output_root": str(self.output_root)}

    def destroy_node(self):
        self.server.stop_server()
        if self.foxglove is not None:
            self.foxglove.stop()
        return super().destroy_node()


def main(args=None):
    rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.ALL)
    try:
        node = ConsoleNode()
    except (ValueError, OSError, RuntimeError, rclpy.exceptions.InvalidParameterValueException,
            rclpy.exceptions.InvalidParameterTypeException) as exc:
        rclpy.logging.get_logger("operator_console").fatal(f"cannot start: {exc}")
        rclpy.try_shutdown()
        raise SystemExit(2) from None
    # One thread: no callback here blocks (the server's threads wait on futures this thread completes),
    # and the single-threaded executor costs the least per frame.
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    try:
        teardown.spin(executor.spin)
    finally:
        teardown.finish("operator_console", [node])
    teardown.leave()
