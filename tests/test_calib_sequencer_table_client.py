"""calib_sequencer.table_client.TableClient.missing: the table's actions count as available once they answer.

A run sends its first goal (HOME) as soon as missing() says the table is there. Seeing the table's endpoints is
not enough: a server that has not yet matched the sequencer's readers sends its answer into the void and the run
aborts with the table moving. missing() asks each action's cancel service (a goal it never had) until it is
answered. Here the table's node exists (its endpoints are in the graph) but is not spun until the test says so:
an action that does not answer is reported missing, though wait_for_server already sees it.
"""

from calib_interfaces.action import Home, MoveTo, Rotate
from rclpy.action import ActionServer
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from calib_sequencer.table_client import TableClient
from rostest_support import Spinning


def _servers(context, namespace):
    node = Node("table_stand_in", namespace=namespace, context=context)
    servers = [ActionServer(node, kind, f"table/{name}", lambda handle: None)
               for kind, name in ((Home, "home"), (MoveTo, "move_to"), (Rotate, "rotate"))]
    return node, servers


def test_an_action_counts_as_available_only_once_its_server_answers(ros_context):
    namespace = "/table_client_probe"
    table_node, servers = _servers(ros_context, namespace)
    node = Node("sequencer_stand_in", namespace=namespace, context=ros_context)
    client = TableClient(node, ReentrantCallbackGroup(), notify=lambda: None)
    spinning = Spinning(ros_context, node)
    table = None
    try:
        assert client.home_client.wait_for_server(timeout_sec=30)
        assert client.missing(1.0) == "table/home"       # seen in the graph, but not answering
        table = Spinning(ros_context, table_node)
        assert client.missing(30.0) is None
    finally:
        if table is not None:
            table.close()
        spinning.close()
        for server in servers:
            server.destroy()
        node.destroy_node()
        table_node.destroy_node()


def test_a_missing_action_is_named(ros_context):
    namespace = "/table_client_missing"
    table_node, servers = _servers(ros_context, namespace)
    servers.pop().destroy()                               # no table/rotate
    node = Node("sequencer_stand_in", namespace=namespace, context=ros_context)
    client = TableClient(node, ReentrantCallbackGroup(), notify=lambda: None)
    try:
        with Spinning(ros_context, node, table_node):
            assert client.missing(2.0) == "table/rotate"
    finally:
        for server in servers:
            server.destroy()
        node.destroy_node()
        table_node.destroy_node()
