"""The rig's node parameters a run records, read ahead (calib_sequencer/parameters.py): read as a node appears,
kept current from /parameter_events, read again after a restart, and what a run's start takes is the node's
value at that moment."""

import os
import signal

from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter

from calib_sequencer import parameters
from rostest_support import call_until_answered, wait_for


def _set(node, target, name, value):
    client = node.create_client(SetParameters, f"/{target}/set_parameters")
    try:
        wait_for(client.service_is_ready, 30, message=client.srv_name)
        answer = call_until_answered(client, SetParameters.Request(parameters=[Parameter(name, value=value)
                                                                               .to_parameter_msg()]))
        assert answer.results[0].successful, answer.results[0].reason
    finally:
        node.destroy_client(client)


def test_parameters_read_ahead_follow_changes_and_restarts(spinning_node, node_processes):
    clients = parameters.ParameterClients(spinning_node)
    timer = spinning_node.create_timer(0.2, clients.refresh)
    target = ("ahead_solver", "/")
    try:
        solver = node_processes("calib_solver", ["--ros-args", "-r", "__node:=ahead_solver",
                                                 "-p", "use_sim_time:=false"])
        wait_for(lambda: clients.known(target) is not None, 60, message="the solver's parameters read ahead",
                 processes=[solver])
        assert clients.known(target)["use_sim_time"] is False
        # A change after the read: its event updates what is kept, and a run's start takes the new value
        # without asking: the solver, stopped (SIGSTOP), could not answer.
        _set(spinning_node, "ahead_solver", "use_sim_time", True)
        wait_for(lambda: clients.known(target)["use_sim_time"] is True, 10, message="the change's event")
        os.kill(solver.pid, signal.SIGSTOP)
        try:
            found = parameters.graph_parameters(clients, timeout=2.0)
        finally:
            os.kill(solver.pid, signal.SIGCONT)
        assert found["/ahead_solver"]["use_sim_time"] is True
        assert found["/ahead_solver"] == clients.known(target)
        # A node that leaves is forgotten; started again (with other values), it is read again.
        solver.close()
        wait_for(lambda: clients.known(target) is None, 30, message="the solver forgotten once gone")
        again = node_processes("calib_solver", ["--ros-args", "-r", "__node:=ahead_solver",
                                                "-p", "use_sim_time:=false"])
        wait_for(lambda: clients.known(target) is not None, 60, message="the new solver's parameters read ahead",
                 processes=[again])
        assert clients.known(target)["use_sim_time"] is False
    finally:
        spinning_node.destroy_timer(timer)


def test_a_run_start_reads_a_node_not_read_ahead(spinning_node, node_processes):
    # No refresh has run: nothing is known, and graph_parameters asks the node itself.
    clients = parameters.ParameterClients(spinning_node)
    solver = node_processes("calib_solver", ["--ros-args", "-r", "__node:=unread_solver", "-p", "use_sim_time:=true"])
    wait_for(lambda: ("unread_solver", "/") in clients.targets(), 60, message="the solver in the graph",
             processes=[solver])
    assert clients.known(("unread_solver", "/")) is None
    found = parameters.graph_parameters(clients, timeout=10.0, expect=("unread_solver",))
    assert found["/unread_solver"]["use_sim_time"] is True
