"""ROS 2 node of the two-axis rotary table: the table core's goals as actions, a stop service, state and diagnostics."""

from __future__ import annotations

import dataclasses
import threading

import rclpy
from calib_interfaces.action import Home, MoveTo, Rotate
from calib_interfaces.msg import TableState
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from autocal_core import teardown
from autocal_core.executors import ThreadedExecutor
from autocal_core.params import Param, declare
from rotary_table import messages
from rotary_table.limits import ABSOLUTE_BOUNDS, PARAMETER_OF, Limits, LimitsConfigError
from rotary_table.senders import Senders
from rotary_table.table import KINDS, Table, TableConfig

ACTIONS = {"home": Home, "move_to": MoveTo, "rotate": Rotate}
# How often the senders of running goals are looked for in the ROS graph (s).
WATCH_PERIOD = 0.05
PORT_WATCH_S = 0.02   # s between looks for a port that did not exist yet (until the first connection)


def _limit(name, default, text):
    return Param(PARAMETER_OF[name], default, text, ABSOLUTE_BOUNDS[name], old=name, read_only=True)


# Every parameter read-only: the table is configured once, at start-up.
PARAMS = (
    Param("port", "/dev/ttyACM0", "serial port of the ESP301 (USB: /dev/ttyACM0 at 921600 baud)"),
    Param("baud", 921600, "baud rate: 19200 (RS-232) or 921600 (USB)", (19200, 921600)),
    Param("inner_axis", 1, "controller axis of the inner table axis (IA)", (1, 3)),
    Param("outer_axis", 2, "controller axis of the outer table axis (OA)", (1, 3)),
    _limit("max_speed", 40.0, "largest rate or speed a goal may ask for, deg/s"),
    _limit("min_speed", 0.1, "smallest non-zero rate or speed a goal may ask for, deg/s"),
    _limit("travel_speed", 30.0, "speed of moves and homing when a goal gives none, deg/s"),
    _limit("accel", 100.0, "acceleration of every motion, deg/s^2"),
    _limit("decel", 100.0, "deceleration of every motion and of ST, deg/s^2"),
    _limit("jerk", 1000.0, "jerk of the S-curve trajectory, deg/s^3"),
    Param("trajectory", "trapezoidal", "trajectory mode: trapezoidal or s_curve"),
    _limit("inner_min", -180.0, "lowest inner position a move_to may target, deg"),
    _limit("inner_max", 180.0, "highest inner position a move_to may target, deg"),
    _limit("outer_min", -180.0, "lowest outer position a move_to may target, deg"),
    _limit("outer_max", 180.0, "highest outer position a move_to may target, deg"),
    _limit("cable_wrap", 360.0, "outer axis' total travel from home allowed by the inner axis' cable, every "
                                "turn counted, deg"),
    Param("poll_period_s", 0.1, "period of polling positions, rates and errors, s", (0.02, 2.0), old="poll_period"),
    Param("read_timeout_s", 0.5, "time-out of one controller reply, s", (0.05, 10.0), old="read_timeout"),
    Param("reconnect_period_s", 1.0, "time between attempts to reach a lost controller, s", (0.1, 60.0),
          old="reconnect_period"),
    Param("diagnostics_period_s", 1.0, "period of /diagnostics, s", (0.1, 60.0), old="diagnostics_period"),
    Param("home_mode", 1, "home search mode of OR (1: home + index, 2: home switch only)", (0, 6)),
    Param("home_timeout_s", 60.0, "longest a home search may take, s", (1.0, 600.0), old="home_timeout"),
    Param("timeout_margin_s", 2.0, "time added to a motion's planned duration before it times out, s",
          (0.1, 60.0), old="timeout_margin"),
    Param("steady_tolerance_deg_s", 0.1, "largest rate error of an axis held steady, deg/s", (0.001, 5.0),
          old="steady_tolerance"),
    Param("position_tolerance_deg", 0.01, "largest position error of a finished move, deg", (0.0001, 1.0),
          old="position_tolerance"),
    Param("require_home", True, "refuse move_to and rotate until a home goal succeeded (the wrap is counted "
                                "from home)"),
)
# Internal name (the table core's TableConfig, Limits) -> parameter.
INTERNAL = {**{limit: param for limit, param in PARAMETER_OF.items()},
            **{name: f"{name}_s" for name in ("poll_period", "read_timeout", "reconnect_period",
                                               "diagnostics_period", "home_timeout", "timeout_margin")},
            "steady_tolerance": "steady_tolerance_deg_s", "position_tolerance": "position_tolerance_deg"}



