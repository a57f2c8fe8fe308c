"""The sequencer's parameters, and those of every node of the rig read through their parameter services."""

import concurrent.futures
import threading
import time

from rcl_interfaces.msg import ParameterEvent
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import qos_profile_parameter_events
from rotary_table.limits import PARAMETER_OF, Limits

from autocal_core.params import Param
from autocal_core.params import declare as declare_params
from autocal_core.services import call

from calib_sequencer.procedure import LIMIT_NAMES

# The run's timing (calib_sequencer.plan.Timing, run.Settings fields without the suffix), in seconds.
TIMING = ("settle_time", "rate_settle_time", "stop_latency", "home_search_time", "table_rotate_slack",
          "stream_timeout", "command_margin", "server_timeout", "solve_timeout")

PARAMS = (
    Param("output_root", "runs", "directory under which run directories <time>-<unit>/ are made"),
    Param("layout_file", "", "the sensor unit's layout file; empty: autocal_core's layouts/scc4.yaml"),
    Param("settle_time_s", 0.5, "at rest after a move before a STATIC/REMOVE_OFFSET window, s", (0.0, 60.0),
          old="settle_time"),
    Param("rate_settle_time_s", 0.3, "after a steady rate before a ROTATE window, s", (0.0, 60.0),
          old="rate_settle_time"),
    Param("stop_latency_s", 1.0, "a rotation is held past its window (the table stops itself then), s", (0.0, 10.0),
          old="stop_latency"),
    Param("home_search_time_s", 0.3, "the table's home search spends at home (plan only), s", (0.0, 60.0),
          old="home_search_time"),
    Param("table_rotate_slack_s", 0.5, "rotary_table adds to a rotation's hold in its wrap check (plan only), s",
          (0.0, 60.0), old="table_rotate_slack"),
    Param("stream_timeout_s", 1.0, "without a raw frame before the sensor stream counts as lost, s", (0.05, 60.0),
          old="stream_timeout"),
    Param("command_margin_s", 20.0, "a table action may run beyond its planned duration, s", (1.0, 600.0),
          old="command_margin"),
    Param("server_timeout_s", 10.0, "to wait for the table and solver servers, s", (0.1, 300.0),
          old="server_timeout"),
    Param("solve_timeout_s", 120.0, "the solve service may take, s", (1.0, 3600.0), old="solve_timeout"),
    Param("solver_options_yaml", "", "solver options as a YAML mapping; empty: the solver's defaults"),
)


def declare(node):
    """Declares the sequencer's parameters (autocal_core.params) and the fallback table limits."""
    declare_params(node, PARAMS)
    defaults = Limits()
    limits = [Param(f"table.{PARAMETER_OF[name]}", float(getattr(defaults, name)),
                    f"table limit {name} the procedure is validated against", (-360.0, 100000.0),
                    old=f"table.{name}")
              for name in LIMIT_NAMES if name != "trajectory"]
    limits.append(Param("table.trajectory", defaults.trajectory,
                        "motion profile the table runs: trapezoidal or s_curve"))
    declare_params(node, limits)


def timing_value(node, name):
    """A timing value (TIMING) in seconds, read under its parameter name <name>_s."""
    return node.get_parameter(f"{name}_s").value


# s a read-ahead of a node's parameters may take (its answers may be lost at first: autocal_core.services).
READ_AHEAD_TIMEOUT_S = 10.0


def _python(value):
    """A ParameterValue as the run's record keeps it (sequences as lists)."""
    value = parameter_value_to_python(value)
    return value if isinstance(value, (bool, int, float, str, type(None))) else list(value)


def _query(lister, getter, timeout, closing):
    """One node's parameters (name -> value); {} when it does not answer."""
    listing = call(lister, ListParameters.Request(), timeout, closing)
    if listing is None or not listing.result.names:
        return {}
    names = list(listing.result.names)
    values = call(getter, GetParameters.Request(names=names), timeout, closing)
    if values is None:
        return {}
    return {n: _python(v) for n, v in zip(names, values.values)}


def _parameter_nodes(node, skip, known=()):
    """(name, namespace) of every node of the rig, but those in skip, that offers parameter services.

    The rig is the asking node's namespace (--rig): another rig's nodes in the same domain are not asked.
    A command-line client may offer no parameter services. known: nodes taken as they are, without asking
    the graph for their services again.
    """
    return [(name, namespace) for name, namespace in node.get_node_names_and_namespaces()
            if namespace == node.get_namespace() and name not in skip and not name.startswith("_")
            and ((name, namespace) in known
                 or any(service.endswith("/get_parameters") for service, _ in
                        node.get_service_names_and_types_by_node(name, namespace)))]


