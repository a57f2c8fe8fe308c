"""The operator_console node reads the table node's limits even when the answer to its first question is lost.

Fast DDS drops an answer to a client the server has not matched yet, and the console asks as soon as it sees
the service; a dropped answer never completes, and the console waited for it for ever (its page then never
showed the table's limits). Here the table's get_parameters service never answers the first question (its
callback holds it until the test ends) and answers the next ones with no value set (the limits' defaults).
"""

from rcl_interfaces.msg import ParameterValue
from rcl_interfaces.srv import GetParameters

from rostest_support import HeldFirst, wait_for
from test_operator_console_browser import request, start_console


def _defaults(question, response):
    response.values = [ParameterValue() for _ in question.names]    # not set: the limits' defaults
    return response


def test_the_table_limits_are_asked_again_when_the_first_answer_never_comes(ros_context, node_processes, tmp_path):
    table = HeldFirst(ros_context, GetParameters, "/rotary_table/get_parameters", _defaults, "rotary_table",
                      start_parameter_services=False)
    try:
        console, url = start_console(node_processes, tmp_path)
        wait_for(lambda: table.requests >= 1, 30, message="the console's first question", processes=[console])
        wait_for(lambda: request(url + "api/state")[1]["limits"] is not None, 30,
                 message="the table limits on the console after the first answer was lost", processes=[console])
        assert table.requests >= 2
        assert request(url + "api/state")[1]["limits"]["max_speed"] > 0
        assert console.alive()
    finally:
        table.close()