class _GoalLink:
    """A goal's action handle as the table core sees it: cancel requests in, feedback out."""

    def __init__(self, handle, kind, inner, outer):
        self.handle, self.kind, self.inner, self.outer = handle, kind, inner, outer

    def cancel_requested(self):
        return self.handle.is_cancel_requested

    def feedback(self, status, steady):
        i, o = status[self.inner], status[self.outer]
        fb = ACTIONS[self.kind].Feedback(inner_position=i.position, outer_position=o.position,
                                         inner_velocity=i.velocity, outer_velocity=o.velocity)
        if self.kind == "rotate":
            fb.steady = steady
        self.handle.publish_feedback(fb)


class RotaryTableNode(Node):
    """The ESP301 table (rotary_table.table) on ROS: parameters, actions, stop service, state, diagnostics."""

    def __init__(self):
        super().__init__("rotary_table")
        self._declare_parameters()
        p = self._params
        limits = Limits.from_mapping({name: p[name] for name in (*ABSOLUTE_BOUNDS, "trajectory")},
                                     source="parameters of rotary_table")
        config = TableConfig(limits=limits, **{k: p[k] for k in (
            "port", "baud", "inner_axis", "outer_axis", "poll_period", "read_timeout", "reconnect_period",
            "home_mode", "home_timeout", "timeout_margin", "steady_tolerance", "position_tolerance",
            "require_home")})
        self.table = Table(config, self.get_logger())
        self.table.on_poll = self._publish_state    # a goal's own poll at the end of its motion
        self._runs = {}             # goal id -> Run, from acceptance to execution
        self._senders = {}          # Run -> Senders, while the goal is live
        self._lock = threading.Lock()
        self._feedback_topics = {kind: self.resolve_topic_name(f"table/{kind}") + "/_action/feedback"
                                 for kind in KINDS}

        self._goals = ReentrantCallbackGroup()
        poller = MutuallyExclusiveCallbackGroup()
        self.state_pub = self.create_publisher(TableState, "table/state", 10)
        self.joint_pub = self.create_publisher(JointState, "joint_states", 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self._servers = [self._action(kind) for kind in KINDS]
        self.create_service(Trigger, "table/stop", self._on_stop, callback_group=MutuallyExclusiveCallbackGroup())
        self.create_timer(config.poll_period, self._poll, callback_group=poller)
        # Until the first connection, a port that appears is connected at once, not at the next poll.
        self._port_watch = self.create_timer(PORT_WATCH_S, self._watch_port, callback_group=poller)
        # Not in the poller's group: a poll that takes its whole period (a slow controller, a loaded machine)
        # would leave the diagnostics timer never picked, and /diagnostics silent while the table runs.
        self.create_timer(p["diagnostics_period"], self._publish_diagnostics,
                          callback_group=MutuallyExclusiveCallbackGroup())
        self.create_timer(WATCH_PERIOD, self._watch_senders, callback_group=MutuallyExclusiveCallbackGroup())
        self.get_logger().info(f"rotary_table on {p['port']} at {p['baud']} baud, inner axis {config.inner_axis}, "
                               f"outer axis {config.outer_axis}; limits {limits}")

    # ---- parameters -------------------------------------------------------------------------

    def _declare_parameters(self):
        self._params = declare(self, [dataclasses.replace(p, read_only=True) for p in PARAMS])
        # Internal names without the unit suffix (the table core's and the limits' own).
        self._params.update({name: self._params[param] for name, param in INTERNAL.items()})

    # ---- polling and publishing -------------------------------------------------------------

    def _poll(self):
        self.table.poll()
        self._publish_state()

    def _watch_port(self):
        if self.table.ever_connected or self.table.closing:
            self._port_watch.cancel()
        elif self.table.port_appeared():
            self._poll()

    def _publish_state(self):
        stamp = self.get_clock().now().to_msg()
        state, joints = messages.table_state(self.table.snapshot(), self.table.inner, self.table.outer, stamp)
        if joints is not None:
            self.joint_pub.publish(joints)
        self.state_pub.publish(state)

    def _publish_diagnostics(self):
        status = messages.diagnostic_status(self.table.snapshot(), self._params, self.table.limits.cable_wrap)
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(array)

    # ---- the big red button -----------------------------------------------------------------

    def _on_stop(self, request, response):
        response.success, response.message = self.table.stop()
        self.get_logger().warning(response.message)
        return response

    # ---- goals ------------------------------------------------------------------------------

    def _action(self, kind):
        return ActionServer(
            self, ACTIONS[kind], f"table/{kind}",
            execute_callback=lambda handle: self._execute(handle, kind),
            goal_callback=lambda request: GoalResponse.REJECT if self.table.closing else GoalResponse.ACCEPT,
            handle_accepted_callback=lambda handle: self._accepted(handle, kind),
            cancel_callback=self._on_cancel,
            callback_group=self._goals)

    def _on_cancel(self, handle):
        self.table.wake()
        return CancelResponse.ACCEPT

    def _accepted(self, handle, kind):
        run = self.table.accept(kind, handle.request, _GoalLink(handle, kind, self.table.inner, self.table.outer))
        with self._lock:
            self._runs[bytes(handle.goal_id.uuid)] = run
            if run.rejection is None:
                self._senders[run] = Senders(handle.request.client, self._subscribers(kind))
        handle.execute()

    def _subscribers(self, kind):
        return {bytes(i.endpoint_gid) for i in self.get_subscriptions_info_by_topic(self._feedback_topics[kind])}

    def _watch_senders(self):
        """Unattended motion is not allowed: a goal whose sender died ends with AB."""
        with self._lock:
            watched = [(run, senders) for run, senders in self._senders.items() if run.orphaned is None]
        if not watched:
            return
        nodes = set(self.get_fully_qualified_node_names())
        subscribers = {}
        for run, senders in watched:
            if not senders.client and run.kind not in subscribers:
                subscribers[run.kind] = self._subscribers(run.kind)
            if senders.gone(nodes, subscribers.get(run.kind, set())):
                self.get_logger().error(f"{run.kind}: {senders}; stopping the table")
                self.table.orphan(run, str(senders))

    def _execute(self, handle, kind):
        with self._lock:
            run = self._runs.pop(bytes(handle.goal_id.uuid))
        try:
            outcome = self.table.execute(run)
        finally:
            with self._lock:
                self._senders.pop(run, None)
        result = ACTIONS[kind].Result(success=outcome.state == "succeeded", error_code=outcome.code,
                                      message=outcome.message)
        if outcome.inner_position is not None:
            result.inner_position, result.outer_position = outcome.inner_position, outcome.outer_position
        if outcome.state == "succeeded":
            handle.succeed()
        elif outcome.state == "canceled" and handle.is_cancel_requested:
            handle.canceled()
        else:
            handle.abort()
        return result

    def close(self):
        """The table never keeps turning after the node: AB when a goal runs, else ST; the port is closed."""
        self.table.close()


def main(args=None):
    rclpy.init(args=args)
    node = None
    executor = ThreadedExecutor(num_threads=8)
    try:
        node = RotaryTableNode()
        executor.add_node(node)
        teardown.spin(executor.spin)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass    # a signal during the start-up
    except (LimitsConfigError, ParameterException, ValueError) as exc:
        # Bad configuration: one clear line naming the parameter and what is allowed, no traceback.
        print(f"rotary_table: bad parameters: {exc}", flush=True)
        raise SystemExit(2) from None
    finally:
        if node is not None:
            node.close()    # AB or ST, the port closed: first
        teardown.finish("rotary_table", [node] if node is not None else [], [executor] if node is not None else [])
    teardown.leave()


if __name__ == "__main__":
    main()