class ParameterClients:
    """The clients of the rig's nodes' parameter services, made as each node is first seen, and each node's
    parameters read then, ahead of any run, and kept current from /parameter_events.

    A client made at the moment of its call loses the first answers while the server matches it
    (autocal_core.services: asked again after 0.2 s, twice per node, list then get), and even answered at once
    the reads were a tenth of a second of every run's start. A node whose parameters changed while they were
    being read (an event in between: which came first is not known) is read again at the run's start; so is a
    node seen again after it left the graph (a restart), and one that has not answered yet.
    skip: node names not to ask (the asking process' own). refresh() runs from a timer while the sequencer
    is idle; closing() tells the reads ahead to give up (the node shuts down).
    """

    def __init__(self, node, skip=(), callback_group=None, closing=lambda: False):
        self.node, self.callback_group, self.closing = node, callback_group, closing
        self.skip = set(skip) | {node.get_name()}
        self._made = {}
        self._values = {}       # target -> its parameters, read ahead and kept current
        self._asking = {}       # target -> True while its read ahead is out, False once an event came meanwhile
        self._lock = threading.Condition()
        node.create_subscription(ParameterEvent, "/parameter_events", self._on_event, qos_profile_parameter_events,
                                 callback_group=callback_group)

    def targets(self):
        with self._lock:
            known = set(self._made)
        return _parameter_nodes(self.node, self.skip, known)

    def refresh(self):
        """Makes the clients of the nodes seen for the first time (the graph is asked for new nodes' services
        only) and reads their parameters in a thread; forgets what it read of a node no longer in the graph."""
        targets = self.targets()
        with self._lock:
            for gone in set(self._values) - set(targets):
                del self._values[gone]
            new = [t for t in targets if t not in self._values and t not in self._asking]
            for target in new:
                self._asking[target] = True
        for target in new:
            threading.Thread(target=self._read_ahead, args=(target,), name="parameters-ahead", daemon=True).start()

    def _read_ahead(self, target):
        values = {}
        try:
            values = _query(*self.of(target), READ_AHEAD_TIMEOUT_S, self.closing)
        finally:
            with self._lock:
                if values and self._asking.get(target):
                    self._values[target] = values
                self._asking.pop(target, None)
                self._lock.notify_all()

    def _on_event(self, event):
        namespace, _, name = event.node.rpartition("/")
        target = (name, namespace or "/")
        with self._lock:
            if target in self._asking:
                self._asking[target] = False
                return
            values = self._values.get(target)
            if values is None:
                return
            for parameter in (*event.new_parameters, *event.changed_parameters):
                values[parameter.name] = _python(parameter.value)
            for parameter in event.deleted_parameters:
                values.pop(parameter.name, None)

    def known(self, target, timeout=0.0):
        """A copy of a node's parameters as read ahead and kept current; None when they must be read now.

        timeout: s to wait for a read ahead under way (it was asked first: its answer comes before a new one's).
        """
        with self._lock:
            self._lock.wait_for(lambda: target not in self._asking or self.closing(), timeout)
            values = self._values.get(target)
            return None if values is None else dict(values)

    def of(self, target):
        """(list_parameters, get_parameters) clients of a (name, namespace) node."""
        with self._lock:
            made = self._made.get(target)
            if made is None:
                name, namespace = target
                base = f"{namespace.rstrip('/')}/{name}"
                made = (self.node.create_client(ListParameters, f"{base}/list_parameters",
                                                callback_group=self.callback_group),
                        self.node.create_client(GetParameters, f"{base}/get_parameters",
                                                callback_group=self.callback_group))
                self._made[target] = made
            return made


def graph_parameters(clients, closing=lambda: False, timeout=1.0, expect=()):
    """node path -> parameters of every node of the rig that offers parameter services, the asking node's too.

    What ParameterClients read ahead is taken as it is; the other nodes are asked all at once: one after the
    other, discovering each node's parameter services added a second or two to every run's start.
    expect: node names the run needs (the table's limits): their parameter services are waited for up to
    `timeout`, since discovery of a node and of its services arrive apart, and late on a loaded machine.
    """
    node = clients.node
    deadline = time.monotonic() + timeout
    targets = clients.targets()
    while (not set(expect) <= {name for name, _ in targets} and time.monotonic() < deadline and not closing()):
        time.sleep(0.05)  # polls the graph: rclpy offers no wait for a node's services
        targets = clients.targets()
    # A read ahead still under way is waited for (it may have lost its first answers already); the wait is
    # the whole timeout at most, shared by the nodes (they are read in parallel).
    answers = {target: clients.known(target, max(0.0, deadline - time.monotonic())) for target in targets}
    unknown = [target for target, values in answers.items() if values is None]
    made = {target: clients.of(target) for target in unknown}
    if unknown:
        with concurrent.futures.ThreadPoolExecutor(max_workers=len(unknown)) as pool:
            left = max(0.1, deadline - time.monotonic())
            answers.update(zip(unknown, pool.map(lambda t: _query(*made[t], left, closing), unknown)))
    found = {}
    for (name, namespace), values in answers.items():
        if values:
            found[f"{namespace.rstrip('/')}/{name}"] = values
        else:
            node.get_logger().warning(f"no parameters from node {namespace.rstrip('/')}/{name}: not recorded")
    names = node.list_parameters([], 0).names
    found[node.get_fully_qualified_name()] = {p.name: p.value for p in node.get_parameters(names)}
    return found


def of_node(parameters, name):
    """The parameters of the node called `name` (any namespace) in graph_parameters' answer; None without one."""
    return next((v for k, v in parameters.items() if k.rsplit("/", 1)[-1] == name), None)
